"""Parts not in play as obstacles (world/obstacles.py, issue 19 item 1): they become MuJoCo bodies when
the tool comes near, a touch fails the cycle with names, time and force, and the touched part moves as
the physics says. The load checks refuse the layouts that would do this (tests/test_load_checks.py), so
the two crash cases build a valid scenario and then move a site or the tray's pitch past the check, as a
designer's mistake the checks missed would: the physics must still catch it."""
import dataclasses
import math

import numpy as np
import pytest

from microrobot.kernel.loop import EVENT
from microrobot.kernel.sim import Simulation
from microrobot.schema import scenario
from microrobot.tasks import obstacle_pool as obstacles
from microrobot.tasks.drive import drive
from microrobot.tasks.params import FINGER_THICKNESS_M
from microrobot.tasks.registry import make_task

DEMO = "pick_and_place_gantry"


def _run(s):
    sim = Simulation(s)
    task = make_task(sim.scenario, sim)
    drive(sim, task, np.empty((50_000, len(sim.columns))))
    return sim, task, task.results(sim.time_s)


def test_pool_size_counts_the_most_parts_one_disc_of_the_tools_reach_can_hold():
    s = scenario.load(DEMO)
    lay = s.layout
    # Open fingers: outer corners hypot(home + thickness, half-width) from the tip; + the part's half diagonal
    # + the wake distance: 0.985 mm on the 1 mm tray: a cell's 4 corners (0.707 mm from its centre), never 5.
    home = lay.axes[lay.gripper_axis].home
    rho = math.hypot(home + FINGER_THICKNESS_M, 5e-4) + lay.parts.size_m / math.sqrt(2) + lay.parts.wake_distance_m
    assert 0.707e-3 < rho < 1e-3
    assert obstacles.pool_size(lay, []) == 4
    one = scenario.load(DEMO, {"layout.parts.rows": 1, "layout.parts.cols": 1, "task.parts": [{"slot": "0_0", "site": "a"}]})
    assert obstacles.pool_size(one.layout, []) == 4  # the tray's pitch, not its size: constant cost
    # Sites 0.93 mm apart in a row of three: a disc of 0.985 mm holds all three.
    assert obstacles.pool_size(lay, [(0.0, 0.0), (0.93e-3, 0.0), (1.86e-3, 0.0)]) == 4
    assert obstacles._most_in_disc([(0.0, 0.0), (0.93e-3, 0.0), (1.86e-3, 0.0)], rho) == 3
    assert obstacles._most_in_disc([(0.0, 0.0), (0.93e-3, 0.0), (1.86e-3, 0.0)], 0.92e-3) == 2


def test_a_neighbours_footprint_gap_is_exact_along_the_opening_and_a_lower_bound_diagonally():
    s = scenario.load(DEMO, {"sensors.ideal": True})
    sim = Simulation(s)
    task = make_task(sim.scenario, sim)
    ob, d, kin = task.obstacles, sim.data, task.world.frame
    tip = kin.to_chuck(d, d.geom_xpos[ob.tip_geom])
    home = s.layout.axes[s.layout.gripper_axis].home
    z = 0.0  # (heights do not enter the footprint gap)
    h = s.layout.parts.size_m / 2
    ob.resting.clear()
    ob.add("x", (tip[0] + 1e-3, tip[1], z, 0.0), "test")  # along the opening: the fingers' outer face to its edge
    ob.add("y", (tip[0], tip[1] + 1e-3, z, 0.0), "test")  # across it: the fingers' half-width to its edge
    ob.add("xy", (tip[0] + 1e-3, tip[1] + 1e-3, z, 0.3), "test")
    D, names, horizontal, vertical = ob.distances(d)
    gx = 1e-3 - h - (home + FINGER_THICKNESS_M)
    gy = 1e-3 - h - 5e-4
    assert horizontal[0] == pytest.approx(gx, abs=1e-9) and horizontal[1] == pytest.approx(gy, abs=1e-9)
    # The turned diagonal part: the gap never exceeds the true distance between the rectangles, which is at
    # least the distance between their closest corners' boxes; brute force over both outlines.
    def outline(cx, cy, hx, hy, yaw, n=400):
        t = np.linspace(-1, 1, n)
        pts = np.concatenate([np.stack([t * hx, np.full(n, s_ * hy)], 1) for s_ in (-1, 1)] +
                             [np.stack([np.full(n, s_ * hx), t * hy], 1) for s_ in (-1, 1)])
        c, sn = math.cos(yaw), math.sin(yaw)
        return pts @ np.array([[c, sn], [-sn, c]]) + (cx, cy)
    part = outline(tip[0] + 1e-3, tip[1] + 1e-3, h, h, 0.3)
    true = min(np.min(np.linalg.norm(part[:, None, :] - outline(tip[0] + sign * (home + 1e-4), tip[1], 1e-4, 5e-4, 0.0)[None],
                                     axis=2)) for sign in (-1, 1))
    assert 0.0 < horizontal[2] <= true + 1e-9
    assert np.all(D >= horizontal - 1e-15) and np.all(D >= vertical - 1e-15)


