"""The motor and its amplifier: current in, force out (MuJoCo's actuator gear is K_f)."""
from __future__ import annotations

import dataclasses

from microrobot.schema.params import param


@dataclasses.dataclass(frozen=True)
class MotorParams:
    """Linear motor (or direct-drive torque motor) and amplifier of one axis."""

    K_f: float = param(10.4, "N/A (N*m/A for theta)", "motor force (torque) constant, the actuator gear",
                       "positive")
    current_limit_a: float = param(5.0, "A", "amplifier current limit (actuator ctrlrange)", "positive")
