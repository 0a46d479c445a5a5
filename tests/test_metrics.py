"""The metrics accumulate at the physics rate: decimating the time series changes no metric.

Each scenario runs short (duration_s override) with record.every_n_steps = 1, 10 and 1000; the
metrics must agree to 1e-9 relative. Independently of the accumulators, the time-weighted metrics
are recomputed with numpy from the full-rate time series (every_n_steps = 1) and compared with the
metrics of the run that wrote a row every 1000 steps.
"""
import json
import math

import numpy as np
import pytest

from microrobot.results.output import read_timeseries

SHORT = {  # open loop, force, motion: long enough for two drive cycles, contact, a whole move
    "openloop_stickslip": {"duration_s": 1.0},
    "force_paper_gains_100khz": {"duration_s": 0.6},
    "motion_point_to_point": {"duration_s": 0.5},
}
EVERY = (1, 10, 1000)


def _same(a, b) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-300)


FIXED = {"stepping.adaptive": False}
ADAPTIVE = {"stepping.adaptive": True}


def _agree(runs: dict) -> None:
    first = next(iter(runs))
    ref = runs[first].metrics
    assert ref and all(r.status == "ok" for r in runs.values())
    for n, r in runs.items():
        assert set(r.metrics) == set(ref)
        bad = {k: (ref[k], r.metrics[k]) for k in ref if not _same(ref[k], r.metrics[k])}
        assert not bad, f"every_n_steps = {n} against {first}: {bad}"


@pytest.mark.parametrize("name", sorted(SHORT))
def test_metrics_do_not_depend_on_row_decimation(run_scenario, name):
    _agree({n: run_scenario(name, **SHORT[name], **FIXED, **{"record.every_n_steps": n}) for n in EVERY})


def test_with_adaptive_stepping_too(run_scenario):
    """Adaptive stepping needs rows on its large steps' ends (every_n a multiple of them: 10 here);
    then decimating further changes no metric either."""
    name = "motion_point_to_point"
    runs = {n: run_scenario(name, **SHORT[name], **ADAPTIVE, **{"record.every_n_steps": n}) for n in (10, 1000)}
    for r in runs.values():
        assert json.loads((r.out_dir / "metrics.json").read_text())["large_steps"] > 4000
    _agree(runs)


def _full_rate(run_scenario, name):
    r = run_scenario(name, **SHORT[name], **FIXED, **{"record.every_n_steps": 1})
    cols, rows = read_timeseries(r.out_dir)
    return (lambda c: rows[:, cols.index(c)]), run_scenario(name, **SHORT[name], **FIXED,
                                                            **{"record.every_n_steps": 1000})


def test_open_loop_metrics_equal_numpy_on_the_full_rate_rows(run_scenario):
    col, coarse = _full_rate(run_scenario, "openloop_stickslip")
    m = coarse.metrics
    x, v = col("x.pos"), col("x.vel")
    assert len(x) == 100_000
    v_s = 1e-3  # the scenario's Stribeck velocity
    assert m["x.stuck_fraction"] == pytest.approx(np.mean(np.abs(v) < v_s), rel=1e-9)
    assert m["x.max_abs_vel_m_per_s"] == pytest.approx(np.max(np.abs(v)), rel=1e-12)
    assert m["x.peak_abs_pos_m"] == pytest.approx(np.max(np.abs(x - x[0])), rel=1e-12)
    t = col("t")
    strokes = [np.ptp(x[(t >= h * 0.5 - 1e-12) & (t < (h + 1) * 0.5 - 1e-12)]) for h in range(2)]  # 1 Hz drive
    assert m["x.mean_half_cycle_stroke_m"] == pytest.approx(np.mean(strokes), rel=1e-9)


def test_force_metrics_equal_numpy_on_the_full_rate_rows(run_scenario):
    col, coarse = _full_rate(run_scenario, "force_paper_gains_100khz")
    m = coarse.metrics
    t, f = col("t"), col("f_contact")
    window = t >= t[-1] - 0.2
    assert m["steady_force_mean_n"] == pytest.approx(np.mean(f[window]), rel=1e-9)
    assert m["steady_force_std_n"] == pytest.approx(np.std(f[window]), rel=1e-9)
    assert m["max_force_n"] == pytest.approx(np.max(f), rel=1e-12)
    assert m["first_contact_s"] == pytest.approx(t[np.argmax(f > 0)], rel=1e-12)


def test_motion_metrics_equal_numpy_on_the_full_rate_rows(run_scenario):
    col, coarse = _full_rate(run_scenario, "motion_point_to_point")
    m = coarse.metrics
    t, e = col("t"), np.abs(col("x.pos") - col("x.pos_des"))
    sample = np.rint(t / 1e-5).astype(int) % 10 == 0  # the controller's samples (dt 1e-5 s, 1e-4 s)
    t, e = t[sample], e[sample]
    assert m["x.rms_tracking_error_m"] == pytest.approx(np.sqrt(np.mean(e * e)), rel=1e-9)
    assert m["x.max_abs_tracking_error_m"] == pytest.approx(np.max(e), rel=1e-12)
    assert m["x.max_abs_tracking_error_late_m"] == pytest.approx(np.max(e[t >= t[-1] / 2]), rel=1e-12)
