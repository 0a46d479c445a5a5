"""Tool kinds: what the tool at the end of the tool chain builds, which force sensors and contact
monitors it has, and its handles in the compiled model (as stage_kinds.py is for stages).

A layout names its tool's kind (`layout.tool.kind`); everything that differs between a
probe and a gripper follows from the kind and the tool's keys, never from a name elsewhere:

  kind     bodies                                   force sensors             contact monitors
  probe    a tip sphere on an arm (part of the      tool: site or             tip_wafer
           last stage's body when massless)         contact_spring
  gripper  a body, optionally a flexure along the   tool: site, flexure or    tip_wafer, finger_left,
           approach (stiffness_n_per_m > 0; with     contact_spring;           finger_right
           lateral slides if stiffness_x/y_n_per_m   grip: the left fingertip's
           > 0), two fingers (the second mirroring   flexure, or the left
           the first), optionally compliant           finger's contact force
           fingertips, a probe tip

A kind is four steps of the model builder (model.py), called where their elements
belong in the MjSpec (the order of bodies, equalities and sensors is MuJoCo's and
kept as it always was):
  add_bodies(spec, parent, layout, approach) -> the tool's root body
  add_constraints(spec, layout)              equalities and excluded pairs
  add_sensors(spec, layout)                  the MuJoCo sensors its force sensors read
  handles(model, data, layout, tip_contact_adr, K, B)
                                             typed handles (ToolHandles) after compiling, with
                                             data at home (mj_forward); the tip-wafer contact
                                             sensor's address and calibrated K, B (SPRING)
and two declarations: `sensors(layout)` (SensorDecl: name, source, parameter prefix, the
MuJoCo sensors) and `monitors(layout)` (MonitorDecl: the contact pairs model.py adds
contact sensors for; the handled part's own monitors are the part's: model.py).
Sim.py builds one ForceSensorRecord per handle, in declaration order (`sim.sensor_names`:
"tool" first, then "grip").

Adding a tool kind: a ToolKind with those functions, registered in KINDS below, and its name
in layout.ToolParams.kind's choices. Adding a force sensor to a kind: a SensorDecl in its
`sensors`, its MuJoCo sensors in `add_sensors` and a ForceSensorHandle in `handles`
(a new source kind: physics/sensors.py's read_force and a constant there).
"""
from __future__ import annotations

import dataclasses
from typing import Callable

import mujoco
import numpy as np

from microrobot.plant.layout import APPROACH_VECTORS, LayoutParams
from microrobot.physics.sensors import CONTACT, FLEXURE, LAT_JOINTS, LAT_NONE, LAT_SITE, SITE, SPRING
from microrobot.plant.stage_kinds import DIRECTION_VECTORS, GEOM, box_inertia, set_inertial

GRIPPER_BODY_HALF = (0.004, 0.004, 0.0025)  # m
MICRO_SOLIMP = (0.9, 0.999, 1e-6, 0.5, 2)  # the `micro` default class's solimp (mjcf/robot.xml)
FINGER_SLOTS = 4  # contacts a finger monitor reports (a box face on a box gives up to 4)
FLEXURE_RANGE_M = 1e-3  # the flexures' travel either way (their joint range)
FINGERTIP_RANGE_M = 2e-4  # a compliant fingertip's travel either way
SOURCES = {"site": SITE, "flexure": FLEXURE, "contact_spring": SPRING}  # layout.tool.force_sensor


@dataclasses.dataclass(frozen=True)
class SensorDecl:
    """A force sensor a tool kind has (module doc)."""

    name: str  # "tool", "grip" (sim.sensor_names)
    source: int  # physics/sensors.py SPRING, SITE, CONTACT or FLEXURE
    params: str  # SensorParams prefix of its noise and resolution keys: "force" (force_noise_std_n ...), "grip"
    mujoco: str  # the MuJoCo sensors it reads (what add_sensors adds for it)
    lateral: int = LAT_NONE  # where its force vector's lateral components come from (physics/sensors.py)


@dataclasses.dataclass(frozen=True)
class MonitorDecl:
    """A contact monitor of the tool: a MuJoCo contact sensor between `geom` and `ref` (None: any)."""

    name: str  # sim.monitor_names: "tip_wafer", "finger_left", ...
    geom: str
    ref: str | None
    slots: int  # contacts the sensor reports (the deepest first)


