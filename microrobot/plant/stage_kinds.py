"""Stage kinds: what a stage's kind decides about its joint, units, encoder and bodies.

A layout names each stage's kind; everything that differs between a linear
motor stage, a direct-drive rotary stage and the gripper's finger drive follows
from the kind, never from the stage's name:

  kind     joint   units          encoder resolution            bodies (model.py)
  linear   slide   m, m/s, N      sensors.encoder_resolution_m  one carriage
  rotary   hinge   rad, rad/s, N*m sensors.encoder_resolution_rad one rotor; the axis passes through
                                                               the tool tip (tool chain) or the wafer
                                                               centre (work chain)
  gripper  slide   m, m/s, N      ideal                          two fingers, the second mirroring the
                                                               first (a joint equality); last in the tool chain

Adding a kind: a StageKind with its `add_body` (how its bodies and joint are
built with MjSpec) and its joint, registered in KINDS below. Code elsewhere asks a kind's
attributes (`linear`, `rotary`, `fingers`, `unit`), never its name, so a new slide or hinge
kind is its entry here only.
"""
from __future__ import annotations

import dataclasses
from typing import Callable

LINEAR, ROTARY, GRIPPER = "linear", "rotary", "gripper"
DIRECTION_VECTORS = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}
COLOURS = {"x": (0.2, 0.45, 0.8, 1), "y": (0.25, 0.65, 0.45, 1), "z": (0.85, 0.55, 0.2, 1)}
ROTOR_COLOUR = (0.6, 0.4, 0.75, 1)
CARRIAGE_HALF_M = (0.03, 0.03, 0.006)  # a carriage's inertia box, and how a horizontal one is drawn
VERTICAL_CARRIAGE_HALF_M = (0.02, 0.006, 0.02)  # how a vertical carriage is drawn: a plate before its rail


def __getattr__(name: str):
    """GEOM (mujoco.mjtGeom), imported only when a model is built: validating a layout imports no MuJoCo."""
    if name == "GEOM":
        import mujoco

        return mujoco.mjtGeom
    raise AttributeError(name)


def box_inertia(mass: float, half: tuple[float, float, float]) -> list[float]:
    a, b, c = (2 * h for h in half)
    return [mass / 12 * (b * b + c * c), mass / 12 * (a * a + c * c), mass / 12 * (a * a + b * b)]


def set_inertial(body, mass: float, inertia) -> None:
    """A body's mass and diagonal inertia, its centre of mass at its origin (MjSpec leaves an unset
    `ipos` to the compiler, which would put it at the body's offset from its parent)."""
    body.mass, body.inertia, body.ipos, body.explicitinertial = mass, list(inertia), [0.0, 0.0, 0.0], True


@dataclasses.dataclass(frozen=True)
class StageKind:
    """What a stage's kind decides (see module doc)."""

    name: str
    unit: str  # position unit
    force_unit: str  # generalized force unit
    encoder_key: str | None  # the SensorParams field with this kind's encoder resolution; None: ideal
    fingers: bool  # the stage drives a follower joint that mirrors it (the gripper's second finger)
    add_body: Callable  # (parent MjsBody, name, StageParams, visual offset) -> the stage's body
    joint: str = "slide"  # its MuJoCo joint: "slide" or "hinge"

    @property
    def rotary(self) -> bool:
        """A hinge: it turns the tool or the wafer about its direction (angles, torques)."""
        return self.joint == "hinge"

    @property
    def linear(self) -> bool:
        """A positioning slide: it moves the tool or the wafer along its direction (a slide that drives no
        fingers): it can press the tip onto the wafer, carry geometric errors, yield in admittance."""
        return self.joint == "slide" and not self.fingers


def _add_linear(parent, name: str, st, visual_offset):
    import mujoco

    GEOM = mujoco.mjtGeom
    body = parent.add_body(name=f"{name}_stage")
    body.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=DIRECTION_VECTORS[st.direction],
                   range=[st.min_pos, st.max_pos])
    set_inertial(body, st.carriage_mass_kg, box_inertia(st.carriage_mass_kg, CARRIAGE_HALF_M))
    drawn = VERTICAL_CARRIAGE_HALF_M if st.direction == "z" else CARRIAGE_HALF_M
    body.add_geom(name=f"{name}_carriage", type=GEOM.mjGEOM_BOX, size=list(drawn),
                  pos=list(visual_offset), rgba=COLOURS[st.direction], contype=0, conaffinity=0, density=0,
                  group=1)  # visual only (the `visual` class's settings)
    return body


def _add_rotary(parent, name: str, st, visual_offset):
    import mujoco

    GEOM = mujoco.mjtGeom
    body = parent.add_body(name=f"{name}_stage")
    body.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_HINGE, axis=DIRECTION_VECTORS[st.direction],
                   range=[st.min_pos, st.max_pos])
    i = st.carriage_inertia_kg_m2
    inertia = [i / 2, i / 2, i / 2]
    inertia["xyz".index(st.direction)] = i
    set_inertial(body, st.carriage_mass_kg, inertia)
    body.add_geom(name=f"{name}_rotor", type=GEOM.mjGEOM_CYLINDER, size=[0.02, 0.004, 0], pos=list(visual_offset),
                  rgba=ROTOR_COLOUR, contype=0, conaffinity=0, density=0, group=1)
    return body


def _add_gripper(parent, name: str, st, visual_offset):
    """Not a body of its own: the fingers hang from the tool body (model.py adds them)."""
    return parent


KINDS: dict[str, StageKind] = {
    LINEAR: StageKind(LINEAR, "m", "N", "encoder_resolution_m", False, _add_linear),
    ROTARY: StageKind(ROTARY, "rad", "N*m", "encoder_resolution_rad", False, _add_rotary, joint="hinge"),
    GRIPPER: StageKind(GRIPPER, "m", "N", None, True, _add_gripper),
}
