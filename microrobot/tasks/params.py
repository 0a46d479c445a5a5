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