@dataclasses.dataclass(frozen=True)
class ForceSensorHandle:
    """What kernel/sim.py needs of one force sensor in the compiled model (ForceSensorRecord's fields)."""

    name: str
    source: int
    params: str
    adr: int = -1  # SITE: site force sensor; FLEXURE: jointpos; SPRING: the tip contact sensor
    monitor: str = ""  # CONTACT: the contact monitor read
    stiffness_n_per_m: float = 0.0  # FLEXURE, SPRING
    damping_ns_per_m: float = 0.0  # SPRING
    axis: tuple[float, float, float] = (0.0, 0.0, 0.0)  # the pressing direction, sensor frame
    static_n: float = 0.0  # SITE: its reading with the robot held still at home (the weight below it) [N]
    mass_kg: float = 0.0  # the mass below the sensor, whose inertia it feels (SITE, LAT_SITE) [kg]
    lateral: int = LAT_NONE
    lat_adr: int = -1
    lat_adr2: int = -1
    lat_k1: float = 0.0
    lat_k2: float = 0.0
    lat1: tuple[float, float, float] = (0.0, 0.0, 0.0)
    lat2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat_adr: int = -1  # framequat of the sensor frame (-1: the world's)
    static_quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)  # its orientation at home
    static_lateral: tuple[float, float] = (0.0, 0.0)  # lateral reading at home, held still [N]


@dataclasses.dataclass(frozen=True)
class ToolHandles:
    """The tool's handles in the compiled model, by name."""

    sensors: dict[str, ForceSensorHandle]  # declaration order: "tool" first
    tip_geom: int  # the tip geom's id
    tip_body: int  # the body carrying the tip (the flexure of a compliant gripper)
    root_body: int  # the tool's root body (the last stage's body for a massless probe)


@dataclasses.dataclass(frozen=True)
class ToolKind:
    """What a tool's kind decides (module doc)."""

    name: str
    add_bodies: Callable  # (spec, parent MjsBody, layout, approach) -> the tool's root body
    add_constraints: Callable  # (spec, layout) -> None
    sensors: Callable  # (layout) -> list[SensorDecl]
    monitors: Callable  # (layout) -> list[MonitorDecl]
    add_sensors: Callable  # (spec, layout) -> None
    handles: Callable  # (model, data at home, layout, tip contact adr, K, B) -> ToolHandles


# --- geometry shared by the kinds -------------------------------------------------------------

def tip_reach(layout: LayoutParams) -> float:
    """Distance from the tool body's origin to the tip sphere's centre, along the approach [m]."""
    if layout.tool.kind == "gripper":
        return 2 * GRIPPER_BODY_HALF[2] + layout.tool.finger_length_m + layout.tool.tip_below_fingers_m
    return layout.tool.probe_length_m


def finger_reach(layout: LayoutParams) -> float:
    """Distance from the tool body's origin to the finger ends, along the approach [m]."""
    return 2 * GRIPPER_BODY_HALF[2] + layout.tool.finger_length_m


