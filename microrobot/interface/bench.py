"""`microrobot bench`: cost of the full per-step loop against bare mj_step.

For each model, in one process and on the same compiled model and time step:
  us_per_step      the kernel a run uses (friction, ripple, controllers, sensors,
                   monitors, injection into qfrc_applied/ctrl, a time-series row
                   every record.every_n_steps), per physics step, with the scenario's
                   task handling its phase events;
  bare_mj_step_us  mujoco.mj_step(model, data, nstep=N): MuJoCo's own C loop with
                   nothing else, per step, continuing from the state the loop has
                   just reached (same contacts, same awake bodies) with its last
                   forces and currents held;
  ratio            the median over repeats of us_per_step / bare_mj_step_us, each
                   pair timed back to back (loop, then bare), so that a machine
                   whose load changes during the bench still gives a fair ratio;
  real_time_factor simulated time per wall time of the loop at the scenario's dt.
us_per_step and bare_mj_step_us are medians over the repeats, after a warm-up
that compiles the loop.

The pick-and-place models time one part's cycle instead (each repeat from a fresh simulation: the
cycle ends, and with it the run, after ~2.2 s): the demo's tray as `--parts N` sets it (N = 1: the
slot alone) and one job from its middle slot to site a, the first `steps` steps of the cycle (at most
the cycle; default 100000 = 2 s at the demo's dt). The resting parts near the tool are MuJoCo bodies
(world/obstacles.py): obstacle_bodies says how many the model has, obstacles_awake_max how many were
physical at once, obstacle_updates how often the task looked at the resting parts again (its O(N) work: at phase events and when the tool has moved). bare_mj_step_us
and ratio are null for them: the cycle's states change from phase to phase, so no bare run does the same
work; compare us_per_step at N parts with N = 1 (same dt, same job).
"""
from __future__ import annotations

import statistics
import time

import mujoco
import numpy as np
from tqdm import tqdm

from microrobot.schema import scenario as scenario_mod
from microrobot.kernel.loop import EVENT
from microrobot.kernel.sim import Simulation
from microrobot.tasks.registry import make_task

# Model name -> the shipped scenario whose set-up is benchmarked.
BENCH_SCENARIOS = {"single_stage": "openloop_ripple", "robot": "robot_touchdown_gantry",
                   "robot_wafer_stage": "robot_touchdown_wafer_stage", "pick_and_place": "pick_and_place_gantry",
                   "pick_and_place_wafer_stage": "pick_and_place_wafer_stage"}
CYCLE_MODELS = ("pick_and_place", "pick_and_place_wafer_stage")
CYCLE_STEPS = 100_000  # the pick-and-place models' default: 2 s of the ~2.2 s cycle


def _loop(sim: Simulation, task, steps: int, rows: np.ndarray) -> None:
    """Take `steps` steps through the kernel, the task handling its events, rows reused."""
    end = sim.step_index + steps
    while sim.step_index < end:
        if sim.run_until(rows, None, end - sim.step_index) == EVENT:
            task.on_event(sim)


