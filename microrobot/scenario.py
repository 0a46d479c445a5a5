"""Scenario files: TOML schema, validation and `--set` overrides.

A scenario is a TOML file whose keys map one to one onto the dataclasses
below (units in each field's metadata, listed by `microrobot keys` and in
README). Missing keys take their defaults; unknown keys, wrong types,
non-finite numbers and out-of-range values are errors that name the file
(or `--set`), the dotted key and what was expected.
"""
from __future__ import annotations

import dataclasses
import re
import tomllib
from pathlib import Path
from typing import Any

from microrobot.control.config import ControlParams, ForceParams, UncertaintyParams
from microrobot.control.open_loop import SineDriveParams
from microrobot.control.trajectory import TrajectoryParams
from microrobot.layout import ROBOT_AXES, LayoutParams
from microrobot.layout import check as check_layout
from microrobot.params import ScenarioError, from_mapping, param, section
from microrobot.physics.contact import ContactParams
from microrobot.physics.lugre import LuGreParams
from microrobot.physics.motor import MotorParams
from microrobot.physics.ripple import RippleParams
from microrobot.physics.sensors import SensorParams
from microrobot.resources import scenarios_dir, shipped_scenarios

DEFAULT_SCENARIO = "openloop_stickslip"
MAX_STEPS = 1e12  # physics steps in one run: far beyond any useful run, well inside int64
MAX_SAMPLES_PER_TAU = 200.0  # sample_period_s / estimator tau beyond which the estimator is meaningless

# The axes each model has, in DOF order.
MODEL_AXES = {"single_stage": ("x",), "robot": ROBOT_AXES}


@dataclasses.dataclass(frozen=True)
class AxisParams:
    """One linear motor stage: moving mass, travel, friction, ripple, motor."""

    mass_kg: float = param(2.0, "kg", "moving mass carried by this motor", "positive")
    travel_m: float = param(0.1, "m", "joint travel, centred on the start position (end stops)", "positive")
    friction: LuGreParams = section(LuGreParams, "LuGre friction of the guide")
    ripple: RippleParams = section(RippleParams, "force ripple (cogging) of the motor")
    motor: MotorParams = section(MotorParams, "motor and amplifier")


@dataclasses.dataclass(frozen=True)
class RecordParams:
    """What is kept of a run."""

    every_n_steps: int = param(10, "-", "write one time-series row every N physics steps", "positive")


