"""The [task] section's common part and the schedule kind's parameters: dataclasses only (they import
microrobot.schema.params and nothing of the kernel). Each kind's own parameters live beside its task
(pick_and_place/params.py); task.kind selects which dataclass reads the rest of [task] (registry.py)."""
from __future__ import annotations

import dataclasses

import math

from microrobot.schema.params import ScenarioError, param

# The fingers' cross-section (plant/tool_kinds.py _add_fingers: finger_half = (1e-4, 5e-4, length / 2)):
# each finger is FINGER_THICKNESS_M thick along the opening and 2 * FINGER_HALF_WIDTH_M wide across it.
# Copied here (this module imports nothing of the plant); tests/test_load_checks.py compares them with
# the built model.
FINGER_THICKNESS_M = 2e-4
FINGER_HALF_WIDTH_M = 5e-4
CLEARANCE_M = 1e-4  # what the open fingers keep from a neighbouring part, and a site's part from a neighbour's


@dataclasses.dataclass(frozen=True)
class TaskParams:
    """What every [task] has: its kind (registry.TASK_KINDS)."""

    kind: str = param("schedule", "-", "what the robot does (registry.TASK_KINDS)")


@dataclasses.dataclass(frozen=True)
class ScheduleParams(TaskParams):
    """task.kind = "schedule": the [[moves]] and force.start_s on one planned timeline."""

    collision_limit_n: float = param(1e-3, "N", "a contact force above this where force control is off is a "
                                     "crash: the run fails (in open loop, under motion control, before "
                                     "force.start_s)", "positive")


@dataclasses.dataclass(frozen=True)
class MoveParams:
    """The move tolerances every part-handling kind's [task] has (its params class derives from this)."""

    move_tolerance_m: float = param(1e-6, "m", "a move has arrived when every linear axis is this close", "positive")
    move_tolerance_rad: float = param(5e-6, "rad", "and every rotary axis this close", "positive")
    move_timeout_s: float = param(2.0, "s", "a move fails after this", "positive")


def check_part_task(s, origin) -> None:
    """What a task that handles micro-parts with the gripper asks of the rest of the scenario: motion
    control (its phases switch axes to force control), no [[moves]] (it plans its own) and a time step
    that resolves the micro-parts' contacts."""
    kind = s.task.kind
    if s.control.mode != "motion":
        raise ScenarioError(origin("control.mode"), "control.mode", f'"motion" for {kind} (its phases '
                            'switch Z and the gripper to force control)', s.control.mode)
    if s.moves:
        raise ScenarioError(origin("moves"), "moves", f"no [[moves]] with {kind} (the task plans them)")
    parts = s.layout.parts
    if s.dt_s > parts.contact_timeconst_s / 2:
        raise ScenarioError(origin("dt_s"), "dt_s", f"<= layout.parts.contact_timeconst_s / 2 = "
                            f"{parts.contact_timeconst_s / 2:g} s for the micro-parts' contacts", s.dt_s)


@dataclasses.dataclass(frozen=True)
class SiteParams:
    """A target site on the process wafer ([[task.sites]]), in the chuck frame (wafer centre at 0)."""

    name: str = param("", "-", "site name, referred to by [[task.parts]]")
    x_m: float = param(0.0, "m", "site x on the wafer")
    y_m: float = param(0.0, "m", "site y on the wafer")
    theta_rad: float = param(0.0, "rad", "orientation the part must have on the site")


@dataclasses.dataclass(frozen=True)
class PartParams:
    """One part to handle ([[task.parts]]): where it is taken from and where it goes."""

    slot: str = param("0_0", "-", "tray slot ROW_COL the part is taken from")
    site: str = param("", "-", "the site it goes to")
    grip_force_n: float = param(0.0, "N", "this part's grip force (0: task.grasp.grip_force_n)", "nonnegative")


def held_part_radius(lay) -> float:
    """The radius about a held part's centre that the part and the closed fingers beside it sweep at any
    yaw [m]: the fingers' outer corners, hypot(size / 2 + finger thickness, finger half-width)."""
    return math.hypot(lay.parts.size_m / 2 + FINGER_THICKNESS_M, FINGER_HALF_WIDTH_M)


def min_site_spacing(lay) -> float:
    """The least distance between two sites [m]: the part's footprint (its diagonal, size * sqrt(2): two
    parts at any yaw never overlap beyond it) plus a margin, the closed fingers' reach beyond the part's
    half-diagonal (held_part_radius - size / sqrt(2)) and CLEARANCE_M: the fingers placing a part on one
    site, at any yaw, stay CLEARANCE_M clear of a part already on the other (and of one still to come)."""
    half_diagonal = lay.parts.size_m / math.sqrt(2)
    return half_diagonal + held_part_radius(lay) + CLEARANCE_M


