"""Pick-and-place: the task that moves micro-parts from the tray to sites on the process wafer.

A task file ([task] with kind = "pick_and_place", params.py) lists the sites on the process wafer,
which tray slot goes to which site, and the cycle of phases every part goes through (phases.py).
Each phase ends on a condition the kernel detects at the exact step (a time, a force threshold) and
has a timeout. A part whose phase times out or fails is marked failed with the reason, the gripper
is cleared, and the run goes on to the next part (the driver: tasks/cycle.py).

What is physical and what is not. The fingers hold the part by MuJoCo's contact forces and friction
alone: there is no weld, so a part slips when the friction the fingers can give is less than what
the motion demands. The part in play is a free body (world/part.py). Parts not in play (in the tray,
or placed and released) are poses the task keeps in the chuck frame (they ride the chuck) while the
tool is far from them, and free bodies with their contacts while it is near (world/obstacles.py): a
finger, the tip or the part in play touching one fails the cycle with the names, the time and the
force, and the touched part moves as MuJoCo says (a placed one's result then says so: disturbed_by,
moved_after_place_m, and its error and success as it now lies). The load checks keep this from
happening in a valid task (the open fingers' footprint against the neighbouring slots, along and
across the opening, and the sites against each other: the part's diagonal plus the closed fingers'
reach, tasks/params.py); resting parts at rest on a chuck whose acceleration stays below what
friction holds (mu*g; checked at load) do not move.

MuJoCo's friction is regularized: a held part creeps down the fingers (~0.26 um/s at the demo's
200 uN per finger; scripts/grip_creep.py) and each part's slip_in_grip_m records what it slid while
carried. layout.parts.noslip_iterations (opt-in) turns on MuJoCo's noslip solver, which holds it to
< 1 nm/s and keeps the Coulomb slip threshold (tests/test_grip.py).
"""
from __future__ import annotations

import math

import numpy as np

from microrobot.plant.model import tray_parts
from microrobot.tasks.cycle import PartCycleTask
from microrobot.tasks.pick_and_place.phases import PHASES, PickContext
from microrobot.tasks.pick_and_place.results import LEFT_WAFER_M, PartResult, PickScorer, parts_table, place_at, summary


class PickAndPlaceTask(PartCycleTask):
    """Runs task.phases for every part (see module doc)."""

    context, phases, result, scorer = PickContext, PHASES, PartResult, PickScorer

    def __init__(self, scenario, sim):
        lay = scenario.layout
        # Where each part rests in its pocket: its own stream of sensors.seed (key 17; insertion's is 16).
        rng = np.random.default_rng([int(scenario.sensors.seed), 17])
        tol_m, tol_rad = lay.parts.pocket_tolerance_m, lay.parts.pocket_tolerance_rad
        pocket = [(*(rng.uniform(-tol_m, tol_m, 2) if tol_m > 0 else (0.0, 0.0)),
                   rng.uniform(-tol_rad, tol_rad) if tol_rad > 0 else 0.0) for _ in scenario.task.parts]
        pocket = [tuple(float(v) for v in o) for o in pocket]
        super().__init__(scenario, sim, pocket=pocket)
        if lay.camera.enabled:  # only then is the renderer imported (it needs an OpenGL platform)
            from microrobot.robot.camera import Camera
            self.ctx.camera = self.robot.camera = Camera(self.robot, sim, lay.camera, scenario.sensors,
                                                          f"scenario {scenario.name}")
        self.cycle = tuple(self.p.phases)
        if tol_m > 0 or tol_rad > 0:
            for r, o in zip(self.parts, pocket):
                r.pocket_offset_x_m, r.pocket_offset_y_m, r.pocket_offset_theta_rad = o
        if self.world.add_obstacles(self._on_moved):
            for name, pose in self.initial_parts():
                self.obstacles.add(name, pose, "on the tray")
            self._by_slot = {r.slot: r for r in self.parts}

    def initial_parts(self) -> list:
        """(slot name, pose (x, y, z, yaw) in the chuck frame) of every part on the tray at the start, each
        where it rests in its pocket."""
        offsets = {j.slot: self.ctx.pocket[k] for k, j in enumerate(self.p.parts)}
        out = []
        for name, (x, y, z, yaw) in tray_parts(self.scenario.layout):
            dx, dy, dyaw = offsets.get(name, (0.0, 0.0, 0.0))
            out.append((name, (x + dx, y + dy, z, yaw + dyaw)))
        return out

    def results(self, t_end_s: float) -> dict:
        if self.obstacles is not None:
            self.obstacles.finish()
        return {"parts": [r.as_dict() for r in self.parts], "summary": summary(self.parts, t_end_s)}

    def table(self, results: dict) -> str:
        return parts_table(results["parts"], results["summary"])

    # --- the cycle's hooks -----------------------------------------------------------------

    def begin_cycle(self, ctx) -> None:
        ctx.score.begin()
        ctx.seen_pose = None

    def end_cycle(self, ctx) -> None:
        if ctx.result.placement_error_x_m is None:  # the cycle had no retract: measure where the part is now
            self.measure(ctx)

    def judge(self, r) -> None:
        self.ctx.score.judge(r)

    def on_fail(self, r) -> None:
        self.ctx.score.max_grip(r)

    # --- the handled part ------------------------------------------------------------------

    def measure(self, ctx) -> None:
        """The scorer's measurement of the part against its site; its final pose for the recorder."""
        r = ctx.result
        ctx.score.measure(r, ctx.site, ctx.z_wafer)
        self.part_updates.append((ctx.robot.time_s, r.slot, r.final_pose))

    def leave_on_wafer(self, ctx) -> None:
        """World: the part stays where the retract left it (measured), out of play, a resting part there;
        one that went up with the gripper is taken away (the scorer fails it)."""
        r = ctx.result
        if self.obstacles is not None and not (r.lifted_m is not None and r.lifted_m > LEFT_WAFER_M):
            self.obstacles.add(ctx.job.slot, r.final_pose, f"on site {ctx.site.name}", r)
        self.park(ctx)

    def _on_moved(self, entry) -> None:
        """A resting part was touched or pushed (world/obstacles.py): a placed one is measured and judged
        again where it now lies; a tray part is picked from there."""
        t = self.robot.time_s
        r = entry.result if entry.result is not None else self._by_slot.get(entry.name)
        what = f"part {entry.name} ({entry.where})"
        if entry.pose is None:
            self.log(t, f"{what}: lost", "it left the workspace")
        else:
            self.log(t, f"{what}: moved", f"touched by {entry.touched}")
        if r is None:  # a tray part no job takes
            return
        r.disturbed_by = entry.touched
        if entry.result is None:  # still on the tray: its cycle starts from where it lies (take)
            return
        if entry.pose is None:
            r.success, r.failure_reason = False, f"disturbed after its placement ({entry.touched}): it left the workspace"
            return
        x0, y0 = r.final_pose[:2]
        r.moved_after_place_m = math.hypot(entry.pose[0] - x0, entry.pose[1] - y0) + (r.moved_after_place_m or 0.0)
        place_at(r, self.sites[r.site], entry.pose)
        self.judge(r)
        if not r.success:
            r.failure_reason = f"disturbed after its placement ({entry.touched}): " + r.failure_reason
