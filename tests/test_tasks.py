"""The task layer on its own: the kind registry, the [task] loader per kind, the chuck kinematics'
analytic IK against finite differences, and a skill driven through the generator protocol."""
import math
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from microrobot.schema import scenario
from microrobot.schema.params import ScenarioError
from microrobot.tasks import skills
from microrobot.tasks.base import PhaseFailed, Task
from microrobot.tasks.params import TaskParams
from microrobot.tasks.registry import DEFAULT_KIND, TASK_KINDS


def test_every_kind_resolves_to_a_task_and_a_params_class_of_its_own_kind():
    assert DEFAULT_KIND in TASK_KINDS
    for name, kind in TASK_KINDS.items():
        assert issubclass(kind.task_class(), Task)
        assert issubclass(kind.params, TaskParams) and kind.params().kind == name


def test_an_unknown_kind_is_one_line_naming_the_key_and_the_kinds():
    with pytest.raises(ScenarioError) as e:
        scenario.load("motion_point_to_point", {"task.kind": "glue"})
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("--set: task.kind:") and "'schedule'" in msg and "'glue'" in msg


def test_a_key_of_another_kind_names_the_file_the_key_and_its_kind(tmp_path):
    path = tmp_path / "t.toml"
    path.write_text('base = "motion_point_to_point"\n[task]\ntravel_height_m = 2e-3\n')
    with pytest.raises(ScenarioError) as e:
        scenario.load(str(path))
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"{path}: task.travel_height_m:")
    assert "a key of task.kind = 'schedule'" in msg and "belongs to task.kind = 'pick_and_place'" in msg
    # The same key is the pick-and-place kind's own:
    s = scenario.load(str(path), {"task.kind": "pick_and_place", "control.mode": "motion", "moves": [],
                                  "layout.file": "gantry", "task.sites": [{"name": "a"}],
                                  "task.parts": [{"slot": "0_0", "site": "a"}], "dt_s": 1e-5,
                                  "duration_s": 1.0})
    assert s.task.travel_height_m == 2e-3


def test_a_key_of_no_kind_lists_the_kinds_keys():
    with pytest.raises(ScenarioError) as e:
        scenario.load("pick_and_place_gantry", {"task.nonsense": 1})
    assert "task.nonsense" in str(e.value) and "travel_height_m" in str(e.value)


