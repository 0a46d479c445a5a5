"""Pick-and-place: the task that moves micro-parts from the tray to sites on the process wafer.

A task file (the scenario's `[task]` with kind = "pick_and_place") lists the sites
on the process wafer, which tray slot goes to which site, and the cycle of phases
every part goes through:

  move      jerk-limited, synchronized lateral move at a safe travel height (Z goes up
            first), to above the part or above its site
  approach  Z down under motion control to a stand-off above the part, then a guarded
            descent at constant speed until the force sensor feels the part's top
            against the backstop between the fingers, then force control holds a light
            seating force
  grasp     the fingers close under force control until the grip-force sensor reads the
            grip force
  lift      Z up to the travel height, the part in the fingers (checked: it came along)
  rotate    the rotary stage turns the part to the site's orientation
  place     Z down to a stand-off above the wafer, guarded descent to contact, then force
            control at the placement force for the dwell time
  release   the fingers open (strategy "press": Z presses harder while they open, so that
            the part-wafer friction holds the part against finger adhesion)
  retract   Z up to the travel height (checked: the part stayed on the wafer)

Each phase ends on a condition the kernel detects at the exact step (a time, a force
threshold) and has a timeout. A part whose phase times out or fails is marked failed
with the reason, the gripper is cleared, and the run goes on to the next part.

What is physical and what is not. The fingers hold the part by MuJoCo's contact
forces and friction alone: there is no weld, so a part slips when the friction the
fingers can give is less than what the motion demands. The part in play is a free
body; parts not in play (in the tray, or placed and released) are not simulated: the
task keeps their poses in the chuck frame and they ride the chuck. That is exact as
long as nothing touches them (the fingers' footprint is checked against the
neighbouring slots) and the chuck's acceleration stays below what friction holds
(mu*g; checked at load).
"""
from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

from microrobot.control.registry import FORCE, MOTION
from microrobot.control.trajectory import plan_move, set_hold, set_ramp, set_segment
from microrobot.kernel import STOP_BODY_OUTSIDE, STOP_CONTACT_ABOVE, STOP_SENSOR_ABOVE, STOP_SENSOR_BELOW, STOP_TIME
from microrobot.model import CHUCK_TOP_Z, PARK_POS_M, finger_reach, part_slot, tip_reach, tray_parts
from microrobot.params import ScenarioError, param, section

PHASES = ("move", "approach", "grasp", "lift", "rotate", "place", "release", "retract")
# The move to the site turns the part as it goes (a cycle with "rotate" after it turns it there instead).
DEFAULT_CYCLE = ["move", "approach", "grasp", "lift", "move", "place", "release", "retract"]
TOOL, GRIP = 0, 1  # force sensors (sim.sensor_names)
SETTLE_S = 0.01  # wait after a move before checking it, or before taring a sensor


# --- schema --------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class SiteParams:
    """A target site on the process wafer ([[task.sites]]), in the chuck frame (wafer centre at 0)."""

    name: str = param("", "-", "site name, referred to by [[task.parts]]")
    x_m: float = param(0.0, "m", "site x on the wafer")
    y_m: float = param(0.0, "m", "site y on the wafer")
    theta_rad: float = param(0.0, "rad", "orientation the part must have on the site")


@dataclasses.dataclass(frozen=True)
class JobParams:
    """One part to place ([[task.parts]]): where it is taken from and where it goes."""

    slot: str = param("0_0", "-", "tray slot ROW_COL the part is taken from")
    site: str = param("", "-", "the site it goes to")
    grip_force_n: float = param(0.0, "N", "this part's grip force (0: task.grasp.grip_force_n)", "nonnegative")


@dataclasses.dataclass(frozen=True)
class ApproachParams:
    """Coming down onto a surface: fast to a stand-off, then a guarded descent."""

    standoff_m: float = param(10e-6, "m", "gap left by the fast motion before the guarded descent", "positive")
    descent_speed_m_per_s: float = param(100e-6, "m/s", "speed of the guarded descent", "positive")
    contact_threshold_n: float = param(5e-6, "N", "force-sensor reading (tared) that means contact", "positive")
    seat_force_n: float = param(10e-6, "N", "pick: force the backstop rests on the part's top with", "positive")
    seat_s: float = param(0.03, "s", "pick: how long it rests there before gripping", "nonnegative")
    timeout_s: float = param(1.0, "s", "the phase fails after this", "positive")


@dataclasses.dataclass(frozen=True)
class GraspParams:
    grip_force_n: float = param(200e-6, "N", "grip force each finger presses the part with", "positive")
    gap_m: float = param(5e-6, "m", "the fingers close fast to this gap to the part", "positive")
    close_speed_m_per_s: float = param(50e-6, "m/s", "then at this speed until they touch it, then under force "
                                       "control", "positive")
    settle_s: float = param(0.03, "s", "hold once the grip force is reached", "nonnegative")
    timeout_s: float = param(0.5, "s", "the phase fails after this", "positive")


