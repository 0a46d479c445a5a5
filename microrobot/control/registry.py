"""The axis controllers: what computes each axis's motor current, and the one place they are registered.

Every axis runs one controller at a time (its `mode`, which the task may change
at a phase boundary through sim.set_mode):

  open_loop  the drive of control/open_loop.py (sine or ramp), every physics step;
  motion     reference (control/trajectory.py) -> sliding mode with friction
             observer (control/sliding_mode.py), every control sample (control/motion.py);
  force      PI force law + trajectory estimator (control/force_pi.py) -> the same
             sliding mode, every control sample;
  admittance reference + the offset of a virtual mass-spring-damper driven by the
             measured force of the axis's direction (control/admittance.py) -> the
             same sliding mode, every control sample.

Each controller module declares a ControllerKind (control/kind.py: its name,
kernel records, gains, how it fills its records, what entering its mode does);
KINDS below lists them, and everything else is generated from that tuple:
MODES and the mode constants, AxisControlRecord (one field per record of every
kind, so that switching modes keeps the servo's observer state, and the outputs
every mode writes, ControlOutputs: the columns `A.pos_des`, `A.vel_des`,
`A.acc_des`, `A.s`, `A.f_friction_est`), ControlGains (control/config.py: the
flat keys of [control.gains] and [control.axes.A.gains]), the choices of
`control.mode`, how kernel/sim.py fills an axis (fill_axis), switches its mode
(set_mode) and changes its gains (set_gains).

Adding a controller: a module with its record dataclass, its gains dataclass
(params.param fields), a `fill`, a numba function giving the servo its
(x_d, xdot_d, xddot_d) or the current, and its ControllerKind; then here its
entry in KINDS, its mode constant (`NAME = MODES.index("name")`) and one
branch in `control_step` (numba compiles branches, not a table of functions).
Its scenario keys appear in `microrobot keys` (regenerate docs/keys.md); a
mode that a whole run can be in (a run_doc) also needs its run metrics
(kernel/metrics.py), since `control.mode` offers it.
"""
from __future__ import annotations

import dataclasses
import typing

import numba

from microrobot.control import admittance, force_pi, motion, open_loop
from microrobot.control.admittance import admittance_reference
from microrobot.control.force_pi import force_reference
from microrobot.control.kind import AxisSetup, ControllerKind
from microrobot.control.open_loop import drive_current
from microrobot.control.sliding_mode import servo_sample
from microrobot.control.trajectory import reference

KINDS: tuple[ControllerKind, ...] = (open_loop.KIND, motion.KIND, force_pi.KIND, admittance.KIND)

MODES = tuple(k.name for k in KINDS)
OPEN_LOOP = MODES.index("open_loop")
MOTION = MODES.index("motion")
FORCE = MODES.index("force")
ADMITTANCE = MODES.index("admittance")
RUN_MODES = tuple(k.name for k in KINDS if k.run_doc is not None)  # the choices of control.mode
AUTO_GAINS = tuple(f for k in KINDS for f in k.auto_gains)  # the ControlGains fields `auto` may choose


@dataclasses.dataclass
class ControlOutputs:
    """What the controller of one axis computed at its latest sample (kernel record)."""

    u: float = 0.0  # motor current held until the next sample [A]
    x_d: float = 0.0  # position reference [m or rad]
    v_d: float = 0.0  # its rate
    a_d: float = 0.0  # its acceleration
    s: float = 0.0  # sliding surface [m/s or rad/s]
    f_hat: float = 0.0  # observer's friction estimate [N or N*m]


def _make_record() -> type:
    fields = [("mode", int, dataclasses.field(default=OPEN_LOOP))]
    for k in KINDS:
        fields += [(name, cls, dataclasses.field(default_factory=cls)) for name, cls in k.records]
    fields.append(("out", ControlOutputs, dataclasses.field(default_factory=ControlOutputs)))
    names = [n for n, _, _ in fields]
    if len(set(names)) != len(names):
        raise TypeError(f"controller kinds declare a record field twice: {names}")
    return dataclasses.make_dataclass(
        "AxisControlRecord", fields, namespace={
            "__module__": __name__, "__doc__": "One axis's controller: its mode (an index into MODES) and "
            "every controller kind's records (kernel record; generated from KINDS)."})


AxisControlRecord = _make_record()


def gains_dataclass(module: str) -> type:
    """The frozen dataclass of every kind's gains, flat (control/config.py ControlGains)."""
    fields, seen = [], set()
    for k in KINDS:
        if k.gains is None:
            continue
        hints = typing.get_type_hints(k.gains)
        for f in dataclasses.fields(k.gains):
            if f.name in seen:
                raise TypeError(f"{k.name}: gain {f.name} is declared by another controller kind too")
            seen.add(f.name)
            fields.append((f.name, hints[f.name], dataclasses.field(default=f.default, metadata=f.metadata)))
    return dataclasses.make_dataclass(
        "ControlGains", fields, frozen=True, namespace={
            "__module__": module, "__doc__": "Every controller kind's gains as flat keys (their defaults: the "
            "paper's values for the servo and the force law), in the axis's units; generated from "
            "control/registry.py KINDS."})


def run_mode_doc() -> str:
    """The meaning of each `control.mode` choice, for its key's doc."""
    return "; ".join(f"{k.name}: {k.run_doc}" for k in KINDS if k.run_doc is not None)


def fill_axis(c, setup: AxisSetup) -> None:
    """Every kind's records of one axis (c: an AxisControlRecord instance) and the mode it starts in."""
    run = KINDS[MODES.index(setup.scenario.control.mode)]
    c.mode = MODES.index(run.run_starts or run.name)
    for k in KINDS:
        k.fill(c, setup)


def set_mode(c, mode: str) -> None:
    """Switch the axis whose control record (numpy) is `c` to `mode` from the next step: the kind
    entered runs its on_enter, every other its on_idle."""
    if mode not in MODES:
        raise ValueError(f"{mode!r}: not a controller mode (one of {', '.join(MODES)})")
    new = MODES.index(mode)
    entering = int(c["mode"]) != new
    for i, k in enumerate(KINDS):
        if i == new:
            if k.on_enter is not None:
                k.on_enter(c, entering)
        elif k.on_idle is not None:
            k.on_idle(c)
    c["mode"] = new


def set_gains(c, gains: dict[str, float]) -> None:
    """Change record entries of the kinds' tunable records by field name (the first record that has it)."""
    parts = [p for k in KINDS for p in k.tunable]
    for key, value in gains.items():
        for part in parts:
            if key in c[part].dtype.names:
                c[part][key] = value
                break
        else:
            raise KeyError(f"{key}: not a gain of the controllers' records ({', '.join(parts)})")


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
            x_d, xd_dot, xd_ddot = force_reference(c.force, t, e.x_m, sensors[c.force.sensor].measured,
                                                   sv.period_s, sv.phi, sv.lam)
        elif c.mode == ADMITTANCE:
            x_d, xd_dot, xd_ddot = admittance_reference(t, c, sensors)
        else:
            x_d, xd_dot, xd_ddot = reference(t, c.reference)
        servo_sample(sv, c.out, e.x_m, e.v_m, x_d, xd_dot, xd_ddot)
    return c.out.u
