"""Honest bookkeeping (issue 19 item 5) and the per-part slip metric (item 2): MuJoCo's solver iteration
count against its cap, monitor statistics over the whole run beside those since the last reset, and
slip_in_grip_m against the creep measured with the stages still."""
import json

import numpy as np
import pytest

from microrobot.physics import monitors
from test_grip import NOSLIP, _held_part

DEMO = "pick_and_place_gantry"
ONE_PART = {"task.parts": [{"slot": "0_0", "site": "a"}]}


def test_the_kernel_counts_steps_at_the_solver_cap_as_python_sees_them():
    sim, task, rows = _held_part({})
    cap = 1  # the held part's solves take 1 to a few iterations: some steps stop at 1, unconverged
    sim.model.opt.iterations = cap
    r = sim.run[0]
    r["solver_cap"], r["solver_capped_steps"], r["max_solver_niter"] = cap, 0, 0  # count from here
    seen, most = 0, 0
    for _ in range(400):  # one step per call: MuJoCo's own count after each, read here
        sim.run_until(rows, None, 1)
        n = int(sim.data.solver_niter.max())
        seen += n >= cap
        most = max(most, n)
    st = sim.solver_stats()
    assert st["capped_steps"] == seen > 0 and st["max_iterations"] == most == cap
    assert st["iterations_cap"] == cap and st["first_capped_s"] is not None
    assert "iteration cap" in st["warning"] and f"{seen} of" in st["warning"]


@pytest.mark.parametrize("sets", [{}, NOSLIP], ids=["default", "noslip"])
def test_a_converged_run_has_no_solver_warning(run_scenario, sets):
    r = run_scenario(DEMO, **ONE_PART, **sets)
    st = json.loads((r.out_dir / "metrics.json").read_text())["solver"]
    cap = 100 + sets.get("layout.parts.noslip_iterations", 0)  # MuJoCo counts the noslip sweeps too
    assert st["iterations_cap"] == cap and 0 < st["max_iterations"] < cap
    assert st["capped_steps"] == 0 and st["warning"] == "" and st["first_capped_s"] is None


def test_contacts_over_run_keep_what_a_reset_forgets():
    sim, task, rows = _held_part({})
    name = "part_finger_left"
    before = sim.monitor_stats()[name]
    assert before["max_force_n"] > 150e-6
    sim.reset_monitor(name)
    sim.data.xfrc_applied[task.part.body, 2] = 0.0
    sim.run_until(rows, None, 200)
    since, over = sim.monitor_stats()[name], sim.monitor_stats_over_run()[name]
    assert since["first_contact_s"] > before["first_contact_s"] == over["first_contact_s"]
    assert over["max_force_n"] == max(before["max_force_n"], since["max_force_n"])
    assert over["contact_losses"] == before["contact_losses"] + since["contact_losses"]
    assert over == monitors.combine(before, since)


def test_combine_is_the_run_statistic():
    a = {"first_contact_s": 1.0, "peak_force_n": 2.0, "contact_losses": 1.0, "max_force_n": 3.0, "max_penetration_m": 1e-8}
    none = {"first_contact_s": None, "peak_force_n": None, "contact_losses": 0.0, "max_force_n": 0.0,
            "max_penetration_m": 0.0}
    b = {"first_contact_s": 5.0, "peak_force_n": 4.0, "contact_losses": 2.0, "max_force_n": 1.0, "max_penetration_m": 2e-8}
    assert monitors.combine(a, b) == {"first_contact_s": 1.0, "peak_force_n": 4.0, "contact_losses": 3.0,
                                      "max_force_n": 3.0, "max_penetration_m": 2e-8}
    assert monitors.combine(none, b) == b and monitors.combine(a, none) == a and monitors.combine(None, b) == b


def _carried_s(r):
    """From the end of the grasp to the place contact (the event log: the phases after them begin)."""
    ev = r.events
    t_lift = next(e["time_s"] for e in ev if e["phase"].endswith(": lift"))
    t_dwell = next(e["time_s"] for e in ev if e["phase"].endswith(": place"))
    return t_lift, t_dwell


@pytest.mark.parametrize("sets", [{}, NOSLIP], ids=["default", "noslip"])
def test_slip_in_grip_is_the_creep_while_carried(run_scenario, sets):
    r = run_scenario(DEMO, **ONE_PART, **sets)
    p, = r.parts
    assert p["success"], p["failure_reason"]
    slip = p["slip_in_grip_m"]
    t_lift, t_place = _carried_s(r)
    if sets:  # held: the creep is gone (<= 1 nm/s, tests/test_grip.py); what is left is the moves' loads
        assert 0 <= slip < 50e-9  # (the demo's four parts: 2 to 30 nm on either layout, against 0.19 to 0.36 um)
    else:  # the still creep (0.26 um/s, tests/test_grip.py) over the carry, to within a factor of two
        assert 0.5 * 0.26e-6 * (t_place - t_lift) < slip < 2 * 0.26e-6 * (t_place - t_lift)
