"""The paper's open-loop Figs. 2-4: converged in the time step, with the paper's signatures."""
import numpy as np
import pytest

from microrobot.schema import scenario
from microrobot.results.output import read_timeseries

# The convergence check runs two of the five drive cycles (every metric compared is per cycle or the
# last cycle's): the 10x smaller step, same sample times, against the scenario's own step.
TWO_CYCLES = {"duration_s": 2.0}
FINE = {**TWO_CYCLES, "dt_s": 1e-6, "record.every_n_steps": 100}

CONVERGED_METRICS = {
    "openloop_presliding": ["x.peak_abs_pos_m", "x.loop_area_last_cycle_j", "x.mean_half_cycle_stroke_m",
                            "x.stuck_fraction"],
    "openloop_ripple": ["x.peak_abs_pos_m", "x.loop_area_last_cycle_j", "x.drift_per_cycle_m",
                        "x.mean_half_cycle_stroke_m", "x.stuck_fraction"],
    "openloop_stickslip": ["x.peak_abs_pos_m", "x.loop_area_last_cycle_j", "x.mean_half_cycle_stroke_m",
                           "x.stuck_fraction", "x.max_abs_vel_m_per_s"],
}


# Each scenario's tests share its runs: one worker each (xdist_group), the fine runs being the long ones.
@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.xdist_group(n)) for n in sorted(CONVERGED_METRICS)])
def test_metrics_converged_in_time_step(run_scenario, name):
    coarse = run_scenario(name, **TWO_CYCLES)
    fine = run_scenario(name, **FINE)
    assert coarse.status == fine.status == "ok"
    for key in CONVERGED_METRICS[name]:
        assert coarse.metrics[key] == pytest.approx(fine.metrics[key], rel=0.01), key


@pytest.mark.xdist_group("openloop_presliding")
def test_fig2_presliding_never_slides(run_scenario):
    r = run_scenario("openloop_presliding")
    m = r.metrics
    cols, rows = read_timeseries(r.out_dir)
    v = rows[:, cols.index("x.vel")]
    assert np.max(np.abs(v)) < 1e-3  # |v| < v_s throughout
    assert m["x.stuck_fraction"] == 1.0
    assert 1e-6 < m["x.peak_abs_pos_m"] < 1e-4  # micrometre motion
    assert m["x.loop_area_last_cycle_j"] > 1e-7  # a hysteresis loop of non-zero area
    assert abs(m["x.drift_per_cycle_m"]) < 0.1e-6  # no ripple: the loop does not wander


@pytest.mark.xdist_group("openloop_ripple")
def test_fig3_ripple_drifts_cycle_to_cycle(run_scenario):
    m = run_scenario("openloop_ripple").metrics
    assert abs(m["x.drift_per_cycle_m"]) > 1e-6
    assert m["x.stuck_fraction"] == 1.0  # still presliding: drift by cogging, not by sliding


@pytest.mark.xdist_group("openloop_stickslip")
def test_fig4_stick_slip(run_scenario):
    r = run_scenario("openloop_stickslip")
    m = r.metrics
    assert 0.25 <= m["x.stuck_fraction"] <= 0.45
    assert m["x.mean_half_cycle_stroke_m"] > 1e-3  # slips millimetres each half cycle
    cols, rows = read_timeseries(r.out_dir)
    t, x = rows[:, 0], rows[:, cols.index("x.pos")]
    # Every half cycle after the first moves the stage by millimetres.
    for h in range(1, 10):
        sel = (t >= h * 0.5) & (t < (h + 1) * 0.5)
        assert np.ptp(x[sel]) > 1e-3, h


def test_presliding_stiffness_in_the_full_simulation(run_scenario):
    # A very slow drive (0.001 Hz) in MuJoCo: quasi-static, the virgin
    # force-displacement slope near rest is the bristle stiffness sigma_0.
    r = run_scenario("openloop_presliding", **{"drive.frequency_hz": 1e-3, "duration_s": 0.5})
    cols, rows = read_timeseries(r.out_dir)
    t = rows[:, 0]
    sel = t > 0.25
    x, f = rows[sel, cols.index("x.pos")], rows[sel, cols.index("x.f_motor")]
    slope = np.polyfit(x, f, 1)[0]
    assert slope == pytest.approx(1e5, rel=0.03)


@pytest.mark.xdist_group("openloop_presliding")
def test_outputs_have_the_documented_columns(run_scenario):
    r = run_scenario("openloop_presliding")
    cols, rows = read_timeseries(r.out_dir)
    assert cols == ["t", "x.pos", "x.vel", "x.z", "x.f_friction", "x.f_ripple", "x.current", "x.f_motor",
                    "f_contact", "tip_gap"]
    assert rows[0, cols.index("tip_gap")] == pytest.approx(scenario.load("openloop_presliding").layout.tool.clearance_m,
                                                           rel=1e-9)
    assert rows.shape == (50_000, len(cols))  # 5 s / (10 * 1e-5 s)
    assert np.allclose(np.diff(rows[:, 0]), 1e-4)
    # f_motor = K_f * current
    assert np.allclose(rows[:, 7], 10.4 * rows[:, 6], rtol=1e-9, atol=1e-12)


def test_a_sine_drive_must_have_20_steps_a_period():
    """A sine the step cannot sample is refused, naming the key and the limit (a 1e308 Hz drive once
    reached the metrics as a traceback)."""
    from microrobot.schema.params import ScenarioError

    assert scenario.load("openloop_presliding", {"drive.frequency_hz": 5000.0}).drive.frequency_hz == 5000.0
    with pytest.raises(ScenarioError) as err:  # dt_s = 1e-5 s: at most 5 kHz
        scenario.load("openloop_presliding", {"drive.frequency_hz": 5001.0})
    assert err.value.key == "drive.frequency_hz" and "5000 Hz" in str(err.value)
