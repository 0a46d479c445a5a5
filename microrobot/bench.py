"""`microrobot bench`: cost of the full per-step loop against bare mj_step.

For each model, in one process and on the same compiled model and time step:
  us_per_step      the loop a run uses (friction, ripple, drive, sensing,
                   injection into qfrc_applied/ctrl, a time-series row every
                   record.every_n_steps), per physics step;
  bare_mj_step_us  mujoco.mj_step(model, data, nstep=N): MuJoCo's own C loop
                   with nothing else, per step, from the same start, each axis
                   held against gravity by a constant force;
  ratio            us_per_step / bare_mj_step_us;
  real_time_factor simulated time per wall time of the full loop at the scenario's dt.
Each is the best of several repeats, after a warm-up that compiles the loop.
"""
from __future__ import annotations

import time

import mujoco
import numpy as np

from microrobot import scenario as scenario_mod
from microrobot.sim import Simulation

# Model name -> the shipped scenario whose set-up is benchmarked.
BENCH_SCENARIOS = {"single_stage": "openloop_ripple", "robot": "robot_touchdown_gantry",
                   "robot_wafer_stage": "robot_touchdown_wafer_stage"}


def bench_model(name: str, steps: int = 200_000, repeats: int = 5) -> dict:
    s = scenario_mod.load(BENCH_SCENARIOS[name])
    sim = Simulation(s)
    buf = np.empty((sim.rows_for(steps) + 1, len(sim.columns)))
    sim.advance(1000, buf)  # compile / load the cached loop
    loop_best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        sim.advance(steps, buf)
        loop_best = min(loop_best, time.perf_counter() - t0)

    # The same model from the same start, parked: a constant force holds each axis
    # against gravity, so the robot stays where the loop's run starts (otherwise Z
    # would fall onto its end stop and the two timings would see different physics).
    bare = mujoco.MjData(sim.model)
    bare.qpos[:] = sim.model.qpos0
    bare.qpos[sim.built.axes.qpos_adr] = [p.home for p in sim.built.plants]
    mujoco.mj_forward(sim.model, bare)
    bare.qfrc_applied[sim.built.axes.dof_adr] = bare.qfrc_bias[sim.built.axes.dof_adr]
    mujoco.mj_step(sim.model, bare, nstep=1000)
    bare_best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        mujoco.mj_step(sim.model, bare, nstep=steps)
        bare_best = min(bare_best, time.perf_counter() - t0)

    us_loop = loop_best / steps * 1e6
    us_bare = bare_best / steps * 1e6
    return {"model": name, "dt_s": s.dt_s, "steps": steps, "us_per_step": round(us_loop, 4),
            "bare_mj_step_us": round(us_bare, 4), "ratio": round(us_loop / us_bare, 4),
            "real_time_factor": round(s.dt_s / (us_loop * 1e-6), 4)}
