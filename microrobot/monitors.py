"""Contact monitors: named geom or body pairs, each with its own full-rate statistics.

A monitor reads one MuJoCo contact sensor (data = "found force dist linvel",
reduce = "mindist", `num` slots: the deepest contacts first) after every
physics step and keeps, at the physics rate rather than the row rate:

  force_n             sum of the normal forces of the reported contacts [N]
  penetration_m       depth of the deepest contact (>= 0) [m]
  first_contact_s     the first step with force > 0 (-1: none yet)
  peak_after_contact  the largest force within peak_window_s after first contact [N]
  losses              how often the force dropped back to 0 after a contact
  max_force_n         the largest force of the run [N]
  max_penetration_m   the deepest penetration of the run [m]
  gap_m               the pair's distance from a geom-distance sensor at gap_adr (-1: none), at
                      any distance up to the sensor's cutoff: negative is penetration [m]

The statistic rules are the ones the bench always had; every contact pair of a
layout (tip-wafer, finger-part, part-wafer, part-tray) is one more monitor.
"""
from __future__ import annotations

import dataclasses

import numba

from microrobot.physics.contact import SENSOR_DIST as SLOT_DIST
from microrobot.physics.contact import SENSOR_FOUND as SLOT_FOUND
from microrobot.physics.contact import SENSOR_NORMAL_FORCE as SLOT_NORMAL_FORCE
from microrobot.records import ColumnSpec

SLOT_SIZE = 8  # one slot of the contact sensor: found, force (3, contact frame: normal first), dist, linvel (3)
PEAK_WINDOW_S = 0.05  # peak_force_n: the largest force within this time after first contact

# The columns contact monitors give a run (columns.py): the tip-wafer pair's in every run, the handled
# part's (its monitors exist in pick-and-place layouts) while a part is in play.
CONTACT_COLUMN = ColumnSpec("f_contact", "N", "force_n", "tip-wafer contact force (MuJoCo's solved normal force)",
                            "force", "tip_wafer")
GAP_COLUMN = ColumnSpec("tip_gap", "m", "gap_m", "tip-wafer gap: MuJoCo's distance between the tip and the wafer "
                        "(negative: penetration)", "gap", "tip_wafer")
PART_COLUMNS = (ColumnSpec("f_part_wafer", "N", "force_n", "part-wafer contact force (MuJoCo's, true)", "grip",
                           "part_wafer", "pick-and-place runs only"),
                ColumnSpec("f_part_finger", "N", "force_n", "part-left finger contact force (true)", "grip",
                           "part_finger_left", "pick-and-place runs only"))


@dataclasses.dataclass
class ContactMonitorRecord:
    """Kernel record of one contact monitor (see module doc)."""

    adr: int = 0  # sensordata address of the contact sensor
    num: int = 1  # slots
    peak_window_s: float = PEAK_WINDOW_S
    force_n: float = 0.0
    penetration_m: float = 0.0
    first_contact_s: float = -1.0
    peak_after_contact_n: float = 0.0
    losses: float = 0.0
    in_contact: float = 0.0
    max_force_n: float = 0.0
    max_penetration_m: float = 0.0
    gap_adr: int = -1  # sensordata address of the pair's geom-distance sensor (-1: none)
    gap_m: float = 0.0


@numba.njit(cache=True, inline="always")
def update(c, sensordata, t: float) -> float:
    """Read monitor c after the physics step that started at time t; returns its force [N]."""
    f = 0.0
    pen = 0.0
    for k in range(c.num):
        a = c.adr + k * SLOT_SIZE
        if sensordata[a + SLOT_FOUND] > 0.0:
            f += sensordata[a + SLOT_NORMAL_FORCE]
            if -sensordata[a + SLOT_DIST] > pen:
                pen = -sensordata[a + SLOT_DIST]
    c.force_n = f
    c.penetration_m = pen
    if c.gap_adr >= 0:
        c.gap_m = sensordata[c.gap_adr]
    if pen > c.max_penetration_m:
        c.max_penetration_m = pen
    if f > 0.0:
        if c.first_contact_s < 0.0:
            c.first_contact_s = t
        if t - c.first_contact_s <= c.peak_window_s and f > c.peak_after_contact_n:
            c.peak_after_contact_n = f
        if f > c.max_force_n:
            c.max_force_n = f
        c.in_contact = 1.0
    elif c.in_contact != 0.0:
        c.losses += 1.0
        c.in_contact = 0.0
    return f


def summary(c) -> dict[str, float | None]:
    """A monitor's statistics for metrics.json (SI; None where there was no contact)."""
    contact = c["first_contact_s"] >= 0.0
    return {
        "first_contact_s": float(c["first_contact_s"]) if contact else None,
        "peak_force_n": float(c["peak_after_contact_n"]) if contact else None,
        "contact_losses": float(c["losses"]),
        "max_force_n": float(c["max_force_n"]),
        "max_penetration_m": float(c["max_penetration_m"]),
    }
