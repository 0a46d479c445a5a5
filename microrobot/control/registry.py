"""The axis controllers: what computes each axis's motor current, and the one place they are registered.

Every axis runs one controller at a time (its `mode`, which the task may change
at a phase boundary):

  open_loop  the drive of control/open_loop.py (sine or ramp), every physics step;
  motion     reference (control/trajectory.py) -> sliding mode with friction
             observer (control/sliding_mode.py), every control sample;
  force      PI force law + trajectory estimator (control/force_pi.py) -> the same
             sliding mode, every control sample.

Each axis carries one record per controller part (AxisControlRecord), so that
switching modes keeps the servo's observer state, and the outputs every mode
writes (ControlOutputs: the columns `A.pos_des`, `A.vel_des`, `A.acc_des`,
`A.s`, `A.f_friction_est`).

Adding a controller: a module with its record dataclass and a numba function
`(t, axis record, sensors) -> current`, a field for its record in
AxisControlRecord, its name in MODES and one branch in `control_step` below.
"""
from __future__ import annotations

import dataclasses

import numba

from microrobot.control.force_pi import ForceLawRecord, force_reference
from microrobot.control.open_loop import DriveRecord, drive_current
from microrobot.control.sliding_mode import SlidingModeRecord, servo_sample
from microrobot.control.trajectory import ReferenceRecord, reference

MODES = ("open_loop", "motion", "force")
OPEN_LOOP, MOTION, FORCE = range(len(MODES))


@dataclasses.dataclass
class ControlOutputs:
    """What the controller of one axis computed at its latest sample (kernel record)."""

    u: float = 0.0  # motor current held until the next sample [A]
    x_d: float = 0.0  # position reference [m or rad]
    v_d: float = 0.0  # its rate
    a_d: float = 0.0  # its acceleration
    s: float = 0.0  # sliding surface [m/s or rad/s]
    f_hat: float = 0.0  # observer's friction estimate [N or N*m]


def _field(cls):
    return dataclasses.field(default_factory=cls)


@dataclasses.dataclass
class AxisControlRecord:
    """One axis's controller: its mode and every controller part's record (kernel record)."""

    mode: int = OPEN_LOOP
    servo: SlidingModeRecord = _field(SlidingModeRecord)
    reference: ReferenceRecord = _field(ReferenceRecord)
    force: ForceLawRecord = _field(ForceLawRecord)
    drive: DriveRecord = _field(DriveRecord)
    out: ControlOutputs = _field(ControlOutputs)


@numba.njit(cache=True, inline="always")
def control_step(t: float, sample: bool, ax, sensors) -> float:
    """The motor current [A] of axis record `ax` for the physics step at time t.

    The open-loop drive is evaluated every step; the closed-loop controllers at
    control samples (`sample`), their current held in between (zero-order hold).
    """
    c = ax.control
    if c.mode == OPEN_LOOP:
        c.out.u = drive_current(c.drive, t)
    elif sample:
        e, sv = ax.encoder, c.servo
        if c.mode == FORCE:
            x_d, xd_dot, xd_ddot = force_reference(c.force, e.x_m, sensors[c.force.sensor].measured, sv.period_s,
                                                   sv.phi, sv.lam)
        else:
            x_d, xd_dot, xd_ddot = reference(t, c.reference)
        servo_sample(sv, c.out, e.x_m, e.v_m, x_d, xd_dot, xd_ddot)
    return c.out.u