def lateral_directions(approach) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The two world axes across the approach, in x, y, z order (the lateral components' directions)."""
    a = np.abs(np.asarray(approach, dtype=float))
    axes = [DIRECTION_VECTORS[d] for i, d in enumerate("xyz") if a[i] < 0.5]
    return axes[0], axes[1]


def lateral_flexure(layout: LayoutParams) -> bool:
    """Whether the compliant gripper's flexure also has lateral slides (stiffness_x/y_n_per_m > 0)."""
    t = layout.tool
    return t.kind == "gripper" and t.stiffness_n_per_m > 0 and (t.stiffness_x_n_per_m > 0 or t.stiffness_y_n_per_m > 0)


def micro_contact(g, layout: LayoutParams) -> None:
    """Contact settings of the micro-scale surfaces (parts, fingers, tray, wafer surface)."""
    p = layout.parts
    g.solref = [p.contact_timeconst_s, 1.0]
    g.friction = [p.friction, 0.005, 0.0001]


def _add_tip(spec, carrier, layout: LayoutParams, approach: np.ndarray) -> None:
    t, reach = layout.tool, tip_reach(layout)
    carrier.add_geom(name="tip", type=GEOM.mjGEOM_SPHERE, size=[t.tip_radius_m, 0, 0], pos=list(approach * reach),
                     rgba=(0.95, 0.6, 0.1, 1), contype=0, conaffinity=0, density=0)
    carrier.add_site(name="tip", pos=list(approach * (reach + t.tip_radius_m)), size=[t.tip_radius_m / 2, 0, 0])


# --- the tool's force sensor (every kind) -----------------------------------------------------

FORCE_SITE = "force_sensor"  # the site between the tool and the stage above it (SITE)
FLEXURE_SITE = "flexure_sensor"  # a site on the compliant gripper's flexure body (its lateral components)


def _tool_sensor_decl(layout: LayoutParams) -> SensorDecl:
    source = SOURCES[layout.tool.force_sensor]
    if source == SITE:
        return SensorDecl("tool", SITE, "force", f"force + framequat at site {FORCE_SITE}", LAT_SITE)
    if source == FLEXURE:
        if lateral_flexure(layout):
            return SensorDecl("tool", FLEXURE, "force", "jointpos flexure, flexure_x, flexure_y; framequat at site "
                              f"{FLEXURE_SITE}", LAT_JOINTS)
        return SensorDecl("tool", FLEXURE, "force", f"jointpos flexure; force + framequat at site {FLEXURE_SITE}",
                          LAT_SITE)
    return SensorDecl("tool", SPRING, "force", "the tip_wafer contact sensor (the pressing component only)")


def _add_tool_sensor(spec, layout: LayoutParams) -> None:
    """The MuJoCo sensors of the tool's force sensor, in the order they always had (the site force or the
    flexure's jointpos), then those of its vector (framequat, the flexure's lateral force or slides)."""
    sensor, obj = mujoco.mjtSensor, mujoco.mjtObj
    d = _tool_sensor_decl(layout)
    if d.source == SITE:
        spec.add_sensor(name="force_sensor", type=sensor.mjSENS_FORCE, objtype=obj.mjOBJ_SITE, objname=FORCE_SITE)
        spec.add_sensor(name="force_sensor_quat", type=sensor.mjSENS_FRAMEQUAT, objtype=obj.mjOBJ_SITE,
                        objname=FORCE_SITE)
    elif d.source == FLEXURE:
        spec.add_sensor(name="flexure_pos", type=sensor.mjSENS_JOINTPOS, objtype=obj.mjOBJ_JOINT, objname="flexure")
        spec.add_sensor(name="flexure_quat", type=sensor.mjSENS_FRAMEQUAT, objtype=obj.mjOBJ_SITE,
                        objname=FLEXURE_SITE)
        if d.lateral == LAT_JOINTS:
            for axis in ("x", "y"):
                spec.add_sensor(name=f"flexure_{axis}_pos", type=sensor.mjSENS_JOINTPOS, objtype=obj.mjOBJ_JOINT,
                                objname=f"flexure_{axis}")
        else:
            spec.add_sensor(name="flexure_force", type=sensor.mjSENS_FORCE, objtype=obj.mjOBJ_SITE,
                            objname=FLEXURE_SITE)


def _quat(xmat) -> tuple[float, float, float, float]:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(xmat, dtype=np.float64).reshape(9))
    return tuple(float(v) for v in q)


