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

A monitor whose sensor also reports the contact frame (data = "found force dist normal
tangent linvel": model._contact_dataspec(frame=True); record slot = SLOT_SIZE_FRAME, frame = 1)
also sums its contacts' force vectors in the world frame:

  force_world[3]      sum over the reported contacts of f_n*n + f_t1*t1 + f_t2*(n x t1) [N]: the
                      force ON the sensor's first object (objname) FROM the second (refname), world x, y, z

MuJoCo's contact sensor gives each contact's force in its contact frame, normal first, and that
frame's normal n and first tangent t1 in world coordinates, n pointing from the sensor's first object
towards its second whatever the geoms' order in the pair: f_n*n + ... is the force ON the second
object; force_world is minus that sum, the force on the first (tests/test_chamfer.py checks it against
mujoco.mj_contactForce and the contact frame, for both geom orders). configure() sets slot and frame
from each sensor's data specification. Such a monitor also keeps, about the world z axis (the
insertion axis of a -z approach), until reset_vector():

  max_axial_n, max_lateral_n  the largest |force_world z| and |force_world x, y| [N]
  ratio_hist[RATIO_BINS]      while ratio_on = 1 (the task arms it), each step with contact counts
                              |lateral| / |axial| into a bin of width RATIO_MAX / RATIO_BINS (the last
                              bin takes what is beyond): ratio_median() reads its median
