"""Admittance control (control/admittance.py): the sampled virtual mass-spring-damper against the ODE's
analytic solution, its stability, the signed direction it reads the force along, a real axis yielding
to a force by F/K, and bad gains as one-line errors."""
import math

import numpy as np
import pytest
import scipy.linalg

from conftest import cli_in_process
from microrobot.schema import records
from microrobot.schema import scenario as scenario_mod
from microrobot.control import admittance, registry
from microrobot.control.admittance import AdmittanceRecord, admittance_update, discretize
from microrobot.schema.params import ScenarioError
from microrobot.kernel.sim import Simulation


def _step_response(M, B, K, F, t):
    """x(t), v(t) of M x'' + B x' + K x = F from rest (analytic: under-, critically, over-damped)."""
    x_ss, w = F / K, math.sqrt(K / M)
    zeta = B / (2.0 * math.sqrt(K * M))
    if abs(zeta - 1.0) < 1e-12:
        return x_ss * (1 - (1 + w * t) * np.exp(-w * t)), x_ss * w * w * t * np.exp(-w * t)
    if zeta < 1.0:
        wd = w * math.sqrt(1 - zeta * zeta)
        e = np.exp(-zeta * w * t)
        x = x_ss * (1 - e * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta * zeta) * np.sin(wd * t)))
        return x, x_ss * w / math.sqrt(1 - zeta * zeta) * e * np.sin(wd * t)
    q = math.sqrt(zeta * zeta - 1)
    r1, r2 = -w * (zeta - q), -w * (zeta + q)
    x = x_ss * (1 + (r2 * np.exp(r1 * t) - r1 * np.exp(r2 * t)) / (r1 - r2))
    return x, x_ss * r1 * r2 * (np.exp(r1 * t) - np.exp(r2 * t)) / (r1 - r2)


def _record(M, B, K, T):
    Ad, Bd = discretize(M, B, K, T)
    return records.array_of(AdmittanceRecord, [AdmittanceRecord(mass=M, damping=B, stiffness=K, Ad=Ad, Bd=Bd)])


def _samples(rec, F, n):
    out = np.empty((n, 3))
    for k in range(n):
        out[k] = admittance_update(rec[0], F)
    return out


