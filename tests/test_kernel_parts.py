"""Each kernel piece on its own: records, estimator, trajectories, observer, force law, stop conditions.

Each is checked against something independent of its implementation: a fine-step
integration, an analytic result, or the dataclass it is generated from.
"""
import dataclasses
import math

import numpy as np
import pytest

from microrobot.schema import records
from microrobot.schema import scenario as scenario_mod
from microrobot.control import estimator, trajectory
from microrobot.control.force_pi import ForceLawRecord
from microrobot.control.observer import observer_update
from microrobot.control.registry import AxisControlRecord
from microrobot.kernel.loop import (END, EVENT, STOP_AXIS_NEAR, STOP_CONTACT_ABOVE, STOP_SENSOR_ABOVE, STOP_TIME, AxisRecord)
from microrobot.physics.lugre import LuGreParams, steady_state_friction
from microrobot.kernel.sim import Simulation
from microrobot.tasks.base import Stop
from microrobot.tasks.schedule import ScheduledTask


# --- records --------------------------------------------------------------------------------

def _leaves(cls, prefix=""):
    for f in dataclasses.fields(cls):
        value = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
        if dataclasses.is_dataclass(value):
            yield from _leaves(type(value), prefix + f.name + ".")
        else:
            yield prefix + f.name


@pytest.mark.parametrize("cls", [AxisRecord, AxisControlRecord, ForceLawRecord, LuGreParams])
def test_record_dtype_has_every_dataclass_field_by_name(cls):
    dt = records.dtype_of(cls)
    def names(d, prefix=""):
        for n in d.names:
            sub = d.fields[n][0]
            yield from (names(sub, prefix + n + ".") if sub.names else [prefix + n])
    assert list(names(dt)) == list(_leaves(cls))
    assert dt.itemsize % 8 == 0 and all(dt.fields[n][0].itemsize % 8 == 0 for n in dt.names)


def test_packing_round_trips_and_flat_offsets_point_at_the_field():
    a = AxisRecord(qpos_adr=3, K_f=10.4, friction=LuGreParams(F_s=1.7))
    a.control.servo.phi = 128.3
    a.control.force.Ad = np.arange(9.0).reshape(3, 3)
    arr = records.array_of(AxisRecord, [AxisRecord(), a])
    assert arr[1]["qpos_adr"] == 3 and arr[1]["friction"]["F_s"] == 1.7
    assert arr[1]["control"]["servo"]["phi"] == 128.3
    assert np.array_equal(arr[1]["control"]["force"]["Ad"], np.arange(9.0).reshape(3, 3))
    flat = records.flat(arr)
    per = records.dtype_of(AxisRecord).itemsize // 8
    for path, value in (("K_f", 10.4), ("friction.F_s", 1.7), ("control.servo.phi", 128.3)):
        assert flat[per + records.flat_offset(records.dtype_of(AxisRecord), path)] == value


# --- estimator ------------------------------------------------------------------------------

