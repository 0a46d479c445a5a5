"""The model builder: a layout (the plant) and a time step -> a compiled MuJoCo model and its handles.

It reads nothing about control. From mjcf/robot.xml (base, options, defaults)
and a layout, through mujoco.MjSpec, it builds:

- the tool chain under `tool_mount` and the work chain under `work_mount`, one
  body per stage in stacking order (stage_kinds.py: each body sits at its
  parent's origin and adds one joint, so a joint moves the tool, or the wafer,
  along or about its own axis by the joint value);
- the tool, by its kind (plant/tool_kinds.py): a probe tip on an arm, or a gripper
  body with the force-sensor site, two fingers (the second coupled to the first by a
  joint equality) and a probe tip; its force sensors and contact monitors;
- the wafer: on a chuck at the end of the work chain with its 3 x 3 target sites
  and the parts tray (approach -z), or standing on a fixture across a horizontal
  approach (the paper's single-stage bench);
- the micro-parts, the tip-wafer contact pair with its calibrated stiffness,
  the contact and force sensors, one motor per stage.

Where the wafer and the tool sit: with every stage at 0 the tip is
`tool.clearance_m` from the wafer. A wafer lying on its chuck keeps its height
and the tool mount is raised to suit; a wafer on a fixture is placed at the
clearance in front of the tip.

Masses: each stage body weighs its carriage_mass_kg; what a motor moves is the
subtree it carries, read from the compiled model (the diagonal of the
joint-space inertia at home; twice a finger for the gripper, which moves two)
and used as the controller's nominal mass.
"""
from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

from microrobot.plant.layout import APPROACH_VECTORS, LayoutParams
from microrobot.plant import structure
from microrobot.physics import contact, geometric_errors, thermal
from microrobot.schema.resources import mjcf_dir
from microrobot.plant import tool_kinds
from microrobot.plant.tool_kinds import (FINGER_SLOTS, GRIPPER_BODY_HALF, MICRO_SOLIMP, ToolHandles, finger_reach,
                                         tip_reach)
from microrobot.plant.tool_kinds import micro_contact as _micro_contact
from microrobot.plant.stage_kinds import DIRECTION_VECTORS, GEOM, KINDS, StageKind, box_inertia, set_inertial
from microrobot.plant.structure import CHUCK_TOP_Z

PARK_POS_M = (0.0, 0.0, -0.1)  # where the handled part waits, under the base, while no part is in play
PART_RGBA = (0.85, 0.8, 0.3, 1.0)  # the tray's parts drawn as geoms (parts_as_geoms)
ERROR_ARMATURE = {"slide": 1e-3, "hinge": 1e-6}  # kg, kg*m^2 on a geometric error's joint (see _add_errors)
TIP_CONTACT_SENSOR = "tip_wafer_contact"
TIP_GAP_SENSOR = "tip_wafer_gap"
TIP_GAP_CUTOFF_M = 0.5  # gaps beyond this read as this (far beyond any stage travel)
TIP_NORMAL_SENSOR = "tip_wafer_normal"  # with the tip-wafer adhesion laws on: the direction they pull along


@dataclasses.dataclass(frozen=True)
class AxisInfo:
    """One stage as the kernel and its controller see it (SI; rad and N*m for rotary stages)."""

    name: str
    kind: StageKind
    qpos_adr: int
    dof_adr: int
    actuator: int
    range_lo: float
    range_hi: float
    moving_mass: float  # kg (kg*m^2): what this motor moves, the controller's nominal mass
    load: float  # N (N*m): the static load the motor holds at home (gravity on a vertical axis)
    direction: np.ndarray  # unit vector of the joint axis


