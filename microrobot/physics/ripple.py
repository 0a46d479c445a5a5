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

from microrobot.schema.params import param

@dataclasses.dataclass(frozen=True)
class RippleParams:
    """Force-ripple parameters of one axis (the paper's values by default)."""

    enabled: bool = param(True, "-", "include force ripple in the plant")
    A_r1: float = param(0.494, "N", "sine amplitude of the ripple")
    A_r2: float = param(0.078, "N", "cosine amplitude of the ripple")
    omega: float = param(314.0, "rad/m", "spatial frequency of the ripple", "nonnegative")

    def record(self, scale: float = 1.0) -> "RippleRecord":
        """The ripple as the kernel applies it: amplitudes times `scale`, zero when disabled."""
        on = scale if self.enabled else 0.0
        return RippleRecord(A_r1=on * self.A_r1, A_r2=on * self.A_r2, omega=self.omega)


@dataclasses.dataclass
class RippleRecord:
    """Kernel record of the ripple in effect (schema/records.py)."""

    A_r1: float = 0.0  # N (N*m on a rotary stage)
    A_r2: float = 0.0  # N (N*m)
    omega: float = 0.0  # rad/m (rad/rad)


@numba.njit(cache=True, inline="always")
def ripple_force(x: float, p) -> float:
    """f_r at position x for a RippleRecord p."""
    wx = p.omega * x
    return p.A_r1 * math.sin(wx) + p.A_r2 * math.cos(wx)
