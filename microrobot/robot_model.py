"""Build the Fig. 1 robot from mjcf/robot.xml plus a layout, through mujoco.MjSpec.

Kinematics: every stage body sits at its parent's origin and adds one joint
(slides along world x, y, z; theta a hinge about the vertical through the tool
tip in the tool chain, or through the wafer centre in the work chain), so a
joint moves the tool (or the wafer) along its own axis only, by the joint
value. Visual geoms show the carriages; they neither collide nor weigh.

Masses: each stage body weighs its carriage_mass_kg; what a motor moves is
then the subtree it carries, read from the compiled model (the diagonal of the
joint-space inertia at home) and used as the controller's nominal mass.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

from microrobot.layout import LayoutParams
from microrobot.physics import contact
from microrobot.resources import mjcf_dir

GEOM = mujoco.mjtGeom
AXIS_DIR = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0), "theta": (0.0, 0.0, 1.0)}
CHUCK_TOP_Z = 0.01  # m, chuck surface above the base
GRIPPER_BODY_HALF = (0.004, 0.004, 0.0025)  # m
STAGE_COLORS = {"x": (0.2, 0.45, 0.8, 1), "y": (0.25, 0.65, 0.45, 1), "z": (0.85, 0.55, 0.2, 1),
                "theta": (0.6, 0.4, 0.75, 1)}


def _box_inertia(mass: float, half: tuple[float, float, float]) -> list[float]:
    a, b, c = (2 * h for h in half)
    return [mass / 12 * (b * b + c * c), mass / 12 * (a * a + c * c), mass / 12 * (a * a + b * b)]


def _add_stage(parent, name: str, layout: LayoutParams, visual_offset: tuple[float, float, float]):
    st = layout.axes[name]
    body = parent.add_body(name=f"{name}_stage")
    if name == "theta":
        body.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_HINGE, axis=AXIS_DIR[name],
                       range=[st.min_pos, st.max_pos])
        i = st.carriage_inertia_kg_m2
        body.mass, body.inertia, body.explicitinertial = st.carriage_mass_kg, [i / 2, i / 2, i], True
        body.add_geom(name="theta_rotor", type=GEOM.mjGEOM_CYLINDER, size=[0.02, 0.004, 0],
                      pos=list(visual_offset), rgba=STAGE_COLORS[name], contype=0, conaffinity=0, density=0)
    else:
        body.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=AXIS_DIR[name],
                       range=[st.min_pos, st.max_pos])
        half = (0.03, 0.03, 0.006)
        body.mass, body.inertia, body.explicitinertial = st.carriage_mass_kg, _box_inertia(st.carriage_mass_kg, half), True
        body.add_geom(name=f"{name}_carriage", type=GEOM.mjGEOM_BOX, size=list(half), pos=list(visual_offset),
                      rgba=STAGE_COLORS[name], contype=0, conaffinity=0, density=0)
    return body


def _add_gripper(parent, layout: LayoutParams):
    """Gripper body (origin = force-sensor site), two coupled fingers, probe tip. Returns the tip's drop [m]."""
    g = layout.gripper
    grip = layout.axes["grip"]
    body = parent.add_body(name="gripper")
    body.mass, body.inertia, body.explicitinertial = g.body_mass_kg, _box_inertia(g.body_mass_kg, GRIPPER_BODY_HALF), True
    body.add_site(name="force_sensor", pos=[0, 0, 0], size=[0.002, 0, 0])
    body.add_geom(name="gripper_body", type=GEOM.mjGEOM_BOX, size=list(GRIPPER_BODY_HALF),
                  pos=[0, 0, -GRIPPER_BODY_HALF[2]], rgba=(0.75, 0.75, 0.78, 1), contype=0, conaffinity=0, density=0)
    finger_half = (1e-4, 5e-4, g.finger_length_m / 2)
    z_finger = -2 * GRIPPER_BODY_HALF[2] - finger_half[2]
    # The bodies are modelled at home (qpos0 = home): each finger's inner face is then
    # grip.home from the axis, so grip = 0 closes the fingers onto each other.
    for side, sign in (("left", -1.0), ("right", 1.0)):
        f = body.add_body(name=f"finger_{side}", pos=[sign * grip.home, 0, 0])
        f.add_joint(name="grip" if side == "left" else "grip_follower", type=mujoco.mjtJoint.mjJNT_SLIDE,
                    axis=[sign, 0, 0], range=[grip.min_pos, grip.max_pos])
        m_f = grip.carriage_mass_kg  # one finger
        f.mass, f.inertia, f.explicitinertial = m_f, _box_inertia(m_f, finger_half), True
        f.add_geom(name=f"finger_{side}", type=GEOM.mjGEOM_BOX, size=list(finger_half),
                   pos=[sign * finger_half[0], 0, z_finger], rgba=(0.8, 0.8, 0.85, 1), contype=2, conaffinity=2,
                   condim=3, density=0)
    drop = 2 * GRIPPER_BODY_HALF[2] + g.finger_length_m + 2e-4  # the tip protrudes 0.2 mm below the fingers
    body.add_geom(name="tip", type=GEOM.mjGEOM_SPHERE, size=[g.tip_radius_m, 0, 0], pos=[0, 0, -drop],
                  rgba=(0.95, 0.6, 0.1, 1), contype=0, conaffinity=0, density=0)
    body.add_site(name="tip", pos=[0, 0, -drop - g.tip_radius_m], size=[g.tip_radius_m / 2, 0, 0])
    return drop


