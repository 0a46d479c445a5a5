"""What the microscope camera costs per image (wall time of Camera.render: MuJoCo's offscreen render,
the pixel read-back and the supersampling average) and what locating the part in it costs, on this
machine's OpenGL platform, for a camera scenario, at its supersampling and at 1.

usage: PYTHONPATH=. python scripts/camera_cost.py [SCENARIO ...]   (default: both shipped camera scenarios)
"""
from __future__ import annotations

import statistics
import sys
import time

import mujoco

from microrobot.kernel.sim import Simulation
from microrobot.plant.model import part_slot
from microrobot.schema import scenario as scenario_mod
from microrobot.tasks import vision
from microrobot.tasks.registry import make_task

N = 10


def cost(name: str, supersampling: int | None) -> tuple[float, float, float]:
    s = scenario_mod.load(name, {} if supersampling is None else {"layout.camera.supersampling": supersampling})
    sim = Simulation(s)
    task = make_task(s, sim)
    ctx = task.ctx
    lay, d = s.layout, sim.data
    sx, sy = part_slot(lay, 0, 0)
    if lay.camera.mount == "tool":  # the camera over the slot, as the task brings it
        for axis, v in task.robot.solve(ctx.lateral, (sx - lay.camera.offset_x_m, sy - lay.camera.offset_y_m), 0.0,
                                        {}).items():
            d.qpos[sim.built.axis(axis).qpos_adr] = v
    task.part.activate(sim, (sx, sy, ctx.z_wafer + ctx.size / 2), 0.003)
    mujoco.mj_forward(sim.model, d)
    t0 = time.perf_counter()
    ctx.camera.render(d)  # the first: GL warm-up
    first = time.perf_counter() - t0
    render, locate = [], []
    for _ in range(N):
        t0 = time.perf_counter()
        image = ctx.camera.render(d)
        t1 = time.perf_counter()
        vision.locate(image)
        locate.append(time.perf_counter() - t1)
        render.append(t1 - t0)
    return first, statistics.median(render), statistics.median(locate)


for name in sys.argv[1:] or ["pick_and_place_gantry_camera", "pick_and_place_wafer_stage_camera"]:
    c = scenario_mod.load(name).layout.camera
    for ss in (None, 1):
        first, render, locate = cost(name, ss)
        print(f"{name}: {c.width_px} x {c.height_px} px, supersampling {c.supersampling if ss is None else ss}: "
              f"render {render * 1e3:.0f} ms per image (median of {N}; the first {first * 1e3:.0f} ms), "
              f"locate {locate * 1e3:.0f} ms")