@pytest.mark.parametrize("M, B, K", [
    (0.125, 0.5, 0.5),  # the defaults: critically damped
    (0.125, 0.05, 0.5),  # under-damped (zeta = 0.1)
    (0.125, 5.0, 0.5),  # over-damped (zeta = 10)
    (1e-6, 1.0, 1e3),  # nearly massless: a fast pole at -B/M = -1e6 1/s, far beyond 1/T
    (2.0, 0.0, 1e4),  # undamped, omega*T = 7 at T = 1e-4 (an oscillation per sample)
])
@pytest.mark.parametrize("T", [1e-5, 1e-4])
def test_the_sampled_law_is_the_exact_step_response(M, B, K, T):
    F = 60e-6
    zeta = B / (2 * math.sqrt(K * M))
    horizon = 8.0 / (zeta * math.sqrt(K / M)) if B > 0 and zeta <= 1 else (8.0 * B / K if B > 0 else 0.05)
    n = min(int(horizon / T), 200_000)
    rec = _record(M, B, K, T)
    got = _samples(rec, F, n)
    t = np.arange(n) * T
    x, v = _step_response(M, B, K, F, t)
    scale = F / K
    np.testing.assert_allclose(got[:, 0], x, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(got[:, 1], v, rtol=0, atol=1e-9 * scale * max(math.sqrt(K / M), K / max(B, 1e-300)))
    # the acceleration handed to the servo is the ODE's at the sample, with the held force
    np.testing.assert_allclose(got[:, 2], (F - B * v - K * x) / M, rtol=0,
                               atol=1e-8 * F / M + 1e-9 * (B * np.max(np.abs(v)) + K * scale) / M)
    assert float(rec[0]["f_ext"]) == F


def test_a_constant_force_settles_at_f_over_k():
    g = admittance.AdmittanceGains()  # the defaults
    M, B, K = g.admittance_mass_kg, g.admittance_damping_ns_per_m, g.admittance_stiffness_n_per_m
    assert B == pytest.approx(2 * math.sqrt(K * M), rel=1e-12)  # critically damped, as documented
    rec = _record(M, B, K, 1e-4)
    got = _samples(rec, 40e-6, 120_000)  # 12 s = 24 / omega_n
    assert got[-1, 0] == pytest.approx(40e-6 / K, rel=1e-6)
    assert np.all(got[:, 0] <= 40e-6 / K * (1 + 1e-12))  # no overshoot
    v_peak = np.max(got[:, 1])  # the slide speed the doc promises: (F/K) omega_n / e
    assert v_peak == pytest.approx(40e-6 / K * math.sqrt(K / M) / math.e, rel=1e-3)


@pytest.mark.parametrize("T", [1e-5, 1e-4, 1e-3])
def test_the_discretization_is_stable_and_matches_an_independent_exponential(T):
    for M in (1e-6, 1e-3, 0.125, 10.0):
        for B in (0.0, 1e-3, 0.5, 100.0):
            for K in (1e-3, 0.5, 1e3, 1e6):
                Ad, Bd = discretize(M, B, K, T)
                radius = max(abs(np.linalg.eigvals(Ad)))
                assert radius <= 1.0 + 1e-9, (M, B, K, T, radius)
                if B == 0.0:  # undamped: energy K x^2 + M v^2 kept, neither grows nor decays
                    assert radius == pytest.approx(1.0, abs=1e-9)
                aug = np.zeros((3, 3))
                aug[0, 1], aug[1, 0], aug[1, 1], aug[1, 2] = 1.0, -K / M, -B / M, 1.0 / M
                E = scipy.linalg.expm(aug * T)
                if np.all(np.isfinite(E)) and np.max(np.abs(aug * T)) < 1e3:  # scipy reliable here
                    np.testing.assert_allclose(Ad, E[:2, :2], rtol=1e-9, atol=1e-12 * np.max(np.abs(E[:2, :2])))
                    np.testing.assert_allclose(Bd, E[:2, 2], rtol=1e-7, atol=1e-12 * np.max(np.abs(E[:2, 2])))


# --- on the robot ------------------------------------------------------------------------------

def _robot(**sets):
    """The gantry with the rigid tool and its site force sensor, tracking nothing but holds (motion)."""
    s = scenario_mod.load("robot_touchdown_gantry", {"duration_s": 2.0, "control.mode": "motion", "moves": [],
                                                     "sensors.ideal": True, **sets})
    return s, Simulation(s)


def test_an_axis_in_admittance_settles_at_its_reference_plus_f_over_k():
    """A known lateral force pushes the real tool (MuJoCo's xfrc_applied on its body); the site force
    sensor measures it, the x stage in admittance yields by F/K and holds there."""
    K, F = 10.0, 50e-6  # a stiffer virtual spring than the default, so that it settles within 2 s: 5 um
    s, sim = _robot(**{"control.axes.x.gains.admittance_stiffness_n_per_m": K,
                       "control.axes.x.gains.admittance_mass_kg": 0.1,
                       "control.axes.x.gains.admittance_damping_ns_per_m": 2.0})  # zeta = 1, omega = 10 rad/s
    home = s.layout.axes["x"].home
    ad = sim.axis("x")["control"]["admittance"]
    assert np.array_equal(ad["u"], [1.0, 0.0, 0.0])  # the tool chain's x stage: +x . F
    ad["x"], ad["v"] = 3e-6, 1e-3  # left over from an earlier admittance phase: reset on entering
    sim.set_mode("x", "admittance")
    assert float(ad["x"]) == 0.0 and float(ad["v"]) == 0.0
    sim.data.xfrc_applied[sim.built.tool.root_body, 0] = F  # pushes the tool along +x, held
    rows = np.empty((sim.rows_for(s.n_steps) + 1, len(sim.columns)))
    sim.run_until(rows)
    n = sim.rows_written
    t = rows[:n, 0]
    x, x_d = rows[:n, sim.columns.index("x.pos")], rows[:n, sim.columns.index("x.pos_des")]
    expected = home + F / K
    late = t > 1.5  # 15 / omega
    assert np.max(np.abs(x_d[late] - expected)) < 2e-3 * F / K  # the virtual system has settled (10 nm)
    assert np.max(np.abs(x[late] - expected)) < 3e-3 * F / K  # and the servo holds the stage there
    # What the sensor gave the controller at the end: the applied force (the stage at rest). On the way
    # it also carries the 50 g tool's inertia, so the path is not the virtual system's alone (the
    # discrete law itself is checked against the analytic response above).
    # Untared (no tare in motion mode), its z component is the weight of what hangs below the sensor.
    weight = sim.built.force_sensor_mass_kg * 9.81
    np.testing.assert_allclose(sim.sensors[sim.sensor_names.index("tool")]["vector"], [F, 0.0, -weight], atol=1e-3 * F)
    assert float(ad["f_ext"]) == pytest.approx(F, rel=1e-3)  # the force the virtual system last saw


def test_reentering_keeps_the_virtual_state_and_set_virtual_rediscretizes():
    s, sim = _robot(duration_s=0.01)
    ad = sim.axis("x")["control"]["admittance"]
    sim.set_mode("x", "admittance")
    ad["x"] = 2e-6
    sim.set_mode("x", "admittance")  # already in admittance: no jump of x_d
    assert float(ad["x"]) == 2e-6
    admittance.set_virtual(ad, 1.0, 3.0, 4.0, s.control.sample_period_s)
    Ad, Bd = discretize(1.0, 3.0, 4.0, s.control.sample_period_s)
    assert np.array_equal(ad["Ad"], Ad) and np.array_equal(ad["Bd"], Bd) and float(ad["stiffness"]) == 4.0
    assert float(ad["x"]) == 2e-6


def test_a_work_chain_stage_reads_the_force_with_the_opposite_sign():
    s = scenario_mod.load("robot_touchdown_wafer_stage", {"duration_s": 0.01})
    sim = Simulation(s)
    work, tool = s.layout.stack.work, s.layout.stack.tool
    for a in sim.built.axes:
        u = sim.axis(a.name)["control"]["admittance"]["u"]
        if a.kind.name != "linear":
            assert np.array_equal(u, np.zeros(3)), a.name
        elif a.name in work:
            assert np.array_equal(u, -a.direction), a.name
        else:
            assert a.name in tool and np.array_equal(u, a.direction), a.name
    assert any(a.name in work and a.kind.name == "linear" for a in sim.built.axes)  # the case is there
    assert int(sim.axis(work[0])["control"]["admittance"]["sensor"]) == sim.sensor_names.index("tool")


def test_admittance_is_a_mode_of_the_registry_not_of_a_run():
    assert "admittance" in registry.MODES and "admittance" not in registry.RUN_MODES
    with pytest.raises(ScenarioError, match="control.mode"):
        scenario_mod.load("motion_point_to_point", {"control.mode": "admittance"})


# --- bad input -----------------------------------------------------------------------------------

@pytest.mark.parametrize("key, value, words", [
    ("control.gains.admittance_mass_kg", "0.0", ["> 0"]),
    ("control.gains.admittance_stiffness_n_per_m", "-1.0", ["> 0"]),
    ("control.gains.admittance_damping_ns_per_m", "-0.1", [">= 0"]),
    ("control.axes.x.gains.admittance_mass_kg", "-2.0", ["> 0"]),
    ("control.axes.x.gains.admittance_stiffness_n_per_m", "0", ["> 0"]),
])
def test_bad_virtual_gains_are_one_line_naming_the_file_and_key(tmp_path, key, value, words):
    table, _, leaf = key.rpartition(".")
    path = tmp_path / "bad.toml"
    path.write_text(f'[layout]\nfile = "single_stage"\n[control]\nmode = "motion"\n[{table}]\n{leaf} = {value}\n')
    out = tmp_path / "out"
    r = cli_in_process("run", str(path), "--out", str(out), cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip()
    assert "\n" not in line
    for w in ["bad.toml", key, *words]:
        assert w in line, line
    assert not out.exists()


def test_zero_damping_is_accepted_and_per_axis_gains_override_the_common_ones():
    s = scenario_mod.load("motion_point_to_point", {"control.gains.admittance_damping_ns_per_m": 0.0,
                                                    "control.axes.x.gains.admittance_stiffness_n_per_m": 2.0})
    g = s.control.gains_of("x")
    assert g.admittance_damping_ns_per_m == 0.0 and g.admittance_stiffness_n_per_m == 2.0
    assert g.admittance_mass_kg == admittance.AdmittanceGains().admittance_mass_kg
