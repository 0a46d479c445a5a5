"""What a real controller sees: a quantized encoder and a noisy force sensor.

Encoder: position rounded to `encoder_resolution_m` (0 = ideal). The controller
derives velocity as the backward difference of successive encoder readings
over one sample period; with an ideal encoder and sample period = dt this is
exactly MuJoCo's velocity (semi-implicit Euler: x[k] - x[k-1] = dt*v[k]).

Force sensor: MuJoCo's tip-wafer contact force plus seeded Gaussian noise of
`force_noise_std_n`, rounded to `force_resolution_n` (0 = ideal). It has one
physics step (dt) of latency: the reading used at a control sample is the
contact force MuJoCo computed during the step that ended at that sample.
"""
from __future__ import annotations

import dataclasses
import math

import numba

from microrobot.params import param


@dataclasses.dataclass(frozen=True)
class SensorParams:
    """Encoder and force-sensor models."""

    encoder_resolution_m: float = param(0.0, "m", "encoder quantization step (0 = ideal; 20e-9 is typical)",
                                        "nonnegative")
    force_noise_std_n: float = param(0.0, "N", "force-sensor noise standard deviation (0 = ideal)", "nonnegative")
    force_resolution_n: float = param(0.0, "N", "force-sensor resolution (0 = ideal)", "nonnegative")
    seed: int = param(0, "-", "seed of the force-sensor noise", "nonnegative")


@numba.njit(cache=True, inline="always")
def quantize(value: float, step: float) -> float:
    """value rounded to a multiple of step (unchanged when step == 0)."""
    if step > 0.0:
        return step * math.floor(value / step + 0.5)
    return value
