"""What a controller kind declares (control/registry.py lists them; each controller module has one).

A ControllerKind names one axis mode and everything the rest of the program
needs to know about it, so that nothing outside its module and its
registration names it:

  name      the mode: sim.set_mode(axis, name); `control.mode = name` if it
            has a run_doc (a mode a whole run can be in)
  records   its kernel records: (field of AxisControlRecord, dataclass); the
            field names are what tasks and columns read (`["control"]["force"]`)
  gains     a frozen dataclass of its scenario gains (params.param fields); its
            fields become flat keys of [control.gains] and [control.axes.A.gains]
  fill      fill(control, setup): its records of one axis from the scenario
            (control: the AxisControlRecord dataclass instance; setup: AxisSetup)
  on_enter  on_enter(control, entering): sim.set_mode names this mode
            (control: the axis's numpy record; entering: it ran another mode)
  on_idle   on_idle(control): sim.set_mode names another mode (whether or not
            this one was running): what must read as off outside it
  tunable   record fields whose entries sim.set_gains may change by name
  auto_gains  its gains fields that `control.tuning = "auto"` chooses where a scenario
            leaves them NaN (design/tuning.py)
  run_doc   what `control.mode = name` means for a run (None: only tasks set it
            per axis); run_starts: the mode every axis starts such a run in
"""
from __future__ import annotations

import dataclasses
from typing import Any, Callable


@dataclasses.dataclass(frozen=True)
class AxisSetup:
    """What a kind's `fill` may read for one axis (sim._axis builds it)."""

    scenario: Any  # the validated Scenario
    axis: Any  # model.AxisInfo: joint addresses, kind, moving mass, chain, direction
    stage: Any  # layout.StageParams of the axis
    gains: Any  # the axis's ControlGains ([control.gains] under [control.axes.A.gains])
    load: float  # static load fed forward [N or N*m] (0 without control.gravity_feedforward)
    tool_sensor: int  # index of the tool's force sensor (sim.sensor_names "tool")


@dataclasses.dataclass(frozen=True)
class ControllerKind:
    """One controller kind (module doc)."""

    name: str
    records: tuple[tuple[str, type], ...]
    fill: Callable[[Any, AxisSetup], None]
    gains: type | None = None
    on_enter: Callable[[Any, bool], None] | None = None
    on_idle: Callable[[Any], None] | None = None
    tunable: tuple[str, ...] = ()
    auto_gains: tuple[str, ...] = ()
    run_doc: str | None = None
    run_starts: str = ""  # "" = the kind itself
