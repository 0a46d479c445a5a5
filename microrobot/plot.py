"""`microrobot plot RUN_DIR`: PNG figures of a run in the style of the paper's figures.

Needs matplotlib (`pip install -e '.[plot]'`). Reads the run's time series and scenario.json;
displays µm, µN and mm (the files stay SI). Every figure names the axes it shows.

Open loop (Figs. 2-4): the driven stage's position vs time, drive force vs displacement.
Force control (Figs. 7-9): contact and desired force, the force axis's position and reference,
and the tip-wafer gap (the tip_gap column: MuJoCo's distance, negative in contact), then a
close-up of the first contact (Fig. 8).
Motion control (the robot's tours too): every moving axis's position and its tracking error
e1 = x - x_d. Pick-and-place: the forces on the handled part, the gap and every axis.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from microrobot.output import read_timeseries

UM, UN, MM = 1e6, 1e6, 1e3  # display scales: m -> µm, N -> µN, m -> mm
MOVING_SPAN_M = 1e-9  # an axis whose position spans less than this over the run is not plotted as moving


class PlotError(Exception):
    """The run directory's files cannot be plotted: one line saying which and why."""


def plot_run(run_dir: Path) -> list[Path]:
    """Write the figures for one run directory; returns the PNG paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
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
    mode = scenario["control"]["mode"]
    if scenario.get("task", {}).get("kind") == "pick_and_place":
        figures.pick_and_place()
    elif mode == "open_loop":
        figures.open_loop()
    elif mode == "force":
        figures.force()
    else:
        figures.motion()
    return figures.written


class _Figures:
    def __init__(self, run_dir: Path, scenario: dict, col: dict, plt):
        self.run_dir, self.s, self.col, self.plt = run_dir, scenario, col, plt
        self.t = col["t"]
        self.name = scenario["name"]
        self.written: list[Path] = []

    # --- helpers ------------------------------------------------------------------------

    def save(self, fig, stem: str) -> None:
        path = self.run_dir / f"{stem}.png"
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        self.plt.close(fig)
        self.written.append(path)

    def rotary(self, axis: str) -> bool:
        return self.s["layout"]["axes"][axis]["kind"] == "rotary"

    def scaled(self, axis: str, values: np.ndarray) -> tuple[np.ndarray, str]:
        """An axis's position-like values for display: mrad on a rotary stage; on a linear one mm,
        or µm where the axis moves less than a millimetre over the run (the paper's bench figures)."""
        if self.rotary(axis):
            return values * 1e3, "mrad"
        small = np.ptp(self.col[f"{axis}.pos"]) < 1e-3
        return (values * UM, "µm") if small else (values * MM, "mm")

    def axes_named(self) -> list[str]:
        return [a for a in self.s["layout"]["axes"] if f"{a}.pos" in self.col]

    def moving_axes(self) -> list[str]:
        return [a for a in self.axes_named() if np.ptp(self.col[f"{a}.pos"]) > MOVING_SPAN_M]

    def gap(self, a) -> None:
        if "tip_gap" in self.col:
            a.plot(self.t, self.col["tip_gap"] * UM, lw=0.8, color="C0", label="tip–wafer gap")
            a.axhline(0.0, color="k", lw=0.6, ls=":", label="wafer surface")
            a.set(ylabel="tip–wafer gap [µm]")
            a.legend(loc="upper right")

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
        self.save(fig, "openloop")

    def force_axis(self) -> str:
        """force.axis, or the one tool-chain stage along the approach (as layout.force_axis resolves it)."""
        if self.s["force"].get("axis"):
            return self.s["force"]["axis"]
        lay = self.s["layout"]
        along = [n for n in lay["stack"]["tool"] if lay["axes"][n]["kind"] == "linear"
                 and lay["axes"][n]["direction"] == lay["tool"]["approach"][-1]]
        return along[0] if along else self.axes_named()[0]

    def force(self) -> None:
        axis = self.force_axis()
        t, col = self.t, self.col
        panels = 3 if "tip_gap" in col else 2
        fig, ax = self.plt.subplots(panels, 1, figsize=(8, 2.6 * panels + 0.5), sharex=True)
        a1, a2 = ax[0], ax[1]
        a1.plot(t, col["f_desired"] * UN, color="C2", lw=1.2, label="desired force f_cd (0 before force control)")
        a1.plot(t, col["f_contact"] * UN, color="C0", lw=0.7, label="contact force (true)")
        a1.set(ylabel="force [µN]", title=f"{self.name}: force control on {axis}")
        a1.legend(loc="upper left")
        # The reference first and thin, the stage on top: at 100 kHz x_d chatters over a wide band.
        x, unit = self.scaled(axis, col[f"{axis}.pos"] - col[f"{axis}.pos"][0])
        xd, _ = self.scaled(axis, col[f"{axis}.pos_des"] - col[f"{axis}.pos"][0])
        a2.plot(t, xd, color="C1", lw=0.5, alpha=0.8, label=f"{axis}: reference x_d", zorder=1)
        a2.plot(t, x, color="C0", lw=1.0, label=f"{axis}: stage position", zorder=2)
        a2.set(ylabel=f"{axis}: position − x(0) [{unit}]")
        a2.legend(loc="center right")
        if panels == 3:
            self.gap(ax[2])
            lo = min(0.0, float(col["tip_gap"].min()) * UM)
            ax[2].set_ylim(lo - 0.5, max(lo, 0.0) + 20.0)  # the last 20 µm of the approach
        ax[-1].set(xlabel="time [s]")
        for a in ax:
            a.grid(alpha=0.3)
        self.save(fig, "force")
        touching = np.nonzero(col["f_contact"] > 0)[0]
        if len(touching):
            t0 = t[touching[0]]
            sel = (t >= t0 - 0.005) & (t <= t0 + 0.1)
            fig, a = self.plt.subplots(figsize=(8, 3.5))
            a.plot((t[sel] - t0) * 1e3, col["f_contact"][sel] * UN, lw=0.8, label="contact force (true)")
            a.axhline(self.s["force"]["desired_n"] * UN, color="C2", ls="--", lw=0.8, label="desired force f_cd")
            a.set(xlabel=f"time after first contact ({t0:.4f} s) [ms]", ylabel="force [µN]",
                  title=f"{self.name}: first contact close-up ({axis})")
            a.legend(loc="upper right")
            a.grid(alpha=0.3)
            self.save(fig, "first_contact")

    def motion(self) -> None:
        axes = self.moving_axes() or self.axes_named()[:1]
        fig, ax = self.plt.subplots(len(axes), 2, figsize=(11, 2.2 * len(axes) + 0.6), sharex=True, squeeze=False)
        for row, axis in zip(ax, axes):
            x, unit = self.scaled(axis, self.col[f"{axis}.pos"])
            row[0].plot(self.t, x, lw=0.9, label="stage")
            if f"{axis}.pos_des" in self.col:
                xd, _ = self.scaled(axis, self.col[f"{axis}.pos_des"])
                row[0].plot(self.t, xd, "--", lw=0.8, label="reference x_d")
                e1 = self.col[f"{axis}.pos"] - self.col[f"{axis}.pos_des"]
                e_scale, e_unit = (1e6, "µrad") if self.rotary(axis) else (UM, "µm")
                row[1].plot(self.t, e1 * e_scale, lw=0.8)
                row[1].set(ylabel=f"{axis}: e1 = x − x_d [{e_unit}]")
            row[0].set(ylabel=f"{axis}: position [{unit}]")
            row[0].legend(loc="best", fontsize=8)
            for a in row:
                a.grid(alpha=0.3)
        ax[0][0].set_title(f"{self.name}: moving axes ({', '.join(axes)})")
        ax[0][1].set_title("tracking error e1 = x − x_d")
        for a in ax[-1]:
            a.set(xlabel="time [s]")
        self.save(fig, "motion")

    def pick_and_place(self) -> None:
        t, col = self.t, self.col
        fig, (a1, a2) = self.plt.subplots(2, 1, figsize=(10, 6), sharex=True)
        for c, label in (("f_grip", "grip force (sensor)"), ("f_part_finger", "part–left finger (true)"),
                         ("f_part_wafer", "part–wafer (true)")):
            if c in col:
                a1.plot(t, col[c] * UN, lw=0.8, label=label)
        a1.set(ylabel="force [µN]", title=f"{self.name}: forces on the handled part")
        a1.legend(loc="upper left")
        a1.grid(alpha=0.3)
        self.gap(a2)
        a2.set(xlabel="time [s]")
        a2.grid(alpha=0.3)
        self.save(fig, "pick_and_place_forces")
        self.motion()
