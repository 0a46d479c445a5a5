"""Force tracking of a time-varying reference ([force.profile], control/force_profile.py): the simulated
contact force (MuJoCo's) against the linearized sampled loop of design/analysis.py, which knows
nothing of MuJoCo: its frequency response for sines, its response to the same reference for ramps
and steps; the profile's validation; a constant profile leaves a run as it was."""
import json
import math

import numpy as np
import pytest

from conftest import cli_in_process
from microrobot.design import analysis
from microrobot.control import force_profile as fp
from microrobot.results.output import read_timeseries
from microrobot.schema import scenario
from microrobot.schema.params import ScenarioError
from microrobot.schema.records import array_of

STIFF, COMPLIANT = "force_tracking_sine_gantry", "force_tracking_sine_compliant_gantry"


def _profile_at(s, t: np.ndarray) -> np.ndarray:
    """(f_d - force.desired_n, rate, second derivative) at times t, from the kernel's own profile function."""
    rec = fp.ForceProfileRecord()
    fp.fill(rec, s.force.profile, s.force.desired_n, s.force.start_s, s.layout.force_path()[0])
    r = array_of(fp.ForceProfileRecord, [rec])[0]
    u = np.array([fp.profile_value(r, float(x)) for x in t])
    u[:, 0] -= s.force.desired_n
    return u


def _contact_force(result, ts: np.ndarray) -> tuple[np.ndarray, float]:
    """A run's contact force at the times ts (its rows are the control samples), and its minimum from ts[0]."""
    cols, rows = read_timeseries(result.out_dir)
    t, fc = rows[:, cols.index("t")], rows[:, cols.index("f_contact")]
    return np.interp(ts, t, fc), float(fc[t >= ts[0]].min())


def _against_linear_model(s, result, without):
    """At the control samples of the metrics window: the run's contact force, the same run's without the
    profile (`without`: the touch-down's own slow tail and steady offset, which superpose), the linear
    loop's response to the reference (from rest at the profile's start) on top of that, and the reference;
    and the run's smallest contact force from the profile's start on."""
    T = s.control.sample_period_s
    t0 = fp.start_time(s.force.profile, s.force.start_s)
    ts = np.arange(int(round(t0 / T)), int(round(s.duration_s / T))) * T
    u = _profile_at(s, ts)
    sim, least = _contact_force(result, ts)
    base, _ = _contact_force(without, ts)
    linear = analysis.reference_response(s, u) + base
    window = ts >= t0 + s.force.profile.settle_s
    return sim[window], linear[window], (u[:, 0] + s.force.desired_n)[window], least


# Short variants of the shipped scenarios: the sine from 0.8 s (the touch-down has settled), the fit over
# the last 0.5 s (stiff) and 0.6 s (compliant). Each frequency below the loop's -3 dB bandwidth
# (the stiff contact: 71 Hz; the compliant gripper with the reference fed forward: above 1 kHz).
SINES = [(STIFF, 10.0), (STIFF, 20.0), (COMPLIANT, 5.0), (COMPLIANT, 20.0)]


@pytest.mark.parametrize("name,f_hz", SINES)
def test_sine_tracking_gain_and_phase_equal_the_linear_analysis(run_scenario, name, f_hz):
    over = {"duration_s": 1.4, "force.profile.start_s": 0.8, "force.profile.settle_s": 0.1 if name == STIFF
            else 0.2, "force.profile.frequency_hz": f_hz}
    s = scenario.load(name, over)
    bandwidth = analysis.bandwidth_hz(s)
    assert bandwidth is None or f_hz < bandwidth / 3
    gain, phase = analysis.frequency_response(s, f_hz)
    m = run_scenario(name, **over).metrics
    assert m["force_tracking_gain"] == pytest.approx(gain, rel=0.05)
    assert abs(m["force_tracking_phase_rad"] - phase) < 0.05
    # The fit is of the tracked sine: the residual error is small against the amplitude.
    assert m["force_tracking_rms_error_n"] < 0.2 * s.force.profile.amplitude_n


# The touch-downs without a profile of their own (the sine scenarios' amplitude_n and frequency_hz are
# keys of the sine kind): the compliant gripper's, and the stiff contact's approach ending 0.1 um above
# the wafer as in force_tracking_sine_gantry.
TOUCH_COMPLIANT, TOUCH_STIFF = "robot_touchdown_compliant_gantry", "robot_touchdown_gantry"
NEAR = {"moves": [{"to": {"z": -0.0049999}, "dwell_s": 0.2}]}


def _ramp(name, ff):
    return {"duration_s": 1.6, "force.profile.kind": "ramp", "force.profile.start_s": 0.9,
            "force.profile.to_n": 10e-6, "force.profile.duration_s": 0.4, "force.profile.settle_s": 0.0,
            "force.profile.feedforward": ff, **(NEAR if name == TOUCH_STIFF else {})}


