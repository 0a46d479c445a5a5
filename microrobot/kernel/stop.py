"""A stop condition as the layers above the kernel state it (kernel/loop.py STOP_* kinds), with what it
means to them. A plain dataclass: importing it loads nothing of the compiled loop."""
from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class Stop:
    """A stop condition as the task layer states it (kernel.STOP_* kinds), with what it means.

    Simulation.set_stops takes any object with kind, index, value, tol and reason; guard and timeout
    say what firing means to the task (they never reach the kernel)."""

    kind: int
    index: int = 0
    value: float = 0.0
    tol: float = 0.0
    reason: str = ""  # what holding it means, for the event log (a guard: its message, a template)
    guard: bool = False  # watched in every phase: firing fails the run (or the part in play)
    timeout: bool = False  # the phase's deadline: firing fails the phase
    # STOP_TOOL_MOVED only (kernel/loop.py): the reference geom, two watched axes' qpos addresses (-1: none)
    # and how far each may move, the anchor (tip x, y, z in the reference frame, the two axes' positions).
    index2: int = 0
    axis_adr: tuple = (-1, -1)
    axis_tol: tuple = (0.0, 0.0)
    anchor: tuple | None = None