def test_every_part_within_half_the_wake_distance_is_a_body_and_untouched_ones_keep_their_pose():
    # A 3 x 3 tray, the middle part picked, the wake distance at 0.5 mm so that the neighbours (0.35-0.4 mm
    # from the open fingers) become bodies during the pick: checked every 20 steps through the whole cycle.
    s = scenario.load(DEMO, {"sensors.ideal": True, "layout.parts.rows": 3, "layout.parts.cols": 3,
                             "layout.parts.wake_distance_m": 5e-4, "task.parts": [{"slot": "1_1", "site": "a"}]})
    sim = Simulation(s)
    task = make_task(sim.scenario, sim)
    ob = task.obstacles
    before = {n: e.pose.copy() for n, e in ob.resting.items() if n != "1_1"}
    rows = np.empty((50_000, len(sim.columns)))
    task.start(sim)
    seen, asleep, checks = set(), set(), 0
    while not task.done:
        if sim.run_until(rows, None, 20) == EVENT:
            task.on_event(sim)
        D, names, _, _ = ob.distances(sim.data)
        for dist, name in zip(D, names):
            if dist < ob.wake / 2:
                assert ob.resting[name].body >= 0, (sim.time_s, name, dist)
        seen |= set(ob.physical)
        for k, entry in enumerate(ob.holder):  # resting untouched, a body sleeps (MuJoCo's islands): no cost
            if entry is not None and sim.data.tree_asleep[sim.model.body_treeid[ob.bodies[k][0]]] >= 0:
                asleep.add(entry.name)
        checks += 1
    assert task.parts[0].success and checks > 1000
    assert len(seen) >= 4  # the four edge neighbours at least were bodies at some time
    assert asleep and asleep <= seen
    for name, pose in before.items():
        entry = ob.resting[name]
        assert not entry.moved and not entry.touched and np.array_equal(entry.pose, pose)
        assert entry.body < 0  # all parked again by the end
    hidden = [u for u in task.part_updates if u[2] is None and u[1] in before]
    assert len(hidden) >= 4  # the recorder was told to draw the body instead


def test_a_finger_path_through_a_neighbour_is_detected_and_the_neighbour_moves():
    s = scenario.load(DEMO, {"sensors.ideal": True, "task.parts": [{"slot": "0_1", "site": "b"}]})
    # 0.5 mm pitch: the open fingers (outer faces 0.45 mm from the centre) come down on slots 0_0 and 0_2.
    s = dataclasses.replace(s, layout=dataclasses.replace(s.layout, parts=dataclasses.replace(s.layout.parts, pitch_m=5e-4)))
    sim, task, res = _run(s)
    part = res["parts"][0]
    assert not part["success"]
    assert part["failure_reason"].startswith("collision: finger_") and "touched part 0_" in part["failure_reason"]
    assert "(on the tray, not in play)" in part["failure_reason"] and " uN)" in part["failure_reason"]
    assert "approach" in [e.phase.split(": ")[-1] for e in task.events]
    moved = [e for e in task.obstacles.resting.values() if e.moved]
    assert {e.name for e in moved} >= {"0_0", "0_2"}
    for e in moved:
        assert e.touched.startswith(("finger_", "the tool"))
    logged = [e for e in task.events if e.phase.endswith(": moved")]
    assert len(logged) == len(moved)


def test_a_site_beside_a_placed_part_fails_and_the_placed_part_is_touched_and_moved():
    s = scenario.load(DEMO, {"sensors.ideal": True, "task.parts": [{"slot": "0_0", "site": "a"}, {"slot": "0_1", "site": "b"}]})
    a = s.task.sites[0]
    sites = [a, dataclasses.replace(s.task.sites[1], x_m=a.x_m + 2e-4, y_m=a.y_m)] + list(s.task.sites[2:])
    s = dataclasses.replace(s, task=dataclasses.replace(s.task, sites=type(s.task.sites)(sites)))
    sim, task, res = _run(s)
    first, second = res["parts"]
    assert not second["success"]
    assert "touched part 0_0 (on site a, not in play)" in second["failure_reason"]
    assert "the part in play" in second["failure_reason"] or "finger_" in second["failure_reason"]
    assert first["disturbed_by"] and first["moved_after_place_m"] > 0.0
    entry = task.obstacles.resting["0_0"]
    assert entry.moved
    # Its result is where it now lies.
    assert first["placement_error_x_m"] == pytest.approx(entry.pose[0] - a.x_m, abs=1e-15)


@pytest.mark.xdist_group("pick_and_place_ideal")  # the demo's ideal-sensor run, shared with test_pick_and_place.py
def test_the_demo_places_every_part_with_no_resting_part_touched(run_scenario):
    """Read from the run's outputs: every obstacle body's two monitors (the tool, the part in play) carried
    no force in the whole run, so no resting part was touched (and an untouched one is not moved: its
    pose stays the stored one), and no placed part's result says it was disturbed."""
    import json

    r = run_scenario(DEMO, **{"sensors.ideal": True})
    res = json.loads((r.out_dir / "metrics.json").read_text())
    assert res["summary"]["successes"] == 4
    monitors = {k: c for k, c in res["contacts"].items() if k.startswith("obstacle_")}
    assert len(monitors) >= 2 and all(c["max_force_n"] == 0.0 and c["first_contact_s"] is None
                                      for c in monitors.values()), monitors
    assert all("disturbed_by" not in p for p in res["parts"])
