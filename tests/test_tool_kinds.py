"""Tool kinds (plant/tool_kinds.py) and the multi-axis force sensor (physics/sensors.py `vector`).

The tool is held still at a pose (every stage at home, theta turned) while a known force F acts on the
body that carries the tip (xfrc_applied, standing for what the tip touches); the generalized forces that
keep every stage still come from MuJoCo's inverse dynamics (qacc = 0), the flexures are set at the
deflection their stiffness gives under F and MuJoCo must find them in equilibrium there. The kernel's own
sensor functions then read the state: the measured vector must be F in world frame, the pressing
component today's `measured`, and the lateral noise must not touch measured's sequence.
"""
import math

import mujoco
import numba
import numpy as np
import pytest

from microrobot.schema import scenario
from microrobot.schema.params import ScenarioError
from microrobot.physics import sensors
from microrobot.physics.sensors import FLEXURE, LAT_JOINTS, LAT_SITE, SITE, SPRING
from microrobot.plant import tool_kinds
from microrobot.kernel.sim import Simulation

F_WORLD = np.array([3e-4, -2e-4, 5e-5])  # N: lateral 0.36 mN, and 50 uN pushing the tip back (+z)
THETA = 0.3  # rad: the tool turned, so that the sensor frame is not the world's

VARIANTS = {
    "site": {"layout.tool.stiffness_n_per_m": 0.0, "layout.tool.finger_stiffness_n_per_m": 0.0,
             "layout.tool.force_sensor": "site"},
    "flexure": {},  # the gantry's compliant gripper, laterally rigid: lateral components from its force sensor
    "flexure_lateral": {"layout.tool.stiffness_x_n_per_m": 20.0, "layout.tool.stiffness_y_n_per_m": 30.0,
                        "layout.tool.damping_x_ns_per_m": 0.05, "layout.tool.damping_y_ns_per_m": 0.05},
}


@numba.njit
def _read_and_sample(recs, sensordata, contacts, tare):
    if tare:
        recs[0].tare_pending = 1
    sensors.read_force(recs[0], sensordata, contacts)
    sensors.sample_force(recs[0])


def _sim(variant: str, **over) -> Simulation:
    o = {"sensors.ideal": True, **VARIANTS[variant], **over}
    return Simulation(scenario.load("robot_touchdown_gantry" if variant == "site" else "robot_touchdown_compliant_gantry", o))


def _hold(sim: Simulation, force: np.ndarray) -> None:
    """sim.data: at home with theta turned, `force` on the tip's body, the flexures deflected as their
    stiffness gives, every other DOF held by the generalized force that makes qacc = 0."""
    m, d = sim.model, sim.data
    d.qvel[:] = 0.0
    d.qpos[sim.built.axis("theta").qpos_adr] = THETA
    tip_body = sim.built.tool.tip_body
    t = sim.scenario.layout.tool
    flex = {}
    if t.stiffness_n_per_m > 0:
        R = np.array([[math.cos(THETA), -math.sin(THETA), 0], [math.sin(THETA), math.cos(THETA), 0], [0, 0, 1]])
        local = R.T @ force
        flex["flexure"] = local @ np.array(sim.built.approach) / t.stiffness_n_per_m
        if t.stiffness_x_n_per_m > 0:
            flex["flexure_x"], flex["flexure_y"] = local[0] / t.stiffness_x_n_per_m, local[1] / t.stiffness_y_n_per_m
    for name, q in flex.items():
        d.qpos[m.jnt_qposadr[m.joint(name).id]] = q
    d.xfrc_applied[:] = 0.0
    d.qfrc_applied[:] = 0.0
    d.qacc[:] = 0.0
    mujoco.mj_inverse(m, d)  # with xfrc_applied 0: what holds the state still without F
    held = d.qfrc_inverse.copy()
    free = [int(m.jnt_dofadr[m.joint(n).id]) for n in flex]
    d.xfrc_applied[tip_body, :3] = force
    f_gen = np.zeros(m.nv)
    mujoco.mj_forward(m, d)
    mujoco.mj_applyFT(m, d, force, np.zeros(3), d.xipos[tip_body], tip_body, f_gen)
    d.qfrc_applied[:] = held - f_gen
    # The flexures are free: their springs alone must balance F there (MuJoCo's equilibrium, not ours).
    for dof in free:
        assert abs(d.qfrc_applied[dof]) <= 1e-9 * max(np.abs(force).max(), 1e-6), "flexure not in equilibrium at k * deflection"
        d.qfrc_applied[dof] = 0.0
    mujoco.mj_forward(m, d)
    assert np.abs(d.qacc).max() < 1e-6, "the held state accelerates"


@pytest.mark.parametrize("variant, source, lateral", [("site", SITE, LAT_SITE), ("flexure", FLEXURE, LAT_SITE),
                                                      ("flexure_lateral", FLEXURE, LAT_JOINTS)])