@dataclasses.dataclass
class BuiltModel:
    model: mujoco.MjModel
    layout: LayoutParams
    axes: list[AxisInfo]
    contact_stiffness_n_per_m: float  # the calibrated K, read back from the compiled model
    contact_damping_ns_per_m: float  # the contact damping B
    tip_contact_adr: int  # sensordata address of the tip-wafer contact sensor (one slot)
    tip_gap_adr: int  # sensordata address of the tip-wafer distance sensor
    approach: np.ndarray  # unit vector: the direction the tip moves to press on the wafer
    tool: ToolHandles  # the tool's force sensors (by name) and bodies (plant/tool_kinds.py)
    handled_part: int = -1  # body id of the physical part that is picked (-1: no parts)
    handled_part_qpos_adr: int = -1  # its free joint's qpos address (position, then quaternion wxyz)
    # The geometric errors' joints (qpos addresses): what a planner's nominal kinematics sets to 0.
    error_qpos_adr: list[int] = dataclasses.field(default_factory=list)
    # The joint-space inertia among the stages at home, in axes order ([kg], [kg*m], [kg*m^2]): its
    # diagonal is each axis's moving_mass, its off-diagonal terms couple stages that move along one
    # another (a fine Z under a coarse one: design/tuning.py feeds them forward).
    axis_inertia: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0)))
    # Contact monitors (physics/monitors.py): (name, sensordata address, slots), the tip-wafer pair first.
    monitors: list[tuple[str, int, int]] = dataclasses.field(default_factory=list)
    # Thermal drift (physics/thermal.py; built with thermal=True only): the structural loop (member, side,
    # L [m]), the chain roots' bodies (tool, work) and the slide joints: (side +1/-1, world axis 0-2,
    # equality id, qpos address).
    thermal_loop: list = dataclasses.field(default_factory=list)
    thermal_bodies: tuple[int, int] = (-1, -1)
    thermal_joints: list[tuple[float, int, int, int]] = dataclasses.field(default_factory=list)

    def axis(self, name: str) -> AxisInfo:
        return next(a for a in self.axes if a.name == name)

    @property
    def axis_names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.axes)

    @property
    def force_sensor_mass_kg(self) -> float:
        """The mass below the tool's force sensor, whose inertia it feels [kg] (0: none, e.g. a flexure)."""
        return self.tool.sensors["tool"].mass_kg if self.tool.sensors["tool"].source == tool_kinds.SITE else 0.0


def _add_errors(spec, stage_body, name: str, st, guide, dt: float):
    """A linear stage's geometric errors (physics/geometric_errors.py): a body between the stage and
    what it carries, with one joint per error (slides along, hinges about the stage frame's axes; the
    hinges pivot at the carriage's guide), each held by a joint equality to its polynomial of the
    stage's joint. Returns the body that carries the rest of the chain (the stage's own without errors)."""
    terms = st.errors.terms()
    if not terms:
        return stage_body
    body = stage_body.add_body(name=f"{name}_errors")
    set_inertial(body, 1e-6, [1e-12, 1e-12, 1e-12])  # what it carries gives its joints their inertia
    half_travel = (st.max_pos - st.min_pos) / 2
    for kind, axis, coefficients in terms:
        joint = f"{name}_{'straightness' if kind == 'slide' else 'angle'}_{axis}"
        # Armature: these joints move what another stage's joint may move along the same axis (the
        # joint-space inertia would be singular); the error's own accelerations are tiny, so is its effect.
        body.add_joint(name=joint, type=mujoco.mjtJoint.mjJNT_SLIDE if kind == "slide" else mujoco.mjtJoint.mjJNT_HINGE,
                       axis=list(DIRECTION_VECTORS[axis]), pos=list(guide) if kind == "hinge" else [0, 0, 0],
                       armature=ERROR_ARMATURE[kind])
        eq = spec.add_equality(type=mujoco.mjtEq.mjEQ_JOINT, name1=joint, name2=name,
                               data=geometric_errors.polycoef(coefficients, half_travel) + [0.0] * 7)
        eq.solref = [2 * dt, 1.0]  # as stiff as the time step allows: the error follows the polynomial
    return body


def _add_thermal(spec, parent, side: str, loop, dt: float):
    """The root of a chain whose members expand (physics/thermal.py): a body with one slide joint per world
    axis its side's members reach along, each held by a joint equality (a single joint: q = q0 + c0) whose
    constant the kernel sets every step. Returns the body that carries the chain."""
    sign = 1.0 if side == "tool" else -1.0
    body = parent.add_body(name=f"thermal_{side}")
    set_inertial(body, 1e-6, [1e-12, 1e-12, 1e-12])  # what it carries gives its joints their inertia
    for i, axis in enumerate(thermal.AXES):
        if not any(s == sign and L[i] != 0.0 for _, s, L in loop):
            continue
        joint = f"thermal_{side}_{axis}"
        body.add_joint(name=joint, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=list(DIRECTION_VECTORS[axis]),
                       armature=thermal.ARMATURE_KG)
        eq = spec.add_equality(type=mujoco.mjtEq.mjEQ_JOINT, name=joint, name1=joint, data=[0.0] * 12)
        eq.solref = [2 * dt, 1.0]
        eq.solimp = list(thermal.SOLIMP)
    return body


