"""What every task is to the runner: hooks with neutral defaults, the stop conditions it states and
the events it logs. Imports nothing of the kernel's machinery (kernel/stop.py is a plain dataclass): the
kinds' params modules and the registry load without it.

A task starts phases. A phase sets modes, references, gains or switches on the simulation and
names the conditions that end it (Stop: a time, an axis within a tolerance of a position, a force
or contact threshold, a body leaving the workspace: kernel.STOP_*). The kernel runs until one of
them holds and returns at that exact step; the task then records an Event (time, phase, what ended
it) and starts the next phase. Between events nothing of the task layer runs.
"""
from __future__ import annotations

import dataclasses

from microrobot.kernel.stop import Stop  # noqa: F401  (the task layer states its stops with it)


@dataclasses.dataclass(frozen=True)
class Event:
    """A phase boundary: when, which phase begins, and what ended the one before it."""

    time_s: float
    phase: str
    reason: str

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


class Task:
    """The interface the runner drives (results/runner.py, drive.py); every hook has a neutral default.

    start(sim)      arm the first phase's stops (sim.set_stops) at t = 0
    on_event(sim)   the kernel stopped on one of the task's conditions (sim.fired_stop)
    results(t)      {"parts": [...], "summary": {...}} for metrics.json, or None
    table(results)  the CLI's printed table for those results, or None (the metrics are printed)
    initial_parts() (name, pose (x, y, z, yaw) in the chuck frame) of the parts drawn at the start
    events          Event list (metrics.json events); part_updates: (t, name, pose or None) for the
                    recorder; images: (t, name, RGB uint8 array, marks) camera images as they were
                    taken (marks: {"true": (u, v), "measured": (u, v)} in pixels, or {}), for the
                    recorder; parts_total / parts_done: the progress bar's count (0: by time)
    """

    def __init__(self, scenario, sim=None):
        self.scenario = scenario
        self.events: list[Event] = []
        self.part_updates: list = []
        self.images: list = []

    parts_total: int = 0
    parts_done: int = 0

    def start(self, sim) -> None:
        pass

    def on_event(self, sim) -> None:
        pass

    def results(self, t_end_s: float) -> dict | None:
        return None

    def table(self, results: dict) -> str | None:
        return None

    def initial_parts(self) -> list:
        return []

    def log(self, time_s: float, phase: str, reason: str) -> None:
        self.events.append(Event(time_s=time_s, phase=phase, reason=reason))


class PhaseFailed(Exception):
    """A phase could not finish: the task fails what it was doing (a part) with this reason."""


@dataclasses.dataclass(frozen=True)
class Phase:
    """One phase of a task's cycle, registered by name in its kind's phase dict.

    run(ctx) is a generator: it yields lists of stops and receives the one that fired, and raises
    PhaseFailed when it cannot finish. guards: the contact monitors watched for collisions (above
    the task's collision limit) while it runs. params: the [task] section it reads (for docs).
    when(ctx): whether the cycle runs it this time (None: always); a phase skipped is not logged."""

    name: str
    run: object  # (ctx) -> generator of lists of Stop
    guards: tuple[str, ...] = ()
    params: str = ""
    when: object = None  # (ctx) -> bool