def parts_grid(n: int) -> dict:
    """--set overrides for n parts on the tray: the squarest grid of rows x cols = n."""
    rows = max(r for r in range(1, int(n ** 0.5) + 1) if n % r == 0) if n else 0
    return {"layout.parts.rows": rows, "layout.parts.cols": n // rows if n else 0}


def cycle_overrides(parts: int | None) -> dict:
    """--set overrides for the pick-and-place bench: n parts on the tray and one job from its middle slot."""
    if parts is None:
        return {}
    if parts < 1:
        raise ValueError("the pick-and-place models need --parts >= 1")
    grid = parts_grid(parts)
    middle = f"{(grid['layout.parts.rows'] - 1) // 2}_{(grid['layout.parts.cols'] - 1) // 2}"
    return {**grid, "task.parts": [{"slot": middle, "site": "a"}]}


def bench_cycle(name: str, steps: int = CYCLE_STEPS, repeats: int = 7, parts: int | None = None,
                overrides: dict | None = None) -> dict:
    """The pick-and-place bench (module doc); overrides: --set values on top."""
    if steps < 1 or repeats < 1:
        raise ValueError("steps and repeats must be >= 1")
    overrides = {**cycle_overrides(parts), "stepping.adaptive": False, **(overrides or {})}
    s = scenario_mod.load(BENCH_SCENARIOS[name], overrides)
    loop_s, awake, events, taken = [], 0, 0, steps
    for _ in tqdm(range(repeats + 1), desc=f"bench {name}", unit="cycle", disable=None, leave=False, delay=1.0):
        sim = Simulation(s)
        task = make_task(sim.scenario, sim)
        counted = _count_awake(task)
        task.start(sim)
        rows = np.empty((steps // s.record.every_n_steps + 2, len(sim.columns)))
        sim.load_kernel()
        t0 = time.perf_counter()
        while sim.step_index < steps and not task.done:
            if sim.run_until(rows, None, steps - sim.step_index) == EVENT:
                task.on_event(sim)
        t1 = time.perf_counter()
        n = sim.step_index
        if _ == 0:  # the first: numba's cache loaded, MuJoCo warmed
            continue
        loop_s.append((t1 - t0) / n)
        awake, events, taken = max(awake, counted["awake"]), counted["events"], n
    us_loop = statistics.median(loop_s) * 1e6
    return {"model": name, "parts": s.layout.parts.rows * s.layout.parts.cols, "dt_s": s.dt_s, "steps": taken,
            "us_per_step": round(us_loop, 4), "bare_mj_step_us": None, "ratio": None,
            "real_time_factor": round(s.dt_s / (us_loop * 1e-6), 4),
            "obstacle_bodies": len(task.obstacles.bodies) if task.obstacles is not None else 0,
            "obstacles_awake_max": awake, "obstacle_updates": events}


def _count_awake(task) -> dict:
    """Counts, while the task runs, the obstacle bodies awake at once and the tool-moved events."""
    out = {"awake": 0, "events": 0}
    ob = task.obstacles
    if ob is None:
        return out
    update = ob.update

    def counting(sim, recovering=False):
        stops = update(sim, recovering)
        out["awake"] = max(out["awake"], len(ob.physical))
        out["events"] += 1
        return stops

    ob.update = counting
    return out


def bench_model(name: str, steps: int = 200_000, repeats: int = 7, parts: int | None = None,
                overrides: dict | None = None) -> dict:
    if name in CYCLE_MODELS:
        return bench_cycle(name, steps if steps != 200_000 else CYCLE_STEPS, repeats, parts, overrides)
    if steps < 1 or repeats < 1:
        raise ValueError("steps and repeats must be >= 1")
    # Fixed stepping: the bench measures the cost of one physics step against bare mj_step (adaptive
    # stepping changes how many steps a run takes, not what one costs).
    s = scenario_mod.load(BENCH_SCENARIOS[name], {**(parts_grid(parts) if parts is not None else {}),
                                                  "stepping.adaptive": False, **(overrides or {})})
    sim = Simulation(s)
    s = sim.scenario  # tuned
    sim.run[0]["end_step"] = np.iinfo(np.int64).max  # the bench runs past the scenario's duration
    task = make_task(s, sim)
    task.start(sim)
    rows = np.empty((steps // s.record.every_n_steps + 2, len(sim.columns)))
    _loop(sim, task, 1000, rows)  # compile / load the cached loop

    m = sim.model
    bare = mujoco.MjData(m)
    loop_s, bare_s, ratios = [], [], []
    for _ in tqdm(range(repeats), desc=f"bench {name}", unit="timing", disable=None, leave=False, delay=1.0):
        t0 = time.perf_counter()
        _loop(sim, task, steps, rows)
        t1 = time.perf_counter()
        mujoco.mj_copyData(bare, m, sim.data)  # where the loop is now, its forces held
        t2 = time.perf_counter()
        mujoco.mj_step(m, bare, nstep=steps)
        t3 = time.perf_counter()
        loop_s.append(t1 - t0)
        bare_s.append(t3 - t2)
        ratios.append((t1 - t0) / (t3 - t2))
    us_loop = statistics.median(loop_s) / steps * 1e6
    us_bare = statistics.median(bare_s) / steps * 1e6
    n_parts = s.layout.parts.rows * s.layout.parts.cols
    return {"model": name, "parts": n_parts, "dt_s": s.dt_s, "steps": steps, "us_per_step": round(us_loop, 4),
            "bare_mj_step_us": round(us_bare, 4), "ratio": round(statistics.median(ratios), 4),
            "real_time_factor": round(s.dt_s / (us_loop * 1e-6), 4)}