@pytest.mark.parametrize("name,ff", [(TOUCH_COMPLIANT, True), (TOUCH_COMPLIANT, False), (TOUCH_STIFF, True)])
def test_a_ramp_down_to_10_uN_follows_the_linear_model_and_keeps_contact(run_scenario, name, ff):
    over = _ramp(name, ff)
    s = scenario.load(name, over)
    result = run_scenario(name, **over)
    without = run_scenario(name, **{k: v for k, v in over.items() if not k.startswith("force.profile.")})
    sim, linear, ref, least = _against_linear_model(s, result, without)
    err_sim, err_lin = (math.sqrt(np.mean((x - ref) ** 2)) for x in (sim, linear))
    # The tracking error is the linear loop's (the one the analysis predicts) ...
    assert err_sim == pytest.approx(err_lin, rel=0.05)
    assert result.metrics["force_tracking_rms_error_n"] == pytest.approx(err_sim, rel=0.05)
    # ... and so is the trace, well within that error.
    assert math.sqrt(np.mean((sim - linear) ** 2)) < 0.05 * err_lin
    # No contact lost on the way down (the touch-down's bounces come before the profile).
    assert least > 0.9 * 10e-6
    assert result.metrics["contact_losses"] == without.metrics["contact_losses"]


def test_the_feed_forward_cuts_the_ramp_error_on_the_compliant_gripper(run_scenario):
    on = run_scenario(TOUCH_COMPLIANT, **_ramp(TOUCH_COMPLIANT, True)).metrics["force_tracking_rms_error_n"]
    off = run_scenario(TOUCH_COMPLIANT, **_ramp(TOUCH_COMPLIANT, False)).metrics["force_tracking_rms_error_n"]
    assert on < off / 10


@pytest.mark.parametrize("ff", [False, True])
def test_steps_follow_the_linear_model(run_scenario, ff):
    over = {"duration_s": 1.5, "force.profile.kind": "steps", "force.profile.start_s": 0.9,
            "force.profile.times_s": [0.0, 0.2, 0.4], "force.profile.forces_n": [70e-6, 30e-6, 50e-6],
            "force.profile.settle_s": 0.0, "force.profile.feedforward": ff}
    s = scenario.load(TOUCH_COMPLIANT, over)
    result = run_scenario(TOUCH_COMPLIANT, **over)
    sim, linear, ref, _ = _against_linear_model(s, result, run_scenario(TOUCH_COMPLIANT, duration_s=1.5))
    err_sim, err_lin = (math.sqrt(np.mean((x - ref) ** 2)) for x in (sim, linear))
    assert err_sim == pytest.approx(err_lin, rel=0.05)
    assert result.metrics["force_tracking_rms_error_n"] == pytest.approx(err_sim, rel=0.05)
    # Fed forward, each step is a 0.4 um jump of x_d: for a few samples the servo leaves its boundary layer
    # (the linearized switching term), and the trace departs from the linear loop's by up to 4 % of the
    # error (0.5 % without the feed-forward).
    assert math.sqrt(np.mean((sim - linear) ** 2)) < (0.1 if ff else 0.02) * err_lin
    # Each step is reached: the last 0.05 s of each within 2 % of its force (5 % without the feed-forward:
    # the loop's slowest pole, 19 rad/s, still carries a few % of a 40 uN step 0.15 s after it).
    t = 0.9 + np.arange(len(sim)) * s.control.sample_period_s
    for start, f in zip((0.9, 1.1, 1.3), (70e-6, 30e-6, 50e-6)):
        late = (t >= start + 0.15) & (t < start + 0.2)
        assert np.all(np.abs(sim[late] - f) < (0.02 if ff else 0.05) * f)


def test_a_constant_profile_spelled_out_changes_nothing(run_scenario):
    name = "robot_touchdown_compliant_gantry"
    plain = run_scenario(name).metrics
    spelled = run_scenario(name, **{"force.profile.kind": "constant", "force.profile.start_s": 1.0,
                                    "force.profile.settle_s": 0.1, "force.profile.feedforward": True}).metrics
    assert spelled == plain
    assert "force_tracking_rms_error_n" not in plain


