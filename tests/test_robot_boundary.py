"""The robot knows only what its sensors tell it (robot/interface.py): the task layer's program reads no
ground truth. Two checks: a static one over the source (no MuJoCo, no Simulation, no true state in the
task layer outside its scorers) and a run of both tasks with the simulation's state hidden from the task
layer (any read from a task module that is not a scorer raises)."""
from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

from microrobot.schema import scenario

TASKS = Path(__file__).resolve().parent.parent / "microrobot" / "tasks"
# A task kind's scorer (results.py) reads the truth for the results; params.py / registry.py / model.py
# are data and the model hook (built before any state exists); obstacle_pool.py sizes the model.
SCORERS = ("results.py",)
NOT_PROGRAM = ("params.py", "registry.py", "model.py", "obstacle_pool.py", "table.py", "vision.py", "drive.py")
# MuJoCo's state, the kernel's records and the world's true readings.
TRUTH = {"data", "qpos", "qvel", "xpos", "xmat", "xquat", "xipos", "site_xpos", "geom_xpos", "cam_xpos", "cam_xmat",
         "sensordata", "contacts", "position", "fired_stop", "set_stops", "ChuckFrame"}
SIM_NAMES = ("sim", "_sim")  # the Simulation itself: the program may hand it to the Robot and the world, never use it
FORBIDDEN_IMPORTS = ("mujoco", "microrobot.kernel.sim", "microrobot.world.frame", "microrobot.world.part",
                     "microrobot.world.obstacles")


def _program_files():
    for path in sorted(TASKS.rglob("*.py")):
        if path.name in SCORERS or path.name in NOT_PROGRAM or path.name == "__init__.py":
            continue
        yield path


def _truth_reads(path: Path) -> list[str]:
    tree = ast.parse(path.read_text())
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute):
            name = node.attr
            owner = getattr(node.value, "attr", getattr(node.value, "id", ""))
            if name in TRUTH or name.startswith("true_") or owner in SIM_NAMES:
                out.append(f"{path.relative_to(TASKS.parent)}:{node.lineno} .{name}")
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
            for n in names:
                if any(n == f or n.startswith(f + ".") for f in FORBIDDEN_IMPORTS):
                    out.append(f"{path.relative_to(TASKS.parent)}:{node.lineno} imports {n}")
    return out


def test_the_task_layer_reads_no_ground_truth_outside_its_scorers():
    bad = [hit for path in _program_files() for hit in _truth_reads(path)]
    assert bad == [], "the task layer reads the simulation's state:\n" + "\n".join(bad)


def test_the_static_check_finds_a_truth_read(tmp_path):
    # The check itself can fail: a phase that reads a true joint position is caught.
    f = tmp_path / "phase.py"
    f.write_text("def lift(ctx):\n    z = ctx.sim.position('z')\n    p = ctx.world.part.true_pose(ctx.sim.data)\n")
    assert sorted(h.split(" ", 1)[1] for h in _truth_reads_at(f)) == [".data", ".position", ".true_pose"]


def _truth_reads_at(path: Path) -> list[str]:
    global TASKS
    saved, TASKS = TASKS, path.parent
    try:
        return _truth_reads(path)
    finally:
        TASKS = saved


# --- both tasks run with the simulation's state hidden from the task layer --------------------------

class StateHidden(AssertionError):
    pass


def _caller_is_task_program() -> str | None:
    """The module of the first frame outside this file, kernel/, world/ and robot/ that is in the task
    layer's program (not a scorer), if any."""
    f = sys._getframe(2)
    while f is not None:
        mod = f.f_globals.get("__name__", "")
        if mod.startswith("microrobot.tasks"):
            leaf = mod.rsplit(".", 1)[-1] + ".py"
            return None if leaf in SCORERS else mod
        if mod.startswith("microrobot."):  # the kernel, the world or the robot, called by whoever
            return None
        f = f.f_back
    return None


def _hide_state(sim):
    """Make sim's MuJoCo data, true positions and kernel records raise when the task program reads them."""
    hidden = {}
    for name in ("data", "axes", "sensors", "contacts", "run"):
        hidden[name] = getattr(sim, name)

    class Hidden(type(sim)):
        def position(self, axis):
            mod = _caller_is_task_program()
            if mod:
                raise StateHidden(f"{mod} read the true position of {axis}")
            return super().position(axis)

    def prop(name):
        def get(self):
            mod = _caller_is_task_program()
            if mod:
                raise StateHidden(f"{mod} read sim.{name}")
            return hidden[name]

        def set_(self, value):
            hidden[name] = value
        return property(get, set_)

    for name in hidden:
        setattr(Hidden, name, prop(name))
        del sim.__dict__[name]
    sim.__class__ = Hidden
    return sim