@dataclasses.dataclass(frozen=True)
class PlaceParams:
    force_n: float = param(50e-6, "N", "placement force (force control)", "positive")
    dwell_s: float = param(0.2, "s", "how long the placement force is held", "nonnegative")
    max_force_n: float = param(100e-6, "N", "peak part-wafer force above which the placement fails", "positive")
    timeout_s: float = param(1.5, "s", "the phase fails after this", "positive")


@dataclasses.dataclass(frozen=True)
class ReleaseParams:
    strategy: str = param("press", "-", "plain: open the fingers holding the placement force; press: press "
                          "harder while they open, so the wafer's friction holds the part against finger "
                          "adhesion", choices=("plain", "press"))
    press_force_n: float = param(80e-6, "N", "press: the force reached before, and held while, the fingers open",
                                 "positive")
    relax_force_n: float = param(1e-6, "N", "the grip force is lowered to this before the fingers open",
                                 "positive")
    timeout_s: float = param(0.5, "s", "the phase fails after this", "positive")


@dataclasses.dataclass(frozen=True)
class TaskParams:
    """What the robot does ([task]): the [[moves]] schedule, or pick-and-place."""

    kind: str = param("schedule", "-", "schedule: [[moves]] and force.start_s; pick_and_place: the cycle below",
                      choices=("schedule", "pick_and_place"))
    phases: list[str] = param(list(DEFAULT_CYCLE), "-", "pick_and_place: the phases every part goes through, in "
                              f"order (from {', '.join(PHASES)})")
    sites: list[SiteParams] = param([], "-", "pick_and_place: the sites on the process wafer ([[task.sites]])")
    parts: list[JobParams] = param([], "-", "pick_and_place: the parts, in order ([[task.parts]])")
    travel_height_m: float = param(1e-3, "m", "lateral moves: the tool's (or held part's) lowest point this far "
                                   "above the wafer", "positive")
    move_tolerance_m: float = param(1e-6, "m", "a move has arrived when every linear axis is this close", "positive")
    move_tolerance_rad: float = param(5e-6, "rad", "and every rotary axis this close", "positive")
    move_timeout_s: float = param(2.0, "s", "a move fails after this", "positive")
    tolerance_m: float = param(1e-6, "m", "a placed part succeeds within this of its site in x and y",
                               "positive")
    tolerance_rad: float = param(1e-3, "rad", "and within this of its orientation", "positive")
    backstop: str = param("always", "-", "always: the backstop touches the part throughout; pick: only until it "
                          "is gripped (afterwards the fingers' friction alone carries it)", choices=("always", "pick"))
    collision_limit_n: float = param(1e-3, "N", "a contact force above this where force control is off is a "
                                     "crash: the schedule's run fails (in open loop, under motion control, before "
                                     "force.start_s), a pick-and-place part fails (outside approach, grasp, place, "
                                     "release)", "positive")
    approach: ApproachParams = section(ApproachParams, "approach and place: coming down")
    grasp: GraspParams = section(GraspParams, "grasp")
    place: PlaceParams = section(PlaceParams, "place")
    release: ReleaseParams = section(ReleaseParams, "release")


