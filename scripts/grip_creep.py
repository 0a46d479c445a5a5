"""The creep of a held part with the stages still (issue 19 item 2): pick_and_place_gantry's first part
is approached, grasped and lifted by the task as in the demo (its compliant gripper under grip-force
control at the demo's grip force), then the run stops issuing phases: every stage holds its position,
the gripper keeps regulating the grip force, and the part's position relative to the left fingertip is
sampled for `--hold` seconds. The creep is the slope of a straight-line fit after `--settle` seconds.

usage: PYTHONPATH=$PWD python scripts/grip_creep.py [--set KEY=VALUE ...] [--hold 1.0] [--settle 0.2]
prints: creep z (the part sliding down the fingers), x, y [nm/s], the grip force, wall time per step.
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from microrobot.kernel.loop import END, EVENT
from microrobot.kernel.sim import Simulation
from microrobot.schema import scenario
from microrobot.tasks.registry import make_task


def held_part(sets: dict, scenario_name: str = "pick_and_place_gantry"):
    """A Simulation and its task, stopped just after the first part's lift (the part in the fingers)."""
    s = scenario.load(scenario_name, {"task.parts": [{"slot": "0_0", "site": "a"}], **sets})
    sim = Simulation(s)
    sim.load_kernel()
    task = make_task(sim.scenario, sim)
    rows = np.empty((200_000, len(sim.columns)))
    task.start(sim)
    while True:
        status = sim.run_until(rows, None, 200_000)
        if status == END:
            raise RuntimeError("the run ended before the lift")
        if status == EVENT:
            done_lift = task.ctx.phase == "lift"
            task.on_event(sim)
            if done_lift and task.ctx.phase != "lift":
                return sim, task


def creep(sim, task, hold_s: float, settle_s: float, samples: int = 200) -> dict:
    """Hold still (no stops: stages at their references, grip force regulated) and fit the part's motion
    relative to the left fingertip [m/s]."""
    m, d = sim.model, sim.data
    tip = m.body("fingertip_left").id if "fingertip_left" in [m.body(i).name for i in range(m.nbody)] \
        else m.body("finger_left").id
    part = task.part.body
    sim.set_stops([])
    rows = np.empty((200_000, len(sim.columns)))
    n = int(round(hold_s / sim.scenario.dt_s / samples))
    t, rel = [], []
    wall = time.perf_counter()
    for _ in range(samples):
        sim.run_until(rows, None, n)
        t.append(sim.time_s)
        rel.append(d.xpos[part] - d.xpos[tip])
    wall = time.perf_counter() - wall
    t, rel = np.array(t), np.array(rel)
    keep = t >= t[0] + settle_s
    slope = [float(np.polyfit(t[keep], rel[keep, k], 1)[0]) for k in range(3)]
    grip = float(sim.contacts[sim.monitor_names.index("part_finger_left")]["force_n"])
    return {"creep_x_nm_per_s": slope[0] * 1e9, "creep_y_nm_per_s": slope[1] * 1e9,
            "creep_z_nm_per_s": slope[2] * 1e9, "moved_z_nm": float(rel[-1, 2] - rel[keep][0, 2]) * 1e9,
            "fit_s": float(t[-1] - t[keep][0]), "grip_force_n": grip,
            "wall_us_per_step": wall / (samples * n) * 1e6}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", action="append", default=[], help="KEY=VALUE (TOML value), as microrobot run --set")
    ap.add_argument("--hold", type=float, default=1.0)
    ap.add_argument("--settle", type=float, default=0.2)
    ap.add_argument("--scenario", default="pick_and_place_gantry")
    a = ap.parse_args()
    import tomllib
    sets = {k: tomllib.loads(f"v = {v}")["v"] for k, v in (x.split("=", 1) for x in a.set)}
    sim, task = held_part(sets, a.scenario)
    print(json.dumps({"sets": sets, **creep(sim, task, a.hold, a.settle)}, indent=1))


if __name__ == "__main__":
    main()
