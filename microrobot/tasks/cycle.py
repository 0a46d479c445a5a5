"""The per-part cycle driver every part-handling kind shares (pick_and_place, insertion).

A PartCycleTask runs, for every [[task.parts]] job in order, one generator: the kind's registered
phases (tasks/base.py Phase) named by its cycle, each logged as "NOUN k (SLOT -> SITE): PHASE" as it
begins. Stops the phases yield reach the kernel together with the guards watched in every phase: the
part in play leaving the workspace, and the contact monitors the phase names (its guards) above the
task's collision limit. A phase that raises PhaseFailed, or a guard that fires, fails the part with
the reason; the gripper is then cleared (recover: the part taken away, the fingers open, Z up to the
travel height) and the next part begins. A cycle that ends is judged by the kind (judge).

What a kind adds: its context class (the phases' blackboard, a PartContext), its phases, the cycle,
its result class, its scorer (results.py: what it measures of the truth, and when), and the hooks
begin_cycle, end_cycle, judge, on_fail, clear_axes.

Who knows what. The phases command the robot and decide from its observations only (ctx.robot:
encoders, force sensors, camera images, the nominal model at the encoders: robot/interface.py). Every Z
target is a height above the wafer in the nominal model, so what the robot cannot sense (a drift, a
stage's geometric error) shows at the part: the travel height and the stand-offs keep margins that
cover it, and every surface is found by touch (the guarded descents). The world (ctx.world,
world/cell.py) puts the part in play where it truly rests and watches the guards; the scorer
(ctx.score) reads the truth at the moments the phases name, for the results only.
"""
from __future__ import annotations

import dataclasses

from microrobot.kernel.loop import STOP_TOOL_MOVED
from microrobot.plant.model import finger_reach, part_slot, tip_reach
from microrobot.plant.structure import CHUCK_TOP_Z
from microrobot.robot.interface import Robot
from microrobot.schema.params import ScenarioError
from microrobot.tasks import skills
from microrobot.tasks.base import PhaseFailed, Task
from microrobot.world.cell import LIFT_OFF, PartWorld

TOOL, GRIP = "tool", "grip"  # force sensors (Robot.sensor_names)
TRAVEL_GUARDS = ("tip_wafer", "finger_left", "finger_right")  # no contact above the limit while travelling
# After the lift, the robot knows it carries the part if the grip sensor still reads at least this fraction of
# the grip force and the fingers (the gripper's encoder) have not closed more than CARRY_CLOSING_M past the
# part's half width: an empty gripper under force control closes on nothing and feels nothing.
CARRY_FORCE_FRACTION = 0.5
CARRY_CLOSING_M = 5e-6


@dataclasses.dataclass
class PartContext(skills.Context):
    """One part's cycle: the task's parameters and geometry, its job and result; the world and the scorer."""

    p: object = None  # the kind's [task] params
    world: object = None  # world/cell.py PartWorld (the part in play, where it truly rests)
    score: object = None  # the kind's scorer (results.py): reads the truth for the results
    z_axis: str = ""
    grip: str = ""
    lateral: list = dataclasses.field(default_factory=list)
    direction: float = 1.0  # the Z axis moves the tip along the approach by this sign
    z_wafer: float = 0.0  # wafer and tray top, chuck frame
    size: float = 0.0  # the part's edge (its width across the fingers)
    height: float = 0.0  # how far a held part hangs below the tip (pick-and-place: its edge)
    finger_depth: float = 0.0  # the finger ends below the tip's lowest point
    holding: bool = False
    grasped: bool = False
    job: object = None  # PartParams
    index: int = 0
    result: object = None  # the kind's per-part result
    site: object = None  # SiteParams
    slot_xy: tuple = (0.0, 0.0)
    moved_pose: tuple | None = None  # world: where the part rests if something moved it on the tray (x, y, z, yaw)
    task: object = None  # the PartCycleTask (its part log)

    def z_for_height(self, height: float, below_tip: bool = True) -> float:
        """The Z axis position that puts the tool's lowest point `height` above the wafer top, in the
        nominal model at the encoder readings. below_tip: the finger ends and a held part count as the
        lowest point (lateral moves)."""
        depth = (max(self.finger_depth, self.height) if self.holding else self.finger_depth) if below_tip else 0.0
        lowest_now = self.robot.tip_height() - depth
        dz = (self.z_wafer + height) - lowest_now
        # A linear stage along the approach moves the tip by its own displacement (times the sign).
        return self.robot.encoder(self.z_axis) - self.direction * dz

    def move_over(self, xy, yaw):
        """Up to the travel height, then over chuck point xy at tool yaw `yaw` (None: keep it)."""
        yield from skills.move_over(self, self.z_axis, self.z_for_height(self.p.travel_height_m), self.lateral, xy, yaw)

    def up_to_travel(self):
        self.robot.set_mode(self.z_axis, "motion")
        yield from skills.move_axes(self, {self.z_axis: self.z_for_height(self.p.travel_height_m)})


