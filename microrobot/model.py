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
from microrobot.resources import mjcf_dir
from microrobot.scenario import Scenario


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
    contact_stiffness_n_per_m: float  # the calibrated K, read back from the compiled model
    contact_damping_ns_per_m: float  # the contact damping B


def build(scenario: Scenario) -> BuiltModel:
    """Compile the scenario's model (currently the single-stage bench)."""
    if scenario.model != "single_stage":
        raise ValueError(f"unknown model {scenario.model!r}")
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
    return BuiltModel(model=model, axes=axes, contact_stiffness_n_per_m=k_read,
                      contact_damping_ns_per_m=s.contact.damping)
