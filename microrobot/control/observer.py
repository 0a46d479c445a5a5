"""Friction observer, the paper's Eqs. 18-20 (nominal parameters, marked ^).

    zhat' = v - |v| / ghat(v) * zhat - k * (x - x_d)
    fhat_f = sigma0^ zhat + sigma1^ zhat' + sigma2^ v

ghat uses F_s - F_c like the plant (the paper's Eq. 19 has it right). Sampled
with the inputs v and e1 = x - x_d held over the sample period T, the ODE is
linear in zhat and is advanced exactly, like the plant's bristle state (see
physics/lugre.py): stable for any speed and any T.
"""
from __future__ import annotations

import math

import numba

from microrobot.physics.lugre import stribeck_level


@numba.njit(cache=True, inline="always")
def observer_update(zhat: float, v: float, e1: float, k: float, period_s: float, p) -> tuple[float, float]:
    """(fhat_f at the current state [N], zhat one sample later [m]) for nominal LuGre record p."""
    sigma_0 = p.sigma_0
    g = stribeck_level(v, p.F_c, p.F_s, p.v_s) / sigma_0
    a = abs(v) / g
    drive = v - k * e1  # zhat' = drive - a*zhat
    zhat_dot = drive - a * zhat
    fhat = sigma_0 * zhat + p.sigma_1 * zhat_dot + p.sigma_2 * v
    if a > 0.0:
        z_ss = drive / a
        z_next = z_ss + (zhat - z_ss) * math.exp(-a * period_s)
    else:
        z_next = zhat + drive * period_s
    return fhat, z_next