def check(s, origin) -> None:
    """Cross-checks of a pick-and-place task against its layout (one-line errors)."""
    t, lay = s.task, s.layout
    if t.kind != "pick_and_place":
        return
    if lay.gripper_axis is None or lay.parts.rows * lay.parts.cols == 0:
        raise ScenarioError(origin("task.kind"), "task.kind", "a layout with a gripper and parts "
                            "(layout.parts.rows, cols) for pick_and_place", t.kind)
    for i, ph in enumerate(t.phases):
        if ph not in PHASES:
            key = f"task.phases[{i}]"
            raise ScenarioError(origin(key), key, f"one of {', '.join(PHASES)}", ph)
    order = [p for p in t.phases if p in ("approach", "grasp", "place", "release")]
    if order[:1] != ["approach"] or order.count("grasp") != 1 or order.count("place") != 1 or \
            order.count("release") != 1 or order.index("grasp") > order.index("place") or \
            order.index("place") > order.index("release"):
        raise ScenarioError(origin("task.phases"), "task.phases", "approach, grasp, place and release once each, "
                            "in that order", t.phases)
    names = [site.name for site in t.sites]
    for i, site in enumerate(t.sites):
        if not site.name or names.count(site.name) > 1:
            key = f"task.sites[{i}].name"
            raise ScenarioError(origin(key), key, "a unique, non-empty site name", site.name)
        if math.hypot(site.x_m, site.y_m) > lay.wafer.diameter_m / 2 - 1e-3:
            key = f"task.sites[{i}]"
            raise ScenarioError(origin(key), key, f"a site on the wafer (within {lay.wafer.diameter_m / 2 - 1e-3:g} m "
                                "of its centre)", (site.x_m, site.y_m))
    if not t.parts:
        raise ScenarioError(origin("task.parts"), "task.parts", "at least one part ([[task.parts]])")
    for i, job in enumerate(t.parts):
        key = f"task.parts[{i}].site"
        if job.site not in names:
            raise ScenarioError(origin(key), key, f"one of the sites ({', '.join(names) or 'none defined'})", job.site)
        key = f"task.parts[{i}].slot"
        try:
            r, c = (int(v) for v in job.slot.split("_"))
        except ValueError:
            raise ScenarioError(origin(key), key, "a tray slot ROW_COL, e.g. \"0_1\"", job.slot) from None
        if not (0 <= r < lay.parts.rows and 0 <= c < lay.parts.cols):
            raise ScenarioError(origin(key), key, f"a slot of the {lay.parts.rows} x {lay.parts.cols} tray "
                                f"(rows 0..{lay.parts.rows - 1}, columns 0..{lay.parts.cols - 1})", job.slot)
    slots = [j.slot for j in t.parts]
    if len(set(slots)) != len(slots):
        raise ScenarioError(origin("task.parts"), "task.parts", "each tray slot at most once", slots)
    grip = lay.axes[lay.gripper_axis]
    available = grip.motor.K_f * grip.motor.current_limit_a - grip.friction.F_s
    if lay.tool.finger_stiffness_n_per_m > 0:
        available = min(available, lay.tool.finger_stiffness_n_per_m * 2e-4)  # the fingertip's stroke
    forces = [("task.grasp.grip_force_n", t.grasp.grip_force_n)] + \
        [(f"task.parts[{i}].grip_force_n", j.grip_force_n) for i, j in enumerate(t.parts)]
    for key, force in forces:
        if force >= available:
            raise ScenarioError(origin(key), key, f"less than the gripper can give ({available:.3g} N)", force)
    half = lay.parts.size_m / 2
    reach_x = grip.home + 2e-4  # the open fingers' outer faces, from the part's centre
    if reach_x + 1e-4 > lay.parts.pitch_m - half:
        raise ScenarioError(origin("layout.parts.pitch_m"), "layout.parts.pitch_m",
                            f"a pitch that leaves the open fingers ({reach_x:g} m from the part's centre) clear of "
                            "the neighbouring parts", lay.parts.pitch_m)
    mu_g = lay.parts.friction * 9.81
    for name in lay.stack.work:
        st = lay.axes[name]
        if st.kind == "linear" and st.max_acc >= mu_g:
            key = f"layout.axes.{name}.max_acc"
            raise ScenarioError(origin(key), key, f"< parts.friction * g = {mu_g:.3g} m/s^2, so that parts resting "
                                "on the moving chuck do not slide", st.max_acc)


# --- the task -------------------------------------------------------------------------------

class PhaseFailed(Exception):
    """A phase could not finish: the part fails with this reason."""


@dataclasses.dataclass
class PartResult:
    """What became of one part (metrics.json `parts`)."""

    slot: str
    site: str
    success: bool = False
    failure_reason: str = ""
    placement_error_x_m: float | None = None
    placement_error_y_m: float | None = None
    placement_error_theta_rad: float | None = None
    # The part against its site at the end of the dwell, still gripped: the placement before the
    # release disturbs it (the difference is what opening the fingers moved it by).
    pre_release_error_x_m: float | None = None
    pre_release_error_y_m: float | None = None
    peak_place_force_n: float | None = None
    force_at_dwell_end_n: float | None = None
    max_grip_force_n: float | None = None
    cycle_time_s: float | None = None
    final_pose: tuple | None = None  # (x, y, z, yaw) in the chuck frame, for the recorder

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d.pop("final_pose")
        return d


