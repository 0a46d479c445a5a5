"""Robust sliding-mode motion control with a friction observer, the paper's Eqs. 10-27
(misprints corrected): the servo law under both motion and force control.

    e1 = x - x_d,  e2 = v - xdot_d,  s = e2 + lambda*e1
    u  = (m/K_f) * ((fhat_f + fhat_r + load)/m + xddot_d - lambda*e2 - phi*s - rho*s/sqrt(s^2 + eps^2))

The paper's Eq. 13 prints `lambda * x~` where its closed loop (Eq. 15) needs
`lambda * e2`. The switching gain is rho = eta*Delta with (Eq. 25, |v| as in
Eq. 21)

    Delta = (F_s,max + (sigma2,max - sigma2^)|v| + 2 A_r1,max + 2 A_r2,max) / m

where "max" values are the nominal ones times (1 + parameter_bound). With
eta > 1, |s| <= eps/sqrt(eta^2 - 1) and |e1| <= eps/(lambda*sqrt(eta^2 - 1)).
`load` is the static load fed forward (gravity on a vertical axis), `coupling` the inertial
force sum_j M_ij xddot_d,j of the other stages' reference accelerations through the joint-space
inertia (a fine stage riding a coarse one along its direction; set only under control.tuning =
"auto": design/tuning.py, kernel/loop.py). Units are
the axis's: m, m/s, N on a linear stage; rad, rad/s, N*m on the rotary one.
"""
from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np

from microrobot.control.observer import observer_update
from microrobot.physics.lugre import LuGreParams
from microrobot.physics.ripple import RippleRecord, ripple_force
from microrobot.schema.records import array_field

MAX_COUPLED = 4  # stages whose reference acceleration one servo feeds forward


@dataclasses.dataclass
class SlidingModeRecord:
    """The servo of one axis: gains, the controller's nominal plant, observer state (kernel record)."""

    phi: float = 0.0  # 1/s
    lam: float = 0.0  # 1/s
    eps: float = 0.0  # m/s (rad/s)
    eta: float = 0.0
    k_obs: float = 0.0  # 1/s
    delta0: float = 0.0  # Delta = delta0 + delta1*|v| [m/s^2]
    delta1: float = 0.0  # [1/s]
    mass: float = 0.0  # nominal moving mass kg (kg*m^2)
    K_f: float = 0.0  # N/A (N*m/A)
    current_limit_a: float = 0.0
    load: float = 0.0  # static load fed forward N (N*m)
    period_s: float = 0.0  # sample period T
    friction: LuGreParams = dataclasses.field(default_factory=LuGreParams)  # nominal
    ripple: RippleRecord = dataclasses.field(default_factory=RippleRecord)  # nominal
    zhat: float = 0.0  # observer bristle state
    n_coupled: int = 0  # how many entries of coupled_axis/coupled_mass are used
    coupled_axis: np.ndarray = array_field((MAX_COUPLED,), "index of a coupled axis (as a float)")
    coupled_mass: np.ndarray = array_field((MAX_COUPLED,), "its joint-space inertia term M_ij [kg, kg*m, kg*m^2]")
    coupling: float = 0.0  # sum_j M_ij * xddot_d,j at the latest sample, fed forward [N or N*m]
    # The encoder's backward-difference velocity is the rate half a sample ago; under tuning = "auto" the
    # reference's rate is taken at the same instant (xdot_d - T/2 xddot_d), else 0: without it the
    # error lags by xddot_d*T/(2 lambda), 3 um at 2 m/s^2 and 1 kHz.
    velocity_lag_s: float = 0.0


def switching_bounds(friction: LuGreParams, ripple: RippleRecord, mass: float, bound: float) -> tuple[float, float]:
    """(delta0, delta1) of Delta = delta0 + delta1*|v| (Eq. 25), maxima = nominal*(1 + bound)."""
    b = 1.0 + bound
    delta0 = (b * friction.F_s + 2 * b * abs(ripple.A_r1) + 2 * b * abs(ripple.A_r2)) / mass
    delta1 = (b - 1.0) * friction.sigma_2 / mass
    return delta0, delta1


@numba.njit(cache=True, inline="always")
def sliding_mode_current(e1: float, e2: float, xdd_d: float, f_hat: float, lam: float, phi: float,
                         rho: float, eps: float, mass: float, K_f: float) -> tuple[float, float]:
    """(motor current u [A], sliding surface s [m/s])."""
    s = e2 + lam * e1
    acc = f_hat / mass + xdd_d - lam * e2 - phi * s - rho * s / math.sqrt(s * s + eps * eps)
    return mass / K_f * acc, s


@numba.njit(cache=True, inline="always")
def servo_sample(sv, out, x_m: float, v_m: float, x_d: float, xd_dot: float, xd_ddot: float) -> float:
    """One sample of the servo: observer, feed-forward, sliding mode, current limit.

    Writes the outputs (x_d, v_d, a_d, s, f_hat, u) into `out` and returns u [A].
    """
    e1 = x_m - x_d
    e2 = v_m - xd_dot + sv.velocity_lag_s * xd_ddot  # the rate the reference had when v_m was
    f_hat_friction, sv.zhat = observer_update(sv.zhat, v_m, e1, sv.k_obs, sv.period_s, sv.friction)
    f_hat = f_hat_friction + ripple_force(x_m, sv.ripple) + sv.load + sv.coupling
    rho = sv.eta * (sv.delta0 + sv.delta1 * abs(v_m))
    u, s = sliding_mode_current(e1, e2, xd_ddot, f_hat, sv.lam, sv.phi, rho, sv.eps, sv.mass, sv.K_f)
    u = min(max(u, -sv.current_limit_a), sv.current_limit_a)
    out.u, out.x_d, out.v_d, out.a_d, out.s, out.f_hat = u, x_d, xd_dot, xd_ddot, s, f_hat_friction
    return u


def boundary_layer_bound(eps: float, lam: float, eta: float) -> float:
    """Steady tracking-error bound |e1| <= eps/(lambda*sqrt(eta^2-1)) [m]."""
    return eps / (lam * math.sqrt(eta * eta - 1.0))
