"""The servo on its own (control/sliding_mode.servo_sample): the sliding-mode law with its friction
observer closes the loop around a plain mass with the true plant's LuGre friction and ripple (+5 %
against the controller's nominal values), integrated here at 1e-5 s without MuJoCo, and sampled at
10 kHz with a zero-order hold; the paper's boundary-layer bound is the independent reference."""
import math

import numba
import numpy as np
import pytest

from microrobot.schema import scenario as scenario_mod
from microrobot.control.registry import ControlOutputs
from microrobot.control.sliding_mode import boundary_layer_bound, servo_sample
from microrobot.physics.lugre import lugre_force_and_update
from microrobot.physics.ripple import ripple_force
from microrobot.schema.records import array_of
from microrobot.kernel.sim import Simulation


@numba.njit
def _closed_loop(sv, out, plant, mass, K_f, dt, every, n, amp, omega):
    """x'' = (K_f u - f_friction - f_ripple) / mass, semi-implicit Euler; the servo every `every` steps
    on the ideal encoder's position and backward-difference velocity; x_d = amp sin(omega t)."""
    x = v = z = u = 0.0
    x_prev = 0.0
    log = np.empty((n // every, 5))  # t, x, x_d, true friction, the observer's estimate
    for k in range(n):
        t = k * dt
        f, z_next = lugre_force_and_update(z, v, dt, plant[0].friction)
        if k % every == 0:
            v_m = (x - x_prev) / (every * dt)
            x_prev = x
            s = math.sin(omega * t)
            c = math.cos(omega * t)
            u = servo_sample(sv[0], out[0], x, v_m, amp * s, amp * omega * c, -amp * omega * omega * s)
            log[k // every] = (t, x, amp * s, f, out[0].f_hat)
        v += dt * (K_f * u - f - ripple_force(x, plant[0].ripple)) / mass
        x += dt * v
        z = z_next
    return log


def test_the_servo_tracks_a_sine_inside_its_boundary_layer_and_the_observer_tracks_the_friction():
    s = scenario_mod.load("motion_sine_plus5")  # the paper's gains at 10 kHz, plant +5 %
    sim = Simulation(s)
    rec = sim.axis("x")
    sv = np.array([rec["control"]["servo"]])
    plant = np.array([rec])  # the true (scaled) friction and ripple of the simulated stage
    assert rec["friction"]["F_s"] == pytest.approx(1.05 * sv[0]["friction"]["F_s"], rel=1e-9)
    mass = sim.built.axis("x").moving_mass
    dt, T = s.dt_s, s.control.sample_period_s
    log = _closed_loop(sv, array_of(ControlOutputs, [ControlOutputs()]), plant, mass, float(rec["K_f"]), dt,
                       round(T / dt), round(3.0 / dt), 1e-3, 2 * math.pi)
    t, x, x_d, f, f_est = log.T
    late = t > 0.5
    g = s.control.gains
    err = np.max(np.abs(x - x_d)[late])
    assert err < boundary_layer_bound(g.eps, g.lambda_, g.eta)
    assert err < 2e-6
    moving = late & (np.abs(f) > 0.1)
    rms = np.sqrt(np.mean(f[moving] ** 2))
    assert np.sqrt(np.mean((f_est - f)[moving] ** 2)) < 0.1 * rms
    assert np.corrcoef(f[moving], f_est[moving])[0, 1] > 0.99


def test_the_current_is_held_at_its_limit():
    s = scenario_mod.load("motion_sine_plus5")
    sim = Simulation(s)
    sv = np.array([sim.axis("x")["control"]["servo"]])
    out = array_of(ControlOutputs, [ControlOutputs()])
    limit = float(sv[0]["current_limit_a"])
    assert limit > 0
    for e1, sign in ((1e-3, -1.0), (-1e-3, 1.0)):  # 1 mm behind or ahead: far outside the boundary layer
        u = servo_sample(sv[0], out[0], e1, 0.0, 0.0, 0.0, 0.0)
        assert u == sign * limit and out[0]["u"] == u
