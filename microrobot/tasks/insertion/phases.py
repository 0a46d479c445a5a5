"""The insertion task's phases (task.py composes its cycle from these; params.py documents the keys):

  move      over the pin's tray slot; with the pin grasped, over its hole (plus the job's deliberate
            offset), turned to the hole's orientation
  approach  guarded descent onto the pin's top (the backstop), which rests off its slot's centre by
            a seeded offset within layout.parts.pocket_tolerance_m; with the pin grasped, guarded
            descent of its end onto the plate: contact (tool force sensor), or the end passing the
            plate's top untouched (it is over the hole)
  grasp     the fingers close under force control to the grip force (tasks/cycle.py grasp): they
            centre the pin across their faces, not along them, so it hangs off the tool's axis by
            the rest and arrives off the hole by it
  lift      Z up to the travel height, the pin in the fingers (checked: it came along)
  search    only where the pin landed on the plate's top (its end not below it): an Archimedean
            spiral around the landing point, pitch task.search.pitch_m, under force control of Z at
            task.search.force_n; where the tool sensor stops feeling the plate (the pin is over the
            mouth) the lateral axes hold and the pin has dropped into the chamfer if Z then advances
            task.search.drop_m (else the spiral goes on); fails when the spiral reaches
            task.search.radius_m ("search: ...")
  insert    Z under force control at task.insert.force_n, the lateral axes in admittance (or held in
            position: task.insert.lateral = "motion"), until the encoders say the pin's end is
            task.insert.depth_m below the plate's top; the scorer's pin-hole monitor counts |lateral| /
            |axial| of the true contact force while the end is within the chamfer's depth
            (chamfer_force_ratio); no advance of Z (its encoder) for task.insert.stall_s raises the force
            command by half up to task.insert.max_force_n, and no advance there is blocked (jammed)
  release   Z holds its position, the grip relaxes, the fingers open
  retract   Z up to the travel height (scored: the pin stayed in the hole)

What the robot knows of the pin: where it should hang in the fingers (its top against the backstop),
so its end is task's pin height below the tip of the nominal model at the encoders; the plate's top is
the nominal one until the pin lands on it (then the touch says where it is). A pin that slips in the
grip therefore looks deeper to the robot than it is: its insertion ends on the encoders' depth and the
scorer (results.py) fails it by its true depth ("insert: the pin was not at depth when the encoders said
so ..."), neither a jam nor a stall to the robot.
"""
from __future__ import annotations

import dataclasses
import math

from microrobot.kernel.loop import STOP_AXIS_NEAR, STOP_SENSOR_ABOVE, STOP_SENSOR_BELOW, STOP_TIME
from microrobot.tasks import cycle, skills
from microrobot.tasks.base import Phase, PhaseFailed, Stop
from microrobot.tasks.cycle import GRIP, TOOL, TRAVEL_GUARDS, PartContext

SEARCH_CHORD_RAD = math.pi / 8  # the spiral as straight chords of this angle (16 per turn)
# Search: a tool-sensor reading below this fraction of task.search.force_n means the plate no longer
# carries the pin (it is over the mouth); the pin must then advance drop_m at this speed at least (Z's
# force loop lowers a free pin at ~20 um/s) or the spiral goes on.
SUPPORT_LOST = 0.25
DROP_SPEED_MIN_M_PER_S = 5e-6


@dataclasses.dataclass
class PinContext(PartContext):
    """One pin's cycle (tasks/cycle.py PartContext) and the plate it goes into."""

    plate_top: float = 0.0  # the plate's top surface, chuck frame [m]: nominal, then where the pin touched it
    plate_top_nominal: float = 0.0  # the layout's
    chamfer_depth: float = 0.0  # [m]
    pocket: list = dataclasses.field(default_factory=list)  # world: every pin's offset in its tray slot (x, y) [m]
    target: tuple = (0.0, 0.0)  # where the robot believes the hole is (chuck frame)
    landed: str = ""  # the approach onto the plate: "top" (outside the mouth) or "mouth"
    t_landed: float = 0.0  # when it ended [s]

    def pin_depth(self) -> float:
        """How far the robot believes the pin's end is below the plate's top [m] (negative: above it): the
        end `height` below the nominal tip at the encoders."""
        return float(self.plate_top - (self.robot.tip_height() - self.height))

    def z_for_depth(self, depth: float) -> float:
        """The Z position at which the robot believes the pin's end is `depth` below the plate's top."""
        return self.z_for_height(self.plate_top - self.z_wafer - depth)

    def hold(self, names) -> None:
        """The named axes hold where their encoders read, under motion control."""
        for n in names:
            self.robot.hold(n)
            self.robot.set_mode(n, "motion")


