"""Stage geometric errors (physics/geometric_errors.py): the tip's true pose follows the Abbe arm."""
import mujoco
import numpy as np
import pytest

from microrobot.plant import model
from microrobot.schema import scenario
from microrobot.schema.params import ScenarioError
from microrobot.physics import geometric_errors
from microrobot.kernel.sim import Simulation
from microrobot.plant.structure import carriage_offsets
from microrobot.tasks.drive import drive
from microrobot.tasks.registry import make_task


def _settled(layout: str, errors: dict, to: dict) -> Simulation:
    """Motion control holds every stage; one move to `to`, then 0.3 s to settle."""
    raw = {"control": {"mode": "motion"}, "duration_s": 0.6, "sensors": {"ideal": True},
           "layout": {"file": layout, "axes": errors}, "moves": [{"to": to}] if to else []}
    s = scenario.from_raw(raw, "<test>")
    sim = Simulation(s)
    rows = np.empty((sim.rows_for(s.n_steps) + 1, len(sim.columns)))
    drive(sim, make_task(s, sim), rows)
    return sim


def _point(sim: Simulation, what: str) -> np.ndarray:
    d = sim.data
    return d.geom("tip").xpos.copy() if what == "tip" else d.site(what).xpos.copy()


def _guide(sim: Simulation, stage: str) -> np.ndarray:
    """World position of the stage's carriage guide (where its tilts pivot)."""
    b = sim.data.body(f"{stage}_stage")
    return b.xpos + b.xmat.reshape(3, 3) @ np.array(carriage_offsets(sim.built.layout)[stage])


CASES = [  # layout, stage, error field, coefficients, move, the point that moves with it
    ("gantry", "x", "angle_y_rad", [2e-5], {}, "tip"),  # pitch of X: the tip ~0.1 m below its guide
    ("gantry", "y", "angle_x_rad", [0.0, 4e-5], {"y": 0.025}, "tip"),  # a linear tilt, at u = 0.5
    ("gantry", "z", "angle_x_rad", [0.0, 0.0, 1e-4], {"z": 0.005}, "tip"),  # quadratic, at u = 0.33
    ("gantry", "x", "straightness_z_m", [1e-6], {}, "tip"),  # no arm: the shift itself
    ("wafer_stage", "x", "angle_y_rad", [2e-5], {}, "target_2_2"),  # the chuck tilts under the tool
    ("wafer_stage", "y", "angle_z_rad", [0.0, 5e-5], {"y": -0.025}, "target_2_2"),  # yaw of Y, u = -0.5
]


@pytest.mark.parametrize("layout, stage, field, coefficients, to, point", CASES)
def test_one_error_alone_moves_the_point_by_angle_times_abbe_arm(layout, stage, field, coefficients, to, point):
    plain = _settled(layout, {}, to)
    tilted = _settled(layout, {stage: {"errors": {field: coefficients}}}, to)
    st = plain.built.layout.axes[stage]
    u = (plain.position(stage) - st.home) / ((st.max_pos - st.min_pos) / 2)
    e = geometric_errors.value(coefficients, u)
    axis = np.array({"x": (1.0, 0, 0), "y": (0, 1.0, 0), "z": (0, 0, 1.0)}[field.split("_")[1]])
    if field.startswith("angle"):
        expected = e * np.cross(axis, _point(plain, point) - _guide(plain, stage))  # small angle: theta x arm
    else:
        expected = e * axis
    moved = _point(tilted, point) - _point(plain, point)
    assert np.linalg.norm(expected) > 2e-7, "a case whose effect is well above the servo's noise"
    np.testing.assert_allclose(moved, expected, rtol=0, atol=0.01 * np.linalg.norm(expected))
    # The controller sees its encoder only: the stage's own joint is where it was told to be.
    assert tilted.position(stage) == pytest.approx(plain.position(stage), abs=5e-9)


def test_errors_off_build_the_same_model():
    lay = scenario.from_raw({"layout": {"file": "gantry"}}).layout
    m = model.build(lay, 1e-5).model
    assert m.neq == 1 and not any("errors" in m.body(b).name for b in range(m.nbody))


@pytest.mark.xdist_group("pick_and_place_ideal")  # the demo's ideal-sensor run, shared with test_pick_and_place.py
def test_placement_error_follows_a_pitch_of_x_by_its_abbe_arm(run_scenario):
    """With ideal sensors the demo places to a few nm; a 5 urad pitch of X moves every placement by
    theta times the arm from X's guide down to the part (the fingers close along x and centre the part
    at the grasp, so only the offset at the site counts). The planner's nominal kinematics does not
    know the error, as a real one would not."""
    base = run_scenario("pick_and_place_gantry", **{"sensors.ideal": True})
    theta = 5e-6
    # The first two of the demo's cycles (a straight and a 30-degree site): each cycle is the same sequence
    # with the other parts resting on the tray as in the 4-part run, so base's first two parts compare.
    tilted = run_scenario("pick_and_place_gantry", **{"sensors.ideal": True, "task.parts": [
        {"slot": "0_0", "site": "a"}, {"slot": "0_1", "site": "b"}], "layout.axes.x.errors.angle_y_rad": [theta]})
    assert len(tilted.parts) == 2
    s = scenario.load("pick_and_place_gantry")
    built = model.build(s.layout, s.dt_s)
    d = mujoco.MjData(built.model)
    mujoco.mj_kinematics(built.model, d)
    guide_z = d.body("x_stage").xpos[2] + carriage_offsets(s.layout)["x"][2]
    part_z = model.CHUCK_TOP_Z + s.layout.wafer.thickness_m + s.layout.parts.size_m / 2
    expected_dx = -theta * (guide_z - part_z)  # rotation about +y moves a point below the pivot to -x
    for a, b in zip(base.parts, tilted.parts):
        assert b["success"], b
        dx = b["placement_error_x_m"] - a["placement_error_x_m"]
        dy = b["placement_error_y_m"] - a["placement_error_y_m"]
        assert dx == pytest.approx(expected_dx, rel=0.05), (a["slot"], dx, expected_dx)
        assert abs(dy) < 0.05 * abs(expected_dx)


@pytest.mark.parametrize("sets, words", [
    ({"layout.axes.x.errors.straightness_x_m": [1e-6]}, ["straightness_x_m", "cross axis"]),
    ({"layout.axes.x.errors.angle_y_rad": [0, 0, 0, 0, 0, 1e-6]}, ["angle_y_rad", "at most 5"]),
    ({"layout.axes.theta.errors.angle_z_rad": [1e-5]}, ["theta.errors", "linear stages only"]),
    ({"layout.axes.y.errors.straightness_z_m": [1e-2]}, ["straightness_z_m", "within"]),
])
def test_bad_errors_are_one_line_errors(sets, words):
    with pytest.raises(ScenarioError) as info:
        scenario.load("robot_corners_gantry", sets)
    assert all(w in str(info.value) for w in words), str(info.value)
