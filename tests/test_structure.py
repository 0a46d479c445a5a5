"""The visual-only machine structure (structure.py): it is there, and it changes no physics."""
import mujoco
import numpy as np
import pytest

from microrobot.plant import model
from microrobot.schema import scenario
from microrobot.plant import structure
from microrobot.kernel.sim import Simulation
from microrobot.tasks.drive import drive
from microrobot.tasks.registry import make_task


def _rows(s, with_structure: bool) -> np.ndarray:
    sim = Simulation(s, model.build(s.layout, s.dt_s, with_structure=with_structure))
    rows = np.empty((sim.rows_for(s.n_steps) + 1, len(sim.columns)))
    kept = []
    drive(sim, make_task(s, sim), rows, on_rows=lambda done: kept.append(done.copy()))
    return np.concatenate(kept)


@pytest.mark.parametrize("name, sets", [
    ("robot_touchdown_wafer_stage", {"duration_s": 0.25}),  # approach, first contact, force control
    ("pick_and_place_gantry", {"duration_s": 0.4}),  # travel, guarded descent, grasp with the fingers
    ("openloop_stickslip", {"duration_s": 0.2}),  # the single-stage bench
])
def test_the_structure_changes_no_output_bit(name, sets):
    s = scenario.load(name, sets)
    with_it, without = _rows(s, True), _rows(s, False)
    assert with_it.shape == without.shape and len(with_it) > 100
    assert np.array_equal(with_it.view(np.uint64), without.view(np.uint64))


@pytest.mark.parametrize("layout", ["gantry", "wafer_stage", "single_stage"])
def test_the_structure_has_no_mass_no_contact_and_its_own_group(layout):
    lay = scenario.from_raw({"layout": {"file": layout}}).layout
    plain = model.build(lay, 1e-5, with_structure=False).model
    full = model.build(lay, 1e-5).model
    added = [g for g in range(full.ngeom) if full.geom_group[g] == structure.STRUCTURE_GROUP]
    assert len(added) == full.ngeom - plain.ngeom >= 2
    assert not full.geom_contype[added].any() and not full.geom_conaffinity[added].any()
    np.testing.assert_array_equal(full.body_mass, plain.body_mass)
    np.testing.assert_array_equal(full.body_inertia, plain.body_inertia)


@pytest.mark.parametrize("layout, carrier", [("gantry", "bridge_beam"), ("wafer_stage", "column")])
def test_the_gripper_hangs_from_the_stages_and_the_machine_stands_on_the_base(layout, carrier):
    m = model.build(scenario.from_raw({"layout": {"file": layout}}).layout, 1e-5).model
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)

    def span_z(name):  # (bottom, top) of a box or cylinder geom, world z [m]
        g = m.geom(name).id
        half = m.geom_size[g][2] if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX else m.geom_size[g][1]
        return d.geom_xpos[g][2] - half, d.geom_xpos[g][2] + half

    # Sensor on the gripper body, hanger on the sensor, lowest stage on the hanger: nothing floats.
    assert span_z("force_sensor_body")[0] == pytest.approx(span_z("gripper_body")[1], abs=1e-9)
    assert span_z("hanger")[0] == pytest.approx(span_z("force_sensor_body")[1], abs=1e-9)
    lowest = "theta_rotor" if layout == "gantry" else "z_carriage"
    assert span_z(lowest)[0] == pytest.approx(span_z("hanger")[1], abs=1e-9)
    # The bridge's posts or the column stand on the base plate.
    post = "bridge_post_0" if layout == "gantry" else "column"
    assert span_z(post)[0] == pytest.approx(span_z("base")[1], abs=1e-9)
    assert span_z(carrier)[1] > span_z(lowest)[1]
