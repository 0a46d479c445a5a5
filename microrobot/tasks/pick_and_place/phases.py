"""Pick-and-place's phases (task.phases composes a cycle from these; params.py documents them):

  move      jerk-limited, synchronized lateral move at a safe travel height (Z goes up first), to
            above the part or above its site
  approach  Z down to a stand-off above the part, a guarded descent until the force sensor feels
            the part's top against the backstop between the fingers, then a light seating force
  grasp     the fingers close under force control until the grip-force sensor reads the grip force
  lift      Z up to the travel height, the part in the fingers (checked: it came along)
  rotate    the rotary stage turns the part to the site's orientation
  place     guarded descent onto the wafer, then the placement force for the dwell time
  release   the fingers open (strategy "press": Z presses harder while they open, so that the
            part-wafer friction holds the part against finger adhesion)
  retract   Z up to the travel height (checked: the part stayed on the wafer)
"""
from __future__ import annotations

import dataclasses
import math
import time

from microrobot.tasks import cycle, skills, vision
from microrobot.tasks.base import Phase, PhaseFailed
from microrobot.tasks.cycle import GRIP, TOOL, TRAVEL_GUARDS, PartContext
from microrobot.tasks.pick_and_place.params import PHASES as PHASE_NAMES


@dataclasses.dataclass
class PickContext(PartContext):
    """One part's cycle (tasks/cycle.py PartContext) and the descent onto a surface."""

    pocket: list = dataclasses.field(default_factory=list)  # world: every part's offset in its slot (dx, dy [m], dyaw [rad])
    camera: object = None  # robot/camera.py Camera, if layout.camera.enabled
    target_xy: tuple = (0.0, 0.0)  # where the pick goes (chuck frame): the slot, or where the camera saw the part
    target_yaw: float = 0.0  # and the tool's yaw for it [rad]

    seen_pose: tuple | None = None  # world: where the part rested when its image was taken (x, y, z, yaw; chuck frame)

    def rest_pose(self):
        """World: the part's centre (x, y, z) in its pocket (chuck frame) and its yaw [rad], where it truly
        rests: as it lay when its image was taken, where something pushed it, else the pocket's drawn offset
        from the slot. The robot never sees this: it aims at the slot, or at what its camera measured."""
        if self.seen_pose is not None:
            return self.seen_pose[:3], self.seen_pose[3]
        if self.moved_pose is not None:  # pushed on the tray while it rested (world/obstacles.py)
            return self.moved_pose[:3], self.moved_pose[3]
        dx, dy, dyaw = self.pocket[self.index]
        return (self.slot_xy[0] + dx, self.slot_xy[1] + dy, self.z_wafer + self.size / 2), dyaw

    def put_in_play(self):
        """The part becomes physical where it rests in its pocket (once per cycle)."""
        if not self.world.part.active:
            centre, yaw = self.rest_pose()
            self.world.put_in_play(self.job.slot, centre, yaw)

    def descend(self, surface_z: float, carried: bool = False, on_descent=None):
        """Fast to the stand-off above `surface_z` (chuck frame, nominal), tare, guarded descent to contact."""
        ap = self.p.approach
        depth = self.size if carried else 0.0  # what hangs below the tip's lowest point
        standoff = self.z_for_height(surface_z - self.z_wafer + ap.standoff_m + depth, below_tip=False)
        yield from skills.descend_to_contact(self, self.z_axis, standoff, self.direction, TOOL,
                                             ap.descent_speed_m_per_s, ap.contact_threshold_n, ap.timeout_s, on_descent)


def move(ctx: PickContext):
    site = ctx.site
    if ctx.grasped:
        yaw = None if "rotate" in ctx.p.phases else site.theta_rad
        yield from ctx.move_over((site.x_m, site.y_m), yaw)
        return
    ctx.target_xy, ctx.target_yaw = ctx.slot_xy, 0.0
    if ctx.camera is not None:
        yield from look(ctx)
    yield from ctx.move_over(ctx.target_xy, ctx.target_yaw)


