"""Peg-in-hole insertion (task.kind = "insertion"): pins from the tray into the holes of a plate on the
process wafer (params.py: keys and the geometry; model.py: the plate and the pin-hole monitor).

Each pin goes through phases.CYCLE (phases.py: what each phase does), every step ending on a condition
the kernel detects at the exact step; the driver (tasks/cycle.py) fails a pin whose phase fails,
clears the gripper and goes on to the next. A pin succeeds when it is still in its hole, at
task.insert.depth_m, after the retract.
"""
from __future__ import annotations

import numpy as np

from microrobot.plant.model import tray_parts
from microrobot.tasks.cycle import PartCycleTask
from microrobot.tasks.insertion.model import plate_top
from microrobot.tasks.insertion.params import chamfer_depth
from microrobot.tasks.insertion.phases import CYCLE, PHASES, PinContext
from microrobot.tasks.insertion.results import PinResult, PinScorer, pins_table, summary


class InsertionTask(PartCycleTask):
    """Runs phases.CYCLE for every pin (module doc)."""

    context, phases, cycle, result, scorer = PinContext, PHASES, CYCLE, PinResult, PinScorer
    noun, done_word = "pin", "inserted"
    part_supports = ("pin_hole",)
    left = "the pin left the workspace at t = {t:.4g} s, at {pos}"

    def __init__(self, scenario, sim):
        p, lay = scenario.task, scenario.layout
        rng = np.random.default_rng([int(scenario.sensors.seed), 16])
        tol = lay.parts.pocket_tolerance_m
        pocket = [tuple(rng.uniform(-tol, tol, 2)) if tol > 0 else (0.0, 0.0) for _ in p.parts]
        top = plate_top(scenario)
        super().__init__(scenario, sim, height=lay.parts.height_m or lay.parts.size_m, plate_top=top,
                         plate_top_nominal=top, chamfer_depth=chamfer_depth(p.hole), pocket=pocket)

    def initial_parts(self) -> list:
        ctx, out = self.ctx, []
        for name, (x, y, z, yaw) in tray_parts(self.scenario.layout):
            k = next((i for i, j in enumerate(self.p.parts) if j.slot == name), None)
            dx, dy = ctx.pocket[k] if k is not None else (0.0, 0.0)
            out.append((name, (x + dx, y + dy, ctx.z_wafer + ctx.height / 2, yaw)))
        return out

    def results(self, t_end_s: float) -> dict:
        for k, r in enumerate(self.parts):
            if k >= max(self._job, 0) and not r.success and not r.failure_reason:
                r.failure_reason = (f"not finished: the run ended at t = {t_end_s:.4g} s (duration_s)"
                                    + (f" in the {self.ctx.phase} phase" if k == self._job else ""))
        return {"parts": [r.as_dict() for r in self.parts], "summary": summary(self.parts, t_end_s)}

    def table(self, results: dict) -> str:
        return pins_table(results["parts"], results["summary"])

    # --- the cycle's hooks -----------------------------------------------------------------

    def begin_cycle(self, ctx) -> None:
        ctx.score.begin()
        ctx.landed = ""

    def judge(self, r) -> None:
        r.success = bool(r.inserted)

    def on_fail(self, r) -> None:
        r.inserted = False
        self.ctx.score.forces(r)

    def clear_axes(self) -> None:
        ctx = self.ctx
        ctx.score.stop_counting()
        for n in [ctx.z_axis, ctx.grip] + ctx.lateral:
            self.robot.set_mode(n, "motion")
            self.robot.hold(n)
