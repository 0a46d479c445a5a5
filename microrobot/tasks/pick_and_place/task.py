"""Pick-and-place: the task that moves micro-parts from the tray to sites on the process wafer.

A task file ([task] with kind = "pick_and_place", params.py) lists the sites on the process wafer,
which tray slot goes to which site, and the cycle of phases every part goes through (phases.py).
Each phase ends on a condition the kernel detects at the exact step (a time, a force threshold) and
has a timeout. A part whose phase times out or fails is marked failed with the reason, the gripper
is cleared, and the run goes on to the next part.

What is physical and what is not. The fingers hold the part by MuJoCo's contact forces and friction
alone: there is no weld, so a part slips when the friction the fingers can give is less than what
the motion demands. The part in play is a free body (tasks/part.py); parts not in play (in the
tray, or placed and released) are not simulated: the task keeps their poses in the chuck frame and
they ride the chuck. That is exact as long as nothing touches them (the fingers' footprint is
checked against the neighbouring slots) and the chuck's acceleration stays below what friction
holds (mu*g; checked at load).
"""
from __future__ import annotations

import math

from microrobot.control.trajectory import set_hold
from microrobot.kernel.loop import STOP_BODY_OUTSIDE, STOP_CONTACT_ABOVE
from microrobot.plant.model import CHUCK_TOP_Z, finger_reach, part_slot, tip_reach, tray_parts
from microrobot.schema.params import ScenarioError
from microrobot.tasks import skills
from microrobot.tasks.base import PhaseFailed, Stop, Task
from microrobot.tasks.kinematics import ChuckKinematics
from microrobot.tasks.part import HandledPart
from microrobot.tasks.pick_and_place.phases import PHASES, PickContext
from microrobot.tasks.pick_and_place.results import PartResult, parts_table, summary


