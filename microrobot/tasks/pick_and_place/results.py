"""Pick-and-place's results: one PartResult per part (metrics.json `parts`), the scorer that measures
them from the ground truth, the summary and the CLI's table.

The scorer is the only part of this task that reads MuJoCo's state (through the world: world/cell.py):
the phases call it at the moments its measurements belong to (the grasp's end, the place's touch-down,
the dwell's end, after the retract), and it never hands a value back to the robot's program.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from microrobot.tasks.table import fmt
from microrobot.tasks.table import parts_table as table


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
    # How far the part moved relative to the fingers between the end of the grasp (grip force reached,
    # settled) and the place contact (the guarded descent's touch-down): its slip in the grip.
    slip_in_grip_m: float | None = None
    # slip_in_grip_m over the carry's duration (grasp end to touch-down) [m/s]: the grip's mean creep rate.
    carry_slip_rate_m_per_s: float | None = None
    cycle_time_s: float | None = None
    # Where the part rested in its pocket off the slot's nominal pose (layout.parts.pocket_tolerance_*;
    # in metrics.json only when a tolerance is set).
    pocket_offset_x_m: float | None = None
    pocket_offset_y_m: float | None = None
    pocket_offset_theta_rad: float | None = None
    # The camera's localization (layout.camera; only with it on): measured minus true pose of the part
    # in its pocket, and the wall time of rendering its image.
    location_error_x_m: float | None = None
    location_error_y_m: float | None = None
    location_error_theta_rad: float | None = None
    camera_render_wall_s: float | None = None
    # A resting part touched (world/obstacles.py): by what, when and how hard, and, once placed, how far it
    # was moved from where it was placed [m] (in metrics.json only when it happened).
    disturbed_by: str = ""
    moved_after_place_m: float | None = None
    final_pose: tuple | None = None  # (x, y, z, yaw) in the chuck frame, for the recorder
    lifted_m: float | None = None  # after the retract, the part's bottom above the wafer [m] (scorer; judge)

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d.pop("final_pose")
        d.pop("lifted_m")
        for group in (("pocket_offset_x_m", "pocket_offset_y_m", "pocket_offset_theta_rad"),
                      ("location_error_x_m", "location_error_y_m", "location_error_theta_rad", "camera_render_wall_s")):
            if all(d[k] is None for k in group):  # not in play: metrics.json as without these features
                for k in group:
                    d.pop(k)
        if not d["disturbed_by"] and d["moved_after_place_m"] is None:
            d.pop("disturbed_by")
            d.pop("moved_after_place_m")
        return d


LEFT_WAFER_M = 5e-6  # after the retract, a part whose bottom is higher than this above the wafer went with the gripper


class PickScorer:
    """What pick-and-place measures of the truth, and when (module doc). world: world/cell.py PartWorld."""

    def __init__(self, world, scenario):
        self.world, self.sim = world, world.sim
        self.p = scenario.task
        lay = scenario.layout
        self.size = lay.parts.size_m
        self._in_fingers_at_grasp = None
        self._monitor = {n: i for i, n in enumerate(world.sim.monitor_names)}

    def _pose(self):
        return self.world.part.true_pose(self.sim.data)

    def begin(self) -> None:
        self._in_fingers_at_grasp = None

    def grasped(self) -> None:
        """The grasp's end: where the part sits in the fingers (slip_in_grip_m's reference)."""
        self._in_fingers_at_grasp = self.world.part.true_in_fingers(self.sim)
        self._grasped_at_s = self.sim.time_s

    def descent_begins(self) -> None:
        """The place's guarded descent begins: the part-wafer monitor's peak starts here."""
        self.sim.reset_monitor("part_wafer")

    def landed(self, r) -> None:
        """The place's touch-down: what the part slid in the grip while carried."""
        if self._in_fingers_at_grasp is not None:
            r.slip_in_grip_m = float(np.linalg.norm(self.world.part.true_in_fingers(self.sim) - self._in_fingers_at_grasp))
            carried_s = self.sim.time_s - self._grasped_at_s
            r.carry_slip_rate_m_per_s = r.slip_in_grip_m / carried_s if carried_s > 0 else None

    def dwell_end(self, r, site) -> None:
        """The dwell's end, the part still gripped: its force on the wafer, its error, the place's peak."""
        c = self.sim.contacts[self._monitor["part_wafer"]]
        r.force_at_dwell_end_n = float(c["force_n"])
        x, y = self._pose()[:2]
        r.pre_release_error_x_m, r.pre_release_error_y_m = float(x - site.x_m), float(y - site.y_m)
        r.peak_place_force_n = float(c["max_force_n"])

    def located(self, r, measured_xy, measured_yaw: float, seen_pose) -> None:
        """The camera's localization against where the part truly rested when its image was taken."""
        x, y, _, yaw = seen_pose
        r.location_error_x_m, r.location_error_y_m = float(measured_xy[0] - x), float(measured_xy[1] - y)
        r.location_error_theta_rad = float(math.remainder(measured_yaw - yaw, math.pi / 2))

    def seen(self) -> tuple:
        """Where the part in play rests now (x, y, z, yaw; chuck frame), for the recorder and its put in play."""
        return tuple(float(v) for v in self._pose())

    def seen_pixel(self, camera, top_z: float) -> tuple[float, float]:
        """Where the part's top centre truly appears in camera's image (the recorder's green mark)."""
        x, y = self._pose()[:2]
        return camera.true_pixel(self.world, (x, y, top_z))

    def max_grip(self, r, again: bool = False) -> None:
        """The largest grip force on the part since it came into play (again: even if recorded before)."""
        if r.max_grip_force_n is None or again:
            r.max_grip_force_n = self.world.part.true_peak_force(self.sim, "part_finger_left")

    def measure(self, r, site, z_wafer: float) -> None:
        """The part against its site (after the retract, or where a cycle without one ended)."""
        pose = self._pose()
        place_at(r, site, pose)
        r.lifted_m = float(pose[2] - self.size / 2 - z_wafer)
        self.max_grip(r)

    def judge(self, r) -> None:
        """r.success and r.failure_reason from what was measured."""
        p = self.p
        if r.lifted_m is not None and r.lifted_m > LEFT_WAFER_M:
            r.success = False
            r.failure_reason = (f"release: the part left the wafer with the gripper (its bottom {r.lifted_m * 1e6:.3g} "
                                "um above the wafer after the retract)")
            return
        if r.peak_place_force_n is not None and r.peak_place_force_n > p.place.max_force_n:
            r.success = False
            r.failure_reason = f"place: peak force {r.peak_place_force_n:.3g} N above the limit {p.place.max_force_n:g} N"
            return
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