def test_validating_a_scenario_imports_neither_mujoco_nor_the_kernel():
    code = ("import sys; from microrobot.schema import scenario; scenario.load('pick_and_place_gantry'); "
            "scenario.load('motion_point_to_point'); "
            "print(sorted(m for m in ('mujoco', 'microrobot.kernel.loop', 'microrobot.kernel.sim', 'microrobot.plant.model') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_schema_keys_list_every_kind_and_keep_the_pick_and_place_keys():
    keys = [k for k, *_ in scenario.schema_keys()]
    for key in ("task.kind", "task.collision_limit_n", "task.phases", "task.parts[].slot", "task.approach.standoff_m",
                "task.release.strategy"):
        assert key in keys
    assert keys.count("task.kind") == 1


# --- the chuck kinematics -----------------------------------------------------------------------

def _fd_solve(sim, kin, names, xy, yaw, fixed):
    """The finite-difference Newton IK the task used before (independent of the analytic Jacobians), on the
    nominal model: every joint that is not a stage at its compiled reference (qpos0)."""
    m, d = sim.model, mujoco.MjData(sim.model)
    q = {n: sim.position(n) for n in sim.axis_names}
    q.update(fixed)

    def pose(qq):
        d.qpos[:] = m.qpos0
        for n, v in qq.items():
            d.qpos[sim.built.axis(n).qpos_adr] = v
        mujoco.mj_kinematics(m, d)
        R = d.xmat[kin.chuck].reshape(3, 3)
        p = R.T @ (d.site_xpos[kin.tip_site] - d.xpos[kin.chuck])
        Rt = R.T @ d.xmat[kin.tool_body].reshape(3, 3)
        return p, math.atan2(Rt[1, 0], Rt[0, 0])

    want = pose({n: sim.position(n) for n in sim.axis_names})[1] if yaw is None else yaw

    def residual(qq):
        p, y = pose(qq)
        return np.array([p[0] - xy[0], p[1] - xy[1], math.remainder(y - want, 2 * math.pi)])

    x = np.array([q[n] for n in names])
    for _ in range(20):
        res = residual(dict(q, **dict(zip(names, x))))
        if np.max(np.abs(res)) < 1e-12:
            break
        J = np.zeros((3, len(names)))
        for c in range(len(names)):
            step = np.zeros(len(names))
            step[c] = 1e-6
            J[:, c] = (residual(dict(q, **dict(zip(names, x + step)))) - res) / 1e-6
        x = x - np.linalg.lstsq(J, res, rcond=None)[0]
    return dict(zip(names, x)), residual(dict(q, **dict(zip(names, x))))


@pytest.mark.parametrize("name", ["pick_and_place_gantry", "pick_and_place_wafer_stage"])
def test_the_analytic_ik_agrees_with_finite_differences_far_below_a_nanometre(name):
    from microrobot.kernel.sim import Simulation
    from microrobot.robot.interface import Robot

    s = scenario.load(name, {"layout.axes.x.errors.angle_z_rad": [1e-4, 2e-3]} if name.endswith("gantry") else {})
    sim = Simulation(s)
    robot = Robot(sim, s.layout)
    kin = robot.nominal
    z, grip = s.layout.force_axis(), s.layout.gripper_axis
    names = [n for n in sim.axis_names if n not in (z, grip)]
    fixed = {z: sim.position(z) + 1e-3 * s.layout.pressing_direction(z) * -1}
    for xy, yaw in [((0.01, -0.02), 0.0), ((0.02, 0.015), 0.3), ((-0.015, 0.004), None), ((0.0, 0.0), -0.2)]:
        if not any(s.layout.axes[n].kind == "rotary" for n in names) and yaw not in (None, 0.0):
            continue  # no rotary stage to turn the tool
        fd, fd_res = _fd_solve(sim, kin, names, xy, yaw, fixed)
        new = kin.solve({n: sim.position(n) for n in sim.axis_names}, names, xy, yaw, fixed)
        for n in names:
            assert abs(new[n] - fd[n]) < 1e-11, (n, new[n], fd[n])
        # The solution puts the tip over xy (the residual Newton stops below), independently evaluated:
        _, res = _fd_solve(sim, kin, names, xy, yaw, {**fixed, **new})
        assert np.max(np.abs(res)) < 1e-12 and np.max(np.abs(fd_res)) < 1e-12


# --- a skill through the generator protocol, on a fake robot -------------------------------------

class _FakeRobot:
    """The Robot verbs a press uses, recording what it is told (robot/interface.py)."""

    sensor_names = ("tool", "grip")
    time_s = 1.0

    def __init__(self):
        self.law, self.modes = None, {}

    def sensor(self, name):
        return self.sensor_names.index(name)

    def set_force(self, axis, sensor, desired_n, direction):
        self.law = (axis, self.sensor(sensor), desired_n, direction)
        self.modes[axis] = "force"


def test_press_sets_the_law_by_sensor_name_and_fails_its_phase_on_the_deadline():
    from microrobot.kernel.loop import STOP_SENSOR_ABOVE, STOP_TIME

    sim = _FakeRobot()
    ctx = skills.Context(robot=sim, layout=None, phase="release")
    gen = skills.press(ctx, "z", "tool", 1e-4, -1.0, 0.5)
    stops = next(gen)
    assert sim.law == ("z", 0, 1e-4, -1.0) and sim.modes == {"z": "force"}
    assert (stops[0].kind, stops[0].index, stops[0].value) == (STOP_SENSOR_ABOVE, 0, pytest.approx(0.95e-4))
    assert stops[1].kind == STOP_TIME and stops[1].value == 1.5 and stops[1].timeout and not stops[0].timeout
    with pytest.raises(PhaseFailed, match=r"^release: the press force 0.0001 N not reached within 0.5 s$"):
        gen.send(stops[1])
    gen = skills.press(ctx, "z", "tool", 1e-4, -1.0, 0.5)
    stops = next(gen)
    with pytest.raises(StopIteration):  # the force reached: the skill is done
        gen.send(stops[0])


def test_pick_and_place_registers_the_phases_its_params_name():
    from microrobot.tasks.pick_and_place.params import PHASES as NAMES
    from microrobot.tasks.pick_and_place.phases import PHASES

    assert tuple(PHASES) == NAMES and all(PHASES[n].name == n for n in NAMES)
    assert {n for n, ph in PHASES.items() if ph.guards} == {"move", "lift", "rotate", "retract"}
