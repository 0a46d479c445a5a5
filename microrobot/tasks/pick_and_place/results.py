"""Pick-and-place's results: one PartResult per part (metrics.json `parts`), the summary and the
CLI's table."""
from __future__ import annotations

import dataclasses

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
    # A resting part touched (tasks/obstacles.py): by what, when and how hard, and, once placed, how far it
    # was moved from where it was placed [m] (in metrics.json only when it happened).
    disturbed_by: str = ""
    moved_after_place_m: float | None = None
    final_pose: tuple | None = None  # (x, y, z, yaw) in the chuck frame, for the recorder

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d.pop("final_pose")
        for group in (("pocket_offset_x_m", "pocket_offset_y_m", "pocket_offset_theta_rad"),
                      ("location_error_x_m", "location_error_y_m", "location_error_theta_rad", "camera_render_wall_s")):
            if all(d[k] is None for k in group):  # not in play: metrics.json as without these features
                for k in group:
                    d.pop(k)
        if not d["disturbed_by"] and d["moved_after_place_m"] is None:
            d.pop("disturbed_by")
            d.pop("moved_after_place_m")
        return d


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
