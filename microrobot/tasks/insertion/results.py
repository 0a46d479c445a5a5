"""The insertion task's per-pin results (metrics.json `parts`), its summary and the printed table."""
from __future__ import annotations

import dataclasses

from microrobot.tasks.table import fmt
from microrobot.tasks.table import parts_table as table


@dataclasses.dataclass
class PinResult:
    """What became of one pin. Forces: the TRUE pin-plate contact force (MuJoCo, monitor pin_hole: world z
    is the insertion axis), not the sensor's reading."""

    slot: str
    site: str
    success: bool = False
    inserted: bool = False
    insertion_depth_m: float | None = None  # the pin's end below the plate's top when the insertion ended
    final_depth_m: float | None = None  # and after the release and retract (a through-hole: it may drop)
    peak_axial_force_n: float | None = None
    peak_lateral_force_n: float | None = None
    chamfer_force_ratio: float | None = None  # median |lateral| / |axial| while the end was within the chamfer
    search_time_s: float | None = None  # from landing to the drop into the mouth (0: no search)
    jammed: bool = False  # blocked: no advance at task.insert.max_force_n
    # How far the pin moved relative to the fingers from the end of the grasp to its landing on the plate
    # (the approach's contact): its slip in the grip while carried [m] (null: it never got there).
    slip_in_grip_m: float | None = None
    cycle_time_s: float | None = None
    failure_reason: str = ""

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def summary(pins: list[PinResult], t_end_s: float) -> dict:
    ok = [r for r in pins if r.success]
    cycles = [r.cycle_time_s for r in ok if r.cycle_time_s is not None]
    return {"parts": len(pins), "successes": len(ok), "failures": len(pins) - len(ok),
            "jammed": sum(1 for r in pins if r.jammed),
            "mean_cycle_time_s": sum(cycles) / len(cycles) if cycles else None,
            "total_time_s": t_end_s,
            "parts_per_hour": len(ok) / t_end_s * 3600.0 if t_end_s > 0 else None}


def _fmt(value, scale: float = 1.0, digits: str = ".6g") -> str:
    return fmt(value, scale, digits, none="-")


def pins_table(parts: list[dict], sm: dict) -> str:
    """The per-pin table (display units: um, uN, s)."""
    head = ("pin", "slot", "hole", "result", "depth um", "axial uN", "lateral uN", "chamfer ratio", "search s",
            "cycle s")
    rows = [(str(k), p["slot"], p["site"], "inserted" if p["success"] else ("JAMMED" if p["jammed"] else "FAILED"),
             _fmt(p["insertion_depth_m"], 1e6, ".1f"), _fmt(p["peak_axial_force_n"], 1e6, ".1f"),
             _fmt(p["peak_lateral_force_n"], 1e6, ".1f"), _fmt(p["chamfer_force_ratio"], 1.0, ".4f"),
             _fmt(p["search_time_s"], 1.0, ".3f"), _fmt(p["cycle_time_s"], 1.0, ".3f"))
            for k, p in enumerate(parts, 1)]
    notes = [f"      pin {k}: {p['failure_reason']}" if p["failure_reason"] else "" for k, p in enumerate(parts, 1)]
    return table(head, rows, notes, f"  {sm['successes']}/{sm['parts']} inserted ({sm['jammed']} jammed); mean cycle "
                 f"{_fmt(sm['mean_cycle_time_s'], 1.0, '.3f')} s; {sm['total_time_s']:.3f} s in all")
