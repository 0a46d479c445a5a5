"""Adaptive stepping against fixed stepping (`stepping.adaptive = false`) on the shipped scenarios.

Each check runs a shipped scenario (shortened where its property shows early) both ways and compares
what the run reports, with the tolerances of issue 21: pick-and-place (ideal sensors) within 5 nm per
placement and 0.5 uN per force; touch-down first contact within 0.1 ms, peak and steady force within
1 %; corner tours within 10 nm; open-loop and bench scenarios equal. Every adaptive run must have taken
large steps where it can (else the comparison would be empty), and its rows lie on the same times.
"""
import math

import mujoco
import numpy as np
import pytest

from microrobot.schema import scenario as scenario_mod
from microrobot.kernel.loop import _separation
from microrobot.results.output import read_timeseries
from microrobot.kernel.sim import Simulation

ON, OFF = {"stepping.adaptive": True}, {"stepping.adaptive": False}


def _both(run_scenario, name, **over):
    fixed = run_scenario(name, **over, **OFF)
    adaptive = run_scenario(name, **over, **ON)
    assert fixed.status == adaptive.status == "ok", (fixed.message, adaptive.message)
    return fixed, adaptive


def _large_steps(result) -> int:
    import json

    return json.loads((result.out_dir / "metrics.json").read_text())["large_steps"]


def test_touchdown_first_contact_peak_and_steady_force(run_scenario):
    fixed, adaptive = _both(run_scenario, "robot_touchdown_gantry", duration_s=3.0)
    assert _large_steps(fixed) == 0 and _large_steps(adaptive) > 500  # the 0.15 s move down
    f, a = fixed.metrics, adaptive.metrics
    assert abs(a["first_contact_s"] - f["first_contact_s"]) <= 1e-4
    assert a["peak_force_n"] == pytest.approx(f["peak_force_n"], rel=0.01)
    assert a["steady_force_mean_n"] == pytest.approx(f["steady_force_mean_n"], rel=0.01)
    # The rows are on the fixed-step grid: the same times, row for row.
    cf, rf = read_timeseries(fixed.out_dir)
    ca, ra = read_timeseries(adaptive.out_dir)
    assert cf == ca and np.array_equal(rf[:, 0], ra[:, 0])


def test_corner_tour_tracking_within_10_nm(run_scenario):
    fixed, adaptive = _both(run_scenario, "robot_corners_gantry", duration_s=2.0)
    assert _large_steps(adaptive) > 5000
    keys = [k for k in fixed.metrics if "tracking_error" in k and k.endswith("_m")]
    assert keys
    for k in keys:
        assert abs(adaptive.metrics[k] - fixed.metrics[k]) <= 10e-9, k
    cf, rf = read_timeseries(fixed.out_dir)
    ca, ra = read_timeseries(adaptive.out_dir)
    assert cf == ca and np.array_equal(rf[:, 0], ra[:, 0])
    for c in cf:  # where the tour is at the end (a corner, at rest)
        if c.endswith(".pos"):
            assert abs(ra[-1, ca.index(c)] - rf[-1, cf.index(c)]) <= 10e-9, c


def test_pick_and_place_one_part_within_5_nm_and_half_a_micronewton(run_scenario):
    over = {"sensors.ideal": True, "task.parts": [{"slot": "0_1", "site": "b"}]}
    fixed, adaptive = _both(run_scenario, "pick_and_place_gantry", **over)
    assert _large_steps(adaptive) > 1000
    assert len(fixed.parts) == len(adaptive.parts) == 1
    for pf, pa in zip(fixed.parts, adaptive.parts):
        assert pf["success"] and pa["success"]
        for k, v in pf.items():
            if k.endswith("error_x_m") or k.endswith("error_y_m"):
                assert abs(pa[k] - v) <= 5e-9, k
            elif k.endswith("force_n"):
                assert abs(pa[k] - v) <= 0.5e-6, k


@pytest.mark.parametrize("name", ["openloop_ripple", "openloop_stickslip"])
def test_open_loop_runs_take_no_large_step_and_are_equal(run_scenario, name):
    fixed, adaptive = _both(run_scenario, name, duration_s=1.0)
    assert _large_steps(adaptive) == 0
    assert adaptive.metrics == fixed.metrics


