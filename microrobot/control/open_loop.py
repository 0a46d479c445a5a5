"""Open-loop motor drives: the paper's sine (Figs. 2-4) and a slow ramp (breakaway tests).

sine:  K_f*u = amplitude_n * sin(2*pi*frequency_hz*t)
ramp:  K_f*u = ramp_rate_n_per_s * t
The motor current u is that force (plus the axis's static load: gravity on a
vertical axis) over K_f [A], clipped at the current limit. The drive acts on
`axis`; every other axis holds its static load, so that only the drive moves it.
It is computed every physics step, not at the controller's sample rate.
"""
from __future__ import annotations

import dataclasses
import math

import numba

from microrobot.control.kind import AxisSetup, ControllerKind
from microrobot.schema.params import param

SINE, RAMP = range(2)
KINDS = ("sine", "ramp")


@dataclasses.dataclass(frozen=True)
class DriveParams:
    """Open-loop drive (scenario keys `drive.*`)."""

    kind: str = param("sine", "-", "drive shape", choices=KINDS)
    amplitude_n: float = param(1.0, "N", "amplitude of the commanded motor force K_f*u (sine; N*m on a rotary "
                               "stage)", "nonnegative")
    frequency_hz: float = param(1.0, "Hz", "frequency of the sinusoidal drive", "positive")
    ramp_rate_n_per_s: float = param(0.5, "N/s", "slope of the ramp drive (N*m/s on a rotary stage)")
    axis: str = param("x", "-", "the driven axis")


@dataclasses.dataclass
class DriveRecord:
    """One axis's open-loop drive (kernel record)."""

    kind: int = SINE
    amplitude_n: float = 0.0
    frequency_hz: float = 0.0
    ramp_rate_n_per_s: float = 0.0
    load: float = 0.0  # static load held [N or N*m]
    K_f: float = 0.0
    current_limit_a: float = 0.0


@numba.njit(cache=True, inline="always")
def drive_current(d, t: float) -> float:
    """The motor current [A] of drive d at time t."""
    if d.kind == SINE:
        f_drive = d.amplitude_n * math.sin(2.0 * math.pi * d.frequency_hz * t)
    else:
        f_drive = d.ramp_rate_n_per_s * t
    u = (f_drive + d.load) / d.K_f
    return min(max(u, -d.current_limit_a), d.current_limit_a)


def fill(c, setup: AxisSetup) -> None:
    """The drive of one axis: the [drive] on its `axis`, the static load on every other."""
    s, st = setup.scenario, setup.stage
    d = c.drive
    driven = setup.axis.name == s.drive.axis
    d.kind = KINDS.index(s.drive.kind)
    d.amplitude_n = s.drive.amplitude_n if driven else 0.0
    d.frequency_hz = s.drive.frequency_hz
    d.ramp_rate_n_per_s = s.drive.ramp_rate_n_per_s if driven else 0.0
    d.load, d.K_f, d.current_limit_a = setup.load, st.motor.K_f, st.motor.current_limit_a


KIND = ControllerKind("open_loop", records=(("drive", DriveRecord),), fill=fill, run_doc="the [drive]")
