"""The demo's grip (issue 19 item 2), on the demo's own compliant gripper under grip-force control at the
demo's grip force: pick_and_place_gantry's task grasps and lifts its first part, then issues nothing
more (the stages hold, the grip-force loop keeps regulating). Without noslip the part creeps down the
fingers at ~0.26 um/s (MuJoCo's regularized friction), and a growing load slides it in proportion
(2 um at ~30 % of the Coulomb limit); with the opt-in noslip solver (layout.parts.noslip_iterations) it
holds to <= 1 nm/s and slips once a force on it (m*a, as an acceleration would give) exceeds what the
two fingers' friction holds, 2*mu*F_g, within 5 %."""
import math

import numpy as np
import pytest

from microrobot.kernel.loop import END, EVENT
from microrobot.kernel.sim import Simulation
from microrobot.schema import scenario
from microrobot.tasks.registry import make_task

DEMO = "pick_and_place_gantry"
NOSLIP = {"layout.parts.noslip_iterations": 100}  # at its default tolerance, 1e-16


def _held_part(sets):
    """The demo's first part just after its lift, the task stopped there (no more stops)."""
    s = scenario.load(DEMO, {"task.parts": [{"slot": "0_0", "site": "a"}], **sets})
    sim = Simulation(s)
    task = make_task(sim.scenario, sim)
    rows = np.empty((100_000, len(sim.columns)))
    task.start(sim)
    while True:
        status = sim.run_until(rows, None, 100_000)
        assert status != END, "the run ended before the lift"
        if status == EVENT:
            lifting = task.ctx.phase == "lift"
            task.on_event(sim)
            if lifting and task.ctx.phase != "lift":
                break
    assert task.ctx.holding
    sim.set_stops([])
    return sim, task, rows


def _steps(sim, rows, n):
    sim.run_until(rows, None, n)


HOLD_NOSLIP = {"layout.parts.hold_noslip_iterations": 10}  # noslip only while the part is carried (world/cell.py)


HOLD_PRIMAL = {"layout.parts.hold_noslip_iterations": 3, "layout.parts.noslip_primal": True}  # its primal form


@pytest.mark.parametrize("sets, limit_nm_per_s", [({}, None), (NOSLIP, 1.0), (HOLD_NOSLIP, 1.0), (HOLD_PRIMAL, 1.0)],
                         ids=["default", "noslip", "hold_noslip", "hold_primal"])
def test_creep_of_a_held_part_and_its_slip_threshold(sets, limit_nm_per_s):
    sim, task, rows = _held_part(sets)
    s = sim.scenario
    dt, mu = s.dt_s, s.layout.parts.friction
    mass = float(sim.model.body_mass[task.part.body])
    d = sim.data
    # Creep: the part against the fingers over 0.5 s, after 0.1 s of settling.
    _steps(sim, rows, int(0.1 / dt))
    t0, z0 = sim.time_s, task.part.true_in_fingers(sim)[2]
    _steps(sim, rows, int(0.5 / dt))
    creep = (task.part.true_in_fingers(sim)[2] - z0) / (sim.time_s - t0)
    if limit_nm_per_s is None:
        assert -400e-9 < creep < -100e-9  # the known creep, down (~ -0.26 um/s): the default is unchanged
    else:
        assert abs(creep) <= limit_nm_per_s * 1e-9
    # Slip threshold: a horizontal force across the fingers (world y) ramped at 400 uN/s on the part.
    grip_n = s.task.grasp.grip_force_n
    f_g = float(sim.contacts[sim.monitor_names.index("part_finger_left")]["force_n"])
    assert f_g == pytest.approx(grip_n, rel=0.01)  # under grip-force control at the demo's grip force
    y0 = task.part.true_in_fingers(sim)
    rate, chunk = 400e-6, 10
    f = 0.0
    while np.linalg.norm(task.part.true_in_fingers(sim) - y0) < 2e-6:
        f += rate * chunk * dt
        d.xfrc_applied[task.part.body, 1] = f
        _steps(sim, rows, chunk)
        assert f < 3 * grip_n, "never slipped"
    weight = mass * 9.81
    theory = math.sqrt((2 * mu * grip_n) ** 2 - weight ** 2)  # weight and the push share the friction cone
    if limit_nm_per_s is None:
        # MuJoCo's regularized friction slides in proportion to the load (the creep above, ~100 times
        # faster at ~100 times the weight): 2 um of slip come well before the Coulomb limit.
        assert f < 0.5 * theory
    else:
        assert f == pytest.approx(theory, rel=0.05)