def _tool_sensor_handle(model, data, layout: LayoutParams, tip_contact_adr: int, K: float, B: float
                        ) -> ForceSensorHandle:
    """The tool's force sensor after compiling: addresses, directions in its frame, its static reading."""
    d = _tool_sensor_decl(layout)
    approach = np.array(APPROACH_VECTORS[layout.tool.approach])
    e1, e2 = (np.array(e) for e in lateral_directions(approach))
    g = np.array(model.opt.gravity)
    if d.source == SPRING:  # the sensor frame is the world's: the approach is fixed
        return ForceSensorHandle("tool", SPRING, d.params, adr=tip_contact_adr, stiffness_n_per_m=K,
                                 damping_ns_per_m=B, axis=tuple(approach), lat1=tuple(e1), lat2=tuple(e2))
    site = FORCE_SITE if d.source == SITE else FLEXURE_SITE
    rot = data.site(site).xmat.reshape(3, 3)
    body = int(model.site_bodyid[model.site(site).id])
    m_sub = float(model.body_subtreemass[body])
    # The site force sensor reads the force the body's parent exerts on it, in the site frame: held
    # still, minus the weight below it; the force on the tool from what it touches is its negative
    # (less that weight: the tare removes it).
    axis, l1, l2 = rot.T @ approach, rot.T @ e1, rot.T @ e2
    on_tool = rot.T @ (m_sub * g)  # held still: minus the parent's force
    common = dict(axis=tuple(float(v) for v in axis), lat1=tuple(float(v) for v in l1),
                  lat2=tuple(float(v) for v in l2), quat_adr=int(model.sensor(f"{'force_sensor' if d.source == SITE else 'flexure'}_quat").adr[0]),
                  static_quat=_quat(rot), mass_kg=m_sub, lateral=d.lateral)
    if d.lateral == LAT_SITE:
        common.update(lat_adr=int(model.sensor("force_sensor" if d.source == SITE else "flexure_force").adr[0]),
                      static_lateral=(float(l1 @ on_tool), float(l2 @ on_tool)))
    if d.source == SITE:
        return ForceSensorHandle("tool", SITE, d.params, adr=int(model.sensor("force_sensor").adr[0]),
                                 static_n=float(axis @ (-on_tool)), **common)
    t = layout.tool
    if d.lateral == LAT_JOINTS:
        common.update(lat_adr=int(model.sensor("flexure_x_pos").adr[0]), lat_adr2=int(model.sensor("flexure_y_pos").adr[0]),
                      lat_k1=t.stiffness_x_n_per_m, lat_k2=t.stiffness_y_n_per_m)
    return ForceSensorHandle("tool", FLEXURE, d.params, adr=int(model.sensor("flexure_pos").adr[0]),
                             stiffness_n_per_m=t.stiffness_n_per_m, **common)


def _common_handles(model, layout: LayoutParams, sensors: dict[str, ForceSensorHandle], root: str | None
                    ) -> ToolHandles:
    tip = model.geom("tip").id
    tip_body = int(model.geom_bodyid[tip])
    return ToolHandles(sensors=sensors, tip_geom=tip, tip_body=tip_body,
                       root_body=model.body(root).id if root else tip_body)


def _tip_monitor() -> MonitorDecl:
    return MonitorDecl("tip_wafer", "tip", "wafer", 1)


# --- probe ------------------------------------------------------------------------------------

def _probe_bodies(spec, parent, layout: LayoutParams, approach: np.ndarray):
    """A probe tip on an arm. A massless probe is part of the last stage's body (a child body of its own
    would change how MuJoCo weighs the stage in its contact model: body_invweight0)."""
    t = layout.tool
    if t.body_mass_kg == 0:
        body = parent
    else:
        body = parent.add_body(name="tool")
        set_inertial(body, t.body_mass_kg, box_inertia(t.body_mass_kg, GRIPPER_BODY_HALF))
    visual = spec.find_default("visual")
    body.add_site(name=FORCE_SITE, pos=[0, 0, 0], size=[0.002, 0, 0])
    reach = tip_reach(layout)
    arm_half = (reach / 2 - 1e-4) * np.abs(approach) + 5e-4 * (1 - np.abs(approach))
    body.add_geom(default=visual, name="arm", type=GEOM.mjGEOM_BOX, size=list(arm_half),
                  pos=list(approach * (reach / 2)), rgba=(0.7, 0.7, 0.7, 1))
    _add_tip(spec, body, layout, approach)
    return body


def _probe_handles(model, data, layout: LayoutParams, tip_contact_adr: int, K: float, B: float) -> ToolHandles:
    tool = _tool_sensor_handle(model, data, layout, tip_contact_adr, K, B)
    return _common_handles(model, layout, {"tool": tool}, "tool" if layout.tool.body_mass_kg > 0 else None)


# --- gripper ----------------------------------------------------------------------------------

