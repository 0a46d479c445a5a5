"""Build the MuJoCo model from the shipped MJCF plus a scenario, via mujoco.MjSpec.

The scenario, not the XML, owns every physical number: moving mass, travel,
motor constant, current limit, wafer position and contact stiffness. The
builder also returns the axis map the step loop needs (qpos/dof/actuator
addresses, joint ranges) so that nothing is looked up by name per step.
"""
from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from microrobot.physics import contact
from microrobot.physics.lugre import LuGreParams
from microrobot.physics.ripple import RippleParams
from microrobot.resources import mjcf_dir
from microrobot.scenario import Scenario


@dataclasses.dataclass(frozen=True)
class AxisPlant:
    """What the loop and the controller need to know about one axis (SI; N*m and rad for theta)."""

    name: str
    friction: LuGreParams  # nominal; the plant's is this times uncertainty.scale
    ripple: RippleParams
    K_f: float  # N/A (N*m/A)
    current_limit_a: float
    moving_mass: float  # kg (kg*m^2): what this motor moves, the controller's nominal mass
    load: float  # N (N*m): static load the motor holds at home (gravity on z)
    limits: tuple[float, float, float]  # trajectory v, a, jerk limits
    home: float  # start position


@dataclasses.dataclass(frozen=True)
class AxisMap:
    """Addresses of the controlled axes in MjModel/MjData, in axis order."""

    names: tuple[str, ...]
    qpos_adr: np.ndarray  # int64, index into qpos
    dof_adr: np.ndarray  # int64, index into qvel / qfrc_applied
    actuator_id: np.ndarray  # int64, index into ctrl
    range_lo: np.ndarray  # joint lower limit [m or rad]
    range_hi: np.ndarray  # joint upper limit [m or rad]
    contact_adr: int  # start of the tip contact sensor in sensordata: found, force(3), dist, linvel(3)


@dataclasses.dataclass
class BuiltModel:
    model: mujoco.MjModel
    axes: AxisMap
    plants: list[AxisPlant]
    contact_stiffness_n_per_m: float  # the calibrated K, read back from the compiled model
    contact_damping_ns_per_m: float  # the contact damping B
    # The force sensor: -1 = the contact's spring force (bench); else the sensordata
    # address of a site force sensor (robot), read along force_sensor_axis and tared.
    force_sensor_adr: int = -1
    force_sensor_axis: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    force_direction: float = 1.0  # +1: pressing moves the force axis towards +; -1 towards -
    # The site sensor's reading with the robot held still at home (the weight below it) [N],
    # and the mass below it [kg], whose inertia the sensor also feels.
    force_sensor_static_n: float = 0.0
    force_sensor_mass_kg: float = 0.0


def build(scenario: Scenario) -> BuiltModel:
    """Compile the scenario's model: the single-stage bench or the robot."""
    if scenario.model == "robot":
        return build_robot(scenario)
    return build_single_stage(scenario)


def build_single_stage(s: Scenario) -> BuiltModel:
    spec = mujoco.MjSpec.from_file(str(mjcf_dir() / "single_stage.xml"))
    spec.option.timestep = s.dt_s
    axis = s.axes["x"]

    stage = spec.body("stage")
    stage.mass = axis.mass_kg
    joint = spec.joint("x")
    joint.range = [-axis.travel_m / 2, axis.travel_m / 2]
    motor = spec.actuator("x_motor")
    motor.gear[0] = axis.motor.K_f
    motor.ctrlrange = [-axis.motor.current_limit_a, axis.motor.current_limit_a]

    # The wafer's -x face sits initial_gap_m beyond the tip sphere's +x surface.
    tip = spec.geom("tip")
    tip_face_x = stage.pos[0] + tip.pos[0] + tip.size[0]
    spec.body("wafer").pos = [tip_face_x + s.contact.initial_gap_m, 0.0, 0.0]

    # Calibrate the contact pair: needs body_invweight0, known only after compiling.
    model = spec.compile()
    inv_weight = float(model.body_invweight0[model.body("stage").id, 0]
                       + model.body_invweight0[model.body("wafer").id, 0])
    pair = spec.pair("tip_wafer")
    pair.solref = contact.solref_for(s.contact.stiffness_n_per_m, s.contact.damping, inv_weight)
    pair.solimp = contact.solimp_for()
    model = spec.compile()

    sensor_adr = int(model.sensor("tip_contact").adr[0])
    jid = model.joint("x").id
    axes = AxisMap(
        names=("x",),
        qpos_adr=np.array([model.jnt_qposadr[jid]], dtype=np.int64),
        dof_adr=np.array([model.jnt_dofadr[jid]], dtype=np.int64),
        actuator_id=np.array([model.actuator("x_motor").id], dtype=np.int64),
        range_lo=np.array([model.jnt_range[jid, 0]]),
        range_hi=np.array([model.jnt_range[jid, 1]]),
        contact_adr=sensor_adr,
    )
    k_read = contact.effective_stiffness(float(model.pair_solref[0, 0]), inv_weight)
    t = s.trajectory
    plant = AxisPlant(name="x", friction=axis.friction, ripple=axis.ripple, K_f=axis.motor.K_f,
                      current_limit_a=axis.motor.current_limit_a, moving_mass=axis.mass_kg, load=0.0,
                      limits=(t.max_vel_m_per_s, t.max_acc_m_per_s2, t.max_jerk_m_per_s3),
                      home=t.start_m if s.control.mode != "open_loop" else 0.0)
    return BuiltModel(model=model, axes=axes, plants=[plant], contact_stiffness_n_per_m=k_read,
                      contact_damping_ns_per_m=s.contact.damping)


