"""`microrobot plot RUN_DIR`: PNG figures of a run in the style of the paper's figures.

Needs matplotlib (`pip install -e '.[plot]'`). Reads the run's time series and scenario.json;
displays µm, µN and mm (the files stay SI). Every figure names the axes it shows.

Open loop (Figs. 2-4): the driven stage's position vs time, drive force vs displacement.
Force control (Figs. 7-9): contact and desired force, the force axis's position and reference,
and the tip-wafer gap (the tip_gap column: MuJoCo's distance, negative in contact), then a
close-up of the first contact (Fig. 8).
Motion control (the robot's tours too): every moving axis's position and e1 = x - x_d (a
tracking error under motion control; under force control x_d is the force loop's output and
e1 an offset, so those intervals are marked). Pick-and-place: the forces on the handled part
with the Z force setpoint, the gap (logarithmic above 10 µm, and a close-up of its lowest
30 µm) and every axis.

Every time axis carries the run's phases: bands from metrics.json's `events` (each event
starts a phase that lasts until the next; pick-and-place phases are coloured by kind, with
the part named above), and strips along the bottom where force control is on: the force
axis wherever f_desired > 0, and a pick-and-place gripper from the grip sensor's touch in
`grasp` to its relax in `release` (the task switches the gripper's mode at those readings).
Rotary positions are shown in degrees, their errors in µrad.
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from microrobot.plant.stage_kinds import KINDS
from microrobot.results.output import read_timeseries
from microrobot.tasks.registry import DEFAULT_KIND, TASK_KINDS

UM, UN, MM = 1e6, 1e6, 1e3  # display scales: m -> µm, N -> µN, m -> mm
MOVING_SPAN_M = 1e-9  # an axis whose position spans less than this over the run is not plotted as moving
GAP_LINEAR_UM = 10.0  # the gap axis is linear below this, logarithmic above (symlog)
CLOSE_UP_UM = 30.0  # the gap close-up: its lowest this many µm
PHASE_GID = "phase"  # gid of a phase band (tests find them by it), FORCE_GID of a force-control strip
FORCE_GID = "force-control"
PHASE_COLOURS = {"move": "#9ecae1", "approach": "#fdae6b", "grasp": "#a1d99b", "lift": "#bcbddc",
                 "rotate": "#c7e9c0", "place": "#fc9272", "release": "#d6a77a", "retract": "#fbb4d9"}
OTHER_COLOURS = ("#9ecae1", "#fdd0a2", "#c7e9c0", "#dadaeb", "#fcbba1", "#d9d9d9")


@dataclasses.dataclass(frozen=True)
class Phase:
    t0: float
    t1: float
    kind: str  # the colour's key: a pick-and-place phase ("grasp"), or a scheduled task's action
    label: str  # the event's full text
    part: str = ""  # pick-and-place: "part 1 (0_0 -> a)"


def phases(run_dir: Path, t_end: float) -> list[Phase]:
    """The run's phases from metrics.json's events: each lasts until the next event (or t_end);
    zero-length ones (`placed`, `task done`) are left out. None where metrics.json has no events."""
    try:
        events = json.loads((run_dir / "metrics.json").read_text()).get("events") or []
        events = [(float(e["time_s"]), str(e["phase"])) for e in events]
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return []
    out = []
    for k, (t0, text) in enumerate(events):
        t1 = events[k + 1][0] if k + 1 < len(events) else t_end
        if t1 <= t0:
            continue
        part, sep, kind = text.partition("): ")
        if sep and part.startswith("part "):
            out.append(Phase(t0, t1, kind, text, part + ")"))
        else:
            out.append(Phase(t0, t1, text.split(":")[0], text))
    return out


def intervals(mask: np.ndarray, t: np.ndarray) -> list[tuple[float, float]]:
    """The (start, end) times of each run of True in mask (rows at times t)."""
    if not mask.any():
        return []
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, ends = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0] - 1
    return [(float(t[a]), float(t[b])) for a, b in zip(starts, ends)]


class PlotError(Exception):
    """The run directory's files cannot be plotted: one line saying which and why."""


