"""Closed-loop control on the bench: motion tracking, the paper's force experiments (Figs. 7-9),
real servo rates, the stability analysis against simulation, and time-step convergence."""
import numpy as np
import pytest

from conftest import cli, cli_in_process
from microrobot.schema import scenario as scenario_mod
from microrobot.design.analysis import analyze
from microrobot.control.sliding_mode import boundary_layer_bound
from microrobot.results.output import read_timeseries

F_D = 50e-6
# Figs. 7-8 with both plant errors (+-5 %); Fig. 9's sliding approach with one (the settling under each error
# is the presliding runs'; the sliding regime is the approach's, whatever the plant's scale).
PAPER = ["force_presliding_plus5", "force_presliding_minus5", "force_sliding_minus5"]


def _by_sign(names):
    """The runs of one plant sign (+5 % or -5 %) on one worker: the far-away tests reuse them (xdist_group)."""
    return [pytest.param(n, marks=pytest.mark.xdist_group("control_" + n.rsplit("_", 1)[-1])) for n in names]


# The sliding experiments (Fig. 9) start 100 um away and creep in for 15.6 s (18.5 M steps at the paper's
# 1 MHz): the suite starts them 60 um away, 3.75 bristle ranges (F_s/sigma_0 = 16 um), enough for the
# bristles to reach 1 - exp(-3.75) = 97.6 % of their steady deflection before contact, which is the
# regime the figure shows. They touch at 9.2 s and settle by 10.4 s (both signs). The full runs' first
# contact and settle time are README claims (scripts/readme_numbers.py).
SLIDING = {"layout.tool.clearance_m": 60e-6, "duration_s": 11.5}
SETS = {"force_sliding_minus5": SLIDING}

# Settle times we state (README): within +-5 % of 50 uN and staying there (the sliding ones from 60 um).
SETTLE_BY_S = {"force_presliding_plus5": 2.0, "force_presliding_minus5": 2.0,
               "force_sliding_minus5": 11.0,
               "force_servo_10khz": 6.0, "force_servo_1khz": 18.0}


def _series(result, *names):
    cols, rows = read_timeseries(result.out_dir)
    return rows[:, 0], [rows[:, cols.index(n)] for n in names]


@pytest.mark.parametrize("name", ["motion_sine_plus5", "motion_point_to_point"])
def test_motion_tracking_within_boundary_layer_and_observer_tracks_friction(run_scenario, name):
    r = run_scenario(name)
    assert r.status == "ok"
    s = scenario_mod.load(name)
    g = s.control.gains
    t, (x, x_d, f, f_est) = _series(r, "x.pos", "x.pos_des", "x.f_friction", "x.f_friction_est")
    late = t > 0.5  # after the start-up transient
    bound = boundary_layer_bound(g.eps, g.lambda_, g.eta)
    assert np.max(np.abs(x - x_d)[late]) < bound
    assert np.max(np.abs(x - x_d)[late]) < 2e-6  # and, in fact, micrometre tracking
    moving = late & (np.abs(f) > 0.1)
    if name == "motion_sine_plus5":
        rms = np.sqrt(np.mean(f[moving] ** 2))
        err = np.sqrt(np.mean((f_est - f)[moving] ** 2))
        assert err < 0.1 * rms  # the plant is 5 % off the observer's model
        assert np.corrcoef(f[moving], f_est[moving])[0, 1] > 0.99


@pytest.mark.parametrize("name", _by_sign(PAPER))
def test_paper_force_experiments_settle_at_50_uN(run_scenario, name):
    r = run_scenario(name, **SETS.get(name, {}))
    m = r.metrics
    assert r.status == "ok"
    assert m["steady_force_mean_n"] == pytest.approx(F_D, rel=0.01)
    assert m["steady_force_std_n"] < 0.01 * F_D
    assert m["settle_time_s"] is not None and m["settle_time_s"] < SETTLE_BY_S[name]
    assert m["contact_losses"] >= 1  # the paper's Fig. 8: intermittent contacts before it settles


@pytest.mark.parametrize("sign", _by_sign(["minus5"]))
def test_from_far_away_contact_comes_later_and_after_sliding(run_scenario, sign):
    near = run_scenario(f"force_presliding_{sign}")
    far = run_scenario(f"force_sliding_{sign}", **SLIDING)
    assert far.metrics["first_contact_s"] > near.metrics["first_contact_s"] + 5.0
    s = scenario_mod.load(f"force_sliding_{sign}")
    # Steady bristle deflection at creeping speed: g(v -> 0) = F_s/sigma_0 (scale cancels).
    bristle_range = s.layout.axes["x"].friction.F_s / s.layout.axes["x"].friction.sigma_0
    for result, saturated in ((far, True), (near, False)):
        t, (z,) = _series(result, "x.z")
        i = np.searchsorted(t, result.metrics["first_contact_s"]) - 1
        # Sliding regime: the bristles are at their steady deflection (Coulomb level) at contact.
        assert (abs(z[i]) > 0.95 * bristle_range) == saturated