class PickAndPlaceTask(Task):
    """Runs the cycle of phases for every part (see module doc)."""

    def __init__(self, scenario, sim):
        super().__init__(scenario, sim)
        p, lay = scenario.task, scenario.layout
        self.p = p
        z_axis = lay.force_axis()
        if z_axis is None:
            raise ScenarioError("<task>", "force.axis", "one linear stage along the tool's approach")
        grip = lay.gripper_axis
        kin = ChuckKinematics(sim)
        self.part = HandledPart(sim, kin)
        self.ctx = PickContext(
            sim=sim, layout=lay, kin=kin, move_tolerance_m=p.move_tolerance_m, move_tolerance_rad=p.move_tolerance_rad,
            move_timeout_s=p.move_timeout_s, p=p, part=self.part, z_axis=z_axis, grip=grip,
            lateral=[n for n in sim.axis_names if n not in (grip, z_axis)], direction=lay.pressing_direction(z_axis),
            z_wafer=CHUCK_TOP_Z + lay.wafer.thickness_m, size=lay.parts.size_m,
            # The tool below its tip's lowest point: the finger ends (a backstop tip is above them).
            finger_depth=max(0.0, finger_reach(lay) - tip_reach(lay) - lay.tool.tip_radius_m), task=self)
        self.parts = [PartResult(slot=j.slot, site=j.site) for j in p.parts]
        self.sites = {site.name: site for site in p.sites}
        self._job = -1
        self._gen = None
        self._recovering = False
        self._cycle_start = 0.0
        self.done = False

    # --- the interface the runner drives ---------------------------------------------------

    @property
    def parts_total(self) -> int:
        return len(self.parts)

    @property
    def parts_done(self) -> int:
        """Parts finished (placed or failed): the run's progress."""
        return min(self._job, len(self.parts))

    def start(self, sim) -> None:
        for name in sim.axis_names:
            set_hold(sim.axis(name)["control"]["reference"], sim.position(name))
        self._next_job(sim, "start")

    def on_event(self, sim) -> None:
        stop = sim.fired_stop
        if stop.guard:
            self._fail(sim, stop.reason.format(t=sim.time_s, pos=self.part.world_text(sim.data)))
            return
        self._resume(sim, stop)

    def initial_parts(self) -> list:
        """(slot name, pose (x, y, z, yaw) in the chuck frame) of every part on the tray at the start."""
        return tray_parts(self.scenario.layout)

    def results(self, t_end_s: float) -> dict:
        return {"parts": [r.as_dict() for r in self.parts], "summary": summary(self.parts, t_end_s)}

    def table(self, results: dict) -> str:
        return parts_table(results["parts"], results["summary"])

    # --- driving the phase generators -------------------------------------------------------

    def _next_job(self, sim, reason: str) -> None:
        self._job += 1
        if self._job >= len(self.parts):
            self.log(sim.time_s, "task done", reason)
            self.done = True
            sim.run[0]["end_step"] = sim.step_index  # nothing left to do: end the run here
            sim.set_stops([])
            return
        self._cycle_start = sim.time_s
        self._recovering = False
        self._gen = self._cycle(sim, self._job)
        self._resume(sim, None)

    def _resume(self, sim, stop) -> None:
        try:
            stops = self._gen.send(stop) if stop is not None else next(self._gen)
        except StopIteration:
            if self._recovering:
                self._next_job(sim, "gripper cleared")
            else:
                self._finish(sim)
            return
        except PhaseFailed as exc:
            if self._recovering:  # clearing the gripper failed too: go on regardless
                self._next_job(sim, f"gripper not cleared: {exc}")
            else:
                self._fail(sim, str(exc))
            return
        sim.set_stops(list(stops) + self._guards(sim))

    def _guards(self, sim) -> list:
        """Conditions watched in every phase: the part leaving the workspace, and the phase's crashes."""
        out = []
        if self.part.active:
            out.append(Stop(STOP_BODY_OUTSIDE, index=self.part.qpos_adr, guard=True,
                            reason="the part left the workspace at t = {t:.4g} s, at {pos}"))
        phase = self.ctx.phase
        limit = self.p.collision_limit_n
        for name in (PHASES[phase].guards if phase in PHASES else ()):
            out.append(Stop(STOP_CONTACT_ABOVE, index=sim.monitor_names.index(name), value=limit, guard=True,
                            reason=f"collision: {name} contact above {limit:g} N in the {phase} phase at "
                                   f"t = {{t:.4g}} s"))
        return out

    def _finish(self, sim) -> None:
        p, r = self.p, self.parts[self._job]
        r.cycle_time_s = sim.time_s - self._cycle_start
        e = (r.placement_error_x_m, r.placement_error_y_m, r.placement_error_theta_rad)
        r.success = abs(e[0]) <= p.tolerance_m and abs(e[1]) <= p.tolerance_m and abs(e[2]) <= p.tolerance_rad
        if not r.success:
            r.failure_reason = (f"placed off its site by x {e[0] * 1e6:.3g} um, y {e[1] * 1e6:.3g} um, theta "
                                f"{e[2] * 1e3:.3g} mrad (tolerance {p.tolerance_m * 1e6:g} um, "
                                f"{p.tolerance_rad * 1e3:g} mrad)")
            pre = (r.pre_release_error_x_m, r.pre_release_error_y_m)
            if pre[0] is not None and max(abs(pre[0]), abs(pre[1])) <= p.tolerance_m:
                r.failure_reason = "release: the fingers dragged the part: " + r.failure_reason + \
                    f"; before the release it was within x {pre[0] * 1e6:.3g} um, y {pre[1] * 1e6:.3g} um"
        self.log(sim.time_s, f"part {self._job + 1} ({r.slot} -> {r.site}): " + ("placed" if r.success else "failed"),
                 "retract done" if r.success else r.failure_reason)
        self._next_job(sim, "part done")

    def _fail(self, sim, reason: str) -> None:
        r = self.parts[self._job]
        r.success, r.failure_reason = False, reason
        r.cycle_time_s = sim.time_s - self._cycle_start
        if r.max_grip_force_n is None:
            r.max_grip_force_n = self.part.peak_force(sim, "part_finger_left")
        self.log(sim.time_s, f"part {self._job + 1} ({r.slot} -> {r.site}): failed", reason)
        self._recovering = True
        self._gen = self._recover()
        self._resume(sim, None)

    def _recover(self):
        """Clear the gripper: the part (if any) is taken away, the fingers open, Z goes up."""
        ctx, sim = self.ctx, self.ctx.sim
        ctx.phase = "recover"
        if self.part.active:
            self.park(ctx)
        sim.set_mode(ctx.z_axis, "motion")
        sim.set_mode(ctx.grip, "motion")
        yield from skills.move_axes(ctx, {ctx.grip: ctx.layout.axes[ctx.grip].home,
                                          ctx.z_axis: ctx.z_for_height(self.p.travel_height_m)}, check=False)

    # --- one part's cycle -----------------------------------------------------------------

    def _cycle(self, sim, k: int):
        ctx, job = self.ctx, self.p.parts[k]
        i, j = (int(v) for v in job.slot.split("_"))
        ctx.job, ctx.index, ctx.result, ctx.site = job, k, self.parts[k], self.sites[job.site]
        ctx.slot_xy = part_slot(ctx.layout, i, j)
        ctx.grasped = False
        for name in self.p.phases:
            ctx.phase = name
            self.log(sim.time_s, f"part {k + 1} ({job.slot} -> {job.site}): {name}", "")
            yield from PHASES[name].run(ctx)
        if ctx.result.placement_error_x_m is None:  # the cycle had no retract: measure where the part is now
            self.measure(ctx)

    # --- the handled part ------------------------------------------------------------------

    def park(self, ctx) -> None:
        self.part.park(ctx.sim)
        ctx.holding = False

    def measure(self, ctx) -> None:
        """The part against its site: the placement errors, its final pose for the recorder."""
        r, site, sim = ctx.result, ctx.site, ctx.sim
        x, y, z, yaw = self.part.pose(sim.data)
        r.placement_error_x_m = float(x - site.x_m)
        r.placement_error_y_m = float(y - site.y_m)
        # A cube looks the same every quarter turn: the error is to the nearest equivalent orientation.
        r.placement_error_theta_rad = float(math.remainder(yaw - site.theta_rad, math.pi / 2))
        r.final_pose = (float(x), float(y), float(z), float(yaw))
        self.part_updates.append((sim.time_s, r.slot, r.final_pose))
        if r.max_grip_force_n is None:
            r.max_grip_force_n = self.part.peak_force(sim, "part_finger_left")
