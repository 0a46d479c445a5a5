"""The [task] section's common part and the schedule kind's parameters: dataclasses only (they import
microrobot.schema.params and nothing of the kernel). Each kind's own parameters live beside its task
(pick_and_place/params.py); task.kind selects which dataclass reads the rest of [task] (registry.py)."""
from __future__ import annotations

import dataclasses

from microrobot.schema.params import ScenarioError, param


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


def check_sites_and_parts(t, lay, origin, site: str = "site", part: str = "part", off_wafer=None) -> None:
    """The [[task.sites]] and [[task.parts]] of a part-handling kind (one-line errors): unique site names,
    every site on the wafer (off_wafer(site) -> what is expected, or None where it is fine), at least one
    part, each going to a known site from a slot of the tray, each slot at most once. site, part: the
    kind's words for them ("hole", "pin")."""
    names = [s.name for s in t.sites]
    for i, s in enumerate(t.sites):
        if not s.name or names.count(s.name) > 1:
            key = f"task.sites[{i}].name"
            raise ScenarioError(origin(key), key, f"a unique, non-empty {site} name", s.name)
        expected = off_wafer(s) if off_wafer is not None else None
        if expected:
            key = f"task.sites[{i}]"
            raise ScenarioError(origin(key), key, expected, (s.x_m, s.y_m))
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