def plot_run(run_dir: Path) -> list[Path]:
    """Write the figures for one run directory; returns the PNG paths."""
    paths = []
    for stem, fig in build_figures(run_dir):
        path = run_dir / f"{stem}.png"
        fig.savefig(path, dpi=110)
        _plt().close(fig)
        paths.append(path)
    return paths


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def build_figures(run_dir: Path) -> list[tuple[str, object]]:
    """The figures of one run directory, not saved: [(file stem, matplotlib Figure)]."""
    plt = _plt()
    import pyarrow as pa

    try:
        columns, rows = read_timeseries(run_dir)
    except (pa.ArrowException, OSError) as exc:
        raise PlotError(f"{run_dir}: the time series cannot be read ({str(exc).splitlines()[0]})") from None
    if len(rows) < 2 or "t" not in columns:
        raise PlotError(f"{run_dir}: the time series has {len(rows)} rows{'' if 't' in columns else ' and no t column'}"
                        f"; nothing to plot")
    try:
        scenario = json.loads((run_dir / "scenario.json").read_text())
        scenario["name"], scenario["control"]["mode"], scenario["layout"]["axes"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise PlotError(f"{run_dir / 'scenario.json'}: not a scenario written by a run ({exc})") from None
    col = {c: rows[:, i] for i, c in enumerate(columns)}
    figures = _Figures(run_dir, scenario, col, plt)
    figures.phases = phases(run_dir, float(col["t"][-1]))
    mode = scenario["control"]["mode"]
    if figures.pick():
        figures.pick_and_place()
    elif mode == "open_loop":
        figures.open_loop()
    elif mode == "force":
        figures.force()
    else:
        figures.motion()
    return figures.figures


class _Figures:
    def __init__(self, run_dir: Path, scenario: dict, col: dict, plt):
        self.run_dir, self.s, self.col, self.plt = run_dir, scenario, col, plt
        self.t = col["t"]
        self.name = scenario["name"]
        self.figures: list[tuple[str, object]] = []
        self.phases: list[Phase] = []
        self._forcing = None

    # --- helpers ------------------------------------------------------------------------

    def save(self, fig, stem: str, time_axes, offset: float = 0.0, scale: float = 1.0) -> None:
        """Mark the phases on every time axis (time shown as (t - offset) * scale), then keep the figure."""
        time_axes = list(time_axes)
        for a in time_axes:
            self.mark_phases(a, offset, scale)
        tops = [a for a in time_axes if not any(a is not b and a.get_position().y0 < b.get_position().y0
                                                and abs(a.get_position().x0 - b.get_position().x0) < 1e-6
                                                for b in time_axes)]
        for a in tops:
            self.label_phases(a, offset, scale)
        handles = self.phase_legend()
        rows = -(-len(handles) // 6)
        fig.tight_layout(rect=(0, 0, 1, 1 - (0.12 + 0.16 * rows) / fig.get_figheight() if handles else 1))
        if handles:
            fig.legend(handles=handles, loc="upper center", ncol=min(len(handles), 6), fontsize=7, frameon=False,
                       bbox_to_anchor=(0.5, 1.0))
        self.figures.append((stem, fig))

    def forcing(self) -> list[tuple[str, float, float]]:
        """(who, start, end) of every force-control interval: the force axis where f_desired > 0, a
        pick-and-place gripper from the grip sensor's touch in grasp to its relax in release."""
        if self._forcing is not None:
            return self._forcing
        out = []
        if "f_desired" in self.col:
            axis = self.force_axis() if self.s["control"]["mode"] == "force" or self.pick() else "the force axis"
            out += [(axis, a, b) for a, b in intervals(self.col["f_desired"] > 0, self.t)]
        grip = [a for a, st in self.s["layout"]["axes"].items() if st.get("kind") == "gripper"]
        if self.pick() and grip and "f_grip" in self.col:
            task = self.s["task"]
            force = task["grasp"]["grip_force_n"]
            touch = min(0.5 * force, task["approach"]["contact_threshold_n"]) if force > 0 else \
                task["approach"]["contact_threshold_n"]
            relax = 1.5 * task["release"]["relax_force_n"]
            f = self.col["f_grip"]
            for ph in self.phases:
                if ph.kind != "grasp":
                    continue
                rel = next((q for q in self.phases if q.part == ph.part and q.kind == "release"), None)
                sel = (self.t >= ph.t0) & (self.t < ph.t1) & (f >= touch)
                if not sel.any():
                    continue
                start = float(self.t[np.argmax(sel)])
                end = ph.t1
                if rel is not None:
                    after = (self.t >= rel.t0) & (self.t < rel.t1) & (f <= relax)
                    end = float(self.t[np.argmax(after)]) if after.any() else rel.t1
                out.append((grip[0], start, end))
        self._forcing = out
        return out

    def pick(self) -> bool:
        """The run's task handles parts: its figure is the gripper's and the parts' forces over its phases."""
        kind = TASK_KINDS.get(self.s.get("task", {}).get("kind", DEFAULT_KIND))
        return kind is not None and kind.plot_parts

    def colour(self, kind: str) -> str:
        if kind in PHASE_COLOURS:
            return PHASE_COLOURS[kind]
        kinds = list(dict.fromkeys(p.kind for p in self.phases if p.kind not in PHASE_COLOURS))
        return OTHER_COLOURS[kinds.index(kind) % len(OTHER_COLOURS)]

    def mark_phases(self, a, offset: float = 0.0, scale: float = 1.0) -> None:
        """Bands for the phases and strips for force control on one time axis (its range kept)."""
        lo, hi = a.get_xlim()
        for ph in self.phases:
            a.axvspan((ph.t0 - offset) * scale, (ph.t1 - offset) * scale, color=self.colour(ph.kind), alpha=0.25,
                      lw=0, zorder=0, gid=PHASE_GID, label=f"_phase {ph.label}")
        who = list(dict.fromkeys(w for w, _, _ in self.forcing()))
        for w, t0, t1 in self.forcing():
            k = who.index(w)
            a.axvspan((t0 - offset) * scale, (t1 - offset) * scale, ymin=0.0 + 0.035 * k, ymax=0.03 + 0.035 * k,
                      color=("#d62728", "#7b3294")[k % 2], alpha=0.8, lw=0, zorder=1, gid=FORCE_GID,
                      label=f"_force control on {w}")
        a.set_xlim(lo, hi)  # the bands must not widen the axis beyond its data

    def label_phases(self, a, offset: float = 0.0, scale: float = 1.0) -> None:
        """Phase names in the bands wide enough for them, and each part above its phases."""
        if any(p.part for p in self.phases):  # room above the axis for the parts
            a.set_title(a.get_title(), pad=24, fontsize=a.title.get_fontsize())
        lo, hi = a.get_xlim()
        span = hi - lo
        for ph in self.phases:
            x0, x1 = (ph.t0 - offset) * scale, (ph.t1 - offset) * scale
            if x1 < lo or x0 > hi:
                continue
            if (x1 - x0) / span >= (0.025 if ph.part else 0.06):  # wide enough for its name
                a.text(0.5 * (max(x0, lo) + min(x1, hi)), 0.98, ph.kind, transform=a.get_xaxis_transform(),
                       rotation=90 if ph.part else 0, ha="center", va="top", fontsize=6, color="0.25",
                       gid=PHASE_GID, clip_on=True)
        for part in dict.fromkeys(p.part for p in self.phases if p.part):
            own = [p for p in self.phases if p.part == part]
            x0, x1 = (own[0].t0 - offset) * scale, (own[-1].t1 - offset) * scale
            a.annotate("", xy=(x0, 1.02), xytext=(x1, 1.02), xycoords=a.get_xaxis_transform(),
                       arrowprops=dict(arrowstyle="<->", lw=0.6, color="0.4"), annotation_clip=False)
            a.text(0.5 * (x0 + x1), 1.035, part.replace("->", "→"), transform=a.get_xaxis_transform(), ha="center",
                   va="bottom", fontsize=7, color="0.2", gid=PHASE_GID)

    def phase_legend(self) -> list:
        from matplotlib.patches import Patch

        handles = [Patch(color=self.colour(k), alpha=0.5, label=k if any(p.part for p in self.phases) else
                   next(p.label for p in self.phases if p.kind == k))
                   for k in dict.fromkeys(p.kind for p in self.phases)]
        who = list(dict.fromkeys(w for w, _, _ in self.forcing()))
        handles += [Patch(color=("#d62728", "#7b3294")[k % 2], label=f"force control on {w} (strip)")
                    for k, w in enumerate(who)]
        return handles

    def rotary(self, axis: str) -> bool:
        return KINDS[self.s["layout"]["axes"][axis]["kind"]].rotary

    def scaled(self, axis: str, values: np.ndarray) -> tuple[np.ndarray, str]:
        """An axis's position-like values for display: degrees on a rotary stage; on a linear one mm,
        or µm where the axis moves less than a millimetre over the run (the paper's bench figures)."""
        if self.rotary(axis):
            return np.degrees(values), "°"
        small = np.ptp(self.col[f"{axis}.pos"]) < 1e-3
        return (values * UM, "µm") if small else (values * MM, "mm")

    def axes_named(self) -> list[str]:
        return [a for a in self.s["layout"]["axes"] if f"{a}.pos" in self.col]

    def moving_axes(self) -> list[str]:
        return [a for a in self.axes_named() if np.ptp(self.col[f"{a}.pos"]) > MOVING_SPAN_M]

    def gap(self, a, close_up: bool = False) -> None:
        """The tip-wafer gap: on a symlog axis (linear to 10 µm, logarithmic above: the whole travel
        and the approach), or close_up: clipped to its lowest CLOSE_UP_UM (contact and the last
        part of each descent)."""
        if "tip_gap" not in self.col:
            return
        g = self.col["tip_gap"] * UM
        a.plot(self.t, g, lw=0.8, color="C0", label="tip–wafer gap")
        a.axhline(0.0, color="k", lw=0.6, ls=":", label="wafer surface (gap 0)")
        if close_up:
            lo = float(g.min())
            bottom = min(lo, 0.0) if lo < CLOSE_UP_UM / 3 else lo  # the wafer surface in view where it is near
            a.set_ylim(bottom - 0.05 * CLOSE_UP_UM, lo + CLOSE_UP_UM)
            a.set(ylabel=f"gap, lowest {CLOSE_UP_UM:g} µm [µm]")
            a.text(0.005, 0.96, f"close-up: clipped to {lo:.4g} … {lo + CLOSE_UP_UM:.4g} µm", fontsize=7, va="top",
                   transform=a.transAxes, color="0.3")
        else:
            a.set_yscale("symlog", linthresh=GAP_LINEAR_UM, linscale=0.7)
            a.set_ylim(min(-1.0, float(g.min()) * 1.2), max(2 * GAP_LINEAR_UM, float(g.max()) * 1.5))
            a.set(ylabel=f"tip–wafer gap [µm]\n(linear to {GAP_LINEAR_UM:g}, log above)")
        a.legend(loc="upper right", fontsize=8)

    # --- figures --------------------------------------------------------------------------

    def open_loop(self) -> None:
        axis = self.s["drive"]["axis"]
        x, f = self.col[f"{axis}.pos"], self.col[f"{axis}.f_motor"]
        fig, (a1, a2) = self.plt.subplots(1, 2, figsize=(10, 4))
        a1.plot(self.t, (x - x[0]) * UM, lw=0.8)
        a1.set(xlabel="time [s]", ylabel=f"{axis}: position − x(0) [µm]", title=f"{self.name}: {axis} position")
        a2.plot((x - x[0]) * UM, f, lw=0.6)
        a2.set(xlabel=f"{axis}: displacement [µm]", ylabel=f"{axis}: motor force K_f·i [N]",
               title=f"{axis}: drive force vs displacement")
        for a in (a1, a2):
            a.grid(alpha=0.3)
        self.save(fig, "openloop", [a1])  # a2's axis is displacement, not time

    def force_axis(self) -> str:
        """force.axis, or the one tool-chain stage along the approach (as layout.force_axis resolves it)."""
        if self.s["force"].get("axis"):
            return self.s["force"]["axis"]
        lay = self.s["layout"]
        along = [n for n in lay["stack"]["tool"] if KINDS[lay["axes"][n]["kind"]].linear
                 and lay["axes"][n]["direction"] == lay["tool"]["approach"][-1]]
        return along[0] if along else self.axes_named()[0]

    def force(self) -> None:
        axis = self.force_axis()
        t, col = self.t, self.col
        panels = 3 if "tip_gap" in col else 2
        fig, ax = self.plt.subplots(panels, 1, figsize=(8, 2.6 * panels + 0.9), sharex=True)
        a1, a2 = ax[0], ax[1]
        a1.plot(t, col["f_desired"] * UN, color="C2", lw=1.2, label="desired force f_cd (0 before force control)")
        a1.plot(t, col["f_contact"] * UN, color="C0", lw=0.7, label="contact force (true)")
        a1.set(ylabel="force [µN]")
        a1.set_title(f"{self.name}: force control on {axis}", pad=14)
        a1.legend(loc="center left", fontsize=8)
        # The reference first and thin, the stage on top: at 100 kHz x_d chatters over a wide band.
        x, unit = self.scaled(axis, col[f"{axis}.pos"] - col[f"{axis}.pos"][0])
        xd, _ = self.scaled(axis, col[f"{axis}.pos_des"] - col[f"{axis}.pos"][0])
        a2.plot(t, xd, color="C1", lw=0.5, alpha=0.8, label=f"{axis}: reference x_d", zorder=1)
        a2.plot(t, x, color="C0", lw=1.0, label=f"{axis}: stage position", zorder=2)
        a2.set(ylabel=f"{axis}: position − x(0) [{unit}]")
        a2.legend(loc="center right", fontsize=8)
        if panels == 3:
            self.gap(ax[2], close_up=True)
        ax[-1].set(xlabel="time [s]")
        for a in ax:
            a.grid(alpha=0.3)
        self.save(fig, "force", ax)
        touching = np.nonzero(col["f_contact"] > 0)[0]
        if len(touching):
            t0 = t[touching[0]]
            sel = (t >= t0 - 0.005) & (t <= t0 + 0.1)
            fig, a = self.plt.subplots(figsize=(8, 3.9))
            a.plot((t[sel] - t0) * 1e3, col["f_contact"][sel] * UN, lw=0.8, label="contact force (true)")
            a.axhline(self.s["force"]["desired_n"] * UN, color="C2", ls="--", lw=0.8, label="desired force f_cd")
            a.set(xlabel=f"time after first contact ({t0:.4f} s) [ms]", ylabel="force [µN]")
            a.set_title(f"{self.name}: first contact close-up ({axis})", pad=14)
            a.legend(loc="upper right", fontsize=8)
            a.grid(alpha=0.3)
            self.save(fig, "first_contact", [a], offset=t0, scale=1e3)

    def motion(self) -> None:
        axes = self.moving_axes() or self.axes_named()[:1]
        forced = {w for w, _, _ in self.forcing()}
        fig, ax = self.plt.subplots(len(axes), 2, figsize=(11, 2.2 * len(axes) + 1.0), sharex=True, squeeze=False)
        for row, axis in zip(ax, axes):
            x, unit = self.scaled(axis, self.col[f"{axis}.pos"])
            row[0].plot(self.t, x, lw=0.9, label="stage")
            if f"{axis}.pos_des" in self.col:
                xd, _ = self.scaled(axis, self.col[f"{axis}.pos_des"])
                row[0].plot(self.t, xd, "--", lw=0.8, label="reference x_d")
                e1 = self.col[f"{axis}.pos"] - self.col[f"{axis}.pos_des"]
                e_scale, e_unit = (1e6, "µrad") if self.rotary(axis) else (UM, "µm")
                row[1].plot(self.t, e1 * e_scale, lw=0.8)
                if axis in forced:  # under force control x_d is the force loop's output: e1 is an offset
                    row[1].set_ylabel(f"{axis}: x − x_d [{e_unit}]\n(an offset where force-controlled)", fontsize=8)
                else:
                    row[1].set(ylabel=f"{axis}: e1 = x − x_d [{e_unit}]")
            row[0].set(ylabel=f"{axis}: position [{unit}]")
            row[0].legend(loc="best", fontsize=8)
            for a in row:
                a.grid(alpha=0.3)
        ax[0][0].set_title(f"{self.name}: moving axes ({', '.join(axes)})", pad=14)
        ax[0][1].set_title("x − x_d: the tracking error e1 under motion control;\n"
                           "under force control (strips) the force loop's offset" if forced else
                           "tracking error e1 = x − x_d", pad=14, fontsize=9 if forced else None)
        for a in ax[-1]:
            a.set(xlabel="time [s]")
        self.save(fig, "motion", ax.ravel())

    def pick_and_place(self) -> None:
        t, col = self.t, self.col
        panels = 3 if "tip_gap" in col else 1
        fig, ax = self.plt.subplots(panels, 1, figsize=(11, 2.6 * panels + 1.4), sharex=True, squeeze=False)
        ax = ax[:, 0]
        a1 = ax[0]
        for c, label in (("f_grip", "grip force (sensor)"), ("f_part_finger", "part–left finger (true)"),
                         ("f_part_wafer", "part–wafer (true)")):
            if c in col:
                a1.plot(t, col[c] * UN, lw=0.8, label=label)
        if "f_desired" in col:
            a1.plot(t, col["f_desired"] * UN, lw=0.8, ls="--", color="k",
                    label=f"{self.force_axis()} force setpoint (seat, place, release press)")
        a1.set(ylabel="force [µN]")
        a1.set_title(f"{self.name}: forces on the handled part", pad=14)
        a1.legend(loc="best", fontsize=7)
        if panels == 3:
            self.gap(ax[1])
            self.gap(ax[2], close_up=True)
        ax[-1].set(xlabel="time [s]")
        for a in ax:
            a.grid(alpha=0.3)
        self.save(fig, "pick_and_place_forces", ax)
        self.motion()