def lift(ctx: PartContext, noun: str = "part"):
    """Z up to the travel height, the part in the fingers: the robot checks it came along by its grip
    sensor and the gripper's encoder (CARRY_FORCE_FRACTION, CARRY_CLOSING_M)."""
    yield from ctx.up_to_travel()
    robot = ctx.robot
    force = ctx.job.grip_force_n or ctx.p.grasp.grip_force_n
    grip, opening = robot.force(GRIP), robot.gripper_opening()
    if grip < CARRY_FORCE_FRACTION * force or opening < ctx.size / 2 - CARRY_CLOSING_M:
        raise PhaseFailed(f"lift: the {noun} was not carried (the grip sensor reads {grip * 1e6:.3g} uN of the "
                          f"{force * 1e6:.3g} uN grip, the fingers {opening * 1e6:.4g} um from the centre against "
                          f"the {noun}'s half width {ctx.size / 2 * 1e6:.4g} um)")


def grasp(ctx: PartContext):
    """The fingers close fast to a small gap, at constant speed until the fingertips feel the part, then
    under force control (closing presses the part) to the job's grip force (else task.grasp's)."""
    g = ctx.p.grasp
    force = ctx.job.grip_force_n or g.grip_force_n
    yield from skills.grasp(ctx, ctx.grip, GRIP, ctx.size / 2 + g.gap_m, g.close_speed_m_per_s, force,
                            min(0.5 * force, ctx.p.approach.contact_threshold_n), g.settle_s, g.timeout_s)
    ctx.holding = True
    ctx.grasped = True