def _gripper_bodies(spec, parent, layout: LayoutParams, approach: np.ndarray):
    """The gripper body with the force-sensor site; a compliant gripper hangs its fingers and tip from a
    flexure along the approach, preloaded so that gravity leaves it at 0 (with lateral slides when
    stiffness_x/y_n_per_m > 0: gravity does not load them for the -z approach they need)."""
    t = layout.tool
    body = parent.add_body(name="gripper")
    set_inertial(body, t.body_mass_kg, box_inertia(t.body_mass_kg, GRIPPER_BODY_HALF))
    visual = spec.find_default("visual")
    body.add_site(name=FORCE_SITE, pos=[0, 0, 0], size=[0.002, 0, 0])
    carrier = body
    body.add_geom(default=visual, name="gripper_body", type=GEOM.mjGEOM_BOX, size=list(GRIPPER_BODY_HALF),
                  pos=[0, 0, -GRIPPER_BODY_HALF[2]], rgba=(0.75, 0.75, 0.78, 1))
    if t.stiffness_n_per_m > 0:
        carrier = body.add_body(name="flexure")
        grip = layout.axes[layout.gripper_axis]
        tips = 2 * t.fingertip_mass_kg if t.finger_stiffness_n_per_m > 0 else 0.0
        carried = t.flexure_mass_kg + 2 * grip.carriage_mass_kg + tips
        sag = carried * 9.81 / t.stiffness_n_per_m  # along the approach, under gravity (approach -z)
        carrier.add_joint(name="flexure", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=list(approach),
                          stiffness=t.stiffness_n_per_m, damping=t.damping_ns_per_m,
                          springref=-sag if layout.tool.approach == "-z" else 0.0,
                          range=[-FLEXURE_RANGE_M, FLEXURE_RANGE_M])
        if lateral_flexure(layout):
            for axis, k, c in (("x", t.stiffness_x_n_per_m, t.damping_x_ns_per_m),
                               ("y", t.stiffness_y_n_per_m, t.damping_y_ns_per_m)):
                carrier.add_joint(name=f"flexure_{axis}", type=mujoco.mjtJoint.mjJNT_SLIDE,
                                  axis=list(DIRECTION_VECTORS[axis]), stiffness=k, damping=c,
                                  range=[-FLEXURE_RANGE_M, FLEXURE_RANGE_M])
        set_inertial(carrier, t.flexure_mass_kg, box_inertia(t.flexure_mass_kg, (5e-4, 5e-4, 5e-4)))
        carrier.add_site(name=FLEXURE_SITE, pos=[0, 0, 0], size=[5e-4, 0, 0])
    _add_fingers(spec, carrier, layout)
    _add_tip(spec, carrier, layout, approach)
    return body


def _add_fingers(spec, body, layout: LayoutParams) -> None:
    """Two fingers on the gripper stage's drive (the second mirrors the first). With compliant
    fingers each finger geom sits on a fingertip flexure along the opening direction."""
    name = layout.gripper_axis
    grip = layout.axes[name]
    t = layout.tool
    opening = np.array(DIRECTION_VECTORS[grip.direction])
    finger_half = (1e-4, 5e-4, t.finger_length_m / 2)
    z_finger = -2 * GRIPPER_BODY_HALF[2] - finger_half[2]
    # The bodies are modelled at home (qpos0 = home): each finger's inner face is then
    # home from the axis, so the gripper stage at 0 closes the fingers onto each other.
    for side, sign in (("left", -1.0), ("right", 1.0)):
        f = body.add_body(name=f"finger_{side}", pos=list(sign * grip.home * opening))
        f.add_joint(name=name if side == "left" else f"{name}_follower", type=mujoco.mjtJoint.mjJNT_SLIDE,
                    axis=list(sign * opening), range=[grip.min_pos, grip.max_pos])
        set_inertial(f, grip.carriage_mass_kg, box_inertia(grip.carriage_mass_kg, finger_half))  # one finger's drive
        holder = f
        if t.finger_stiffness_n_per_m > 0:
            holder = f.add_body(name=f"fingertip_{side}")
            # The joint axis points at the part, as the approach flexure's points at the wafer: what the
            # fingertip grips pushes it back (negative deflection), the sensor reads -k * deflection.
            holder.add_joint(name=f"fingertip_{side}", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=list(-sign * opening),
                             stiffness=t.finger_stiffness_n_per_m, damping=t.finger_damping_ns_per_m,
                             range=[-FINGERTIP_RANGE_M, FINGERTIP_RANGE_M])
            set_inertial(holder, t.fingertip_mass_kg, box_inertia(t.fingertip_mass_kg, finger_half))
        g = holder.add_geom(default=spec.find_default("micro"), name=f"finger_{side}", type=GEOM.mjGEOM_BOX,
                            size=list(finger_half), pos=list(sign * finger_half[0] * opening + np.array([0, 0, z_finger])),
                            rgba=(0.8, 0.8, 0.85, 1), density=0)
        micro_contact(g, layout)


