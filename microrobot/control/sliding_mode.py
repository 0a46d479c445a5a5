"""Robust sliding-mode motion control, the paper's Eqs. 10-27 (misprints corrected).

    e1 = x - x_d,  e2 = v - xdot_d,  s = e2 + lambda*e1
    u  = (m/K_f) * ((fhat_f + fhat_r)/m + xddot_d - lambda*e2 - phi*s - rho*s/sqrt(s^2 + eps^2))

The paper's Eq. 13 prints `lambda * x~` where its closed loop (Eq. 15) needs
`lambda * e2`. The switching gain is rho = eta*Delta with (Eq. 25, |v| as in
Eq. 21)

    Delta = (F_s,max + (sigma2,max - sigma2^)|v| + 2 A_r1,max + 2 A_r2,max) / m

where "max" values are the nominal ones times (1 + parameter_bound). With
eta > 1, |s| <= eps/sqrt(eta^2 - 1) and |e1| <= eps/(lambda*sqrt(eta^2 - 1)).
"""
from __future__ import annotations

import math

import numba


@numba.njit(cache=True, inline="always")
def sliding_mode_current(e1: float, e2: float, xdd_d: float, f_hat: float, lam: float, phi: float,
                         rho: float, eps: float, mass: float, K_f: float) -> tuple[float, float]:
    """(motor current u [A], sliding surface s [m/s])."""
    s = e2 + lam * e1
    acc = f_hat / mass + xdd_d - lam * e2 - phi * s - rho * s / math.sqrt(s * s + eps * eps)
    return mass / K_f * acc, s


def boundary_layer_bound(eps: float, lam: float, eta: float) -> float:
    """Steady tracking-error bound |e1| <= eps/(lambda*sqrt(eta^2-1)) [m]."""
    return eps / (lam * math.sqrt(eta * eta - 1.0))