class PickAndPlaceTask:
    """Runs the cycle of phases for every part (see module doc). Same interface as task.ScheduledTask."""

    def __init__(self, scenario, sim):
        from microrobot.task import Event

        self._Event = Event
        self.s, self.t = scenario, scenario.task
        self.sim = sim
        lay = scenario.layout
        self.lay = lay
        self.events: list = []
        self.results = [PartResult(slot=j.slot, site=j.site) for j in self.t.parts]
        self.sites = {site.name: site for site in self.t.sites}
        m = sim.model
        self.grip = lay.gripper_axis
        self.z_axis = lay.force_axis()
        if self.z_axis is None:
            raise ScenarioError("<task>", "force.axis", "one linear stage along the tool's approach")
        self.lateral = [n for n in sim.axis_names if n not in (self.grip, self.z_axis)]
        self.z_wafer = CHUCK_TOP_Z + lay.wafer.thickness_m  # wafer and tray top, chuck frame
        self.size = lay.parts.size_m
        # The tool below its tip's lowest point: the finger ends (a backstop tip is above them).
        self.finger_depth = max(0.0, finger_reach(lay) - tip_reach(lay) - lay.tool.tip_radius_m)
        self.part_body = sim.built.handled_part
        self.part_adr = sim.built.handled_part_qpos_adr
        self.part_dof = int(m.jnt_dofadr[m.body_jntadr[self.part_body]])
        self.chuck = m.body("chuck").id
        self.tip_site = m.site("tip").id
        self.tool_body = m.body("gripper").id
        self._scratch = mujoco.MjData(m)
        self.part_monitors = {n: sim.monitor_names.index(n) for n in sim.monitor_names}
        self.tool_sensor_direction = lay.pressing_direction(self.z_axis)
        self._job = -1
        self._gen = None
        self._phase_name = "start"
        self._recovering = False
        self.part_updates: list = []  # (time, slot, pose in the chuck frame or None: in play), for the recorder
        self._cycle_start = 0.0
        self.holding = False
        self.part_active = False
        self.done = False

    # --- the interface the runner drives ---------------------------------------------------

    def start(self, sim) -> None:
        for name in sim.axis_names:
            set_hold(sim.axis(name)["control"]["reference"], sim.position(name))
        self._next_job(sim, "start")

    @property
    def parts_total(self) -> int:
        return len(self.results)

    @property
    def parts_done(self) -> int:
        """Parts finished (placed or failed): the run's progress."""
        return min(self._job, len(self.results))

    def on_event(self, sim) -> None:
        stop = sim.fired_stop
        if stop.reason.startswith("guard:"):
            self._fail(sim, stop.reason[len("guard:"):].format(t=sim.time_s, pos=self._part_world(sim)))
            return
        self._resume(sim, stop)

    # --- driving the phase generators -------------------------------------------------------

    def _next_job(self, sim, reason: str) -> None:
        self._job += 1
        if self._job >= len(self.results):
            self._log(sim, "task done", reason)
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
        """Conditions watched in every phase: the part leaving the workspace, and crashes."""
        from microrobot.sim import Stop

        out = []
        if self.part_active:
            out.append(Stop(STOP_BODY_OUTSIDE, index=self.part_adr,
                            reason="guard:the part left the workspace at t = {t:.4g} s, at {pos}"))
        if self._phase_name in ("move", "lift", "rotate", "retract"):
            for name in ("tip_wafer", "finger_left", "finger_right"):
                out.append(Stop(STOP_CONTACT_ABOVE, index=self.part_monitors[name], value=self.t.collision_limit_n,
                                reason=f"guard:collision: {name} contact above {self.t.collision_limit_n:g} N in "
                                       f"the {self._phase_name} phase at t = {{t:.4g}} s"))
        return out

    def _log(self, sim, phase: str, reason: str) -> None:
        self.events.append(self._Event(time_s=sim.time_s, phase=phase, reason=reason))

    def _finish(self, sim) -> None:
        r = self.results[self._job]
        r.cycle_time_s = sim.time_s - self._cycle_start
        e = (r.placement_error_x_m, r.placement_error_y_m, r.placement_error_theta_rad)
        within = abs(e[0]) <= self.t.tolerance_m and abs(e[1]) <= self.t.tolerance_m and \
            abs(e[2]) <= self.t.tolerance_rad
        r.success = within
        if not within:
            r.failure_reason = (f"placed off its site by x {e[0] * 1e6:.3g} um, y {e[1] * 1e6:.3g} um, theta "
                                f"{e[2] * 1e3:.3g} mrad (tolerance {self.t.tolerance_m * 1e6:g} um, "
                                f"{self.t.tolerance_rad * 1e3:g} mrad)")
            pre = (r.pre_release_error_x_m, r.pre_release_error_y_m)
            if pre[0] is not None and max(abs(pre[0]), abs(pre[1])) <= self.t.tolerance_m:
                r.failure_reason = "release: the fingers dragged the part: " + r.failure_reason + \
                    f"; before the release it was within x {pre[0] * 1e6:.3g} um, y {pre[1] * 1e6:.3g} um"
        self._log(sim, f"part {self._job + 1} ({r.slot} -> {r.site}): " + ("placed" if r.success else "failed"),
                  "retract done" if r.success else r.failure_reason)
        self._next_job(sim, "part done")

    def _fail(self, sim, reason: str) -> None:
        r = self.results[self._job]
        r.success, r.failure_reason = False, reason
        r.cycle_time_s = sim.time_s - self._cycle_start
        if r.max_grip_force_n is None:
            r.max_grip_force_n = self._max_grip(sim)
        self._log(sim, f"part {self._job + 1} ({r.slot} -> {r.site}): failed", reason)
        self._recovering = True
        self._gen = self._recover(sim)
        self._resume(sim, None)

    def _recover(self, sim):
        """Clear the gripper: the part (if any) is taken away, the fingers open, Z goes up."""
        self._phase_name = "recover"
        if self.part_active:
            self._park(sim)
        sim.set_mode(self.z_axis, "motion")
        sim.set_mode(self.grip, "motion")
        yield from self._move_axes(sim, {self.grip: self.lay.axes[self.grip].home,
                                         self.z_axis: self._z_for_height(sim, self.t.travel_height_m)},
                                   check=False)

    # --- one part's cycle -----------------------------------------------------------------

    def _cycle(self, sim, k: int):
        job, r = self.t.parts[k], self.results[k]
        site = self.sites[job.site]
        i, j = (int(v) for v in job.slot.split("_"))
        slot_xy = part_slot(self.lay, i, j)
        grasped = False
        for phase in self.t.phases:
            self._phase_name = phase
            self._log(sim, f"part {k + 1} ({job.slot} -> {job.site}): {phase}", "")
            if phase == "move":
                target = (site.x_m, site.y_m) if grasped else slot_xy
                yaw = None if (grasped and "rotate" in self.t.phases) else (site.theta_rad if grasped else 0.0)
                yield from self._move_over(sim, target, yaw)
            elif phase == "rotate":
                yield from self._move_over(sim, (site.x_m, site.y_m), site.theta_rad)
            elif phase == "approach":
                yield from self._approach_pick(sim, slot_xy, r)
            elif phase == "grasp":
                yield from self._grasp(sim, r)
                grasped = True
            elif phase == "lift":
                yield from self._lift(sim)
            elif phase == "place":
                yield from self._place(sim, site, r)
            elif phase == "release":
                yield from self._release(sim)
            elif phase == "retract":
                yield from self._retract(sim, site, r)
        if r.placement_error_x_m is None:  # the cycle had no retract: measure where the part is now
            self._measure(sim, site, r)

    # --- phases ------------------------------------------------------------------------------

    def _move_over(self, sim, xy, yaw):
        """Z up to the travel height first, then the lateral axes (and yaw) together."""
        z_travel = self._z_for_height(sim, self.t.travel_height_m)
        if sim.position(self.z_axis) < z_travel - self.t.move_tolerance_m:
            yield from self._move_axes(sim, {self.z_axis: z_travel})
        targets = self._solve(sim, xy, yaw, z_travel)
        yield from self._move_axes(sim, targets)

    def _approach_pick(self, sim, slot_xy, r):
        ap = self.t.approach
        self._activate(sim, slot_xy)
        self.reset_part_monitors(sim)
        part_top = self.z_wafer + self.size
        yield from self._descend_to_contact(sim, part_top, ap)
        yield from self._force_hold(sim, ap.seat_force_n, ap.seat_s)

    def _grasp(self, sim, r):
        g = self.t.grasp
        force = self.t.parts[self._job].grip_force_n or g.grip_force_n
        from microrobot.sim import Stop

        # Fast to a small gap, close at constant speed until the fingertips feel the part, then
        # force control of the grip (closing presses the part) to the grip force.
        t0 = sim.time_s
        yield from self._move_axes(sim, {self.grip: self.size / 2 + g.gap_m})
        sim.request_tare(GRIP)
        yield [Stop(STOP_TIME, value=sim.time_s + SETTLE_S, reason="settled")]
        set_ramp(sim.axis(self.grip)["control"]["reference"], sim.time_s, sim.position(self.grip), -g.close_speed_m_per_s)
        touch = min(0.5 * force, self.t.approach.contact_threshold_n)
        fired = yield [Stop(STOP_SENSOR_ABOVE, index=GRIP, value=touch, reason="touch"),
                       Stop(STOP_TIME, value=t0 + g.timeout_s, reason="timeout")]
        if fired.reason == "timeout":
            raise PhaseFailed(f"grasp: the fingers did not touch the part within {g.timeout_s:g} s")
        sim.set_force_law(self.grip, GRIP, force, -1.0)
        sim.set_mode(self.grip, "force")
        fired = yield [Stop(STOP_SENSOR_ABOVE, index=GRIP, value=0.95 * force, reason="grip force"),
                       Stop(STOP_TIME, value=t0 + g.timeout_s, reason="timeout")]
        if fired.reason == "timeout":
            raise PhaseFailed(f"grasp: grip force {float(sim.sensors[GRIP]['measured']):.3g} N not reached "
                              f"{force:g} N within {g.timeout_s:g} s")
        yield [Stop(STOP_TIME, value=sim.time_s + g.settle_s, reason="settled")]
        self.holding = True
        if self.t.backstop == "pick":
            sim.set_pair_enabled("part_tip", False)

    def _lift(self, sim):
        z_travel = self._z_for_height(sim, self.t.travel_height_m)
        sim.set_mode(self.z_axis, "motion")
        yield from self._move_axes(sim, {self.z_axis: z_travel})
        # The part must have come along: its bottom near where the fingers carry it.
        carried = self._tip_height(sim) - self.size
        bottom = self._part_chuck(sim)[2] - self.size / 2
        if abs(bottom - carried) > 20e-6:
            raise PhaseFailed(f"lift: the part was not carried (its bottom {bottom * 1e3:.4g} mm, the fingers' "
                              f"{carried * 1e3:.4g} mm above the chuck)")

    def _place(self, sim, site, r):
        ap, pl = self.t.approach, self.t.place
        from microrobot.sim import Stop

        yield from self._descend_to_contact(sim, self.z_wafer, ap, carried=True, monitor="part_wafer")
        self._set_force(sim, pl.force_n)
        yield [Stop(STOP_TIME, value=sim.time_s + pl.dwell_s, reason="dwell")]
        c = sim.contacts[self.part_monitors["part_wafer"]]
        r.force_at_dwell_end_n = float(c["force_n"])
        x, y = self._part_chuck(sim)[:2]
        r.pre_release_error_x_m, r.pre_release_error_y_m = float(x - site.x_m), float(y - site.y_m)
        r.peak_place_force_n = float(c["max_force_n"])
        if r.peak_place_force_n > pl.max_force_n:
            raise PhaseFailed(f"place: peak force {r.peak_place_force_n:.3g} N above the limit "
                              f"{pl.max_force_n:g} N")

    def _release(self, sim):
        rl = self.t.release
        if rl.strategy == "press":  # press first, then open: the wafer's friction must hold by then
            from microrobot.sim import Stop

            self._set_force(sim, rl.press_force_n)
            fired = yield [Stop(STOP_SENSOR_ABOVE, index=TOOL, value=0.95 * rl.press_force_n, reason="pressed"),
                           Stop(STOP_TIME, value=sim.time_s + rl.timeout_s, reason="timeout")]
            if fired.reason == "timeout":
                raise PhaseFailed(f"release: the press force {rl.press_force_n:g} N not reached within "
                                  f"{rl.timeout_s:g} s")
        # Relax the grip before opening: a finger that lets go first would otherwise push the part
        # across the wafer with what the other still squeezes.
        from microrobot.sim import Stop

        sim.set_force_law(self.grip, GRIP, rl.relax_force_n, -1.0)
        yield [Stop(STOP_SENSOR_BELOW, index=GRIP, value=1.5 * rl.relax_force_n, reason="relaxed"),
               Stop(STOP_TIME, value=sim.time_s + rl.timeout_s, reason="timeout")]
        sim.set_mode(self.grip, "motion")
        self.holding = False
        yield from self._move_axes(sim, {self.grip: self.lay.axes[self.grip].home})

    def _retract(self, sim, site, r):
        z_travel = self._z_for_height(sim, self.t.travel_height_m)
        sim.set_mode(self.z_axis, "motion")
        yield from self._move_axes(sim, {self.z_axis: z_travel})
        r.max_grip_force_n = self._max_grip(sim)
        bottom = self._part_chuck(sim)[2] - self.size / 2
        if bottom - self.z_wafer > 5e-6:
            raise PhaseFailed(f"release: the part left the wafer with the gripper (its bottom "
                              f"{(bottom - self.z_wafer) * 1e6:.3g} um above the wafer after the retract)")
        self._measure(sim, site, r)
        self._park(sim)

    # --- building blocks -------------------------------------------------------------------

    def _descend_to_contact(self, sim, surface_z, ap, carried: bool = False, monitor: str | None = None):
        """Fast to the stand-off above `surface_z` (chuck frame), tare, guarded descent to contact.
        monitor: a contact monitor whose statistics start with the descent (the first-contact peak)."""
        from microrobot.sim import Stop

        depth = self.size if carried else 0.0  # what hangs below the tip's lowest point
        z_standoff = self._z_for_height(sim, surface_z - self.z_wafer + ap.standoff_m + depth, below_tip=False)
        sim.set_mode(self.z_axis, "motion")
        yield from self._move_axes(sim, {self.z_axis: z_standoff})
        sim.request_tare(TOOL)
        yield [Stop(STOP_TIME, value=sim.time_s + SETTLE_S, reason="settled")]
        if monitor is not None:
            sim.reset_monitor(monitor)
        ref = sim.axis(self.z_axis)["control"]["reference"]
        direction = self.tool_sensor_direction
        set_ramp(ref, sim.time_s, sim.position(self.z_axis), direction * ap.descent_speed_m_per_s)
        t_out = sim.time_s + ap.timeout_s
        fired = yield [Stop(STOP_SENSOR_ABOVE, index=TOOL, value=ap.contact_threshold_n, reason="contact"),
                       Stop(STOP_TIME, value=t_out, reason="timeout")]
        if fired.reason == "timeout":
            raise PhaseFailed(f"{self._phase_name}: no contact within {ap.timeout_s:g} s of guarded descent")

    def _set_force(self, sim, force_n: float) -> None:
        sim.set_force_law(self.z_axis, TOOL, force_n, self.tool_sensor_direction)
        if int(sim.axis(self.z_axis)["control"]["mode"]) != FORCE:
            sim.set_mode(self.z_axis, "force")

    def _force_hold(self, sim, force_n: float, duration_s: float):
        from microrobot.sim import Stop

        self._set_force(sim, force_n)
        yield [Stop(STOP_TIME, value=sim.time_s + duration_s, reason="seated")]

    def _move_axes(self, sim, targets: dict, check: bool = True):
        """Synchronized jerk-limited move of the named axes (motion control) to their targets."""
        from microrobot.sim import Stop

        names = list(targets)
        lay = self.lay
        here = np.array([sim.position(n) for n in names])
        goal = np.array([targets[n] for n in names])
        limits = np.array([[lay.axes[n].max_vel, lay.axes[n].max_acc, lay.axes[n].max_jerk] for n in names])
        t0 = sim.time_s
        segments = plan_move(t0, here, goal, limits)
        for n, seg in zip(names, segments):
            if int(sim.axis(n)["control"]["mode"]) != MOTION:
                sim.set_mode(n, "motion")
            set_segment(sim.axis(n)["control"]["reference"], seg)
        t_end = t0 + segments[0].T
        deadline = t0 + max(self.t.move_timeout_s, segments[0].T + SETTLE_S)
        yield [Stop(STOP_TIME, value=t_end + SETTLE_S, reason="move done")]
        tol = {n: self.t.move_tolerance_rad if lay.axes[n].kind == "rotary" else self.t.move_tolerance_m for n in names}
        while check:
            off = {n: abs(sim.position(n) - targets[n]) for n in names}
            err = max(off.values())
            if all(off[n] <= tol[n] for n in names):
                return
            if sim.time_s >= deadline:
                worst = max(names, key=lambda n: off[n] / tol[n])
                raise PhaseFailed(f"{self._phase_name}: the move did not arrive within {self.t.move_timeout_s:g} s "
                                  f"({worst} still {off[worst]:.3g} {self.lay.kind(worst).unit} off)")
            yield [Stop(STOP_TIME, value=sim.time_s + SETTLE_S, reason="settling")]

    # --- geometry ------------------------------------------------------------------------

    def _tip_height(self, sim) -> float:
        """Height of the tip's lowest point above the chuck origin, in the chuck frame [m]."""
        d = sim.data
        R = d.xmat[self.chuck].reshape(3, 3)
        return float((R.T @ (d.site_xpos[self.tip_site] - d.xpos[self.chuck]))[2])

    def _z_for_height(self, sim, height: float, below_tip: bool = True) -> float:
        """The Z axis position that puts the tool's lowest point `height` above the wafer top.

        below_tip: the finger ends and a held part count as the lowest point (lateral moves)."""
        depth = (max(self.finger_depth, self.size) if self.holding else self.finger_depth) if below_tip else 0.0
        lowest_now = self._tip_height(sim) - depth
        dz = (self.z_wafer + height) - lowest_now
        # A linear stage along the approach moves the tip by its own displacement (times the sign).
        return sim.position(self.z_axis) - self.tool_sensor_direction * dz

    def _solve(self, sim, xy, yaw, z_axis_value) -> dict:
        """Axis targets putting the tip above chuck point xy with tool yaw (chuck frame; None: keep)."""
        m, d = sim.model, self._scratch
        names = self.lateral
        q = {n: sim.position(n) for n in sim.axis_names}
        q[self.z_axis] = z_axis_value
        want_yaw = self._tool_yaw(sim.data) if yaw is None else yaw

        def residual(qq):
            d.qpos[:] = sim.data.qpos
            # The planner's kinematics is the nominal one: it knows the layout, not the stages'
            # geometric errors (a real controller sees its encoders only).
            d.qpos[sim.built.error_qpos_adr] = 0.0
            for n, v in qq.items():
                d.qpos[sim.built.axis(n).qpos_adr] = v
            mujoco.mj_kinematics(m, d)
            R = d.xmat[self.chuck].reshape(3, 3)
            p = R.T @ (d.site_xpos[self.tip_site] - d.xpos[self.chuck])
            dyaw = math.remainder(self._tool_yaw(d) - want_yaw, 2 * math.pi)
            return np.array([p[0] - xy[0], p[1] - xy[1], dyaw])

        x = np.array([q[n] for n in names])
        for _ in range(20):
            qq = dict(q, **dict(zip(names, x)))
            res = residual(qq)
            if np.max(np.abs(res)) < 1e-12:
                break
            J = np.zeros((3, len(names)))
            for c in range(len(names)):
                step = np.zeros(len(names))
                step[c] = 1e-6
                J[:, c] = (residual(dict(q, **dict(zip(names, x + step)))) - res) / 1e-6
            x = x - np.linalg.lstsq(J, res, rcond=None)[0]
        out = dict(zip(names, x))
        for n, v in out.items():
            st = self.lay.axes[n]
            if not st.min_pos < v < st.max_pos:
                raise PhaseFailed(f"{self._phase_name}: {n} would have to go to {v:.6g}, beyond its end stops")
        return out

    def _tool_yaw(self, d) -> float:
        """The gripper's yaw about the vertical, relative to the chuck [rad]."""
        R = d.xmat[self.chuck].reshape(3, 3).T @ d.xmat[self.tool_body].reshape(3, 3)
        return math.atan2(R[1, 0], R[0, 0])

    # --- the handled part ------------------------------------------------------------------

    def _activate(self, sim, slot_xy) -> None:
        """The part in slot_xy becomes the physical handled part, resting on the tray."""
        m, d = sim.model, sim.data
        R = d.xmat[self.chuck].reshape(3, 3)
        local = np.array([slot_xy[0], slot_xy[1], self.z_wafer + self.size / 2])
        pos = d.xpos[self.chuck] + R @ local
        quat = d.xquat[self.chuck].copy()
        a = self.part_adr
        d.qpos[a:a + 3], d.qpos[a + 3:a + 7] = pos, quat
        d.qvel[self.part_dof:self.part_dof + 6] = 0.0
        m.body_gravcomp[self.part_body] = 0.0
        self.part_active = True
        self.part_updates.append((sim.time_s, self.t.parts[self._job].slot, None))

    def _park(self, sim) -> None:
        m, d = sim.model, sim.data
        sim.set_pair_enabled("part_tip", True)
        a = self.part_adr
        d.qpos[a:a + 3], d.qpos[a + 3:a + 7] = PARK_POS_M, (1.0, 0.0, 0.0, 0.0)
        d.qvel[self.part_dof:self.part_dof + 6] = 0.0
        m.body_gravcomp[self.part_body] = 1.0
        self.part_active = False
        self.holding = False

    def reset_part_monitors(self, sim) -> None:
        for name in ("part_finger_left", "part_finger_right", "part_wafer", "part_tray", "part_tip"):
            sim.reset_monitor(name)

    def _max_grip(self, sim) -> float:
        return float(sim.contacts[self.part_monitors["part_finger_left"]]["max_force_n"])

    def _part_chuck(self, sim) -> np.ndarray:
        """The handled part's centre (x, y, z) and yaw in the chuck frame."""
        d = sim.data
        R = d.xmat[self.chuck].reshape(3, 3)
        p = R.T @ (d.xpos[self.part_body] - d.xpos[self.chuck])
        Rp = R.T @ d.xmat[self.part_body].reshape(3, 3)
        return np.array([p[0], p[1], p[2], math.atan2(Rp[1, 0], Rp[0, 0])])

    def _part_world(self, sim) -> str:
        p = sim.data.xpos[self.part_body]
        return f"({p[0]:.4g}, {p[1]:.4g}, {p[2]:.4g}) m"

    def _measure(self, sim, site, r) -> None:
        x, y, z, yaw = self._part_chuck(sim)
        r.placement_error_x_m = float(x - site.x_m)
        r.placement_error_y_m = float(y - site.y_m)
        # A cube looks the same every quarter turn: the error is to the nearest equivalent orientation.
        r.placement_error_theta_rad = float(math.remainder(yaw - site.theta_rad, math.pi / 2))
        r.final_pose = (float(x), float(y), float(z), float(yaw))
        self.part_updates.append((sim.time_s, r.slot, r.final_pose))
        if r.max_grip_force_n is None:
            r.max_grip_force_n = self._max_grip(sim)

    def initial_parts(self) -> list:
        """(slot name, pose (x, y, z, yaw) in the chuck frame) of every part on the tray at the start."""
        return tray_parts(self.lay)

    # --- results -----------------------------------------------------------------------------

    def summary(self, t_end_s: float) -> dict:
        ok = [r for r in self.results if r.success]
        placed = [r for r in self.results if r.placement_error_x_m is not None]

        def worst(key):
            vals = [abs(getattr(r, key)) for r in placed]
            return max(vals) if vals else None

        return {"parts": len(self.results), "successes": len(ok), "failures": len(self.results) - len(ok),
                "worst_placement_error_x_m": worst("placement_error_x_m"),
                "worst_placement_error_y_m": worst("placement_error_y_m"),
                "worst_placement_error_theta_rad": worst("placement_error_theta_rad"),
                "total_time_s": t_end_s,
                "parts_per_hour": len(ok) / t_end_s * 3600.0 if t_end_s > 0 else None}
