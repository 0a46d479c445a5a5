"""Open-loop sinusoidal motor drive of the paper's Figs. 2-4.

The commanded motor force is K_f*u = amplitude_n * sin(2*pi*frequency_hz*t),
so the motor current is u = amplitude_n/K_f * sin(...) [A], clipped at the
amplifier's current limit.
"""
from __future__ import annotations

import dataclasses

from microrobot.params import param


@dataclasses.dataclass(frozen=True)
class SineDriveParams:
    """Open-loop drive: motor force amplitude and frequency."""

    amplitude_n: float = param(1.0, "N", "amplitude of the commanded motor force K_f*u", "nonnegative")
    frequency_hz: float = param(1.0, "Hz", "frequency of the sinusoidal drive", "positive")