"""
from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np

from microrobot.physics.contact import SENSOR_DIST as SLOT_DIST
from microrobot.physics.contact import SENSOR_FOUND as SLOT_FOUND
from microrobot.physics.contact import SENSOR_NORMAL_FORCE as SLOT_NORMAL_FORCE
from microrobot.schema.records import ColumnSpec
from microrobot.schema.records import array_field

SLOT_SIZE = 8  # one slot of the contact sensor: found, force (3, contact frame: normal first), dist, linvel (3)
# With the contact frame: found, force (3), dist, normal (3), tangent (3), linvel (3) (mjtConDataField order).
SLOT_SIZE_FRAME = 14
SLOT_NORMAL, SLOT_TANGENT = 5, 8
RATIO_BINS, RATIO_MAX = 2048, 4.0  # the |lateral| / |axial| histogram: 2e-3 wide bins
PEAK_WINDOW_S = 0.05  # peak_force_n: the largest force within this time after first contact

# The columns contact monitors give a run (kernel/columns.py): the tip-wafer pair's in every run, the handled
# part's (its monitors exist in pick-and-place layouts) while a part is in play.
CONTACT_COLUMN = ColumnSpec("f_contact", "N", "force_n", "tip-wafer contact force (MuJoCo's solved normal force)",
                            "force", "tip_wafer")
GAP_COLUMN = ColumnSpec("tip_gap", "m", "gap_m", "tip-wafer gap: MuJoCo's distance between the tip and the wafer "
                        "(negative: penetration)", "gap", "tip_wafer")
PART_COLUMNS = (ColumnSpec("f_part_wafer", "N", "force_n", "part-wafer contact force (MuJoCo's, true)", "grip",
                           "part_wafer", "pick-and-place runs only"),
                ColumnSpec("f_part_finger", "N", "force_n", "part-left finger contact force (true)", "grip",
                           "part_finger_left", "pick-and-place runs only"))
# The insertion kind's pin-hole monitor (tasks/insertion/model.py: a frame monitor): its world force vector.
PIN_HOLE_COLUMNS = tuple(ColumnSpec(f"f_pin_hole_{a}", "N", f"force_world.{i}", f"pin-hole contact force on the pin "
                                    f"from the hole plate, world {a} (MuJoCo's contact forces, true: the pin_hole "
                                    "monitor's force_world)", "grip", "pin_hole", "insertion runs")
                         for i, a in enumerate("xyz"))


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
    slot: int = SLOT_SIZE  # sensordata values per contact slot
    frame: int = 0  # 1: the slots hold the contact frame, force_world is summed
    force_world: np.ndarray = array_field((3,), "sum of the contacts' force vectors, world frame [N] (see module doc)")
    max_axial_n: float = 0.0
    max_lateral_n: float = 0.0
    ratio_on: int = 0  # 1: count |lateral| / |axial| into ratio_hist every step with contact
    ratio_hist: np.ndarray = array_field((RATIO_BINS,), "histogram of |lateral| / |axial| (see module doc)")


@numba.njit(cache=True, inline="always")
def update(c, sensordata, t: float) -> float:
    """Read monitor c after the physics step that started at time t; returns its force [N]."""
    f = 0.0
    pen = 0.0
    fx = fy = fz = 0.0
    for k in range(c.num):
        a = c.adr + k * c.slot
        if sensordata[a + SLOT_FOUND] > 0.0:
            f += sensordata[a + SLOT_NORMAL_FORCE]
            if -sensordata[a + SLOT_DIST] > pen:
                pen = -sensordata[a + SLOT_DIST]
            if c.frame != 0:
                fn, f1, f2 = sensordata[a + 1], sensordata[a + 2], sensordata[a + 3]
                nx, ny, nz = sensordata[a + SLOT_NORMAL], sensordata[a + SLOT_NORMAL + 1], sensordata[a + SLOT_NORMAL + 2]
                tx, ty, tz = sensordata[a + SLOT_TANGENT], sensordata[a + SLOT_TANGENT + 1], \
                    sensordata[a + SLOT_TANGENT + 2]
                fx += fn * nx + f1 * tx + f2 * (ny * tz - nz * ty)
                fy += fn * ny + f1 * ty + f2 * (nz * tx - nx * tz)
                fz += fn * nz + f1 * tz + f2 * (nx * ty - ny * tx)
    if c.frame != 0:
        c.force_world[0], c.force_world[1], c.force_world[2] = -fx, -fy, -fz  # on the first object
        axial, lateral = abs(fz), math.sqrt(fx * fx + fy * fy)
        if axial > c.max_axial_n:
            c.max_axial_n = axial
        if lateral > c.max_lateral_n:
            c.max_lateral_n = lateral
        if c.ratio_on != 0 and axial > 0.0:
            b = int(lateral / axial * (RATIO_BINS / RATIO_MAX))
            c.ratio_hist[min(b, RATIO_BINS - 1)] += 1.0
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


def combine(a: dict | None, b: dict) -> dict:
    """Two spans' summary() statistics of one monitor as one (a: the earlier, None: none): the first
    contact, the larger peak and maximum force and penetration, the losses summed."""
    if a is None:
        return dict(b)

    def larger(x, y):
        return y if x is None else x if y is None else max(x, y)

    return {"first_contact_s": a["first_contact_s"] if a["first_contact_s"] is not None else b["first_contact_s"],
            "peak_force_n": larger(a["peak_force_n"], b["peak_force_n"]),
            "contact_losses": a["contact_losses"] + b["contact_losses"],
            "max_force_n": max(a["max_force_n"], b["max_force_n"]),
            "max_penetration_m": max(a["max_penetration_m"], b["max_penetration_m"])}


def slot_layout(dataspec: int) -> tuple[int, int]:
    """(slot size, frame flag) of a contact sensor's data specification (mjtConDataField bits): the
    two layouts a monitor reads, "found force dist linvel" and that with "normal tangent"."""
    import mujoco

    c = mujoco.mjtConDataField
    base = (1 << int(c.mjCONDATA_FOUND)) | (1 << int(c.mjCONDATA_FORCE)) | (1 << int(c.mjCONDATA_DIST)) | \
        (1 << int(c.mjCONDATA_LINVEL))
    frame = (1 << int(c.mjCONDATA_NORMAL)) | (1 << int(c.mjCONDATA_TANGENT))
    if dataspec == base:
        return SLOT_SIZE, 0
    if dataspec == base | frame:
        return SLOT_SIZE_FRAME, 1
    raise ValueError(f"a contact monitor's sensor reads found force dist linvel [normal tangent], not bits {dataspec:#x}")


def configure(contacts, model, names) -> None:
    """Set each monitor record's slot size and frame flag from its contact sensor (NAME_contact) in model
    (Simulation does it for its monitors when it builds them)."""
    for i, name in enumerate(names):
        slot, frame = slot_layout(int(model.sensor_intprm[model.sensor(f"{name}_contact").id, 0]))
        contacts[i]["slot"], contacts[i]["frame"] = slot, frame


# A monitor's configuration (what Simulation sets from the model, and the task's arming of the ratio
# histogram): reset() keeps these; every other field is a statistic or the latest reading.
CONFIG_FIELDS = ("adr", "num", "peak_window_s", "gap_adr", "slot", "frame", "ratio_on")


def reset(c) -> None:
    """Restart monitor c's statistics (numpy record c): every field back to ContactMonitorRecord's default
    but its configuration (CONFIG_FIELDS)."""
    fresh = ContactMonitorRecord()
    for f in dataclasses.fields(ContactMonitorRecord):
        if f.name not in CONFIG_FIELDS:
            c[f.name] = getattr(fresh, f.name)


def reset_vector(c) -> None:
    """Restart a frame monitor's vector statistics (numpy record c), keeping its layout."""
    c["max_axial_n"], c["max_lateral_n"], c["ratio_on"] = 0.0, 0.0, 0
    c["ratio_hist"][:] = 0.0


def ratio_median(hist) -> float | None:
    """The median of a ratio_hist (linear within its bin; None: no count)."""
    hist = np.asarray(hist, dtype=float)
    n = hist.sum()
    if n <= 0:
        return None
    cum = np.cumsum(hist)
    b = int(np.searchsorted(cum, n / 2))
    below = cum[b - 1] if b > 0 else 0.0
    width = RATIO_MAX / RATIO_BINS
    return float((b + (n / 2 - below) / hist[b]) * width)