BAD = [
    ({"force.profile.kind": "sine", "force.profile.to_n": 1e-6}, "force.profile.to_n",
     "belongs to force.profile.kind = 'ramp'"),
    ({"force.profile.times_s": [0.1], "force.profile.forces_n": [1e-6]}, "force.profile.forces_n",
     "belongs to force.profile.kind = 'steps'"),
    ({"force.profile.kind": "sine", "force.profile.amplitude_n": 60e-6}, "force.profile.amplitude_n",
     "negative"),
    ({"force.profile.kind": "sine", "force.profile.amplitude_n": 1e-6, "force.profile.frequency_hz": 0.0},
     "force.profile.frequency_hz", "(0, 500] Hz"),
    ({"force.profile.kind": "sine", "force.profile.amplitude_n": 1e-6, "force.profile.frequency_hz": 800.0},
     "force.profile.frequency_hz", "control samples"),
    ({"force.profile.kind": "steps", "force.profile.times_s": [0.1, 0.2], "force.profile.forces_n": [1e-6]},
     "force.profile.forces_n", "one force per time"),
    ({"force.profile.kind": "steps", "force.profile.times_s": [0.2, 0.1], "force.profile.forces_n": [1e-6, 2e-6]},
     "force.profile.times_s[1]", "increasing"),
    ({"force.profile.kind": "steps", "force.profile.times_s": [-0.1], "force.profile.forces_n": [1e-6]},
     "force.profile.times_s[0]", ">= 0"),
    ({"force.profile.kind": "steps", "force.profile.times_s": [0.1], "force.profile.forces_n": [-1e-6]},
     "force.profile.forces_n[0]", "cannot pull"),
    ({"force.profile.kind": "ramp", "force.profile.duration_s": 0.0}, "force.profile.duration_s", "> 0"),
    ({"force.profile.kind": "ramp", "force.profile.to_n": -1e-6}, "force.profile.to_n", ">= 0"),
    ({"force.profile.kind": "wobble"}, "force.profile.kind", "'sine'"),
    ({"force.profile.kind": "ramp", "control.mode": "motion"}, "force.profile.kind", "control.mode"),
]


@pytest.mark.parametrize("over,key,words", BAD)
def test_a_bad_profile_is_one_line_naming_file_and_key(over, key, words):
    with pytest.raises(ScenarioError) as e:
        scenario.load("robot_touchdown_compliant_gantry", over)
    msg = str(e.value)
    assert "\n" not in msg and f": {key}: " in msg and words in msg
    assert msg.startswith("--set")


def test_a_key_of_another_kind_in_a_file_names_the_file(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('base = "robot_touchdown_compliant_gantry"\n[force.profile]\nkind = "ramp"\nfrequency_hz = 2.0\n')
    with pytest.raises(ScenarioError) as e:
        scenario.load(str(path))
    assert str(e.value).startswith(str(path)) and "force.profile.frequency_hz" in str(e.value) \
        and "belongs to force.profile.kind = 'sine'" in str(e.value)


def test_analyze_reports_the_frequency_response_as_text_and_json(tmp_path):
    s = scenario.load(COMPLIANT)
    text = cli_in_process("analyze", COMPLIANT, "--frequency", "5", "--frequency", "20", cwd=tmp_path)
    assert text.returncode == 0, text.stderr
    g5, p5 = analysis.frequency_response(s, 5.0)
    assert f"f = 5 Hz: gain {g5:.6f}, phase {p5:+.6f} rad" in text.stdout
    assert "verdict: STABLE" in text.stdout  # the report as it was, plus the new lines
    js = cli_in_process("analyze", COMPLIANT, "--frequency", "5", "--frequency", "20", "--json", cwd=tmp_path)
    assert js.returncode == 0, js.stderr
    d = json.loads(js.stdout)
    assert d["frequency_hz"] == [5.0, 20.0]
    assert d["closed_loop_gain"][0] == pytest.approx(g5, rel=1e-12)
    assert d["closed_loop_phase_rad"][1] == pytest.approx(analysis.frequency_response(s, 20.0)[1], rel=1e-12)
    assert d["stable"] is True and d["gains"]["K_p"] == 400.0 and d["gains"]["lambda"] > 0
    assert f"{d['spectral_radius']:.9f}" in text.stdout and f"{d['max_stable_period_s']:.4g} s" in text.stdout
    assert len(d["poles"]) == text.stdout.count("|z| = ")
    bad = cli_in_process("analyze", COMPLIANT, "--frequency", "-1", cwd=tmp_path)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "--frequency" in bad.stderr


def test_the_frequency_response_is_the_loop_at_steady_state():
    """H(e^{jwT}) is what the linear loop's samples settle to for a sampled sine (independent of the
    resolvent formula: the loop iterated)."""
    s = scenario.load(STIFF)
    T, f = s.control.sample_period_s, 20.0
    n = int(round(1.5 / T))
    t = np.arange(n) * T
    w = 2 * math.pi * f
    u = np.column_stack([np.sin(w * t), w * np.cos(w * t), -w * w * np.sin(w * t)])
    y = analysis.reference_response(s, u)
    last = t >= 1.0
    A = np.column_stack([np.sin(w * t[last]), np.cos(w * t[last])])
    a, b = np.linalg.lstsq(A, y[last], rcond=None)[0]
    gain, phase = analysis.frequency_response(s, f)
    assert math.hypot(a, b) == pytest.approx(gain, rel=1e-4)
    assert math.atan2(b, a) == pytest.approx(phase, abs=1e-4)
