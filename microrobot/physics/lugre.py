"""LuGre dynamic friction (Canudas de Wit et al.), the paper's Eqs. 4-7.

    zdot = v - |v| / g(v) * z
    g(v) = (F_c + (F_s - F_c) * exp(-(v / v_s)^2)) / sigma_0
    f_f  = sigma_0 * z + sigma_1 * zdot + sigma_2 * v

The paper's Eq. 5 prints `F_s + F_c` inside g(v); its own Eq. 19 and the
standard LuGre model use `F_s - F_c`, which is what is implemented (with
`F_s + F_c` the static friction would be 2.8 N, not the stated 1.6 N).

Units: z in m, v in m/s, forces in N. For the rotary stage the same code runs
in torque units (N*m, rad, rad/s).

Integration of z. With v held over one step, zdot = v - a*z with a = |v|/g(v)
>= 0 is linear in z and has the exact solution

    z(t + dt) = z_ss + (z - z_ss) * exp(-a * dt),   z_ss = sign(v) * g(v).

This exponential update is unconditionally stable: |z| relaxes monotonically
towards |z_ss| = g(v) <= F_s/sigma_0 however large a*dt is (at 0.1 m/s,
a ~ 8e3 1/s, and forward Euler would need dt < 2/a = 0.24 ms, at 1 m/s
24 us). It therefore keeps z inside the LuGre bound |z| <= F_s/sigma_0 when z
starts inside it, for any speed and any step.
"""
from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np

from microrobot.schema.params import param


@dataclasses.dataclass(frozen=True)
class LuGreParams:
    """LuGre friction parameters of one axis (the paper's values by default)."""

    sigma_0: float = param(1e5, "N/m", "bristle (presliding) stiffness", "positive")
    sigma_1: float = param(316.2, "N*s/m", "bristle micro-damping", "nonnegative")
    sigma_2: float = param(0.8, "N*s/m", "viscous friction coefficient", "nonnegative")
    F_c: float = param(1.2, "N", "Coulomb friction level", "nonnegative")
    F_s: float = param(1.6, "N", "static (Stribeck peak) friction level, F_s >= F_c", "positive")
    v_s: float = param(1e-3, "m/s", "Stribeck velocity (the paper's x_2s)", "positive")

    def scaled(self, factor: float) -> "LuGreParams":
        """All parameters multiplied by `factor` (the paper's +-5 % plant)."""
        return LuGreParams(*(factor * v for v in dataclasses.astuple(self)))


@numba.njit(cache=True, inline="always")
def stribeck_level(v: float, F_c: float, F_s: float, v_s: float) -> float:
    """sigma_0 * g(v): the steady-state friction level at speed v [N]."""
    r = v / v_s
    return F_c + (F_s - F_c) * math.exp(-r * r)


@numba.njit(cache=True, inline="always")
def lugre_force_and_update(z: float, v: float, dt: float, p) -> tuple[float, float]:
    """Friction force at state (z, v) and the bristle state one step dt later.

    p is a LuGreParams record (schema/records.py). The force is
    computed from the state at the start of the step, so the force MuJoCo is
    given and the state it is computed from belong together.
    """
    sigma_0 = p.sigma_0
    g = stribeck_level(v, p.F_c, p.F_s, p.v_s) / sigma_0  # g(v) [m]
    a = abs(v) / g  # relaxation rate [1/s]
    zdot = v - a * z
    force = sigma_0 * z + p.sigma_1 * zdot + p.sigma_2 * v
    if a > 0.0:
        z_ss = g if v > 0.0 else -g
        z_next = z_ss + (z - z_ss) * math.exp(-a * dt)
    else:
        z_next = z
    return force, z_next


def steady_state_friction(v, p: LuGreParams):
    """Steady sliding friction sign(v)*(F_c + (F_s-F_c) exp(-(v/v_s)^2)) + sigma_2 v [N] (numpy)."""
    v = np.asarray(v, dtype=float)
    return np.sign(v) * (p.F_c + (p.F_s - p.F_c) * np.exp(-((v / p.v_s) ** 2))) + p.sigma_2 * v


@numba.njit(cache=True, inline="always")
def lugre_mean_force_and_update(z: float, v: float, dt: float, n: int, p) -> tuple[float, float]:
    """One large step of n steps dt at speed v (adaptive stepping, kernel/loop.py): the mean of the forces
    that n calls of lugre_force_and_update would give, and the bristle state after them.

    With v held, the n steps' states are z_i = z_ss + (z - z_ss) * r^i (r = exp(-a*dt)), so their
    mean is z_ss + (z - z_ss) * (1 - r^n) / (n * (1 - r)), and the force, linear in z, is that of
    the mean state; the state after them is the exact update over n*dt. The large step then gives
    MuJoCo the impulse the n small steps would have (for v constant over it), not the force at its
    start held for n*dt, which would lag the bristles' relaxation (a*dt ~ 0.04 at 0.05 m/s).
    """
    sigma_0 = p.sigma_0
    g = stribeck_level(v, p.F_c, p.F_s, p.v_s) / sigma_0
    a = abs(v) / g
    z_mean, z_next = z, z
    if a > 0.0:
        z_ss = g if v > 0.0 else -g
        one = math.expm1(-a * dt)  # r - 1
        if one != 0.0:
            z_mean = z_ss + (z - z_ss) * math.expm1(-a * dt * n) / (n * one)
        z_next = z_ss + (z - z_ss) * math.exp(-a * dt * n)
    force = sigma_0 * z_mean + p.sigma_1 * (v - a * z_mean) + p.sigma_2 * v
    return force, z_next