def _gripper_constraints(spec, layout: LayoutParams) -> None:
    """The second finger mirrors the first. The coupling is as stiff as the micro-contacts (MuJoCo's
    default time constant of 20 ms would let a gripped part push the second finger open)."""
    gripper = layout.gripper_axis
    eq = spec.add_equality(type=mujoco.mjtEq.mjEQ_JOINT, name1=f"{gripper}_follower", name2=gripper,
                           data=[0, 1, 0, 0, 0] + [0] * 7)
    if layout.parts.rows * layout.parts.cols:
        eq.solref, eq.solimp = [layout.parts.contact_timeconst_s, 1.0], list(MICRO_SOLIMP)
    spec.add_exclude(bodyname1="finger_left", bodyname2="finger_right")
    if layout.tool.finger_stiffness_n_per_m > 0:
        spec.add_exclude(bodyname1="fingertip_left", bodyname2="fingertip_right")


def _gripper_sensor_decls(layout: LayoutParams) -> list[SensorDecl]:
    grip = (SensorDecl("grip", FLEXURE, "grip", "jointpos fingertip_left") if layout.tool.finger_stiffness_n_per_m > 0
            else SensorDecl("grip", CONTACT, "grip", "the finger_left contact monitor (its normal force)"))
    return [_tool_sensor_decl(layout), grip]


def _gripper_monitors(layout: LayoutParams) -> list[MonitorDecl]:
    return [_tip_monitor()] + [MonitorDecl(f"finger_{side}", f"finger_{side}", None, FINGER_SLOTS)
                               for side in ("left", "right")]


def _gripper_sensors(spec, layout: LayoutParams) -> None:
    if layout.tool.finger_stiffness_n_per_m > 0:
        spec.add_sensor(name="fingertip_pos", type=mujoco.mjtSensor.mjSENS_JOINTPOS,
                        objtype=mujoco.mjtObj.mjOBJ_JOINT, objname="fingertip_left")
    _add_tool_sensor(spec, layout)


def _gripper_handles(model, data, layout: LayoutParams, tip_contact_adr: int, K: float, B: float) -> ToolHandles:
    tool = _tool_sensor_handle(model, data, layout, tip_contact_adr, K, B)
    if layout.tool.finger_stiffness_n_per_m > 0:  # a compliant fingertip: its deflection times its stiffness
        grip = ForceSensorHandle("grip", FLEXURE, "grip", adr=int(model.sensor("fingertip_pos").adr[0]),
                                 stiffness_n_per_m=layout.tool.finger_stiffness_n_per_m)
    else:  # rigid fingers: the finger's contact normal force
        grip = ForceSensorHandle("grip", CONTACT, "grip", monitor="finger_left")
    return _common_handles(model, layout, {"tool": tool, "grip": grip}, "gripper")


def _probe_sensor_decls(layout: LayoutParams) -> list[SensorDecl]:
    return [_tool_sensor_decl(layout)]


KINDS: dict[str, ToolKind] = {
    "probe": ToolKind("probe", _probe_bodies, lambda spec, layout: None, _probe_sensor_decls,
                      lambda layout: [_tip_monitor()], _add_tool_sensor, _probe_handles),
    "gripper": ToolKind("gripper", _gripper_bodies, _gripper_constraints, _gripper_sensor_decls,
                        _gripper_monitors, _gripper_sensors, _gripper_handles),
}
