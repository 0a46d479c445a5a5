"""Force ripple (cogging) of a linear motor, the paper's Eq. 8.

    f_r = A_r1 * sin(omega * x) + A_r2 * cos(omega * x)      [N], x in m

omega is a spatial frequency [rad/m] (314 rad/m: a 20 mm magnet pitch). For
the rotary stage the same form gives a cogging torque [N*m] periodic in the
angle [rad], omega then in rad/rad (cogging periods per revolution).
"""
from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np

from microrobot.params import param

A_R1, A_R2, OMEGA = range(3)
N_PARAMS = 3


@dataclasses.dataclass(frozen=True)
class RippleParams:
    """Force-ripple parameters of one axis (the paper's values by default)."""

    enabled: bool = param(True, "-", "include force ripple in the plant")
    A_r1: float = param(0.494, "N", "sine amplitude of the ripple")
    A_r2: float = param(0.078, "N", "cosine amplitude of the ripple")
    omega: float = param(314.0, "rad/m", "spatial frequency of the ripple", "nonnegative")

    def packed(self) -> np.ndarray:
        """[A_r1, A_r2, omega]; amplitudes are zero when the ripple is disabled."""
        on = 1.0 if self.enabled else 0.0
        return np.array([on * self.A_r1, on * self.A_r2, self.omega])


@numba.njit(cache=True, inline="always")
def ripple_force(x: float, p: np.ndarray) -> float:
    """f_r at position x for a packed parameter row [A_r1, A_r2, omega]."""
    wx = p[OMEGA] * x
    return p[A_R1] * math.sin(wx) + p[A_R2] * math.cos(wx)