def _add_chuck(parent, layout: LayoutParams, dt: float):
    """Chuck with the process wafer, its target sites and the parts tray."""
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
            chuck.add_site(name=f"target_{i}{j}", pos=[(i - 1) * w.target_pitch_m, (j - 1) * w.target_pitch_m, z_top],
                           size=[1e-4, 0, 0], rgba=(0.9, 0.1, 0.1, 1))
    tray_half = (max(p.cols, 1) * p.pitch_m / 2 + 5e-4, max(p.rows, 1) * p.pitch_m / 2 + 5e-4, 2.5e-4)
    tray = chuck.add_geom(name="parts_tray", type=GEOM.mjGEOM_BOX, size=list(tray_half),
                          pos=[0, p.tray_y_m, z_top - tray_half[2]], rgba=(0.35, 0.35, 0.4, 1),
                          contype=2, conaffinity=2, condim=3, density=0)
    tray.solref, tray.solimp = [2 * dt, 1.0], [0.99, 0.999, 1e-6, 0.5, 2]
    return z_top


def _add_parts(spec, layout: LayoutParams, z_top: float, dt: float, tray_origin: np.ndarray):
    p = layout.parts
    # On a fixed tray (gantry) the parts start asleep: resting parts cost nothing until
    # something touches them. On a moving chuck (wafer_stage) a sleeping part would stay
    # behind in the world while the tray slides away, so there they stay awake and ride
    # the tray on friction (mu = 0.5 holds them up to ~4.9 m/s^2).
    policy = mujoco.mjtSleepPolicy.mjSLEEP_INIT if not layout.stack.work else mujoco.mjtSleepPolicy.mjSLEEP_NEVER
    h = p.size_m / 2
    for i in range(p.rows):
        for j in range(p.cols):
            x = tray_origin[0] + (j - (p.cols - 1) / 2) * p.pitch_m
            y = tray_origin[1] + p.tray_y_m + (i - (p.rows - 1) / 2) * p.pitch_m
            b = spec.worldbody.add_body(name=f"part_{i}{j}", pos=[x, y, z_top + h])
            b.sleep = policy
            b.add_freejoint(name=f"part_{i}{j}")
            g = b.add_geom(name=f"part_{i}{j}", type=GEOM.mjGEOM_BOX, size=[h, h, h], density=p.density_kg_per_m3,
                           rgba=(0.85, 0.8, 0.3, 1), contype=2, conaffinity=2, condim=3)
            g.solref, g.solimp = [2 * dt, 1.0], [0.99, 0.999, 1e-6, 0.5, 2]


