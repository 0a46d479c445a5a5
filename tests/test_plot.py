"""`microrobot plot` (microrobot/interface/plot.py): the phases on every time axis, axis ranges that show the interesting
part, and honest names."""
import json

import pytest

from microrobot.interface import plot


@pytest.fixture(scope="module")
def pick_one_part(run_scenario):
    return run_scenario("pick_and_place_gantry", **{"task.parts": [{"slot": "0_0", "site": "b"}]})


def _bands(ax, gid=plot.PHASE_GID):
    return [p for p in ax.patches if p.get_gid() == gid]


def _close(figures):
    import matplotlib.pyplot as plt

    for _, fig in figures:
        plt.close(fig)


def test_pick_and_place_figures_band_every_time_axis_with_its_phases(pick_one_part):
    out = pick_one_part.out_dir
    events = json.loads((out / "metrics.json").read_text())["events"]
    phases = plot.phases(out, events[-1]["time_s"])  # the run ends when the task is done
    kinds = [p.kind for p in phases]
    assert kinds == ["move", "approach", "grasp", "lift", "move", "place", "release", "retract"]
    assert [p.t0 for p in phases] == [e["time_s"] for e in events[:8]]
    figures = plot.build_figures(out)
    try:
        assert [stem for stem, _ in figures] == ["pick_and_place_forces", "motion"]
        for stem, fig in figures:
            for ax in fig.axes:
                bands = _bands(ax)
                assert len(bands) == len(phases), (stem, ax.get_ylabel())
                strips = _bands(ax, plot.FORCE_GID)
                who = {p.get_label() for p in strips}
                assert who == {"_force control on z", "_force control on grip"}, (stem, ax.get_ylabel(), who)
            legend = [t.get_text() for lg in fig.legends for t in lg.get_texts()]
            assert {"grasp", "place", "release", "force control on z (strip)"} <= set(legend), legend
            tops = [ax for ax in fig.axes if any(t.get_gid() == plot.PHASE_GID for t in ax.texts)]
            labels = {t.get_text() for ax in tops for t in ax.texts}
            assert {"approach", "grasp", "place", "release", "part 1 (0_0 → b)"} <= labels, labels
        forces = dict(figures)["pick_and_place_forces"]
        gap, close_up = forces.axes[1], forces.axes[2]
        assert gap.get_yscale() == "symlog"
        lo, hi = close_up.get_ylim()
        assert hi - lo == pytest.approx(plot.CLOSE_UP_UM * 1.05)
        assert 250 < lo < 320, "the close-up shows the lowest part of the gap (the tip over the placed part)"
        motion = dict(figures)["motion"]
        labels = [ax.get_ylabel() for ax in motion.axes]
        assert "theta: position [°]" in labels and not any("mrad" in t for t in labels)
        grip = next(t for t in labels if t.startswith("grip: x − x_d"))
        assert "offset" in grip and "e1" not in grip
    finally:
        _close(figures)
    # The grip is force-controlled from its touch within grasp to its relax within release.
    grasp = next(p for p in phases if p.kind == "grasp")
    release = next(p for p in phases if p.kind == "release")
    strips = [(p.get_x(), p.get_x() + p.get_width()) for p in _bands(forces.axes[0], plot.FORCE_GID)
              if p.get_label() == "_force control on grip"]
    assert len(strips) == 1 and grasp.t0 < strips[0][0] < grasp.t1 and release.t0 < strips[0][1] <= release.t1


def test_a_force_run_bands_its_move_and_force_control(run_scenario):
    r = run_scenario("robot_touchdown_wafer_stage", **{"duration_s": 0.5})
    figures = plot.build_figures(r.out_dir)
    try:
        force = dict(figures)["force"]
        start = json.loads((r.out_dir / "scenario.json").read_text())["force"]["start_s"]
        for ax in force.axes:
            assert [p.get_label() for p in _bands(ax)][0].startswith("_phase move 1/")
            strips = _bands(ax, plot.FORCE_GID)
            assert len(strips) == 1 and strips[0].get_x() == pytest.approx(start, abs=1e-3)
        assert force.axes[0].get_xlim()[1] < 0.6, "the bands do not widen the time axis"
    finally:
        _close(figures)