class PartCycleTask(Task):
    """Runs the cycle of phases for every part (module doc). Subclasses set the class attributes and
    override the hooks; __init__ takes the context's kind-specific fields."""

    context: type = PartContext
    phases: dict = {}  # name -> Phase: the kind's registered phases
    cycle: tuple = ()  # the phase names every part goes through (an instance may set its own)
    result: type = None  # (slot=, site=) -> the kind's per-part result
    scorer: type = None  # (world, scenario) -> the kind's scorer (results.py)
    noun: str = "part"  # the event log's word for a part
    done_word: str = "placed"  # and for a part whose cycle succeeded
    # Contact monitors, besides the part's own (tray, wafer), that carry the part where the task works it
    # (insertion: the hole plate): while one touches it, it is not carried (world/cell.py's noslip).
    part_supports: tuple[str, ...] = ()
    left: str = "the part left the workspace at t = {t:.4g} s, at {pos}"

    def __init__(self, scenario, sim, height: float | None = None, **fields):
        super().__init__(scenario, sim)
        p, lay = scenario.task, scenario.layout
        self.p = p
        z_axis = lay.force_axis()
        if z_axis is None:
            raise ScenarioError("<task>", "force.axis", "one linear stage along the tool's approach")
        grip = lay.gripper_axis
        self.robot = Robot(sim, lay)
        self.world = PartWorld(sim, self.part_updates, supports=self.part_supports)
        self.part = self.world.part
        self.ctx = self.context(
            robot=self.robot, layout=lay, move_tolerance_m=p.move_tolerance_m, move_tolerance_rad=p.move_tolerance_rad,
            move_timeout_s=p.move_timeout_s, p=p, world=self.world, z_axis=z_axis, grip=grip,
            lateral=[n for n in self.robot.axis_names if n not in (grip, z_axis)], direction=lay.pressing_direction(z_axis),
            z_wafer=CHUCK_TOP_Z + lay.wafer.thickness_m, size=lay.parts.size_m,
            height=lay.parts.size_m if height is None else height,
            # The tool below its tip's lowest point: the finger ends (a backstop tip is above them).
            finger_depth=max(0.0, finger_reach(lay) - tip_reach(lay) - lay.tool.tip_radius_m), task=self, **fields)
        self.parts = [self.result(slot=j.slot, site=j.site) for j in p.parts]
        self.sites = {site.name: site for site in p.sites}
        self.ctx.score = self.scorer(self.world, scenario)
        self._job = -1
        self._gen = None
        self._phase_stops = []  # the current phase's own stops (re-armed with fresh guards after a tool move)
        self._recovering = False
        self._cycle_start = 0.0
        self.done = False

    @property
    def obstacles(self):
        """world/obstacles.py Obstacles, where the kind's model has them (the resting parts), else None."""
        return self.world.obstacles

    # --- the interface the runner drives ---------------------------------------------------

    @property
    def parts_total(self) -> int:
        return len(self.parts)

    @property
    def parts_done(self) -> int:
        """Parts finished (done or failed): the run's progress."""
        return min(self._job, len(self.parts))

    def start(self, sim) -> None:
        for name in self.robot.axis_names:
            self.robot.hold(name)
        self._next_job("start")

    def on_event(self, sim) -> None:
        stop = self.world.fired
        if stop.kind == STOP_TOOL_MOVED or stop.reason == LIFT_OFF:  # the world's own stops (world/): arm again
            self._arm()
            return
        if stop.guard:
            reason = self.world.guard_text(stop)
            if self._recovering:  # the cycle has failed already: what happens now is on the record only
                self.log(self.robot.time_s, "recover", reason)
                self._arm()
            else:
                self._fail(reason)
            return
        self._resume(stop)

    # --- the kind's hooks ------------------------------------------------------------------

    def begin_cycle(self, ctx) -> None:
        """Before the first phase of ctx.index's cycle (ctx.job, result, site, slot_xy are set)."""

    def end_cycle(self, ctx) -> None:
        """After its last phase."""

    def judge(self, r) -> None:
        """The cycle ended: set r.success (and r.failure_reason where it did not succeed)."""
        r.success = True

    def on_fail(self, r) -> None:
        """The part failed (r.failure_reason set): what the kind records of it."""

    def clear_axes(self) -> None:
        """Recovery: the Z axis and the gripper to motion control."""
        self.robot.set_mode(self.ctx.z_axis, "motion")
        self.robot.set_mode(self.ctx.grip, "motion")

    # --- driving the phase generators -------------------------------------------------------

    def _label(self, k: int) -> str:
        job = self.p.parts[k]
        return f"{self.noun} {k + 1} ({job.slot} -> {job.site})"

    def _next_job(self, reason: str) -> None:
        t = self.robot.time_s
        self._job += 1
        if self._job >= len(self.parts):
            if self.obstacles is not None:
                self.obstacles.finish()
            self.log(t, "task done", reason)
            self.done = True
            self.robot.end_run()  # nothing left to do: end the run here
            self.world.arm([])
            return
        self._cycle_start = t
        self._recovering = False
        self._gen = self._cycle(self._job)
        self._resume(None)

    def _resume(self, stop) -> None:
        try:
            stops = self._gen.send(stop) if stop is not None else next(self._gen)
        except StopIteration:
            if self._recovering:
                self._next_job("gripper cleared")
            else:
                self._finish()
            return
        except PhaseFailed as exc:
            if self._recovering:  # clearing the gripper failed too: go on regardless
                self._next_job(f"gripper not cleared: {exc}")
            else:
                self._fail(str(exc))
            return
        self._phase_stops = self.robot.check_stops(stops)
        self._arm()

    def _arm(self) -> None:
        self.world.arm(self._phase_stops + self._guards())

    def _guards(self) -> list:
        """Conditions watched in every phase (world/cell.py guards): the part leaving the workspace, the
        phase's crashes, the resting parts near the tool."""
        phase = self.ctx.phase
        monitors = self.phases[phase].guards if phase in self.phases else ()
        return self.world.guards(monitors, self.p.collision_limit_n, phase, self.left, self._recovering)

    def _finish(self) -> None:
        r = self.parts[self._job]
        r.cycle_time_s = self.robot.time_s - self._cycle_start
        self.judge(r)
        self.log(self.robot.time_s, f"{self._label(self._job)}: " + (self.done_word if r.success else "failed"),
                 "retract done" if r.success else r.failure_reason)
        self._next_job(f"{self.noun} done")

    def _fail(self, reason: str) -> None:
        r = self.parts[self._job]
        r.success, r.failure_reason = False, reason
        r.cycle_time_s = self.robot.time_s - self._cycle_start
        self.on_fail(r)
        self.log(self.robot.time_s, f"{self._label(self._job)}: failed", reason)
        self._recovering = True
        self._gen = self._recover()
        self._resume(None)

    def _recover(self):
        """Clear the gripper: the part (if any) is taken away, the fingers open, Z goes up."""
        ctx = self.ctx
        ctx.phase = "recover"
        if self.part.active:
            self.park(ctx)
        ctx.holding = False
        self.clear_axes()
        yield from skills.move_axes(ctx, {ctx.grip: ctx.layout.axes[ctx.grip].home,
                                          ctx.z_axis: ctx.z_for_height(self.p.travel_height_m)}, check=False)

    # --- one part's cycle -----------------------------------------------------------------

    def _cycle(self, k: int):
        ctx, job = self.ctx, self.p.parts[k]
        i, j = (int(v) for v in job.slot.split("_"))
        ctx.job, ctx.index, ctx.result, ctx.site = job, k, self.parts[k], self.sites[job.site]
        ctx.slot_xy = part_slot(ctx.layout, i, j)
        ctx.moved_pose = self.obstacles.take(job.slot) if self.obstacles is not None else None
        ctx.grasped = False
        self.begin_cycle(ctx)
        for name in self.cycle:
            phase = self.phases[name]
            if phase.when is not None and not phase.when(ctx):
                continue
            ctx.phase = name
            self.log(self.robot.time_s, f"{self._label(k)}: {name}", "")
            yield from phase.run(ctx)
        self.end_cycle(ctx)

    def park(self, ctx) -> None:
        """The part in play taken out of the simulation (it rests where it is, in the task's bookkeeping)."""
        self.world.park()
        ctx.holding = False
