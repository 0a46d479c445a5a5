"""The model builder: a layout (the plant) and a time step -> a compiled MuJoCo model and its handles.

It reads nothing about control. From mjcf/robot.xml (base, options, defaults)
and a layout, through mujoco.MjSpec, it builds:

- the tool chain under `tool_mount` and the work chain under `work_mount`, one
  body per stage in stacking order (stage_kinds.py: each body sits at its
  parent's origin and adds one joint, so a joint moves the tool, or the wafer,
  along or about its own axis by the joint value);
- the tool: a probe tip on an arm, or a gripper body with the force-sensor site,
  two fingers (the second coupled to the first by a joint equality) and a probe tip;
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

import mujoco
import numpy as np

from microrobot.layout import APPROACH_VECTORS, LayoutParams
from microrobot.physics import contact
from microrobot.resources import mjcf_dir
from microrobot.stage_kinds import DIRECTION_VECTORS, GEOM, GRIPPER, StageKind, box_inertia

CHUCK_TOP_Z = 0.01  # m, chuck surface above the base
GRIPPER_BODY_HALF = (0.004, 0.004, 0.0025)  # m
TIP_BELOW_FINGERS_M = 2e-4  # the gripper's probe tip protrudes this far below the fingers
MICRO_SOLIMP = (0.99, 0.999, 1e-6, 0.5, 2)  # the `micro` default class's solimp (mjcf/robot.xml)
TIP_CONTACT_SENSOR = "tip_wafer_contact"
FINGER_SLOTS = 4  # contacts a finger monitor reports (a box face on a box gives up to 4)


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
    in_tool_chain: bool
    direction: np.ndarray  # unit vector of the joint axis


@dataclasses.dataclass
class BuiltModel:
    model: mujoco.MjModel
    layout: LayoutParams
    axes: list[AxisInfo]
    contact_stiffness_n_per_m: float  # the calibrated K, read back from the compiled model
    contact_damping_ns_per_m: float  # the contact damping B
    tip_contact_adr: int  # sensordata address of the tip-wafer contact sensor (one slot)
    approach: np.ndarray  # unit vector: the direction the tip moves to press on the wafer
    # The tool's site force sensor (layout.tool.force_sensor = "site"): its sensordata address,
    # the pressing direction in its frame, its reading with the robot held still at home (the
    # weight below it) [N] and the mass below it [kg], whose inertia it also feels.
    force_site_adr: int = -1
    force_site_axis: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    force_sensor_static_n: float = 0.0
    force_sensor_mass_kg: float = 0.0
    part_bodies: list[int] = dataclasses.field(default_factory=list)
    # Contact monitors (monitors.py): (name, sensordata address, slots), the tip-wafer pair first.
    monitors: list[tuple[str, int, int]] = dataclasses.field(default_factory=list)

    def axis(self, name: str) -> AxisInfo:
        return next(a for a in self.axes if a.name == name)

    @property
    def axis_names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.axes)



def tip_reach(layout: LayoutParams) -> float:
    """Distance from the tool body's origin to the tip sphere's centre, along the approach [m]."""
    if layout.tool.kind == "gripper":
        return 2 * GRIPPER_BODY_HALF[2] + layout.tool.finger_length_m + TIP_BELOW_FINGERS_M
    return layout.tool.probe_length_m


def _add_tool(spec, parent, layout: LayoutParams, approach: np.ndarray):
    """The tool with its force-sensor site and tip; for a gripper, its body and fingers.

    A massless probe is part of the last stage's body (a child body of its own would
    change how MuJoCo weighs the stage in its contact model: body_invweight0)."""
    t = layout.tool
    if t.kind == "probe" and t.body_mass_kg == 0:
        body = parent
    else:
        body = parent.add_body(name="gripper" if t.kind == "gripper" else "tool")
        body.mass, body.inertia = t.body_mass_kg, box_inertia(t.body_mass_kg, GRIPPER_BODY_HALF)
        body.explicitinertial = True
    visual = spec.find_default("visual")
    body.add_site(name="force_sensor", pos=[0, 0, 0], size=[0.002, 0, 0])
    reach = tip_reach(layout)
    if t.kind == "gripper":
        body.add_geom(default=visual, name="gripper_body", type=GEOM.mjGEOM_BOX, size=list(GRIPPER_BODY_HALF),
                      pos=[0, 0, -GRIPPER_BODY_HALF[2]], rgba=(0.75, 0.75, 0.78, 1))
        _add_fingers(spec, body, layout)
    else:
        arm_half = (reach / 2 - 1e-4) * np.abs(approach) + 5e-4 * (1 - np.abs(approach))
        body.add_geom(default=visual, name="arm", type=GEOM.mjGEOM_BOX, size=list(arm_half),
                      pos=list(approach * (reach / 2)), rgba=(0.7, 0.7, 0.7, 1))
    body.add_geom(name="tip", type=GEOM.mjGEOM_SPHERE, size=[t.tip_radius_m, 0, 0], pos=list(approach * reach),
                  rgba=(0.95, 0.6, 0.1, 1), contype=0, conaffinity=0, density=0)
    body.add_site(name="tip", pos=list(approach * (reach + t.tip_radius_m)), size=[t.tip_radius_m / 2, 0, 0])
    return body


def _add_fingers(spec, body, layout: LayoutParams) -> None:
    name = layout.gripper_axis
    grip = layout.axes[name]
    opening = np.array(DIRECTION_VECTORS[grip.direction])
    finger_half = (1e-4, 5e-4, layout.tool.finger_length_m / 2)
    z_finger = -2 * GRIPPER_BODY_HALF[2] - finger_half[2]
    # The bodies are modelled at home (qpos0 = home): each finger's inner face is then
    # home from the axis, so the gripper stage at 0 closes the fingers onto each other.
    for side, sign in (("left", -1.0), ("right", 1.0)):
        f = body.add_body(name=f"finger_{side}", pos=list(sign * grip.home * opening))
        f.add_joint(name=name if side == "left" else f"{name}_follower", type=mujoco.mjtJoint.mjJNT_SLIDE,
                    axis=list(sign * opening), range=[grip.min_pos, grip.max_pos])
        m_f = grip.carriage_mass_kg  # one finger
        f.mass, f.inertia, f.explicitinertial = m_f, box_inertia(m_f, finger_half), True
        g = f.add_geom(default=spec.find_default("micro"), name=f"finger_{side}", type=GEOM.mjGEOM_BOX,
                       size=list(finger_half), pos=list(sign * finger_half[0] * opening + np.array([0, 0, z_finger])),
                       rgba=(0.8, 0.8, 0.85, 1), density=0)
        g.solref = [2 * spec.option.timestep, 1.0]


def _add_chuck(spec, parent, layout: LayoutParams, dt: float) -> None:
    """Chuck with the process wafer lying on it, its target sites and the parts tray."""
    w, p = layout.wafer, layout.parts
    chuck = parent.add_body(name="chuck")
    r = w.diameter_m / 2
    chuck.mass, chuck.explicitinertial = w.chuck_mass_kg, True
    chuck.inertia = [w.chuck_mass_kg * r * r / 4, w.chuck_mass_kg * r * r / 4, w.chuck_mass_kg * r * r / 2]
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
        tray_half = (p.cols * p.pitch_m / 2 + 5e-4, p.rows * p.pitch_m / 2 + 5e-4, 2.5e-4)
        tray = chuck.add_geom(default=spec.find_default("micro"), name="parts_tray", type=GEOM.mjGEOM_BOX,
                              size=list(tray_half), pos=[0, p.tray_y_m, z_top - tray_half[2]],
                              rgba=(0.35, 0.35, 0.4, 1), density=0)
        tray.solref = [2 * dt, 1.0]


def _add_fixture(parent, layout: LayoutParams, face: np.ndarray, approach: np.ndarray) -> None:
    """A wafer standing across a horizontal approach, its surface at `face` (world frame)."""
    w = layout.wafer
    fixture = parent.add_body(name="fixture", pos=list(face))
    half = (w.thickness_m / 2) * np.abs(approach) + (w.diameter_m / 2) * (1 - np.abs(approach))
    fixture.add_geom(name="wafer", type=GEOM.mjGEOM_BOX, size=list(half), pos=list(approach * (w.thickness_m / 2)),
                     rgba=(0.55, 0.6, 0.65, 1), contype=0, conaffinity=0)


def _add_parts(spec, layout: LayoutParams, z_top: float, dt: float) -> None:
    p = layout.parts
    # On a fixed tray the parts start asleep: resting parts cost nothing until something
    # touches them. On a moving chuck a sleeping part would stay behind in the world while
    # the tray slides away, so there they stay awake and ride the tray on friction.
    policy = mujoco.mjtSleepPolicy.mjSLEEP_INIT if not layout.stack.work else mujoco.mjtSleepPolicy.mjSLEEP_NEVER
    h = p.size_m / 2
    for i in range(p.rows):
        for j in range(p.cols):
            x = (j - (p.cols - 1) / 2) * p.pitch_m
            y = p.tray_y_m + (i - (p.rows - 1) / 2) * p.pitch_m
            b = spec.worldbody.add_body(name=f"part_{i}_{j}", pos=[x, y, z_top + h])
            b.sleep = policy
            b.add_freejoint(name=f"part_{i}_{j}")
            g = b.add_geom(default=spec.find_default("micro"), name=f"part_{i}_{j}", type=GEOM.mjGEOM_BOX,
                           size=[h, h, h], density=p.density_kg_per_m3, rgba=(0.85, 0.8, 0.3, 1))
            g.solref = [2 * dt, 1.0]


def build_spec(layout: LayoutParams, dt: float) -> mujoco.MjSpec:
    """The layout's MjSpec (tip-wafer contact not yet calibrated: see build)."""
    spec = mujoco.MjSpec.from_file(str(mjcf_dir() / "robot.xml"))
    spec.option.timestep = dt
    n_parts = layout.parts.rows * layout.parts.cols
    if n_parts:
        spec.option.enableflags |= int(mujoco.mjtEnableBit.mjENBL_SLEEP)
    approach = np.array(APPROACH_VECTORS[layout.tool.approach])
    tool_chain = [n for n in layout.stack.tool if layout.axes[n].kind != GRIPPER]
    work_chain = list(layout.stack.work)
    reach, r, clearance = tip_reach(layout), layout.tool.tip_radius_m, layout.tool.clearance_m
    z_wafer = CHUCK_TOP_Z + layout.wafer.thickness_m
    tool_mount = spec.body("tool_mount")
    if layout.tool.approach == "-z":
        tool_mount.pos = [0, 0, z_wafer + clearance + reach + r]
    else:
        tool_mount.pos = [0, 0, 0]
    parent = tool_mount
    for k, name in enumerate(tool_chain):
        offset = (0.0, 0.0, 0.03 + 0.015 * (len(tool_chain) - k))
        parent = layout.kind(name).add_body(parent, name, layout.axes[name], offset)
    _add_tool(spec, parent, layout, approach)
    parent = spec.body("work_mount")
    for k, name in enumerate(work_chain):
        offset = (0.0, 0.0, -0.006 - 0.013 * (len(work_chain) - k))
        parent = layout.kind(name).add_body(parent, name, layout.axes[name], offset)
    if layout.tool.approach == "-z":
        _add_chuck(spec, parent, layout, dt)
        _add_parts(spec, layout, z_wafer, dt)
    else:
        origin = np.array(tool_mount.pos)
        face = np.array([origin[i] + approach[i] * (reach + r) for i in range(3)]) + approach * clearance
        _add_fixture(parent, layout, face, approach)

    gripper = layout.gripper_axis
    if gripper is not None:
        spec.add_equality(type=mujoco.mjtEq.mjEQ_JOINT, name1=f"{gripper}_follower", name2=gripper,
                          data=[0, 1, 0, 0, 0] + [0] * 7)
        spec.add_exclude(bodyname1="finger_left", bodyname2="finger_right")
    for name, st in layout.axes.items():
        spec.add_actuator(name=f"{name}_motor", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                          gear=[st.motor.K_f, 0, 0, 0, 0, 0],
                          ctrlrange=[-st.motor.current_limit_a, st.motor.current_limit_a],
                          ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE)
    pair = spec.add_pair(name="tip_wafer", geomname1="tip", geomname2="wafer", condim=1)
    pair.solimp = contact.solimp_for()
    spec.add_sensor(name=TIP_CONTACT_SENSOR, type=mujoco.mjtSensor.mjSENS_CONTACT, objtype=mujoco.mjtObj.mjOBJ_GEOM,
                    objname="tip", reftype=mujoco.mjtObj.mjOBJ_GEOM, refname="wafer",
                    intprm=[_contact_dataspec(), 1, 1])
    if gripper is not None:  # each finger against whatever it touches (a part, the wafer)
        for side in ("left", "right"):
            spec.add_sensor(name=f"finger_{side}_contact", type=mujoco.mjtSensor.mjSENS_CONTACT,
                            objtype=mujoco.mjtObj.mjOBJ_GEOM, objname=f"finger_{side}",
                            intprm=[_contact_dataspec(), 1, FINGER_SLOTS])
    if layout.tool.force_sensor == "site":
        spec.add_sensor(name="force_sensor", type=mujoco.mjtSensor.mjSENS_FORCE, objtype=mujoco.mjtObj.mjOBJ_SITE,
                        objname="force_sensor")
    return spec