@dataclasses.dataclass(frozen=True)
class MoveParams:
    """One synchronized point-to-point move of the robot (a [[moves]] entry)."""

    to: dict[str, float] = param({}, "m (rad for theta)", "target per axis, e.g. {x = 0.05, z = -0.01}; "
                                 "axes not named stay where they are")
    dwell_s: float = param(0.0, "s", "wait after the move", "nonnegative")


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A complete, validated run description (SI units throughout)."""

    name: str = param("", "-", "scenario name (default: the file name without .toml)")
    description: str = param("", "-", "one line shown by `microrobot list`")
    model: str = param("single_stage", "-", "which model to build", choices=tuple(MODEL_AXES))
    duration_s: float = param(5.0, "s", "simulated time", "positive")
    dt_s: float = param(1e-5, "s", "physics time step", "positive")
    drive: SineDriveParams = section(SineDriveParams, "open-loop sinusoidal drive")
    axes: dict[str, AxisParams] = param({}, "-", "per-axis parameters, [axes.A] for axis A")
    contact: ContactParams = section(ContactParams, "gripper-wafer contact")
    control: ControlParams = section(ControlParams, "controller")
    force: ForceParams = section(ForceParams, "force-control task")
    trajectory: TrajectoryParams = section(TrajectoryParams, "motion-control reference")
    sensors: SensorParams = section(SensorParams, "encoder and force sensor")
    uncertainty: UncertaintyParams = section(UncertaintyParams, "plant-model mismatch")
    layout: LayoutParams = section(LayoutParams, "robot layout (model = robot): the file, and overrides of its keys")
    moves: list[MoveParams] = param([], "-", "robot moves, in order ([[moves]])")
    record: RecordParams = section(RecordParams, "recording")

    @property
    def steps_per_sample(self) -> int:
        """Physics steps per controller sample (sample_period_s / dt_s)."""
        return int(round(self.control.sample_period_s / self.dt_s))

    @property
    def n_steps(self) -> int:
        """Number of physics steps: duration_s/dt_s rounded to the nearest integer."""
        return int(round(self.duration_s / self.dt_s))


def parse_set(items: list[str]) -> dict[str, Any]:
    """`key=value` strings -> {dotted key: value}; values are TOML literals, else plain strings."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ScenarioError("--set", item, "KEY=VALUE with a dotted key, e.g. axes.x.friction.F_s=1.5")
        try:
            value = tomllib.loads(f"v = {text.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = text.strip()
        out[key] = value
    return out


def _apply_override(raw: dict, key: str, value: Any) -> None:
    parts = key.split(".")
    node = raw
    for depth, part in enumerate(parts[:-1]):
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise ScenarioError("--set", ".".join(parts[: depth + 1]), "a table, to set keys inside it")
    node[parts[-1]] = value


def resolve_path(name_or_path: str | None) -> Path:
    """A scenario file path, or the name of a shipped scenario (None: the default)."""
    if name_or_path is None:
        name_or_path = DEFAULT_SCENARIO
    path = Path(name_or_path)
    if path.is_file():
        return path
    shipped = shipped_scenarios()
    if path.suffix != ".toml" and path.name == name_or_path and name_or_path in shipped:
        return shipped[name_or_path]
    if path.suffix == ".toml" or path.name != name_or_path:
        raise ScenarioError(str(path), "<file>", "an existing scenario file")
    raise ScenarioError(name_or_path, "<scenario>",
                        f"a scenario file or one of the shipped scenarios ({', '.join(shipped)})")


def load(name_or_path: str | None = None, overrides: dict[str, Any] | None = None) -> Scenario:
    """Read, override and validate a scenario. Raises ScenarioError on any bad input."""
    path = resolve_path(name_or_path)
    raw = _read_toml(path)
    overrides = overrides or {}
    for key, value in overrides.items():
        _apply_override(raw, key, value)
    raw.setdefault("name", path.stem)
    return from_raw(raw, str(path), set(overrides), base_dir=path.parent)


def _read_toml(path: Path) -> dict[str, Any]:
    """A TOML file's contents; a ScenarioError naming the file when it cannot be read or parsed."""
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(str(path), "<syntax>", f"valid TOML ({exc})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(path), "<file>", f"a readable text file ({exc})") from None


def resolve_layout(name_or_path: str, base_dir: Path | None = None) -> Path:
    """A layout file path (relative ones next to the scenario first), or the name of a
    shipped layout (scenarios/layouts/NAME.toml)."""
    path = Path(name_or_path)
    if base_dir is not None and not path.is_absolute() and (base_dir / path).is_file():
        return base_dir / path
    if path.is_file():
        return path
    shipped = scenarios_dir() / "layouts" / f"{name_or_path}.toml"
    if path.suffix != ".toml" and shipped.is_file():
        return shipped
    names = ", ".join(p.stem for p in sorted((scenarios_dir() / "layouts").glob("*.toml")))
    raise FileNotFoundError(f"a layout file or one of the shipped layouts ({names})")


def _flat_keys(table: dict, prefix: str) -> set[str]:
    keys = set()
    for k, v in table.items():
        keys.add(prefix + k)
        if isinstance(v, dict):
            keys |= _flat_keys(v, prefix + k + ".")
    return keys


def _deep_merge(base: dict, top: dict) -> dict:
    out = dict(base)
    for k, v in top.items():
        out[k] = _deep_merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def from_raw(raw: dict[str, Any], source: str = "<scenario>", set_keys: set[str] = frozenset(),
             base_dir: Path | None = None) -> Scenario:
    """Validate a raw mapping (as read from TOML) into a Scenario.

    base_dir: where relative paths in the scenario (layout.file) are looked up first.
    """
    layout_source, scenario_layout_keys = None, set()
    if raw.get("model") == "robot":
        # The layout file underneath, the scenario's [layout] table and --set on top of it.
        table = raw.get("layout", {})
        if not isinstance(table, dict):
            raise ScenarioError("--set" if "layout" in set_keys else source, "layout",
                                "a table with file = \"NAME\" and layout overrides", table)
        scenario_layout_keys = {"layout." + k for k in _flat_keys(table, "")}
        name = table.get("file", "gantry")
        try:
            layout_path = resolve_layout(str(name), base_dir)
        except FileNotFoundError as exc:
            key = "layout.file"
            raise ScenarioError("--set" if key in set_keys else source, key, str(exc), name) from None
        layout_raw = _read_toml(layout_path)
        layout_source = str(layout_path)
        raw = {**raw, "layout": _deep_merge(layout_raw, table)}

    def origin(key: str) -> str:
        key = re.sub(r"\[\d+\]", "", key)  # moves[2].to.x comes from whoever set "moves"
        parts = key.split(".")
        overridden = (any(".".join(parts[:i]) in set_keys for i in range(1, len(parts) + 1))
                      or any(k.startswith(key + ".") for k in set_keys))
        if overridden:
            return "--set"
        if layout_source and key.startswith("layout.") and key not in scenario_layout_keys:
            return layout_source
        return source

    scenario = from_mapping(Scenario, raw, origin)
    return _check_consistency(scenario, origin)


def _check_consistency(s: Scenario, origin) -> Scenario:
    """Checks that involve more than one value; fills in the model's default axes."""
    if s.model not in MODEL_AXES:
        raise ScenarioError(origin("model"), "model", f"one of {', '.join(MODEL_AXES)}", s.model)
    names = MODEL_AXES[s.model]
    if s.model == "robot":
        if s.axes:
            raise ScenarioError(origin("axes"), "axes", "no [axes] for the robot: its axes are in the layout "
                                "([layout.axes.A])")
        check_layout(s.layout, origin)
        axes = {}
        for i, move in enumerate(s.moves):
            for axis, target in move.to.items():
                key = f"moves[{i}].to.{axis}"
                if axis not in names:
                    raise ScenarioError(origin(key), key, f"an axis of the robot ({', '.join(names)})")
                st = s.layout.axes[axis]
                if not st.min_pos < target < st.max_pos:
                    raise ScenarioError(origin(key), key, f"a target strictly within the end stops ({st.min_pos}, "
                                        f"{st.max_pos}) of layout.axes.{axis}", target)
    else:
        for axis in s.axes:
            if axis not in names:
                key = f"axes.{axis}"
                raise ScenarioError(origin(key), key, f"an axis of model {s.model} ({', '.join(names)})")
        if s.moves:
            raise ScenarioError(origin("moves"), "moves", "no [[moves]] on the single-stage bench (use [trajectory])")
        axes = {name: s.axes.get(name, AxisParams()) for name in names}
    for name, axis in axes.items():
        if axis.friction.F_s < axis.friction.F_c:
            key = f"axes.{name}.friction.F_s"
            raise ScenarioError(origin(key), key, f"F_s >= F_c = {axis.friction.F_c}", axis.friction.F_s)
    if s.duration_s / s.dt_s > MAX_STEPS:
        raise ScenarioError(origin("dt_s"), "dt_s", f"at most {MAX_STEPS:.0e} steps in duration_s = {s.duration_s:g} s",
                            s.dt_s)
    if s.record.every_n_steps > MAX_STEPS:
        key = "record.every_n_steps"
        raise ScenarioError(origin(key), key, f"an integer <= {MAX_STEPS:.0e}", s.record.every_n_steps)
    if s.dt_s > s.duration_s:
        raise ScenarioError(origin("dt_s"), "dt_s", f"a time step <= duration_s = {s.duration_s}", s.dt_s)
    ratio = s.control.sample_period_s / s.dt_s
    if s.control.mode != "open_loop" and (abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1):
        key = "control.sample_period_s"
        raise ScenarioError(origin(key), key, f"a whole multiple (>= 1) of dt_s = {s.dt_s:g} s",
                            s.control.sample_period_s)
    if s.control.mode == "open_loop" and s.drive.axis not in names:
        raise ScenarioError(origin("drive.axis"), "drive.axis", f"an axis of model {s.model} ({', '.join(names)})",
                            s.drive.axis)
    force_axes = ("z",) if s.model == "robot" else ("x",)
    if s.control.mode == "force" and s.force.axis not in force_axes:
        raise ScenarioError(origin("force.axis"), "force.axis", f"one of {', '.join(force_axes)} for model {s.model}",
                            s.force.axis)
    if s.control.mode != "open_loop" and s.control.sample_period_s / s.control.estimator.tau > MAX_SAMPLES_PER_TAU:
        key = "control.estimator.tau"
        raise ScenarioError(origin(key), key, f"tau >= sample_period_s/{MAX_SAMPLES_PER_TAU:g} = "
                            f"{s.control.sample_period_s / MAX_SAMPLES_PER_TAU:g} s (a faster estimator has "
                            f"settled within one sample; its discretization is then only rounding)",
                            s.control.estimator.tau)
    if s.control.mode != "open_loop" and s.control.gains.eta <= 1.0:
        key = "control.gains.eta"
        raise ScenarioError(origin(key), key, "eta > 1 (the boundary-layer bound needs eta^2 - 1 > 0)",
                            s.control.gains.eta)
    return dataclasses.replace(s, axes=axes)