def satisfy_joint_equalities(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """Set every joint-equality follower (a second finger, a geometric error) to what its polynomial of
    its lead gives, MuJoCo's rule q1 - q1_0 = poly(q2 - q2_0): a state that starts on its constraints."""
    for e in range(model.neq):
        if model.eq_type[e] != mujoco.mjtEq.mjEQ_JOINT or model.eq_obj2id[e] < 0:
            continue
        a1, a2 = int(model.jnt_qposadr[model.eq_obj1id[e]]), int(model.jnt_qposadr[model.eq_obj2id[e]])
        dq = data.qpos[a2] - model.qpos0[a2]
        c = model.eq_data[e, :5]
        data.qpos[a1] = model.qpos0[a1] + c[0] + dq * (c[1] + dq * (c[2] + dq * (c[3] + dq * c[4])))


def _add_chuck(spec, parent, layout: LayoutParams, parts_as_geoms: bool) -> None:
    """Chuck with the process wafer lying on it, its target sites and the parts tray.

    The wafer is drawn (and touched by the tip) as a disc; parts and fingers touch a box of the same
    top surface (box-box contacts are MuJoCo primitives, exact at the nanometre). Parts that are not
    in play are not simulated (the task keeps their poses: world/part.py); the one in play is the
    handled part, a free body (_add_handled_part)."""
    w, p = layout.wafer, layout.parts
    chuck = parent.add_body(name="chuck")
    r = w.diameter_m / 2
    set_inertial(chuck, w.chuck_mass_kg, [w.chuck_mass_kg * r * r / 4, w.chuck_mass_kg * r * r / 4,
                                          w.chuck_mass_kg * r * r / 2])
    chuck.add_geom(name="chuck", type=GEOM.mjGEOM_BOX, size=[0.045, 0.055, CHUCK_TOP_Z / 2],
                   pos=[0, 0.005, CHUCK_TOP_Z / 2], rgba=(0.4, 0.42, 0.45, 1), contype=0, conaffinity=0, density=0)
    z_top = CHUCK_TOP_Z + w.thickness_m
    chuck.add_geom(name="wafer", type=GEOM.mjGEOM_CYLINDER, size=[r, w.thickness_m / 2, 0],
                   pos=[0, 0, CHUCK_TOP_Z + w.thickness_m / 2], rgba=(0.55, 0.6, 0.7, 1),
                   contype=0, conaffinity=0, density=0)
    for i in range(3):
        for j in range(3):
            chuck.add_site(name=f"target_{i}_{j}",
                           pos=[(i - 1) * w.target_pitch_m, (j - 1) * w.target_pitch_m, z_top],
                           size=[1e-4, 0, 0], rgba=(0.9, 0.1, 0.1, 1))
    if p.rows * p.cols:
        micro = spec.find_default("micro")
        surface = chuck.add_geom(default=micro, name="wafer_surface", type=GEOM.mjGEOM_BOX,
                                 size=[r, r, w.thickness_m / 2], pos=[0, 0, CHUCK_TOP_Z + w.thickness_m / 2],
                                 rgba=(0, 0, 0, 0), density=0, group=3)
        _micro_contact(surface, layout)
        tray_half = (p.cols * p.pitch_m / 2 + 5e-4, p.rows * p.pitch_m / 2 + 5e-4, 2.5e-4)
        tray = chuck.add_geom(default=micro, name="parts_tray", type=GEOM.mjGEOM_BOX,
                              size=list(tray_half), pos=[0, p.tray_y_m, z_top - tray_half[2]],
                              rgba=(0.35, 0.35, 0.4, 1), density=0)
        _micro_contact(tray, layout)
        if parts_as_geoms:  # for looking at the model (viewer, MJCF export): the tray's contents
            h = p.size_m / 2
            for i in range(p.rows):
                for j in range(p.cols):
                    chuck.add_geom(name=f"part_{i}_{j}", type=GEOM.mjGEOM_BOX, size=[h, h, h], density=0,
                                   pos=list(part_slot(layout, i, j)) + [z_top + h], rgba=PART_RGBA,
                                   contype=0, conaffinity=0)


def part_slot(layout: LayoutParams, i: int, j: int) -> tuple[float, float]:
    """Centre (x, y) of tray slot (row i, column j) in the chuck frame [m]."""
    p = layout.parts
    return (j - (p.cols - 1) / 2) * p.pitch_m, p.tray_y_m + (i - (p.rows - 1) / 2) * p.pitch_m


def tray_parts(layout: LayoutParams) -> list[tuple[str, tuple[float, float, float, float]]]:
    """(slot name ROW_COL, pose (x, y, z, yaw) in the chuck frame [m, rad]) of every part resting on the tray."""
    p = layout.parts
    z = CHUCK_TOP_Z + layout.wafer.thickness_m + p.size_m / 2
    return [(f"{i}_{j}", (*part_slot(layout, i, j), z, 0.0)) for i in range(p.rows) for j in range(p.cols)]


def _add_fixture(parent, layout: LayoutParams, face: np.ndarray, approach: np.ndarray) -> None:
    """A wafer standing across a horizontal approach, its surface at `face` (world frame)."""
    w = layout.wafer
    fixture = parent.add_body(name="fixture", pos=list(face))
    half = (w.thickness_m / 2) * np.abs(approach) + (w.diameter_m / 2) * (1 - np.abs(approach))
    fixture.add_geom(name="wafer", type=GEOM.mjGEOM_BOX, size=list(half), pos=list(approach * (w.thickness_m / 2)),
                     rgba=(0.55, 0.6, 0.65, 1), contype=0, conaffinity=0)


# The handled part's contacts: (monitor and pair name, other geom, pull-off key, slots).
PART_PAIRS = (("part_finger_left", "finger_left", "finger_left", 4),
              ("part_finger_right", "finger_right", "finger_right", 4),
              ("part_wafer", "wafer_surface", "wafer", 4), ("part_tray", "parts_tray", "tray", 4),
              ("part_tip", "tip", None, 1))


def _add_handled_part(spec, layout: LayoutParams) -> None:
    """The one physical micro-part: a free body that takes a resting part's place when it is picked.

    It touches only what PART_PAIRS names, through explicit contact pairs with the micro-contact
    settings and the pull-off force of each surface (MuJoCo's adhesion acts per contact: a face
    on a face makes four, so each carries a quarter; it pulls across up to adhesion_range_m).
    While no part is in play it waits under the base, its weight compensated (gravcomp)."""
    _add_part_body(spec, layout, "part", PARK_POS_M)
    for name, other, key, slots in PART_PAIRS:
        _add_part_pair(spec, layout, name, "part", other, key, slots)


def _add_part_body(spec, layout: LayoutParams, name: str, pos) -> None:
    """A micro-part as a free body `name` (its geom of the same name) at pos, weight compensated."""
    p = layout.parts
    h = p.size_m / 2
    hz = (p.height_m or p.size_m) / 2  # a pin: its length along z
    b = spec.worldbody.add_body(name=name, pos=list(pos))
    b.gravcomp = 1.0
    b.add_freejoint(name=name)
    mass = p.density_kg_per_m3 * (p.size_m ** 2 * p.height_m if p.height_m else p.size_m ** 3)
    set_inertial(b, mass, [max(i, p.min_inertia_kg_m2) for i in box_inertia(mass, (h, h, hz))])
    b.add_geom(name=name, type=GEOM.mjGEOM_BOX, size=[h, h, hz], density=0, rgba=(0.95, 0.75, 0.15, 1),
               contype=0, conaffinity=0)


def _add_part_pair(spec, layout: LayoutParams, name: str, part: str, other: str, key, slots: int,
                   monitor: bool = True) -> None:
    """The contact pair `name` of part geom `part` with geom `other` (micro-contact settings, the pull-off
    force of layout.parts.pull_off_n.KEY, none for key None) and, if monitor, its contact sensor."""
    p = layout.parts
    pair = spec.add_pair(name=name, geomname1=part, geomname2=other, condim=1 if other == "tip" else 3)
    pair.solref = [p.contact_timeconst_s, 1.0]
    pair.solimp = list(MICRO_SOLIMP)
    pair.friction = [p.friction, p.friction, 0.005, 0.0001, 0.0001]
    pull_off = getattr(p.pull_off_n, key) if key else 0.0
    if pull_off > 0:
        pair.adhesion = pull_off / slots
        pair.gap = p.adhesion_range_m
    if monitor:
        spec.add_sensor(name=f"{name}_contact", type=mujoco.mjtSensor.mjSENS_CONTACT,
                        objtype=mujoco.mjtObj.mjOBJ_BODY, objname=part, reftype=mujoco.mjtObj.mjOBJ_GEOM,
                        refname=other, intprm=[_contact_dataspec(), 1, slots])


# A resting part's contacts when it is an obstacle body (the handled part's, and the other obstacles');
# what touches it from the tool or the part in play is what its two monitors see (add_obstacle_parts).
OBSTACLE_PAIRS = (("finger_left", "finger_left", 4), ("finger_right", "finger_right", 4), ("tip", None, 1),
                  ("wafer_surface", "wafer", 4), ("parts_tray", "tray", 4), ("part", None, 4))
OBSTACLE_TOUCH_SLOTS = 8  # the tool's fingers and tip on one part: up to 4 contacts each, the deepest kept


def obstacle_name(k: int) -> str:
    return f"obstacle_{k}"


def obstacle_park_pos(k: int) -> tuple[float, float, float]:
    """Where obstacle body k waits (under the base, 2 mm apart and from the handled part) [m]."""
    return PARK_POS_M[0] + 2e-3 * (k + 1), PARK_POS_M[1], PARK_POS_M[2]


OBSTACLE_SLEEP_TOLERANCE_M_PER_S = 1e-4  # an obstacle body slower than this (MuJoCo's sleep_tolerance) may sleep


def add_obstacle_parts(spec, layout: LayoutParams, count: int) -> None:
    """`count` more free part bodies, obstacle_0 ..., each with the handled part's contacts, with each other
    and with the handled part, parked like it: a part that is not in play (on the tray, or placed) takes
    one while the tool is near it (world/obstacles.py). Two contact monitors each: obstacle_K_tool (with
    anything of the tool's chain: fingers, tip) and obstacle_K_part (with the part in play).

    They may sleep (MuJoCo's sleeping islands): one resting untouched on the tray or the wafer, slower than
    OBSTACLE_SLEEP_TOLERANCE_M_PER_S, leaves the pipeline with its contacts (a tray of resting bodies
    then costs what parked ones do), and anything awake touching it wakes it at once, as if it had been
    awake all along. Nothing else sleeps: the stages are actuated, the part in play is kept awake."""
    if count:
        spec.option.enableflags |= int(mujoco.mjtEnableBit.mjENBL_SLEEP)
        spec.option.sleep_tolerance = OBSTACLE_SLEEP_TOLERANCE_M_PER_S
        spec.body("part").sleep = mujoco.mjtSleepPolicy.mjSLEEP_NEVER
    tool_root = spec.body("tool_mount").name
    for k in range(count):
        name = obstacle_name(k)
        _add_part_body(spec, layout, name, obstacle_park_pos(k))
        spec.body(name).sleep = mujoco.mjtSleepPolicy.mjSLEEP_ALLOWED
        for other, key, slots in OBSTACLE_PAIRS:
            _add_part_pair(spec, layout, f"{name}_{other}", name, other, key, slots, monitor=False)
        for j in range(k):
            _add_part_pair(spec, layout, f"{name}_{obstacle_name(j)}", name, obstacle_name(j), None, 4, monitor=False)
        spec.add_sensor(name=f"{name}_tool_contact", type=mujoco.mjtSensor.mjSENS_CONTACT,
                        objtype=mujoco.mjtObj.mjOBJ_BODY, objname=name, reftype=mujoco.mjtObj.mjOBJ_XBODY,
                        refname=tool_root, intprm=[_contact_dataspec(), 1, OBSTACLE_TOUCH_SLOTS])
        spec.add_sensor(name=f"{name}_part_contact", type=mujoco.mjtSensor.mjSENS_CONTACT,
                        objtype=mujoco.mjtObj.mjOBJ_BODY, objname=name, reftype=mujoco.mjtObj.mjOBJ_BODY,
                        refname="part", intprm=[_contact_dataspec(), 1, 4])


def build_spec(layout: LayoutParams, dt: float, parts_as_geoms: bool = False,
               with_structure: bool = True, extend=None, thermal_drift: bool = False) -> mujoco.MjSpec:
    """The layout's MjSpec (tip-wafer contact not yet calibrated: see build). parts_as_geoms adds the
    tray's parts as visual geoms of the chuck (for looking at the model, not for simulating it);
    with_structure adds the visual-only machine structure (structure.py; no physics); extend(spec),
    if given, adds what a task kind needs (its workpieces: tasks/registry.py) last, before compiling;
    thermal_drift adds the expanding structure's joints at the chains' roots (_add_thermal)."""
    spec = mujoco.MjSpec.from_file(str(mjcf_dir() / "robot.xml"))
    spec.option.timestep = dt
    # The noslip solver (layout.parts.noslip_*): on for the whole run where noslip_iterations asks, else
    # switched on while a part is held (world/cell.py PartWorld.arm); its tolerance either way.
    spec.option.noslip_iterations = layout.parts.noslip_iterations
    spec.option.noslip_tolerance = layout.parts.noslip_tolerance
    if layout.parts.noslip_primal:
        spec.option.enableflags |= int(mujoco.mjtEnableBit.mjENBL_PRIMALNOSLIP)
    n_parts = layout.parts.rows * layout.parts.cols
    approach = np.array(APPROACH_VECTORS[layout.tool.approach])
    tool_chain = [n for n in layout.stack.tool if not KINDS[layout.axes[n].kind].fingers]
    work_chain = list(layout.stack.work)
    reach, r, clearance = tip_reach(layout), layout.tool.tip_radius_m, layout.tool.clearance_m
    z_wafer = CHUCK_TOP_Z + layout.wafer.thickness_m
    tool_mount = spec.body("tool_mount")
    if layout.tool.approach == "-z":
        tool_mount.pos = [0, 0, z_wafer + clearance + reach + r]
    else:
        tool_mount.pos = [0, 0, 0]
    offsets = structure.carriage_offsets(layout)
    loop = structure.thermal_members(layout) if thermal_drift else []
    parent = _add_thermal(spec, tool_mount, "tool", loop, dt) if thermal_drift else tool_mount
    for name in tool_chain:
        parent = layout.kind(name).add_body(parent, name, layout.axes[name], offsets[name])
        parent = _add_errors(spec, parent, name, layout.axes[name], offsets[name], dt)
    kind = tool_kinds.KINDS[layout.tool.kind]
    tool_body = kind.add_bodies(spec, parent, layout, approach)
    parent = spec.body("work_mount")
    if thermal_drift:
        parent = _add_thermal(spec, parent, "work", loop, dt)
    for name in work_chain:
        parent = layout.kind(name).add_body(parent, name, layout.axes[name], offsets[name])
        parent = _add_errors(spec, parent, name, layout.axes[name], offsets[name], dt)
    if layout.tool.approach == "-z":
        _add_chuck(spec, parent, layout, parts_as_geoms)
    else:
        origin = np.array(tool_mount.pos)
        face = np.array([origin[i] + approach[i] * (reach + r) for i in range(3)]) + approach * clearance
        _add_fixture(parent, layout, face, approach)

    kind.add_constraints(spec, layout)
    for name, st in layout.axes.items():
        spec.add_actuator(name=f"{name}_motor", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                          gear=[st.motor.K_f, 0, 0, 0, 0, 0],
                          ctrlrange=[-st.motor.current_limit_a, st.motor.current_limit_a],
                          ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE)
    pair = spec.add_pair(name="tip_wafer", geomname1="tip", geomname2="wafer", condim=1)
    pair.solimp = contact.solimp_for()
    for mon in kind.monitors(layout):  # the tool's contact monitors (the tip-wafer pair first)
        ref = dict(reftype=mujoco.mjtObj.mjOBJ_GEOM, refname=mon.ref) if mon.ref else {}
        spec.add_sensor(name=f"{mon.name}_contact", type=mujoco.mjtSensor.mjSENS_CONTACT,
                        objtype=mujoco.mjtObj.mjOBJ_GEOM, objname=mon.geom, intprm=[_contact_dataspec(), 1, mon.slots],
                        **ref)
    # The tip-wafer distance at any gap (the contact sensor sees only touching pairs): the tip_gap
    # column. A sensor, read after the step: it changes no dynamics (~0.3 % of a step's cost).
    spec.add_sensor(name=TIP_GAP_SENSOR, type=mujoco.mjtSensor.mjSENS_GEOMDIST, objtype=mujoco.mjtObj.mjOBJ_GEOM,
                    objname="tip", reftype=mujoco.mjtObj.mjOBJ_GEOM, refname="wafer", cutoff=TIP_GAP_CUTOFF_M)
    if layout.adhesion.tip_wafer.on:  # physics/adhesion.py: only then (the model is otherwise unchanged)
        spec.add_sensor(name=TIP_NORMAL_SENSOR, type=mujoco.mjtSensor.mjSENS_GEOMNORMAL,
                        objtype=mujoco.mjtObj.mjOBJ_GEOM, objname="tip", reftype=mujoco.mjtObj.mjOBJ_GEOM,
                        refname="wafer", cutoff=TIP_GAP_CUTOFF_M)
    if n_parts:
        _add_handled_part(spec, layout)
    kind.add_sensors(spec, layout)  # what the tool's force sensors read (sensors that change no dynamics)
    if with_structure:
        structure.add(spec, layout, offsets, tool_body.name)
    if layout.camera.enabled:
        add_camera(spec, layout, tool_body.name)
    if extend is not None:
        extend(spec)
    return spec


CAMERA = "microscope"  # the camera's name in the model (robot/camera.py)


def add_camera(spec, layout: LayoutParams, tool_body: str) -> None:
    """The top-view camera ([layout.camera]; rendering only, no physics): looking straight down (MuJoCo's
    camera looks along its -z, image right = its x), its vertical field of view set so that the image is
    field_of_view_m wide at working_distance_m (telecentric: at any distance). tool mount: on the tool body, beside the tip by offset_*_m,
    the pinhole working_distance_m above the tip's lowest point; fixed: on the chuck, over the tray's
    centre, working_distance_m above the parts' top faces. The offscreen buffer is sized to the image."""
    c, p = layout.camera, layout.parts
    fovy = 2 * math.degrees(math.atan(c.field_of_view_m * c.height_px / c.width_px / 2 / c.working_distance_m))
    if c.mount == "tool":
        lowest = tip_reach(layout) + layout.tool.tip_radius_m
        body, pos = spec.body(tool_body), [c.offset_x_m, c.offset_y_m, c.working_distance_m - lowest]
    else:
        top = CHUCK_TOP_Z + layout.wafer.thickness_m + (p.height_m or p.size_m)
        body, pos = spec.body("chuck"), [0.0, p.tray_y_m, top + c.working_distance_m]
    if c.lens == "telecentric":  # orthographic: fovy is the image's height [m]
        cam = body.add_camera(name=CAMERA, pos=pos, fovy=c.field_of_view_m * c.height_px / c.width_px)
        cam.proj = mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC
    else:
        body.add_camera(name=CAMERA, pos=pos, fovy=fovy)
    g = spec.visual.global_
    g.offwidth = max(g.offwidth, c.width_px * c.supersampling)
    g.offheight = max(g.offheight, c.height_px * c.supersampling)
    spec.visual.quality.offsamples = max(spec.visual.quality.offsamples, 8)  # anti-aliased part edges


def build(layout: LayoutParams, dt: float, parts_as_geoms: bool = False, with_structure: bool = True,
          extend=None, thermal_drift: bool = False) -> BuiltModel:
    """Compile the layout at time step dt (seconds) and read back the handles the kernel needs.
    extend(spec): a task kind's additions; thermal_drift: the expanding structure's joints (build_spec)."""
    spec = build_spec(layout, dt, parts_as_geoms, with_structure, extend, thermal_drift)
    wafer_body = "chuck" if layout.tool.approach == "-z" else "fixture"
    # Calibrating the contact needs body_invweight0, known only after compiling.
    model = spec.compile()
    tool = int(model.geom_bodyid[model.geom("tip").id])
    inv_weight = float(model.body_invweight0[tool, 0] + model.body_invweight0[model.body(wafer_body).id, 0])
    K, B = layout.contact.stiffness_n_per_m, layout.contact.damping
    spec.pair("tip_wafer").solref = contact.solref_for(K, B, inv_weight)
    model = spec.compile()

    names = tuple(layout.axes)
    jids = [model.joint(n).id for n in names]
    # Home pose (the bodies' modelled positions: qpos0); the moving masses and loads there.
    data = mujoco.MjData(model)
    for n, j in zip(names, jids):
        data.qpos[model.jnt_qposadr[j]] = layout.axes[n].home
    gripper = layout.gripper_axis
    if gripper is not None:  # the second finger mirrors the first (a joint equality)
        data.qpos[model.jnt_qposadr[model.joint(f"{gripper}_follower").id]] = layout.axes[gripper].home
    # qpos0 = home for the stages and the second finger; a geometric error's joint keeps 0 there, its
    # polynomial (c0 at home) being measured from that (MuJoCo's joint equality uses qpos0).
    model.qpos0[:] = data.qpos
    satisfy_joint_equalities(model, data)
    mujoco.mj_forward(model, data)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    axes = []
    for n, j in zip(names, jids):
        kind = layout.kind(n)
        dof = int(model.jnt_dofadr[j])
        axes.append(AxisInfo(
            name=n, kind=kind, qpos_adr=int(model.jnt_qposadr[j]), dof_adr=dof,
            actuator=int(model.actuator(f"{n}_motor").id), range_lo=float(model.jnt_range[j, 0]),
            range_hi=float(model.jnt_range[j, 1]),
            moving_mass=float(M[dof, dof] * (2.0 if kind.fingers else 1.0)), load=float(data.qfrc_bias[dof]),
            direction=np.array(DIRECTION_VECTORS[layout.axes[n].direction])))
    approach = np.array(APPROACH_VECTORS[layout.tool.approach])
    tip_contact_adr = int(model.sensor(TIP_CONTACT_SENSOR).adr[0])
    K_eff = contact.effective_stiffness(float(model.pair_solref[0, 0]), inv_weight)
    built = BuiltModel(
        model=model, layout=layout, axes=axes,
        contact_stiffness_n_per_m=K_eff,
        contact_damping_ns_per_m=B, tip_contact_adr=tip_contact_adr,
        tip_gap_adr=int(model.sensor(TIP_GAP_SENSOR).adr[0]),
        approach=approach, tool=tool_kinds.KINDS[layout.tool.kind].handles(model, data, layout, tip_contact_adr, K_eff, B),
        monitors=[(model.sensor(i).name.removesuffix("_contact"), int(model.sensor_adr[i]),
                   int(model.sensor_intprm[i, 2])) for i in range(model.nsensor)
                  if model.sensor_type[i] == mujoco.mjtSensor.mjSENS_CONTACT])
    dofs = [a.dof_adr for a in axes]
    built.axis_inertia = M[np.ix_(dofs, dofs)].copy()
    built.error_qpos_adr = [int(model.jnt_qposadr[j]) for j in range(model.njnt)
                            if model.body(model.jnt_bodyid[j]).name.endswith("_errors")]
    # Obstacle bodies (add_obstacle_parts) are parked, light and apart from everything: MuJoCo's solver
    # tolerance, which it scales by the mean joint-space inertia, stays what it is without them (the
    # diagonal summed in MuJoCo's order: bitwise its own value for the model without them).
    obstacle_dofs = {int(model.jnt_dofadr[model.body_jntadr[b]]) + k for b in range(model.nbody)
                     if model.body(b).name.startswith("obstacle_") for k in range(6)}
    if obstacle_dofs:
        total, n = 0.0, 0
        for i in range(model.nv):
            if i not in obstacle_dofs:
                total, n = total + float(M[i, i]), n + 1
        model.stat.meaninertia = total / n
    if thermal_drift:  # the planner's nominal kinematics knows no drift: these joints are at 0 there too
        built.thermal_loop = structure.thermal_members(layout)
        built.thermal_bodies = (model.body("thermal_tool").id, model.body("thermal_work").id)
        for e in range(model.neq):
            name = model.equality(e).name
            if name.startswith("thermal_"):
                adr = int(model.jnt_qposadr[model.eq_obj1id[e]])
                built.thermal_joints.append((1.0 if "_tool_" in name else -1.0, "xyz".index(name[-1]), e, adr))
                built.error_qpos_adr.append(adr)
        # MuJoCo scales its solver's tolerance by the mean joint-space inertia: as without these joints'
        # armature (physics/thermal.py ARMATURE_KG), so that contacts are solved as accurately as without.
        dofs = [int(model.jnt_dofadr[model.eq_obj1id[e]]) for _, _, e, _ in built.thermal_joints]
        od = sorted(obstacle_dofs)
        model.stat.meaninertia = float(np.trace(M) - M[dofs, dofs].sum() - M[od, od].sum()) / (model.nv - len(od))
    if "part" in [model.body(b).name for b in range(model.nbody)]:
        built.handled_part = model.body("part").id
        built.handled_part_qpos_adr = int(model.jnt_qposadr[model.body_jntadr[built.handled_part]])
    return built


def _contact_dataspec(frame: bool = False) -> int:
    """Bit field of the contact sensor's data="found force dist linvel" (frame: "found force dist normal
    tangent linvel", for a monitor that sums its force vectors in the world frame: physics/monitors.py)."""
    c = mujoco.mjtConDataField
    bits = (1 << int(c.mjCONDATA_FOUND)) | (1 << int(c.mjCONDATA_FORCE)) | (1 << int(c.mjCONDATA_DIST)) | \
        (1 << int(c.mjCONDATA_LINVEL))
    if frame:
        bits |= (1 << int(c.mjCONDATA_NORMAL)) | (1 << int(c.mjCONDATA_TANGENT))
    return bits
