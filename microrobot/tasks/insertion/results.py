"""The insertion task's per-pin results (metrics.json `parts`), the scorer that measures them from the
ground truth, its summary and the printed table.

The scorer is the only part of insertion that reads MuJoCo's state (the pin's true depth, its slip in
the grip, the true pin-hole forces and the chamfer ratio's window); the phases decide from the encoders
and the force sensor alone (phases.py), so a pin that slips in the grip can look inserted to the robot
and is still scored by where it truly is.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from microrobot.physics.monitors import ratio_median, reset_vector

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
    # What the robot believed insertion_depth_m was when it ended the insertion: from the Z encoder on the
    # nominal model, the pin's end hanging where the fingers hold it (the difference is the pin's slip in
    # the grip, or the drift, that the robot cannot sense).
    encoder_depth_m: float | None = None
    peak_axial_force_n: float | None = None
    peak_lateral_force_n: float | None = None
    chamfer_force_ratio: float | None = None  # median |lateral| / |axial| while the end was within the chamfer
    search_time_s: float | None = None  # from landing to the drop into the mouth (0: no search)
    jammed: bool = False  # blocked: no advance at task.insert.max_force_n
    # How far the pin moved relative to the fingers from the end of the grasp to its landing on the plate
    # (the approach's contact): its slip in the grip while carried [m] (null: it never got there).
    slip_in_grip_m: float | None = None
    # slip_in_grip_m over the carry's duration (grasp end to touch-down) [m/s]: the grip's mean creep rate.
    carry_slip_rate_m_per_s: float | None = None
    cycle_time_s: float | None = None
    failure_reason: str = ""

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


INSERTED_TOLERANCE_M = 5e-6  # inserted: the pin's end within this of task.insert.depth_m after the retract


class PinScorer:
    """What insertion measures of the truth, and when (module doc). world: world/cell.py PartWorld."""

    def __init__(self, world, scenario):
        from microrobot.tasks.insertion.model import MONITOR, plate_top
        from microrobot.tasks.insertion.params import chamfer_depth

        self.world, self.sim = world, world.sim
        self.p = scenario.task
        self.height = scenario.layout.parts.height_m or scenario.layout.parts.size_m
        self.plate_top = plate_top(scenario)
        self.chamfer_depth = chamfer_depth(self.p.hole)
        self.c = self.sim.contacts[self.sim.monitor_names.index(MONITOR)]
        self._in_fingers_at_grasp = None

    def depth(self) -> float:
        """How far the pin's end truly is below the plate's top [m] (negative: above it)."""
        return float(self.plate_top - (self.world.part.true_pose(self.sim.data)[2] - self.height / 2))

    def begin(self) -> None:
        reset_vector(self.c)
        self._in_fingers_at_grasp = None

    def grasped(self) -> None:
        self._in_fingers_at_grasp = self.world.part.true_in_fingers(self.sim)
        self._grasped_at_s = self.sim.time_s

    def landed(self, r) -> None:
        """The approach's landing on the plate: what the pin slid in the grip while carried."""
        if self._in_fingers_at_grasp is not None:
            r.slip_in_grip_m = float(np.linalg.norm(self.world.part.true_in_fingers(self.sim) - self._in_fingers_at_grasp))
            carried_s = self.sim.time_s - self._grasped_at_s
            r.carry_slip_rate_m_per_s = r.slip_in_grip_m / carried_s if carried_s > 0 else None

    def insert_begins(self) -> None:
        """The chamfer ratio counts while the pin's end is truly within the chamfer."""
        self.c["ratio_on"] = 1 if self.depth() < self.chamfer_depth else 0

    @property
    def counting(self) -> bool:
        return bool(self.c["ratio_on"])

    def insert_check(self, chamfer_crossed: bool) -> None:
        if chamfer_crossed or (self.c["ratio_on"] and self.depth() >= self.chamfer_depth):
            self.c["ratio_on"] = 0

    def stop_counting(self) -> None:
        self.c["ratio_on"] = 0

    def forces(self, r) -> None:
        r.peak_axial_force_n, r.peak_lateral_force_n = float(self.c["max_axial_n"]), float(self.c["max_lateral_n"])

    def insert_ends(self, r) -> None:
        self.c["ratio_on"] = 0
        r.chamfer_force_ratio = ratio_median(self.c["ratio_hist"])
        r.insertion_depth_m = self.depth()
        self.forces(r)

    def retracted(self, r) -> tuple:
        """After the retract: the pin's final depth, whether it is inserted; its pose (for the recorder)."""
        r.final_depth_m = self.depth()  # released in a through-hole, the pin may drop
        self.forces(r)
        want = self.p.insert.depth_m
        if r.final_depth_m < want - INSERTED_TOLERANCE_M:
            r.inserted = False
            if r.insertion_depth_m is not None and r.insertion_depth_m >= want - INSERTED_TOLERANCE_M:
                r.failure_reason = (f"retract: the pin came out with the gripper (its end {r.final_depth_m * 1e6:.3g} "
                                    f"um into the hole, wanted {want * 1e6:.3g} um)")
            else:  # the robot's encoders said it was at depth: the pin had moved in the grip
                slip = f"; it slid {r.slip_in_grip_m * 1e6:.3g} um in the grip while carried" if r.slip_in_grip_m else ""
                r.failure_reason = (f"insert: the pin was not at depth when the encoders said so (its end "
                                    f"{(r.insertion_depth_m or 0.0) * 1e6:.3g} um into the hole, wanted "
                                    f"{want * 1e6:.3g} um){slip}")
        else:
            r.inserted = True
        return tuple(float(v) for v in self.world.part.true_pose(self.sim.data))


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