@pytest.mark.parametrize("name,overrides", [
    ("pick_and_place_gantry", {"task.parts": [{"slot": "0_0", "site": "a"}]}),
    ("insertion_gantry", {"task.parts": [{"slot": "0_1", "site": "b"}]}),
])
def test_both_tasks_run_with_the_state_hidden_from_the_task_layer(name, overrides):
    import numpy as np

    from microrobot.kernel.sim import Simulation
    from microrobot.tasks.drive import drive
    from microrobot.tasks.registry import make_task

    s = scenario.load(name, {"sensors.ideal": True, "record.every_n_steps": 1000, **overrides})
    sim = Simulation(s)
    task = make_task(s, sim)
    _hide_state(sim)
    rows = np.empty((4096, len(sim.columns)))
    drive(sim, task, rows)
    parts = task.results(sim.time_s)["parts"]
    assert [p["success"] for p in parts] == [True], parts


def test_the_hidden_state_catches_a_task_program_read():
    from microrobot.kernel.sim import Simulation

    s = scenario.load("pick_and_place_gantry", {"sensors.ideal": True})
    sim = _hide_state(Simulation(s))
    code = compile("def leak(sim):\n    return sim.data.qpos[0]\n", "leak.py", "exec")
    ns = {"__name__": "microrobot.tasks.pick_and_place.phases"}
    exec(code, ns)
    with pytest.raises(StateHidden, match="microrobot.tasks.pick_and_place.phases read sim.data"):
        ns["leak"](sim)
    ns_scorer = {"__name__": "microrobot.tasks.pick_and_place.results"}
    exec(code, ns_scorer)
    assert ns_scorer["leak"](sim) == sim.data.qpos[0]  # a scorer may read it


def test_insertion_believes_its_encoders_and_is_scored_by_the_pins_true_depth():
    """The robot ends an insertion on its encoders: it believes the pin's end hangs its length below the
    backstop of the nominal model (the flexure undeflected) at the Z encoder (encoder_depth_m). The pin
    truly hangs elsewhere: gripped at 20 uN (a tenth of the default) it sits below the backstop after the
    grasp and creeps down while carried (MuJoCo's regularized friction), and the flexure deflects under the
    insertion force. It lands in the mouth untouched, so nothing tells the robot. The scorer's
    insertion_depth_m is MuJoCo's; their difference must be exactly what the robot cannot sense, read
    from MuJoCo at the insertion's end (the pin's top below the true backstop, plus the backstop's true
    height minus its nominal one), and `inserted` follows the true depth. A robot that read the pin's
    true pose would show no difference while the gap is micrometres."""
    import numpy as np

    from microrobot.kernel.sim import Simulation
    from microrobot.tasks.drive import drive
    from microrobot.tasks.insertion import results
    from microrobot.tasks.registry import make_task

    s = scenario.load("insertion_gantry", {"sensors.ideal": True, "record.every_n_steps": 1000,
                                           "task.parts": [{"slot": "0_2", "site": "c", "grip_force_n": 20e-6}]})
    sim = Simulation(s)
    task = make_task(s, sim)
    seen = {}
    scorer = task.ctx.score
    ends = scorer.insert_ends

    def spy(r):
        d, frame = sim.data, task.world.frame
        tip = frame.tip_height(d)  # the true backstop, chuck frame
        top = task.part.true_pose(d)[2] + task.ctx.height / 2
        seen["unsensed"] = (tip - top) + (task.robot.tip_height() - tip)  # the pin below the nominal backstop
        ends(r)
    scorer.insert_ends = spy
    drive(sim, task, np.empty((4096, len(sim.columns))))
    pin = task.results(sim.time_s)["parts"][0]
    assert pin["slip_in_grip_m"] > 0.1e-6  # it did creep while carried (0.26 um measured)
    assert seen["unsensed"] > 1e-6  # micrometres the robot does not know of (3.2 um measured)
    assert pin["insertion_depth_m"] - pin["encoder_depth_m"] == pytest.approx(seen["unsensed"], abs=1e-9)
    assert pin["inserted"] == (pin["final_depth_m"] >= s.task.insert.depth_m - results.INSERTED_TOLERANCE_M)