def move(ctx: PinContext):
    if not ctx.grasped:
        yield from ctx.move_over(ctx.slot_xy, 0.0)
        return
    site, job = ctx.site, ctx.job
    ctx.target = (site.x_m + job.offset_x_m, site.y_m + job.offset_y_m)
    yield from ctx.move_over(ctx.target, site.theta_rad)


def approach(ctx: PinContext):
    if ctx.grasped:
        yield from approach_plate(ctx)
        return
    ap = ctx.p.approach
    dx, dy = ctx.pocket[ctx.index]  # world: where the pin truly rests in its slot
    ctx.world.put_in_play(ctx.job.slot, (ctx.slot_xy[0] + dx, ctx.slot_xy[1] + dy, ctx.z_wafer + ctx.height / 2))
    standoff = ctx.z_for_height(ctx.height + ap.standoff_m, below_tip=False)
    yield from skills.descend_to_contact(ctx, ctx.z_axis, standoff, ctx.direction, TOOL,
                                         ap.descent_speed_m_per_s, ap.contact_threshold_n, ap.timeout_s)
    yield from skills.force_hold(ctx, ctx.z_axis, TOOL, ap.seat_force_n, ctx.direction, ap.seat_s)


def approach_plate(ctx: PinContext):
    """Guarded descent of the pin's end onto the plate; ctx.landed: "top" (it touched outside the mouth),
    "mouth" (it touched the chamfer, or passed the plate's top untouched)."""
    robot, ap, srch = ctx.robot, ctx.p.approach, ctx.p.search
    ctx.plate_top = ctx.plate_top_nominal
    plate = ctx.plate_top - ctx.z_wafer
    standoff = ctx.z_for_height(plate + ap.standoff_m)
    robot.set_mode(ctx.z_axis, "motion")
    yield from skills.move_axes(ctx, {ctx.z_axis: standoff})
    yield from skills.tare(ctx, TOOL)
    z_mouth = ctx.z_for_height(plate - srch.drop_m)  # the end past the plate's top
    robot.ramp(ctx.z_axis, ctx.direction * ctx.p.insert.approach_speed_m_per_s)
    fired = yield [Stop(STOP_SENSOR_ABOVE, index=ctx.sensor(TOOL), value=ap.contact_threshold_n, reason="contact"),
                   Stop(STOP_AXIS_NEAR, index=robot.axis_index(ctx.z_axis), value=z_mouth, tol=0.2e-6,
                        reason="over the hole"),
                   skills.deadline(robot.time_s + ap.timeout_s)]
    if fired.timeout:
        raise PhaseFailed(f"approach: no contact with the plate within {ap.timeout_s:g} s")
    # Hold the force the contact was found with while deciding (the chamfer or the top).
    skills.set_force(ctx, ctx.z_axis, TOOL, srch.force_n, ctx.direction)
    yield from skills.wait(ctx, skills.SETTLE_S, "landed")
    ctx.landed = "mouth" if fired.reason == "over the hole" or ctx.pin_depth() > 0.5e-6 else "top"
    if ctx.landed == "top":  # the touch says where the plate's top is (a drift shows here, not in the depth)
        ctx.plate_top = robot.tip_height() - ctx.height
    ctx.t_landed = robot.time_s
    ctx.score.landed(ctx.result)


def grasp(ctx: PinContext):
    yield from cycle.grasp(ctx)
    ctx.score.grasped()


def lift(ctx: PinContext):
    yield from cycle.lift(ctx, "pin")


