"""The task kinds: task.kind -> what the rest of the package needs to know of it.

A task kind is one package or module under tasks/ (its params dataclass and checks in a module that
imports nothing of the kernel, its task class beside them) plus one entry in TASK_KINDS below. No
module outside tasks/ names a kind: the scenario loader reads [task] with the kind's params class
and runs its check, the runner makes its task (make_task), the model builder calls its extend_model
hook, and the kernel layer reads the plain attributes (handles_parts).

The task class and the model hook are named as "module:attribute" and imported only when a run
needs them, so validating a scenario imports neither MuJoCo nor the kernel.
"""
from __future__ import annotations

import dataclasses
import importlib
from typing import Callable

from microrobot.schema.params import ScenarioError
from microrobot.tasks.params import ScheduleParams, TaskParams
from microrobot.tasks.pick_and_place.params import PickAndPlaceParams
from microrobot.tasks.pick_and_place.params import check as check_pick_and_place
from microrobot.tasks.insertion import params as insertion


@dataclasses.dataclass(frozen=True)
class TaskKind:
    """One task kind (see module doc)."""

    name: str
    params: type  # the [task] dataclass (a TaskParams), read from the scenario with the kind's keys
    task: str  # "module:Class" of its Task (imported lazily: make_task)
    doc: str  # one line for `microrobot keys` (the task.kind row)
    check: Callable | None = None  # (scenario, origin) -> None: cross-checks, one-line ScenarioErrors
    extend_model: str | None = None  # "module:function" (spec, scenario) -> None: adds its bodies before compile
    handles_parts: bool = False  # it handles micro-parts with the gripper: the layout's force axis is its Z, the
    # grip sensor and the part monitors are columns
    plot_parts: bool = False  # `microrobot plot` draws the gripper's and the parts' forces over its phases

    def task_class(self) -> type:
        return _resolve(self.task)

    def model_hook(self, scenario) -> Callable | None:
        """extend(spec) for model.build, or None."""
        if self.extend_model is None:
            return None
        hook = _resolve(self.extend_model)
        return lambda spec: hook(spec, scenario)


def _resolve(ref: str):
    module, _, name = ref.partition(":")
    return getattr(importlib.import_module(module), name)


DEFAULT_KIND = "schedule"
TASK_KINDS: dict[str, TaskKind] = {
    "schedule": TaskKind("schedule", ScheduleParams, "microrobot.tasks.schedule:ScheduledTask",
                         "[[moves]] and force.start_s"),
    "pick_and_place": TaskKind("pick_and_place", PickAndPlaceParams, "microrobot.tasks.pick_and_place.task:"
                               "PickAndPlaceTask", "the parts from the tray to the sites, through task.phases",
                               check=check_pick_and_place, extend_model="microrobot.tasks.pick_and_place.model:"
                               "extend_model", handles_parts=True, plot_parts=True),
    "insertion": TaskKind("insertion", insertion.InsertionParams, "microrobot.tasks.insertion.task:InsertionTask",
                          "pins from the tray into chamfered holes, under hybrid force/admittance control",
                          check=insertion.check, extend_model="microrobot.tasks.insertion.model:extend_model",
                          handles_parts=True),
}


def task_kind(name: str) -> TaskKind:
    """The registered kind `name` (KeyError if none)."""
    return TASK_KINDS[name]


def make_task(scenario, sim):
    """The task a scenario asks for (scenario.task.kind)."""
    return task_kind(scenario.task.kind).task_class()(scenario, sim)


def read_params(raw, origin, replaced=None) -> TaskParams:
    """[task] as read from a scenario (a mapping) -> its kind's params; one-line ScenarioErrors for a
    kind that is not registered and a key that belongs to another kind (or to none)."""
    from microrobot.schema.params import from_mapping, toml_key

    if not isinstance(raw, dict):
        raise ScenarioError(origin("task"), "task", "a table with kind = \"KIND\" and that kind's keys", raw)
    name = raw.get("kind", DEFAULT_KIND)
    if name not in TASK_KINDS:
        raise ScenarioError(origin("task.kind"), "task.kind", f"one of {', '.join(map(repr, TASK_KINDS))}", name)
    params = TASK_KINDS[name].params
    known = [toml_key(f) for f in dataclasses.fields(params) if f.init]
    for key in raw:
        if key in known:
            continue
        owners = [k for k, kind in TASK_KINDS.items() if key in [toml_key(f) for f in dataclasses.fields(kind.params)]]
        if owners:
            raise ScenarioError(origin(f"task.{key}"), f"task.{key}", f"a key of task.kind = {name!r} "
                                f"({', '.join(known)}); {key} belongs to task.kind = {owners[0]!r}")
    return from_mapping(params, raw, origin, "task.", replaced)


def task_keys():
    """(dotted key, type name, unit, default, doc) of [task]: task.kind, then every kind's own keys, each
    doc prefixed by its kind (`microrobot keys`, docs/keys.md)."""
    from microrobot.schema.params import iter_keys

    yield ("task.kind", "str", "-", DEFAULT_KIND, "what the robot does: " +
           "; ".join(f"{k}: {kind.doc}" for k, kind in TASK_KINDS.items()) + f" ({' / '.join(TASK_KINDS)})")
    for name, kind in TASK_KINDS.items():
        for key, tp, unit, default, doc in iter_keys(kind.params, "task."):
            if key != "task.kind":
                yield key, tp, unit, default, f"{name}: {doc}"