def build_robot(s: Scenario) -> BuiltModel:
    """The Fig. 1 robot from mjcf/robot.xml and the scenario's layout (see robot_model.py)."""
    from microrobot.robot_model import build_spec

    layout = s.layout
    K, B = s.contact.stiffness_n_per_m, s.contact.damping
    spec, _ = build_spec(layout, s.dt_s, K, B)
    model = spec.compile()
    inv_weight = float(model.body_invweight0[model.body("gripper").id, 0]
                       + model.body_invweight0[model.body("chuck").id, 0])
    spec.pair("tip_wafer").solref = contact.solref_for(K, B, inv_weight)
    model = spec.compile()

    names = ("x", "y", "z", "theta", "grip")
    jids = [model.joint(n).id for n in names]
    # Home pose; the moving masses and gravity loads the motors see there.
    data = mujoco.MjData(model)
    for n, j in zip(names, jids):
        data.qpos[model.jnt_qposadr[j]] = layout.axes[n].home
    # The second finger mirrors grip (a joint equality): same value, same range.
    data.qpos[model.jnt_qposadr[model.joint("grip_follower").id]] = layout.axes["grip"].home
    model.qpos0[:] = data.qpos  # the bodies' modelled positions are the home pose
    mujoco.mj_forward(model, data)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    plants = []
    for n, j in zip(names, jids):
        st, dof = layout.axes[n], model.jnt_dofadr[j]
        # grip drives both fingers through the coupling: it moves two fingers' mass.
        mass = M[dof, dof] * (2.0 if n == "grip" else 1.0)
        plants.append(AxisPlant(name=n, friction=st.friction, ripple=st.ripple, K_f=st.motor.K_f,
                                current_limit_a=st.motor.current_limit_a, moving_mass=float(mass),
                                load=float(data.qfrc_bias[dof]), limits=(st.max_vel, st.max_acc, st.max_jerk),
                                home=st.home))
    axes = AxisMap(
        names=names,
        qpos_adr=np.array([model.jnt_qposadr[j] for j in jids], dtype=np.int64),
        dof_adr=np.array([model.jnt_dofadr[j] for j in jids], dtype=np.int64),
        actuator_id=np.array([model.actuator(f"{n}_motor").id for n in names], dtype=np.int64),
        range_lo=np.array([model.jnt_range[j, 0] for j in jids]),
        range_hi=np.array([model.jnt_range[j, 1] for j in jids]),
        contact_adr=int(model.sensor("tip_contact").adr[0]),
    )
    k_read = contact.effective_stiffness(float(model.pair_solref[0, 0]), inv_weight)
    # The site force sensor reads the force the gripper's parent exerts on it, in
    # the site frame (z up): the wafer pushing the tip up lowers it. Pressing = -F_z.
    axis = np.array([0.0, 0.0, -1.0])
    gripper = model.body("gripper").id
    m_sub = float(model.body_subtreemass[gripper])
    site_rot = data.site("force_sensor").xmat.reshape(3, 3)
    static = float(axis @ (site_rot.T @ (-m_sub * model.opt.gravity)))  # held still: it carries the weight
    return BuiltModel(model=model, axes=axes, plants=plants, contact_stiffness_n_per_m=k_read,
                      contact_damping_ns_per_m=B, force_sensor_adr=int(model.sensor("force_sensor").adr[0]),
                      force_sensor_axis=axis, force_direction=-1.0, force_sensor_static_n=static,
                      force_sensor_mass_kg=m_sub)
