"""PI direct force control producing the position command, the paper's Eq. 28.

    x_d = (K_p * ft + K_i * integral(ft dt)) / (phi * lambda),   ft = f_cd - f_measured

Dividing by phi*lambda decouples the force gains from the motion gains
(Siciliano-Villani). Sampled: the integral is accumulated by the rectangle
rule including the current sample's error.
"""
from __future__ import annotations

import numba


@numba.njit(cache=True, inline="always")
def force_pi(f_desired: float, f_measured: float, integral: float, period_s: float, K_p: float, K_i: float,
             phi: float, lam: float) -> tuple[float, float]:
    """(x_d [m], integral of the force error one sample later [N*s])."""
    ft = f_desired - f_measured
    integral = integral + ft * period_s
    return (K_p * ft + K_i * integral) / (phi * lam), integral
