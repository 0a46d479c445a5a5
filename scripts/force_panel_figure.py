"""A PNG of a recording's force panel through snap-in and snap-off (issue 18), rendered headless by Rerun's
native viewer (../shared/NOTES-mujoco-rerun.md: software Vulkan under a virtual X server, --screenshot-to).

The recording's own contact-force panel (its entities force/*: f_contact, f_measured, f_desired and the
adhesion laws' columns that are not zero, in uN, with the recording's colours) and the tip-wafer gap,
each over the whole run and zoomed on two instants: the snap-in (the first row of the run's
timeseries.parquet with f_contact > 0) and the snap-off (the last), in a blueprint of their own (an
.rbl opened with the recording).

usage: PYTHONPATH=. python scripts/force_panel_figure.py RUN_DIR OUT.png [HALF_WIDTH_S]
  e.g. (after `microrobot run adhesion_cycle_vdw_compliant`):
  PYTHONPATH=. python scripts/force_panel_figure.py runs/adhesion_cycle_vdw_compliant \
      docs/figures/adhesion_cycle_vdw_compliant_force.png
needs xvfb-run, mesa-vulkan-drivers, libvulkan1 (apt) and the venv's rerun.
"""
from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import rerun.blueprint as rrb

from microrobot.recording.recorder import APP_ID, FORCE, GAP
from microrobot.results.output import read_timeseries

FORCE_COLUMNS = ("f_contact", "f_measured", "f_desired")


def _view(name: str, contents, t0: float | None = None, t1: float | None = None) -> rrb.TimeSeriesView:
    axis_x = None
    if t0 is not None:
        axis_x = rrb.TimeAxis(view_range=rrb.TimeRange(start=rrb.TimeRangeBoundary.absolute(seconds=t0),
                                                       end=rrb.TimeRangeBoundary.absolute(seconds=t1)))
    return rrb.TimeSeriesView(name=name, contents=contents, axis_x=axis_x,
                              plot_legend=rrb.PlotLegend(corner=rrb.Corner2D.LeftTop, visible=True))


def blueprint(entities: list[str], snap_in_s: float, snap_off_s: float, half: float) -> rrb.Blueprint:
    a, b = (snap_in_s - half, snap_in_s + half), (snap_off_s - half, snap_off_s + half)
    rows = rrb.Vertical(
        _view("Contact force [uN]: the whole cycle", entities),
        rrb.Horizontal(_view(f"Contact force [uN]: snap-in, t = {a[0]:.3f} .. {a[1]:.3f} s", entities, *a),
                       _view(f"Contact force [uN]: snap-off, t = {b[0]:.3f} .. {b[1]:.3f} s", entities, *b)),
        rrb.Horizontal(_view("Tip-wafer gap [um]: snap-in", [f"/{GAP}"], *a),
                       _view("Tip-wafer gap [um]: snap-off", [f"/{GAP}"], *b)),
        row_shares=[3, 3, 2])
    return rrb.Blueprint(rows, rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
                         rrb.TimePanel(state="collapsed"))


def main(argv: list[str]) -> None:
    run, png = Path(argv[0]), argv[1]
    half = float(argv[2]) if len(argv) > 2 else 0.01
    cols, rows = read_timeseries(run)
    col = {c: rows[:, i] for i, c in enumerate(cols)}
    touching = np.nonzero(col["f_contact"] > 0)[0]
    t_in, t_off = col["t"][touching[0]], col["t"][touching[-1]]
    laws = [c for c in cols if c.startswith("f_adh_") and np.any(col[c] != 0)]
    entities = [f"/{FORCE}/{c}" for c in (*FORCE_COLUMNS, *laws)]
    print(f"snap-in (first contact) {t_in:.5f} s, snap-off (last contact) {t_off:.5f} s; laws {laws}")
    rrd = str(run / "recording.rrd")
    with tempfile.TemporaryDirectory() as tmp:
        rbl = Path(tmp) / "force_panel.rbl"
        blueprint(entities, t_in, t_off, half).save(APP_ID, rbl)
        rerun = Path(sys.executable).with_name("rerun")
        subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 1600x1000x24", str(rerun), "--port", "auto",
                        "--window-size", "1600x1000", "--screenshot-to", png, rrd, str(rbl)], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=300)
    print(png)


if __name__ == "__main__":
    main(sys.argv[1:])
