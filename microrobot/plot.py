"""`microrobot plot RUN_DIR`: PNG figures of a run in the style of the paper's figures.

Needs matplotlib (`pip install -e '.[plot]'`). Reads the run's timeseries.csv
and scenario.json; displays micrometres and micronewtons (the files stay SI).

Open loop (Figs. 2-4): position vs time, drive force vs displacement.
Force control (Figs. 7-9): contact force and position vs time, and a close-up
of the first contact (Fig. 8). Motion control: position and tracking error.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from microrobot.output import read_timeseries

UM, UN = 1e6, 1e6  # display scales: m -> um, N -> uN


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
        scenario["name"], scenario["control"]["mode"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise PlotError(f"{run_dir / 'scenario.json'}: not a scenario written by a run ({exc})") from None
    col = {c: rows[:, i] for i, c in enumerate(columns)}
    t = col["t"]
    name = scenario["name"]
    mode = scenario["control"]["mode"]
    written = []

    def save(fig, stem):
        path = run_dir / f"{stem}.png"
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    if mode == "open_loop":
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
        a1.plot(t, col["x.pos"] * UM, lw=0.8)
        a1.set(xlabel="time [s]", ylabel="position [um]", title=f"{name}: position")
        a2.plot(col["x.pos"] * UM, col["x.f_motor"], lw=0.6)
        a2.set(xlabel="displacement [um]", ylabel="motor force K_f u [N]", title="force vs displacement")
        for a in (a1, a2):
            a.grid(alpha=0.3)
        save(fig, "openloop")
    elif mode == "force":
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        a1.plot(t, col["f_contact"] * UN, lw=0.7, label="contact force")
        a1.plot(t, col["f_desired"] * UN, "--", lw=0.8, label="desired")
        a1.set(ylabel="force [uN]", title=f"{name}: force and position")
        a1.legend(loc="upper left")
        gap = scenario["layout"]["tool"]["clearance_m"]
        a2.plot(t, col["x.pos"] * UM, lw=0.8, label="stage")
        a2.plot(t, col["x.pos_des"] * UM, lw=0.6, alpha=0.7, label="x_d")
        a2.axhline(gap * UM, color="k", lw=0.6, ls=":", label="wafer")
        a2.set(xlabel="time [s]", ylabel="position [um]")
        a2.legend(loc="lower right")
        for a in (a1, a2):
            a.grid(alpha=0.3)
        save(fig, "force")
        touching = np.nonzero(col["f_contact"] > 0)[0]
        if len(touching):
            t0 = t[touching[0]]
            sel = (t >= t0 - 0.005) & (t <= t0 + 0.1)
            fig, a = plt.subplots(figsize=(8, 3.5))
            a.plot((t[sel] - t0) * 1e3, col["f_contact"][sel] * UN, lw=0.8)
            a.axhline(scenario["force"]["desired_n"] * UN, color="k", ls="--", lw=0.6)
            a.set(xlabel=f"time after first contact ({t0:.4f} s) [ms]", ylabel="force [uN]",
                  title=f"{name}: first contact close-up")
            a.grid(alpha=0.3)
            save(fig, "first_contact")
    else:
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        a1.plot(t, col["x.pos"] * 1e3, lw=0.8, label="stage")
        a1.plot(t, col["x.pos_des"] * 1e3, "--", lw=0.8, label="desired")
        a1.set(ylabel="position [mm]", title=f"{name}: tracking")
        a1.legend()
        a2.plot(t, (col["x.pos"] - col["x.pos_des"]) * UM, lw=0.8)
        a2.set(xlabel="time [s]", ylabel="error e1 [um]")
        for a in (a1, a2):
            a.grid(alpha=0.3)
        save(fig, "motion")
    return written