def place_at(r, site, pose) -> None:
    """Result r's placement errors and final pose for a part at pose (x, y, z, yaw; chuck frame) on `site`."""
    x, y, z, yaw = (float(v) for v in pose)
    r.placement_error_x_m = x - site.x_m
    r.placement_error_y_m = y - site.y_m
    # A cube looks the same every quarter turn: the error is to the nearest equivalent orientation.
    r.placement_error_theta_rad = float(math.remainder(yaw - site.theta_rad, math.pi / 2))
    r.final_pose = (x, y, z, yaw)


def summary(results: list[PartResult], t_end_s: float) -> dict:
    ok = [r for r in results if r.success]
    placed = [r for r in results if r.placement_error_x_m is not None]

    def worst(key):
        vals = [abs(getattr(r, key)) for r in placed]
        return max(vals) if vals else None

    return {"parts": len(results), "successes": len(ok), "failures": len(results) - len(ok),
            "worst_placement_error_x_m": worst("placement_error_x_m"),
            "worst_placement_error_y_m": worst("placement_error_y_m"),
            "worst_placement_error_theta_rad": worst("placement_error_theta_rad"),
            "total_time_s": t_end_s,
            "parts_per_hour": len(ok) / t_end_s * 3600.0 if t_end_s > 0 else None}


def parts_table(parts: list[dict], summary: dict) -> str:
    """The per-part result table of a pick-and-place run (display units: um, mrad, uN)."""
    head = ("part", "slot", "site", "result", "dx um", "dy um", "dtheta mrad", "peak uN", "dwell-end uN",
            "grip uN", "cycle s")
    rows = [(str(k), p["slot"], p["site"], "placed" if p["success"] else "FAILED",
             fmt(p["placement_error_x_m"], 1e6, ".3f"), fmt(p["placement_error_y_m"], 1e6, ".3f"),
             fmt(p["placement_error_theta_rad"], 1e3, ".4f"), fmt(p["peak_place_force_n"], 1e6, ".1f"),
             fmt(p["force_at_dwell_end_n"], 1e6, ".1f"), fmt(p["max_grip_force_n"], 1e6, ".1f"),
             fmt(p["cycle_time_s"], 1.0, ".3f")) for k, p in enumerate(parts, 1)]
    notes = [f"      part {k}: {p['failure_reason']}" if p["failure_reason"] else "" for k, p in enumerate(parts, 1)]
    sm = summary
    return table(head, rows, notes,
                 f"  {sm['successes']}/{sm['parts']} placed; worst |dx| {fmt(sm['worst_placement_error_x_m'], 1e6, '.3f')} um, "
                 f"|dy| {fmt(sm['worst_placement_error_y_m'], 1e6, '.3f')} um, "
                 f"|dtheta| {fmt(sm['worst_placement_error_theta_rad'], 1e3, '.4f')} mrad; "
                 f"{sm['total_time_s']:.3f} s, {fmt(sm['parts_per_hour'], 1.0, '.0f')} parts/hour")