def test_the_vector_is_the_force_on_the_tool_in_world_frame(variant, source, lateral):
    sim = _sim(variant)
    rec = sim.sensors[sim.sensor_names.index("tool")]
    assert (int(rec["source"]), int(rec["lateral"])) == (source, lateral)
    recs = sim.sensors[:1]
    _hold(sim, np.zeros(3))
    _read_and_sample(recs, sim.data.sensordata, sim.contacts, True)  # tare: the weight below the sensor
    np.testing.assert_allclose(recs[0]["vector"], 0.0, atol=1e-12)
    _hold(sim, F_WORLD)
    _read_and_sample(recs, sim.data.sensordata, sim.contacts, False)
    v = np.array(recs[0]["vector"])
    np.testing.assert_allclose(v, F_WORLD, rtol=1e-6, atol=1e-6 * np.abs(F_WORLD).max())
    # measured is the pressing component: the force along the approach (-z) pushing the tip back
    assert float(recs[0]["measured"]) == pytest.approx(-F_WORLD @ sim.built.approach, rel=1e-6)


def test_the_lateral_flexure_has_its_slides_and_the_shipped_gripper_none():
    lateral = _sim("flexure_lateral").model
    for name, k in (("flexure_x", 20.0), ("flexure_y", 30.0)):
        j = lateral.joint(name).id
        assert lateral.jnt_stiffness[j] == k and lateral.dof_damping[lateral.jnt_dofadr[j]] == 0.05
    shipped = _sim("flexure").model
    assert "flexure_x" not in [shipped.joint(j).name for j in range(shipped.njnt)]


def test_the_spring_source_has_only_the_pressing_component():
    s = scenario.load("force_servo_10khz")
    sim = Simulation(s)
    rec = sim.sensors[0:1]
    assert int(rec[0]["source"]) == SPRING and sim.sensor_names == ["tool"]
    rec[0]["reading"] = 2e-5
    _sample_only(rec)
    np.testing.assert_allclose(rec[0]["vector"], -2e-5 * np.array(sim.built.approach), rtol=1e-12)


def test_lateral_noise_has_its_deviation_and_leaves_measured_alone():
    std, n = 3e-6, 20_000
    quiet = _sim("site", **{"sensors.ideal": False, "sensors.force_noise_std_n": 1e-6, "sensors.seed": 4})
    noisy = _sim("site", **{"sensors.ideal": False, "sensors.force_noise_std_n": 1e-6, "sensors.seed": 4,
                            "sensors.force_lateral_noise_std_n": std})
    for sim in (quiet, noisy):
        _hold(sim, F_WORLD)
    a = _sample_loop(quiet.sensors[:1], quiet.data.sensordata, quiet.contacts, n)
    b = _sample_loop(noisy.sensors[:1], noisy.data.sensordata, noisy.contacts, n)
    np.testing.assert_array_equal(a[:, 0], b[:, 0])  # measured: the same sequence, bit for bit
    np.testing.assert_allclose(a[:, 1:3], np.broadcast_to(a[0, 1:3], (n, 2)), rtol=0, atol=1e-18)  # no lateral noise
    lateral = b[:, 1:3] - a[:, 1:3]  # world x, y; the noise is in the sensor frame (turned by THETA)
    assert np.std(lateral[:, 0]) == pytest.approx(std, rel=0.03) and np.std(lateral[:, 1]) == pytest.approx(std, rel=0.03)
    assert abs(np.corrcoef(lateral[:, 0], b[:, 0] - b[:, 0].mean())[0, 1]) < 0.05  # not measured's draws


@numba.njit
def _sample_only(recs):
    sensors.sample_force(recs[0])


@numba.njit
def _sample_loop(recs, sensordata, contacts, n):
    out = np.empty((n, 3))
    for i in range(n):
        sensors.read_force(recs[0], sensordata, contacts)
        sensors.sample_force(recs[0])
        out[i, 0], out[i, 1], out[i, 2] = recs[0].measured, recs[0].vector[0], recs[0].vector[1]
    return out




@pytest.mark.parametrize("key, value", [("layout.tool.stiffness_x_n_per_m", 10.0),
                                        ("layout.tool.stiffness_y_n_per_m", 10.0)])
def test_one_lateral_stiffness_alone_is_refused_with_its_key(key, value):
    with pytest.raises(ScenarioError, match=key.replace(".", r"\.")):
        scenario.load("robot_touchdown_gantry", {key: value})


def test_every_kind_declares_what_it_builds():
    for name, kind in tool_kinds.KINDS.items():
        assert kind.name == name
    lay = scenario.load("pick_and_place_gantry").layout
    assert [d.name for d in tool_kinds.KINDS["gripper"].sensors(lay)] == ["tool", "grip"]
    assert [m.name for m in tool_kinds.KINDS["gripper"].monitors(lay)] == ["tip_wafer", "finger_left", "finger_right"]