@pytest.mark.parametrize("name", ["force_servo_10khz", "force_servo_1khz"])
def test_real_servo_rates_settle(run_scenario, name):
    r = run_scenario(name)
    m = r.metrics
    s = scenario_mod.load(name)
    assert s.control.sample_period_s in (1e-4, 1e-3)
    assert m["steady_force_mean_n"] == pytest.approx(F_D, rel=0.01)
    assert m["settle_time_s"] is not None and m["settle_time_s"] < SETTLE_BY_S[name]
    assert analyze(s).stable


@pytest.mark.parametrize("name", ["force_paper_gains_100khz", "force_fast_estimator_bounce"])
def test_analysis_unstable_means_no_settling(run_scenario, name):
    s = scenario_mod.load(name)
    assert not analyze(s).stable
    m = run_scenario(name).metrics
    assert m["settle_time_s"] is None
    assert m["contact_losses"] > 50  # it keeps bouncing
    assert abs(m["steady_force_mean_n"] - F_D) > 0.05 * F_D or m["steady_force_std_n"] > 0.2 * F_D


def test_analysis_stable_means_settling(run_scenario):
    # The same 100 kHz set-up the analysis rejects becomes stable with small gains: check both ways.
    over = {"control.gains.K_p": 3.0, "control.gains.K_i": 800.0, "control.estimator.feedforward": False,
            "duration_s": 7.0}
    s = scenario_mod.load("force_paper_gains_100khz", over)
    assert analyze(s).stable
    m = run_scenario("force_paper_gains_100khz", **over).metrics
    assert m["settle_time_s"] is not None
    assert m["steady_force_mean_n"] == pytest.approx(F_D, rel=0.01)


def test_convergence_halving_dt(run_scenario):
    base = {"duration_s": 0.5}  # first contact at ~0.41 s plus the 50 ms peak window
    a = run_scenario("force_presliding_plus5", **base).metrics
    b = run_scenario("force_presliding_plus5", **base, **{"dt_s": 5e-7, "control.sample_period_s": 5e-7,
                                                          "record.every_n_steps": 200}).metrics
    assert a["first_contact_s"] == pytest.approx(b["first_contact_s"], rel=0.01)
    assert a["peak_force_n"] == pytest.approx(b["peak_force_n"], rel=0.02)


@pytest.mark.xdist_group("control_plus5")  # force_presliding_plus5, as run above
def test_paper_outputs_have_control_columns(run_scenario):
    cols, _ = read_timeseries(run_scenario("force_presliding_plus5").out_dir)
    for c in ("x.pos_des", "x.vel_des", "x.acc_des", "x.s", "x.f_friction_est", "f_measured", "f_desired"):
        assert c in cols
    m = run_scenario("force_presliding_plus5").metrics
    for k in ("first_contact_s", "peak_force_n", "contact_losses", "settle_time_s", "steady_force_mean_n",
              "steady_force_std_n", "max_current_a"):
        assert k in m


@pytest.mark.parametrize("args, words", [
    (["--set", "control.gains.K_p=-1"], ["--set", "control.gains.K_p", ">= 0"]),
    (["--set", "control.gains.phi=-5"], ["--set", "control.gains.phi", "> 0"]),
    (["--set", "control.sample_period_s=1.5e-5"], ["--set", "control.sample_period_s", "multiple"]),
    (["--set", "control.sample_period_s=5e-6"], ["--set", "control.sample_period_s", "multiple"]),
    (["--set", "control.gains.eta=1.0"], ["--set", "control.gains.eta", "eta > 1"]),
    (["--set", "control.mode=\"fast\""], ["--set", "control.mode", "open_loop"]),
    (["--set", "control.estimator.tau=0"], ["--set", "control.estimator.tau", "> 0"]),
])
def test_bad_controller_parameters(tmp_path, args, words):
    r = cli_in_process("run", "force_paper_gains_100khz", *args, "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert r.returncode == 2
    line = r.stderr.strip()
    assert "\n" not in line
    for w in words:
        assert w in line
    assert not (tmp_path / "o").exists()


def test_analyze_command(tmp_path):
    r = cli_in_process("analyze", "force_servo_10khz", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "verdict: STABLE" in r.stdout and "largest stable sample period" in r.stdout
    r = cli_in_process("analyze", "force_paper_gains_100khz", cwd=tmp_path)
    assert "verdict: UNSTABLE" in r.stdout
    r = cli_in_process("analyze", "openloop_stickslip", cwd=tmp_path)
    assert r.returncode == 2
