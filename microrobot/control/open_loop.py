"""Open-loop motor drives: the paper's sine (Figs. 2-4) and a slow ramp (breakaway tests).

sine:  K_f*u = amplitude_n * sin(2*pi*frequency_hz*t)
ramp:  K_f*u = ramp_rate_n_per_s * t
The motor current u is that force over K_f [A], clipped at the current limit.
On the robot the drive acts on `axis`; every axis also holds its static load
(gravity on z) so that only the drive moves it.
"""
from __future__ import annotations

import dataclasses

from microrobot.params import param


@dataclasses.dataclass(frozen=True)
class SineDriveParams:
    """Open-loop drive: motor force amplitude and frequency."""

    kind: str = param("sine", "-", "drive shape", choices=("sine", "ramp"))
    amplitude_n: float = param(1.0, "N", "amplitude of the commanded motor force K_f*u (sine)", "nonnegative")
    frequency_hz: float = param(1.0, "Hz", "frequency of the sinusoidal drive", "positive")
    ramp_rate_n_per_s: float = param(0.5, "N/s", "slope of the ramp drive (N*m/s on theta)")
    axis: str = param("x", "-", "the driven axis")