def build(layout: LayoutParams, dt: float) -> BuiltModel:
    """Compile the layout at time step dt (seconds) and read back the handles the kernel needs."""
    spec = build_spec(layout, dt)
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
    model.qpos0[:] = data.qpos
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
            in_tool_chain=n in layout.stack.tool, direction=np.array(DIRECTION_VECTORS[layout.axes[n].direction])))
    approach = np.array(APPROACH_VECTORS[layout.tool.approach])
    built = BuiltModel(
        model=model, layout=layout, axes=axes,
        contact_stiffness_n_per_m=contact.effective_stiffness(float(model.pair_solref[0, 0]), inv_weight),
        contact_damping_ns_per_m=B, tip_contact_adr=int(model.sensor(TIP_CONTACT_SENSOR).adr[0]),
        approach=approach,
        part_bodies=[b for b in range(model.nbody) if model.body(b).name.startswith("part_")],
        monitors=[(model.sensor(i).name.removesuffix("_contact"), int(model.sensor_adr[i]),
                   int(model.sensor_intprm[i, 2])) for i in range(model.nsensor)
                  if model.sensor_type[i] == mujoco.mjtSensor.mjSENS_CONTACT])
    if layout.tool.force_sensor == "site":
        # The site force sensor reads the force the tool's parent exerts on it, in the site
        # frame: the wafer pushing the tip back lowers it along the approach direction.
        site_rot = data.site("force_sensor").xmat.reshape(3, 3)
        axis = site_rot.T @ approach
        m_sub = float(model.body_subtreemass[tool])
        built.force_site_adr = int(model.sensor("force_sensor").adr[0])
        built.force_site_axis = axis
        built.force_sensor_static_n = float(axis @ (site_rot.T @ (-m_sub * model.opt.gravity)))
        built.force_sensor_mass_kg = m_sub
    return built


def _contact_dataspec() -> int:
    """Bit field of the contact sensor's data="found force dist linvel"."""
    c = mujoco.mjtConDataField
    return (1 << int(c.mjCONDATA_FOUND)) | (1 << int(c.mjCONDATA_FORCE)) | (1 << int(c.mjCONDATA_DIST)) | \
        (1 << int(c.mjCONDATA_LINVEL))