def check_tray_clearance(lay, origin) -> None:
    """The open fingers over a tray slot keep CLEARANCE_M from every neighbouring slot's part, in x and y.

    Over a slot the tool is at yaw 0 and the fingers, open, stand along the gripper's opening with their
    inner faces `home` from the part's centre: each a rectangle [home, home + thickness] along the opening
    by [-half-width, half-width] across it. A neighbour (one pitch away along a row, a column or a
    diagonal, where the tray has one) is a square of the part's size; a finger touches it only where the
    two overlap along the opening AND across it (within CLEARANCE_M). The pitch is the same along rows
    and columns, so whether the gripper opens along x or y makes no difference (one-line errors)."""
    p = lay.parts
    half, pitch = p.size_m / 2, p.pitch_m
    home = lay.axes[lay.gripper_axis].home
    finger = ((home, home + FINGER_THICKNESS_M), (-FINGER_HALF_WIDTH_M, FINGER_HALF_WIDTH_M))

    def gap(a, b):  # distance between intervals a and b (negative: they overlap)
        return max(b[0] - a[1], a[0] - b[1])

    steps_x = (-1, 0, 1) if p.cols > 1 else (0,)
    steps_y = (-1, 0, 1) if p.rows > 1 else (0,)
    # Along the opening first, then across it, then the diagonals (which only add where both are tight).
    neighbours = sorted(((i, j) for i in steps_x for j in steps_y if (i, j) != (0, 0)),
                        key=lambda n: (n[1] != 0) + 2 * (n[0] != 0 and n[1] != 0))
    for i, j in neighbours:
        part = ((i * pitch - half, i * pitch + half), (j * pitch - half, j * pitch + half))
        gx, gy = gap(finger[0], part[0]), gap(finger[1], part[1])
        if gx < CLEARANCE_M and gy < CLEARANCE_M:
            where = "along the opening" if j == 0 else ("across it" if i == 0 else "diagonally")
            raise ScenarioError(origin("layout.parts.pitch_m"), "layout.parts.pitch_m",
                                f"a pitch that leaves the open fingers (outer faces {home + FINGER_THICKNESS_M:g} m "
                                f"from the part's centre, half-width {FINGER_HALF_WIDTH_M:g} m) {CLEARANCE_M:g} m "
                                f"clear of the neighbouring parts (the neighbour {where} is {max(gx, gy):.3g} m "
                                "away)", pitch)


def check_sites_and_parts(t, lay, origin, site: str = "site", part: str = "part", off_wafer=None,
                          min_spacing_m: float | None = None, spacing_why: str = "") -> None:
    """The [[task.sites]] and [[task.parts]] of a part-handling kind (one-line errors): unique site names,
    every site on the wafer (off_wafer(site) -> what is expected, or None where it is fine), no two sites
    at one place or closer than min_spacing_m (None: min_site_spacing(lay); spacing_why says why), at
    least one part, each going to a known site from a slot of the tray, each slot and each site at most
    once. site, part: the kind's words for them ("hole", "pin")."""
    names = [s.name for s in t.sites]
    for i, s in enumerate(t.sites):
        if not s.name or names.count(s.name) > 1:
            key = f"task.sites[{i}].name"
            raise ScenarioError(origin(key), key, f"a unique, non-empty {site} name", s.name)
        expected = off_wafer(s) if off_wafer is not None else None
        if expected:
            key = f"task.sites[{i}]"
            raise ScenarioError(origin(key), key, expected, (s.x_m, s.y_m))
    spacing = min_site_spacing(lay) if min_spacing_m is None else min_spacing_m
    why = spacing_why or (f"the part's diagonal {lay.parts.size_m * math.sqrt(2):g} m, plus the closed fingers' reach "
                          f"beyond it and {CLEARANCE_M:g} m")
    for i, a in enumerate(t.sites):
        for k in range(i):
            b = t.sites[k]
            d = math.hypot(a.x_m - b.x_m, a.y_m - b.y_m)
            key = f"task.sites[{i}]"
            if d == 0.0:
                raise ScenarioError(origin(key), key, f"a {site} of its own (a duplicate of task.sites[{k}], "
                                    f"{b.name!r})", (a.x_m, a.y_m))
            if d < spacing:
                raise ScenarioError(origin(key), key, f"a {site} at least {spacing:g} m from task.sites[{k}] "
                                    f"({b.name!r}, {d:.3g} m away; {why})", (a.x_m, a.y_m))
    if not t.parts:
        raise ScenarioError(origin("task.parts"), "task.parts", f"at least one {part} ([[task.parts]])")
    rows, cols = lay.parts.rows, lay.parts.cols
    for i, job in enumerate(t.parts):
        key = f"task.parts[{i}].site"
        if job.site not in names:
            raise ScenarioError(origin(key), key, f"one of the {site}s ({', '.join(names) or 'none defined'})",
                                job.site)
        key = f"task.parts[{i}].slot"
        try:
            r, c = (int(v) for v in job.slot.split("_"))
        except ValueError:
            raise ScenarioError(origin(key), key, "a tray slot ROW_COL, e.g. \"0_1\"", job.slot) from None
        if not (0 <= r < rows and 0 <= c < cols):
            raise ScenarioError(origin(key), key, f"a slot of the {rows} x {cols} tray (rows 0..{rows - 1}, "
                                f"columns 0..{cols - 1})", job.slot)
    slots = [j.slot for j in t.parts]
    if len(set(slots)) != len(slots):
        raise ScenarioError(origin("task.parts"), "task.parts", "each tray slot at most once", slots)
    for i, job in enumerate(t.parts):
        first = next(k for k, j in enumerate(t.parts) if j.site == job.site)
        if first != i:
            key = f"task.parts[{i}].site"
            raise ScenarioError(origin(key), key, f"a {site} no other {part} goes to (task.parts[{first}] goes to "
                                f"{job.site!r})", job.site)
