"""LuGre friction against analytic results: Stribeck curve, presliding stiffness, bristle bound."""
import numba
import numpy as np
import pytest

from microrobot.physics.lugre import LuGreParams, lugre_force_and_update, steady_state_friction
from microrobot.schema.records import array_of


@numba.njit
def friction_step(z, v, dt, params, force_out):
    """The kernel's per-axis friction update (lugre_force_and_update), over an array of axes."""
    for i in range(z.shape[0]):
        f, zn = lugre_force_and_update(z[i], v[i], dt, params[i])
        force_out[i] = f
        z[i] = zn

P = LuGreParams()  # the paper's parameters


def _records(n: int, p: LuGreParams = P) -> np.ndarray:
    return array_of(LuGreParams, [p] * n)


def _slide(v: float, duration_s: float, dt: float, p: LuGreParams = P) -> float:
    """Friction after sliding at constant v for duration_s, from z = 0."""
    z, v_arr, force = np.zeros(1), np.full(1, v), np.zeros(1)
    params = _records(1, p)
    for _ in range(int(duration_s / dt)):
        friction_step(z, v_arr, dt, params, force)
    return float(force[0])


@pytest.mark.parametrize("v", np.logspace(-5, -1, 9))
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_steady_sliding_matches_stribeck_curve(v, sign):
    # Relax for 25 time constants g(v)/|v| (at least 10 ms), with a step well
    # below that time constant so the result is not an artefact of a big step.
    g = (P.F_c + (P.F_s - P.F_c) * np.exp(-((v / P.v_s) ** 2))) / P.sigma_0
    tau = g / v
    dt = min(1e-4, tau / 50)
    f = _slide(sign * v, max(25 * tau, 1e-2), dt)
    expected = float(steady_state_friction(sign * v, P))
    assert f == pytest.approx(expected, rel=0.01)


def test_presliding_slope_is_sigma_0():
    # Imposed slow motion from rest: 1e-7 m/s for 1 s gives 0.1 um, far inside
    # the bristle range F_s/sigma_0 = 16 um, where f = sigma_0 * x to first order.
    v, dt = 1e-7, 1e-4
    z, v_arr, force = np.zeros(1), np.full(1, v), np.zeros(1)
    params = _records(1)
    xs, fs = [], []
    for i in range(10_000):
        friction_step(z, v_arr, dt, params, force)
        xs.append(i * dt * v)
        fs.append(force[0])
    slope = np.polyfit(xs, fs, 1)[0]
    assert slope == pytest.approx(P.sigma_0, rel=0.03)


@pytest.mark.parametrize("dt", [1e-6, 1e-5, 1e-3, 1.0])
def test_bristle_state_stays_inside_lugre_bound(dt):
    rng = np.random.default_rng(1234)
    bound = P.F_s / P.sigma_0
    n_axes = 64
    z = rng.uniform(-bound, bound, n_axes)  # start inside the bound
    params = _records(n_axes)
    force = np.zeros(n_axes)
    worst = 0.0
    for _ in range(2000):
        # Speeds from creeping to 10 m/s, random signs: the stiff end (a*dt >> 1)
        # is where an explicit update would overshoot.
        v = rng.choice([-1.0, 1.0], n_axes) * 10.0 ** rng.uniform(-7, 1, n_axes)
        friction_step(z, v, dt, params, force)
        worst = max(worst, float(np.max(np.abs(z))))
    assert worst <= bound * (1 + 1e-12)
    assert np.all(np.isfinite(force))