def look(ctx: PickContext):
    """The camera's image of the part in its pocket: the part located in it (tasks/vision.py) becomes the
    pick's target (its centre, and its yaw for the tool), mapped to the chuck frame through the camera's
    calibrated pose on the nominal model (robot/camera.py). A tool-mounted camera is first brought over the
    slot (the tool at yaw 0, the tip offset_*_m away); a fixed one sees the tray as it is."""
    cam, robot = ctx.camera, ctx.robot
    c = ctx.layout.camera
    if c.mount == "tool":
        yield from ctx.move_over((ctx.slot_xy[0] - c.offset_x_m, ctx.slot_xy[1] - c.offset_y_m), 0.0)
    ctx.put_in_play()
    yield from skills.wait(ctx, max(c.exposure_s, robot.dt_s), "exposure")
    t0 = time.perf_counter()
    image = cam.image()
    r = ctx.result
    r.camera_render_wall_s = time.perf_counter() - t0
    found = vision.locate(image)
    # World: where the part truly lay in the image (for its later put in play, the recorder and the scorer).
    ctx.seen_pose = ctx.score.seen()
    # Out of play again until its approach (it rests where it is, as the tray's other parts do): a physical
    # part on a chuck that moves would creep on the tray (MuJoCo's regularized friction) after its image.
    ctx.world.park()
    ctx.task.part_updates.append((robot.time_s, ctx.job.slot, ctx.seen_pose))
    top = ctx.z_wafer + ctx.size
    marks = {"true": ctx.score.seen_pixel(cam, top)}
    if found is None:
        ctx.task.images.append((robot.time_s, ctx.job.slot, image, marks))
        raise PhaseFailed("look: no part in the camera's image")
    u, v, angle, _ = found
    marks["measured"] = (u, v)
    ctx.task.images.append((robot.time_s, ctx.job.slot, image, marks))
    mx, my = cam.pixel_to_chuck(u, v, top)
    myaw = cam.yaw_in_chuck(angle)
    ctx.target_xy, ctx.target_yaw = (float(mx), float(my)), float(math.remainder(myaw, math.pi / 2))
    ctx.score.located(r, (mx, my), myaw, ctx.seen_pose)


def rotate(ctx: PickContext):
    site = ctx.site
    yield from ctx.move_over((site.x_m, site.y_m), site.theta_rad)


def approach(ctx: PickContext):
    ap = ctx.p.approach
    ctx.put_in_play()
    yield from ctx.descend(ctx.z_wafer + ctx.size)
    yield from skills.force_hold(ctx, ctx.z_axis, TOOL, ap.seat_force_n, ctx.direction, ap.seat_s)


def grasp(ctx: PickContext):
    yield from cycle.grasp(ctx)
    ctx.score.grasped()
    if ctx.p.backstop == "pick":
        ctx.world.set_pair_enabled("part_tip", False)


def lift(ctx: PickContext):
    yield from cycle.lift(ctx, "part")


def place(ctx: PickContext):
    pl = ctx.p.place
    yield from ctx.descend(ctx.z_wafer, carried=True, on_descent=ctx.score.descent_begins)
    ctx.score.landed(ctx.result)
    yield from skills.force_hold(ctx, ctx.z_axis, TOOL, pl.force_n, ctx.direction, pl.dwell_s, "dwell")
    ctx.score.dwell_end(ctx.result, ctx.site)


def release(ctx: PickContext):
    rl = ctx.p.release
    if rl.strategy == "press":  # press first, then open: the wafer's friction must hold by then
        yield from skills.press(ctx, ctx.z_axis, TOOL, rl.press_force_n, ctx.direction, rl.timeout_s)
    # Relax the grip before opening: a finger that lets go first would otherwise push the part
    # across the wafer with what the other still squeezes.
    yield from skills.relax_grip(ctx, ctx.grip, GRIP, rl.relax_force_n, rl.timeout_s)
    ctx.holding = False
    yield from skills.release(ctx, ctx.grip, ctx.layout.axes[ctx.grip].home)


def retract(ctx: PickContext):
    """Z up to the travel height. Whether the part stayed on the wafer is the scorer's to say (the robot
    cannot see it): judge fails a part that went up with the gripper, and the world takes it away."""
    yield from ctx.up_to_travel()
    ctx.score.max_grip(ctx.result, again=True)
    ctx.task.measure(ctx)
    ctx.task.leave_on_wafer(ctx)


PHASES: dict[str, Phase] = {ph.name: ph for ph in (
    Phase("move", move, TRAVEL_GUARDS, "task.travel_height_m, task.move_*"),
    Phase("approach", approach, (), "task.approach"),
    Phase("grasp", grasp, (), "task.grasp"),
    Phase("lift", lift, TRAVEL_GUARDS, "task.travel_height_m"),
    Phase("rotate", rotate, TRAVEL_GUARDS, "task.travel_height_m, task.move_*"),
    Phase("place", place, (), "task.approach, task.place"),
    Phase("release", release, (), "task.release"),
    Phase("retract", retract, TRAVEL_GUARDS, "task.travel_height_m"),
)}
assert tuple(PHASES) == PHASE_NAMES, "params.PHASES names the registered phases"