def test_the_separation_bound_is_below_mujocos_distance():
    """The kernel's bound on the tool-work distance (bounding boxes along the approach) never exceeds
    MuJoCo's own geom distance, over random poses of the gantry."""
    s = scenario_mod.load("pick_and_place_gantry", ON)
    sim = Simulation(s)
    m, d = sim.model, sim.data
    _, _, _, tool, work, xpos, xmat, aabb, approach, _, _ = sim._stepping
    rng = np.random.default_rng(1)
    axes = sim.built.axes
    checked = 0
    for _ in range(200):
        for a in axes:
            d.qpos[a.qpos_adr] = rng.uniform(a.range_lo, a.range_hi)
        mujoco.mj_forward(m, d)
        bound = _separation(tool, work, xpos, xmat, aabb, approach)
        true = min(mujoco.mj_geomDistance(m, d, int(g), int(w), 1.0, None) for g in tool for w in work)
        if true < 1.0:
            assert bound <= true + 1e-12
            checked += 1
    assert checked > 50


def test_dt_max_must_divide_the_sample_period():
    with pytest.raises(scenario_mod.ScenarioError, match="stepping.dt_max_s"):
        scenario_mod.load("pick_and_place_gantry", {"stepping.dt_max_s": 3e-5})
    with pytest.raises(scenario_mod.ScenarioError, match="stepping.dt_max_s"):
        scenario_mod.load("pick_and_place_gantry", {"stepping.dt_max_s": 4e-5})  # 2 steps, not a divisor of 5
    s = scenario_mod.load("robot_corners_gantry", {**ON, "stepping.dt_max_s": 2e-5})
    assert s.steps_per_large_step == 2 and Simulation(s).large_step_steps == 2
    assert math.isclose(scenario_mod.load("pick_and_place_gantry", ON).steps_per_large_step, 5)


def test_rows_finer_than_the_large_step_mean_fixed_stepping(run_scenario):
    """every_n_steps = 7 is no multiple of the corner tour's large step (10): the run steps exactly as
    with adaptive stepping off, and says so."""
    import json

    over = {"duration_s": 0.3, "record.every_n_steps": 7}
    fixed, adaptive = _both(run_scenario, "robot_corners_gantry", **over)
    m = json.loads((adaptive.out_dir / "metrics.json").read_text())
    assert m["large_steps"] == 0 and "not a multiple" in m["stepping"]
    assert adaptive.metrics == fixed.metrics


def test_large_steps_end_before_any_contact_and_wait_for_settling():
    """Every large step of a touch-down lies at least settle_s before the first contact, and none is
    taken in contact or within settle_s after one (the kernel's metrics rows: t, h, f_contact)."""
    from microrobot.tasks.drive import drive
    from microrobot.tasks.registry import make_task

    s = scenario_mod.load("robot_touchdown_compliant_gantry", {**ON, "duration_s": 0.7})
    sim = Simulation(s)
    seen = []
    add = sim.metrics.add
    sim.metrics.add = lambda rows: (seen.append(rows.copy()), add(rows))
    drive(sim, make_task(s, sim), np.empty((5000, len(sim.columns))))
    rows = np.concatenate(seen)
    t, h, f = rows[:, 0], rows[:, 1], rows[:, sim.metric_columns.index("f_contact")]
    large = h > 1.5 * s.dt_s
    assert large.sum() > 500 and np.all(h[large] == pytest.approx(10 * s.dt_s))
    assert np.any(f > 0)  # it touches down, and repeatedly bounces before settling
    first = t[np.argmax(f > 0)]
    assert np.max(t[large] + h[large]) <= first - s.stepping.settle_s
    touching = np.flatnonzero(f > 0)
    for i in np.flatnonzero(large):  # none within settle_s after a contact
        before = touching[touching < i]
        assert not len(before) or t[i] - t[before[-1]] >= s.stepping.settle_s
    assert np.allclose(np.diff(t), h[:-1])  # the steps tile the time line


@pytest.mark.parametrize("v", [-0.05, -2e-4, 0.0, 1e-3, 0.1])
@pytest.mark.parametrize("z", [-1.5e-5, 0.0, 4e-6])
def test_a_large_steps_friction_is_the_mean_of_the_small_steps(v, z):
    """lugre_mean_force_and_update over n steps equals n calls of lugre_force_and_update at the held
    speed: the mean of their forces and the state after them."""
    from microrobot.schema import records
    from microrobot.physics.lugre import LuGreParams, lugre_force_and_update, lugre_mean_force_and_update

    p = records.array_of(LuGreParams, [LuGreParams()])[0]
    dt, n = 1e-5, 10
    forces, zz = [], z
    for _ in range(n):
        f, zz = lugre_force_and_update(zz, v, dt, p)
        forces.append(f)
    f_mean, z_next = lugre_mean_force_and_update(z, v, dt, n, p)
    assert f_mean == pytest.approx(np.mean(forces), rel=1e-9, abs=1e-12)
    assert z_next == pytest.approx(zz, rel=1e-9, abs=1e-18)