def build_spec(layout: LayoutParams, dt: float, contact_stiffness: float, contact_damping: float,
               inv_weight: float | None = None) -> tuple[mujoco.MjSpec, float]:
    """The robot's MjSpec; returns (spec, tip height above the wafer at home [m])."""
    spec = mujoco.MjSpec.from_file(str(mjcf_dir() / "robot.xml"))
    spec.option.timestep = dt
    spec.option.enableflags |= int(mujoco.mjtEnableBit.mjENBL_SLEEP)
    z_wafer = CHUCK_TOP_Z + layout.wafer.thickness_m
    drop = 2 * GRIPPER_BODY_HALF[2] + layout.gripper.finger_length_m + 2e-4
    tool_z = z_wafer + layout.gripper.clearance_m + drop + layout.gripper.tip_radius_m
    tool = spec.body("tool_mount")
    tool.pos = [0, 0, tool_z]
    parent = tool
    for k, name in enumerate(layout.stack.tool):
        parent = _add_stage(parent, name, layout, (0.0, 0.0, 0.03 + 0.015 * (len(layout.stack.tool) - k)))
    _add_gripper(parent, layout)
    parent = spec.body("work_mount")
    for k, name in enumerate(layout.stack.work):
        parent = _add_stage(parent, name, layout, (0.0, 0.0, -0.006 - 0.013 * (len(layout.stack.work) - k)))
    z_top = _add_chuck(parent, layout, dt)
    _add_parts(spec, layout, z_top, dt, np.zeros(2))

    # Home positions: qpos0 = home (the stages start there), fingers coupled.
    for name in ("x", "y", "z", "theta", "grip"):
        spec.joint(name).ref = 0.0
    spec.add_equality(type=mujoco.mjtEq.mjEQ_JOINT, name1="grip_follower", name2="grip", data=[0, 1, 0, 0, 0] + [0] * 7)
    spec.add_exclude(bodyname1="finger_left", bodyname2="finger_right")
    for name in ("x", "y", "z", "theta", "grip"):
        st = layout.axes[name]
        spec.add_actuator(name=f"{name}_motor", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                          gear=[st.motor.K_f, 0, 0, 0, 0, 0], ctrlrange=[-st.motor.current_limit_a, st.motor.current_limit_a],
                          ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE)
    pair = spec.add_pair(name="tip_wafer", geomname1="tip", geomname2="wafer", condim=1)
    pair.solimp = contact.solimp_for()
    pair.solref = contact.solref_for(contact_stiffness, contact_damping, inv_weight or 1.0)
    spec.add_sensor(name="tip_contact", type=mujoco.mjtSensor.mjSENS_CONTACT, objtype=mujoco.mjtObj.mjOBJ_GEOM,
                    objname="tip", reftype=mujoco.mjtObj.mjOBJ_GEOM, refname="wafer",
                    intprm=[_contact_dataspec(), 1, 1] + [0] * 0)
    spec.add_sensor(name="force_sensor", type=mujoco.mjtSensor.mjSENS_FORCE, objtype=mujoco.mjtObj.mjOBJ_SITE,
                    objname="force_sensor")
    return spec, layout.gripper.clearance_m


def _contact_dataspec() -> int:
    """Bit field of the contact sensor's data="found force dist linvel"."""
    c = mujoco.mjtConDataField
    return (1 << int(c.mjCONDATA_FOUND)) | (1 << int(c.mjCONDATA_FORCE)) | (1 << int(c.mjCONDATA_DIST)) | \
        (1 << int(c.mjCONDATA_LINVEL))