def _rk4(A, B, y, u, T, n=20000):
    h = T / n
    f = lambda y: A @ y + B * u  # noqa: E731
    for _ in range(n):
        k1 = f(y); k2 = f(y + h / 2 * k1); k3 = f(y + h / 2 * k2); k4 = f(y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y


@pytest.mark.parametrize("tau, T", [(1e-3, 1e-5), (1e-3, 1e-4), (3e-2, 1e-6), (1e-4, 1e-3)])
def test_estimator_discretization_is_the_exact_zero_order_hold(tau, T):
    p = estimator.EstimatorParams(tau=tau)
    Ad, Bd = estimator.discretize(p, T)
    A, B = estimator.continuous_matrices(p)
    y0, u = np.array([1e-6, -2e-4, 3e-2]), 5e-6
    np.testing.assert_allclose(Ad @ y0 + Bd * u, _rk4(A, B, y0, u, T), rtol=1e-7, atol=1e-12)
    assert max(abs(np.linalg.eigvals(Ad))) < 1  # stable whatever T/tau


@pytest.mark.parametrize("T", [1e-5, 1e-4])
def test_estimator_follows_a_sampled_ramp_with_its_rate(T):
    # x_d = r*t sampled and held: after many tau the rate estimate is r and the acceleration 0, up to
    # the staircase's ripple seen at the sample instants: (T/tau)^2/4 of r, (T/tau)^2/12 of r/tau.
    p = estimator.EstimatorParams(tau=1e-3)
    r = 2e-3
    Ad, Bd = estimator.discretize(p, T)
    y = np.zeros(3)
    for k in range(int(0.2 / T)):
        y = Ad @ y + Bd * (r * k * T)
    q = (T / p.tau) ** 2
    assert y[1] == pytest.approx(r, rel=q / 2)
    assert abs(y[2]) < (r / p.tau) * q / 6


# --- trajectories ---------------------------------------------------------------------------

@pytest.mark.parametrize("distance, limits", [(0.05, (0.2, 2.0, 100.0)), (1e-4, (0.2, 2.0, 100.0)),
                                              (0.01, (0.1, 1.0, 100.0)), (1.5, (3.0, 30.0, 2000.0))])
def test_quintic_move_respects_every_limit_and_reaches_one(distance, limits):
    T = trajectory.move_duration(distance, *limits)
    r = records.array_of(trajectory.ReferenceRecord, [trajectory.ReferenceRecord()])[0]
    trajectory.set_segment(r, trajectory.Segment(t0=0.0, T=T, x0=0.0, x1=distance))
    ts = np.linspace(0, T, 20001)
    pos, vel, acc = np.array([trajectory.reference(t, r) for t in ts]).T
    jerk = np.gradient(acc, ts)
    peaks = (np.max(np.abs(vel)), np.max(np.abs(acc)), np.max(np.abs(jerk)))
    ratios = [p / lim for p, lim in zip(peaks, limits)]
    assert max(ratios) == pytest.approx(1.0, abs=2e-3)  # the binding limit is met
    assert all(q <= 1.0 + 2e-3 for q in ratios)
    assert pos[0] == 0.0 and pos[-1] == pytest.approx(distance, abs=1e-15)
    np.testing.assert_allclose(vel, np.gradient(pos, ts), atol=1e-3 * peaks[0])


def test_synchronized_moves_share_the_slowest_duration():
    limits = np.array([[0.2, 2.0, 100.0], [0.2, 2.0, 100.0], [3.0, 30.0, 2000.0]])
    segs = trajectory.plan_move(1.0, np.zeros(3), np.array([0.05, np.nan, 1.0]), limits)
    T = max(trajectory.move_duration(0.05, *limits[0]), trajectory.move_duration(1.0, *limits[2]))
    assert [s.T for s in segs] == [T] * 3 and [s.t0 for s in segs] == [1.0] * 3
    assert segs[1].x0 == segs[1].x1 == 0.0  # NaN: the axis stays


# --- observer and force law -----------------------------------------------------------------

def _nominal():
    return records.array_of(LuGreParams, [LuGreParams()])[0]


@pytest.mark.parametrize("v", [1e-4, 1e-3, 1e-2])
def test_observer_converges_to_the_steady_friction_at_zero_error(v):
    zhat, p, T = 0.0, _nominal(), 1e-4
    q = LuGreParams()
    relax_s = (q.F_c + (q.F_s - q.F_c) * math.exp(-((v / q.v_s) ** 2))) / q.sigma_0 / v  # g(v)/v
    for _ in range(int(40 * relax_s / T) + 1):
        f, zhat = observer_update(zhat, v, 0.0, 5.0, T, p)
    assert f == pytest.approx(float(steady_state_friction(v, LuGreParams())), rel=1e-9)


def test_observer_at_rest_integrates_the_tracking_error():
    p = _nominal()
    zhat = 0.0
    for _ in range(100):
        _, zhat = observer_update(zhat, 0.0, 2e-6, 5.0, 1e-4, p)
    assert zhat == pytest.approx(-5.0 * 2e-6 * 100 * 1e-4, rel=1e-12)


def test_force_law_ramps_at_the_integral_rate_before_contact():
    # Far from the wafer the error is f_d throughout: x_d = x0 + (K_p f_d + K_i f_d t)/(phi lambda).
    s = scenario_mod.load("force_servo_10khz", {"duration_s": 0.5})
    sim = Simulation(s)
    task = ScheduledTask(s, sim)
    task.start(sim)
    rows = np.empty((sim.rows_for(s.n_steps) + 1, len(sim.columns)))
    sim.run_until(rows, None, s.n_steps)
    g = s.control.gains
    t = rows[: sim.rows_written, 0]
    x_d = rows[: sim.rows_written, sim.columns.index("x.pos_des")]
    samples = np.floor(t / 1e-4 + 1e-9)  # the last sample at or before each row
    expected = (g.K_p * 50e-6 + g.K_i * 50e-6 * (samples + 1) * 1e-4) / (g.phi * g.lambda_)
    late = t > 0.01
    np.testing.assert_allclose(x_d[late], expected[late], rtol=1e-9)


# --- stop conditions -------------------------------------------------------------------------

def _bench(**over):
    s = scenario_mod.load("force_servo_10khz", over)
    sim = Simulation(s)
    ScheduledTask(s, sim).start(sim)
    return s, sim, np.empty((sim.rows_for(s.n_steps) + 1, len(sim.columns)))


def test_time_stop_returns_at_the_first_step_at_or_after_it():
    s, sim, rows = _bench(duration_s=0.1)
    sim.set_stops([Stop(STOP_TIME, value=0.012345)])
    assert sim.run_until(rows) == EVENT
    k = sim.step_index
    assert k * s.dt_s >= 0.012345 > (k - 1) * s.dt_s
    sim.set_stops([])
    assert sim.run_until(rows) == END and sim.step_index == s.n_steps


def test_force_and_contact_stops_fire_at_the_touch():
    s, sim, rows = _bench(duration_s=8.0)
    sim.set_stops([Stop(STOP_CONTACT_ABOVE, index=0, value=0.0), Stop(STOP_TIME, value=7.0)])
    assert sim.run_until(rows) == EVENT and sim.fired_stop.kind == STOP_CONTACT_ABOVE
    assert sim.time_s == pytest.approx(5.00555, abs=2e-5)  # the scenario's first contact
    sim.set_stops([Stop(STOP_SENSOR_ABOVE, index=0, value=40e-6)])
    assert sim.run_until(rows) == EVENT
    assert float(sim.sensors[0]["measured"]) >= 40e-6


def test_axis_near_stop_compares_the_encoder_reading():
    # What the robot knows: the encoder at its latest sample, not MuJoCo's position (with a 1 um encoder
    # the stop holds where the reading is 2 um, while the stage is anywhere within half a count of it).
    s, sim, rows = _bench(duration_s=8.0, **{"sensors.encoder_resolution_m": 1e-6})
    sim.set_stops([Stop(STOP_AXIS_NEAR, index=0, value=2e-6, tol=1e-8)])
    assert sim.run_until(rows) == EVENT
    assert float(sim.axes[0]["encoder"]["x_m"]) == pytest.approx(2e-6, abs=1e-12)
    assert abs(sim.data.qpos[0] - 2e-6) <= 0.5e-6 + 1e-9
    assert abs(sim.data.qpos[0] - 2e-6) > 1e-8  # not where the true position would have stopped it


def test_runs_are_bitwise_deterministic():
    outs = []
    for _ in range(2):
        s, sim, rows = _bench(duration_s=0.3)
        sim.run_until(rows)
        outs.append(rows[: sim.rows_written].copy())
    assert outs[0].tobytes() == outs[1].tobytes()