def search(ctx: PinContext):
    """The spiral around ctx.target (chuck frame) under force control of Z (module doc)."""
    robot, s, centre = ctx.robot, ctx.p.search, ctx.target
    if s.strategy == "none":
        raise PhaseFailed("search: the pin landed on the plate's top outside the chamfer (task.search.strategy "
                          "= none)")
    skills.set_force(ctx, ctx.z_axis, TOOL, s.force_n, ctx.direction)
    t0 = robot.time_s
    z0 = robot.encoder(ctx.z_axis)
    z_drop = z0 + ctx.direction * s.drop_m
    z_index = robot.axis_index(ctx.z_axis)
    phi = math.pi / 2  # r = pitch / 4: the first chord starts near the landing point
    while True:
        r = s.pitch_m * phi / (2 * math.pi)
        if r > s.radius_m:
            raise PhaseFailed(f"search: the hole not found within the search area (radius {s.radius_m * 1e6:g} "
                              f"um, pitch {s.pitch_m * 1e6:g} um) after {robot.time_s - t0:.3g} s")
        if robot.time_s - t0 > s.timeout_s:
            raise PhaseFailed(f"search: the hole not found within {s.timeout_s:g} s (spiral radius "
                              f"{r * 1e6:.3g} um)")
        dphi = min(SEARCH_CHORD_RAD, 0.5 * s.pitch_m / max(r, 1e-9))
        phi2 = phi + dphi
        r2 = s.pitch_m * phi2 / (2 * math.pi)
        xy = (centre[0] + r2 * math.cos(phi2), centre[1] + r2 * math.sin(phi2))
        targets = robot.solve(ctx.lateral, xy, None, {ctx.z_axis: robot.encoder(ctx.z_axis)})
        here_xy = robot.tip_in_chuck()[:2]
        length = float(math.hypot(xy[0] - here_xy[0], xy[1] - here_xy[1]))
        T = max(length / s.speed_m_per_s, 1e-3)
        for n, v in targets.items():
            if robot.mode(n) != "motion":
                robot.set_mode(n, "motion")
            robot.ramp(n, (v - robot.encoder(n)) / T)
        tool = ctx.sensor(TOOL)
        fired = yield [Stop(STOP_AXIS_NEAR, index=z_index, value=z_drop, tol=0.2e-6, reason="dropped"),
                       Stop(STOP_SENSOR_BELOW, index=tool, value=SUPPORT_LOST * s.force_n, reason="support lost"),
                       Stop(STOP_TIME, value=robot.time_s + T, reason="chord")]
        if fired.reason == "support lost":
            # The plate stopped carrying the pin: hold the lateral axes and let Z press it down. It has
            # found the mouth if Z advances drop_m from HERE: while the pin slides on the plate it tilts in
            # the grip, which lets Z creep by micrometres over a spiral, so an advance counted from the
            # landing can miss a pin passing right over the hole.
            for n in ctx.lateral:
                robot.hold(n)
            z_here = robot.encoder(ctx.z_axis)
            fired = yield [Stop(STOP_AXIS_NEAR, index=z_index, value=z_here + ctx.direction * s.drop_m, tol=0.2e-6,
                                reason="dropped"),
                           Stop(STOP_SENSOR_ABOVE, index=tool, value=s.force_n, reason="carried again"),
                           Stop(STOP_TIME, value=robot.time_s + s.drop_m / DROP_SPEED_MIN_M_PER_S, reason="no drop")]
            if fired.reason != "dropped":
                continue  # an edge caught on the rim, or noise: the spiral goes on from here
        if fired.reason == "dropped":
            for n in ctx.lateral:
                robot.hold(n)
            return
        phi = phi2


def insert(ctx: PinContext):
    """Chamfer crossing and insertion to task.insert.depth_m, by the encoders (module doc)."""
    robot, ins, r, score = ctx.robot, ctx.p.insert, ctx.result, ctx.score
    r.search_time_s = robot.time_s - ctx.t_landed  # the search (if any) ended here
    for n in ctx.lateral:
        robot.hold(n)
        robot.set_mode(n, "admittance" if ins.lateral == "admittance" else "motion")
    force = ins.force_n
    skills.set_force(ctx, ctx.z_axis, TOOL, force, ctx.direction)
    z_index = robot.axis_index(ctx.z_axis)
    z_depth = ctx.z_for_depth(ins.depth_m)
    score.insert_begins()
    z_chamfer = ctx.z_for_depth(ctx.chamfer_depth)
    t0 = last_t = robot.time_s
    last_depth = ctx.pin_depth()
    while True:
        stops = [Stop(STOP_AXIS_NEAR, index=z_index, value=z_depth, tol=0.2e-6, reason="depth"),
                 Stop(STOP_TIME, value=robot.time_s + ins.stall_s, reason="check"),
                 skills.deadline(t0 + ins.timeout_s)]
        if score.counting:
            stops.append(Stop(STOP_AXIS_NEAR, index=z_index, value=z_chamfer, tol=0.2e-6, reason="chamfer crossed"))
        fired = yield stops
        depth = ctx.pin_depth()
        score.insert_check(fired.reason == "chamfer crossed")
        if fired.reason == "depth" or depth >= ins.depth_m:
            break
        if fired.timeout:
            _end_insert(ctx, jammed=False)
            raise PhaseFailed(f"insert: not at depth {ins.depth_m * 1e6:g} um within {ins.timeout_s:g} s (at "
                              f"{depth * 1e6:.3g} um by the encoders)")
        if fired.reason == "check":
            advance = depth - last_depth
            if advance < ins.stall_speed_m_per_s * (robot.time_s - last_t):
                if force >= ins.max_force_n:
                    _end_insert(ctx, jammed=True)
                    raise PhaseFailed(f"insert: blocked at {depth * 1e6:.3g} um into the hole: the axial force "
                                      f"reached {ins.max_force_n * 1e6:.3g} uN and the pin does not advance")
                force = min(ins.max_force_n, 1.5 * force)
                skills.set_force(ctx, ctx.z_axis, TOOL, force, ctx.direction)
            last_t, last_depth = robot.time_s, depth
    _end_insert(ctx, jammed=False)


def _end_insert(ctx: PinContext, jammed: bool) -> None:
    ctx.result.encoder_depth_m = ctx.pin_depth()  # the robot's own belief, beside the scorer's truth
    ctx.score.insert_ends(ctx.result)
    ctx.hold([ctx.z_axis] + ctx.lateral)
    ctx.result.jammed = jammed


def release(ctx: PinContext):
    rl = ctx.p.release
    ctx.hold([ctx.z_axis] + ctx.lateral)  # where the insertion left them
    yield from skills.relax_grip(ctx, ctx.grip, GRIP, rl.relax_force_n, rl.timeout_s)
    ctx.holding = False
    yield from skills.release(ctx, ctx.grip, ctx.layout.axes[ctx.grip].home)


def retract(ctx: PinContext):
    yield from ctx.up_to_travel()
    pose = ctx.score.retracted(ctx.result)
    ctx.task.part_updates.append((ctx.robot.time_s, ctx.job.slot, pose))
    ctx.world.park()


PHASES: dict[str, Phase] = {ph.name: ph for ph in (
    Phase("move", move, TRAVEL_GUARDS, "task.travel_height_m, task.move_*, [[task.parts]] offset_*"),
    Phase("approach", approach, (), "task.approach, task.insert.approach_speed_m_per_s, task.search.drop_m"),
    Phase("grasp", grasp, (), "task.grasp"),
    Phase("lift", lift, TRAVEL_GUARDS, "task.travel_height_m"),
    Phase("search", search, (), "task.search", when=lambda ctx: ctx.landed == "top"),
    Phase("insert", insert, (), "task.insert"),
    Phase("release", release, (), "task.release"),
    Phase("retract", retract, TRAVEL_GUARDS, "task.travel_height_m"),
)}
# Every pin's cycle: pick it from the tray, then over the hole, onto the plate and in.
CYCLE = ("move", "approach", "grasp", "lift", "move", "approach", "search", "insert", "release", "retract")
