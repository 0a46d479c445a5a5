"""Scenario files: TOML schema, validation and `--set` overrides.

A scenario is a TOML file whose keys map one to one onto the dataclasses
below (units in each field's metadata, listed by `microrobot keys` and in
docs/keys.md). It names its plant, a layout file (`[layout] file = ...`, the
single-stage bench by default), and may override any layout key under
`[layout]`. Missing keys take their defaults; unknown keys, wrong types,
non-finite numbers and out-of-range values are errors that name the file (or
`--set`), the dotted key and what was expected; a key that a redesign replaced
names the key that replaces it.

`base = "pick_and_place_gantry"` (a shipped name, or a path relative to the file)
builds a scenario on another: the file then holds only the keys that differ
(read_with_bases; docs/scenarios.md).
"""
from __future__ import annotations

import difflib

import dataclasses
import math
import re
import tomllib
from pathlib import Path
from typing import Any

from microrobot.control.config import AxisControlParams, ControlGains, ControlParams, ForceParams, UncertaintyParams
from microrobot.control.force_profile import check as check_profile
from microrobot.control.registry import AUTO_GAINS
from microrobot.control.open_loop import DriveParams
from microrobot.identification.experiment import IdentifyParams
from microrobot.identification.experiment import check as check_identify
from microrobot.plant.layout import LayoutParams
from microrobot.plant.layout import check as check_layout
from microrobot.schema.params import ScenarioError, from_mapping, iter_keys, param, section, toml_key
from microrobot.physics.sensors import SensorParams
from microrobot.physics import thermal as thermal_drift
from microrobot.physics.thermal import ThermalParams
from microrobot.tasks.params import ScheduleParams, TaskParams
from microrobot.tasks.registry import read_params, task_keys, task_kind
from microrobot.schema.resources import scenarios_dir, shipped_scenarios

DEFAULT_SCENARIO = "pick_and_place_gantry"
DEFAULT_LAYOUT = "single_stage"
NAME_RE = re.compile(r"[A-Za-z0-9._-]{1,100}")  # a scenario name is a directory name under runs/
MAX_STEPS = 1e12  # physics steps in one run: far beyond any useful run, well inside int64
MAX_SAMPLES_PER_TAU = 200.0  # sample_period_s / estimator tau beyond which the estimator is meaningless
MOVE_KINDS = ("point_to_point", "sine")

# Keys the plant-schema redesign replaced: (pattern on the dotted key, what replaces it).
REPLACED_KEYS = (
    (r"model", 'layout.file ("single_stage": the bench; "gantry", "wafer_stage": the robot)'),
    (r"axes\.(\w+)\.mass_kg", r"layout.axes.\1.carriage_mass_kg"),
    (r"axes\.(\w+)\.travel_m", r"layout.axes.\1.min_pos and layout.axes.\1.max_pos (the end stops)"),
    (r"axes\.(\w+)\.(.+)", r"layout.axes.\1.\2"),
    (r"axes", "layout.axes"),
    (r"contact\.initial_gap_m", "layout.tool.clearance_m"),
    (r"contact\.(\w+)", r"layout.contact.\1"),
    (r"contact", "layout.contact"),
    (r"trajectory\.start_m", "layout.axes.A.home"),
    (r"trajectory\.target_m", "[[moves]] to = {A = TARGET}"),
    (r"trajectory\.max_vel_m_per_s", "layout.axes.A.max_vel"),
    (r"trajectory\.max_acc_m_per_s2", "layout.axes.A.max_acc"),
    (r"trajectory\.max_jerk_m_per_s3", "layout.axes.A.max_jerk"),
    (r"trajectory\.(kind|amplitude_m|frequency_hz)", '[[moves]] kind = "sine" with axis, amplitude, frequency_hz'),
    (r"trajectory", "[[moves]]"),
    (r"layout\.gripper\.(\w+)", r"layout.tool.\1"),
    (r"layout\.gripper", "layout.tool"),
    (r"(layout\.)?parts\.pull_off_n\.finger", "layout.parts.pull_off_n.finger_left and .finger_right (one per finger)"),
)


@dataclasses.dataclass(frozen=True)
class RecordParams:
    """What is kept of a run."""

    every_n_steps: int = param(10, "-", "write one time-series row every N physics steps", "positive")
    timeseries: bool = param(True, "-", "write timeseries.parquet (metrics are computed either way)")
    csv: bool = param(False, "-", "also write timeseries.csv")


@dataclasses.dataclass(frozen=True)
class SteppingParams:
    """Adaptive time stepping (kernel/loop.py): the large step dt_max_s where nothing can touch, dt_s elsewhere."""

    adaptive: bool = param(False, "-", "take the large step dt_max_s while no contact can occur within it (and "
                           "within settle_s after it), every axis is under a sampled controller and no free body "
                           "moves; dt_s otherwise")
    dt_max_s: float = param(0.0, "s", "the large step (0: control.sample_period_s); a whole multiple of dt_s that "
                            "divides control.sample_period_s", "nonnegative")
    min_gap_m: float = param(0.5e-3, "m", "the smallest tool-work separation a large step may start from, on top "
                             "of the travel bound (so that the last 0.5 mm of an approach and its deceleration are "
                             "at dt_s)", "positive")
    settle_s: float = param(0.01, "s", "contact-free time at dt_s before the first large step, and the time "
                            "at dt_s kept before any contact at the current speed bound", "nonnegative")


@dataclasses.dataclass(frozen=True)
class MoveParams:
    """One phase of motion ([[moves]] entry): a synchronized point-to-point move, or a sine on one axis."""

    kind: str = param("point_to_point", "-", "point_to_point: all named axes to their targets together; "
                      "sine: one axis oscillates about where it is", choices=MOVE_KINDS)
    to: dict[str, float] = param({}, "m (rad)", "point_to_point: target per axis, e.g. {x = 0.05, z = -0.01}; "
                                 "axes not named stay where they are")
    dwell_s: float = param(0.0, "s", "wait after the move (sine: how long it runs; 0: to the end of the run)",
                           "nonnegative")
    axis: str = param("", "-", "sine: the axis")
    amplitude: float = param(0.0, "m (rad)", "sine: amplitude")
    frequency_hz: float = param(1.0, "Hz", "sine: frequency", "positive")


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A complete, validated run description (SI units throughout)."""

    name: str = param("scenario", "-", "scenario name, a plain file name: it names runs/<name>/ (default: the file name without .toml)")
    base: str = param("", "-", "the scenario this file builds on: a shipped scenario's name or a file path (its keys "
                      "underneath this file's; recorded in scenario.json; \"\": none). Not an override")
    description: str = param("", "-", "one line shown by `microrobot list`")
    duration_s: float = param(5.0, "s", "simulated time", "positive")
    dt_s: float = param(1e-5, "s", "physics time step", "positive")
    layout: LayoutParams = section(LayoutParams, "the plant: the layout file, and overrides of its keys")
    drive: DriveParams = section(DriveParams, "open-loop drive")
    control: ControlParams = section(ControlParams, "controller")
    force: ForceParams = section(ForceParams, "force-control task")
    moves: list[MoveParams] = param([], "-", "moves, in order ([[moves]])")
    # task.kind selects the dataclass that reads the rest of [task] (tasks/registry.py TASK_KINDS).
    task: TaskParams = section(ScheduleParams, "what the robot does (task.kind: tasks/registry.py)")
    identify: IdentifyParams = section(IdentifyParams, "a friction/ripple identification experiment on one "
                                       "axis (docs/identify.md)")
    sensors: SensorParams = section(SensorParams, "encoders and force sensor")
    uncertainty: UncertaintyParams = section(UncertaintyParams, "plant-model mismatch")
    record: RecordParams = section(RecordParams, "what is written")
    stepping: SteppingParams = section(SteppingParams, "time stepping: the large step where nothing touches")
    thermal: ThermalParams = section(ThermalParams, "the machine's temperature history: its structure expands "
                                     "and the tip drifts against the wafer (physics/thermal.py; materials: "
                                     "layout.thermal)")

    @property
    def steps_per_sample(self) -> int:
        """Physics steps per controller sample (sample_period_s / dt_s)."""
        return int(round(self.control.sample_period_s / self.dt_s))

    @property
    def steps_per_large_step(self) -> int:
        """Physics steps dt_s in one large step of adaptive stepping (1: adaptive stepping off)."""
        if not self.stepping.adaptive:
            return 1
        return int(round((self.stepping.dt_max_s or self.control.sample_period_s) / self.dt_s))

    @property
    def n_steps(self) -> int:
        """Number of physics steps: duration_s/dt_s rounded to the nearest integer."""
        return int(round(self.duration_s / self.dt_s))

    @property
    def force_axis(self) -> str | None:
        """The force-controlled axis (force mode), else None."""
        return self.layout.force_axis(self.force.axis) if self.control.mode == "force" else None


def replaced_key(key: str) -> str | None:
    """What replaces a removed scenario key, or None if the key was never part of the schema."""
    for pattern, new in REPLACED_KEYS:
        if re.fullmatch(pattern, key):
            return re.sub(pattern, new, key) if "\\" in new else new
    return None


def parse_set(items: list[str], source: str = "--set") -> dict[str, Any]:
    """`key=value` strings -> {dotted key: value}; values are TOML literals, else plain strings."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ScenarioError(source, item, "KEY=VALUE with a dotted key, e.g. layout.axes.x.friction.F_s=1.5")
        out[key] = parse_literal(text.strip(), source, key)
    return out


def parse_literal(text: str, source: str, key: str) -> Any:
    """A TOML literal (a number, true, "text", [..], {..}); anything else is taken as a plain string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text
    except ValueError as exc:  # Python's 4300-digit limit on integer literals
        raise ScenarioError(source, key, f"a number in float range ({exc.args[0].split(';')[0]})") from None


def _apply_override(raw: dict, key: str, value: Any, label: str = "--set") -> None:
    parts = key.split(".")
    node = raw
    for depth, part in enumerate(parts[:-1]):
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise ScenarioError(label, ".".join(parts[: depth + 1]), "a table, to set keys inside it")
    node[parts[-1]] = value


def _is_file(path: Path) -> bool:
    try:
        return path.is_file()
    except OSError:  # a name too long for the file system, say: no such file
        return False


def resolve_path(name_or_path: str | None) -> Path:
    """A scenario file path, or the name of a shipped scenario (None: the default)."""
    if name_or_path is None:
        name_or_path = DEFAULT_SCENARIO
    path = Path(name_or_path)
    if _is_file(path):
        return path
    shipped = shipped_scenarios()
    if path.suffix != ".toml" and path.name == name_or_path and name_or_path in shipped:
        return shipped[name_or_path]
    if path.suffix == ".toml" or path.name != name_or_path:
        raise ScenarioError(str(path), "<file>", "an existing scenario file")
    raise ScenarioError(name_or_path, "<scenario>", f"a scenario file or one of the shipped scenarios "
                        f"({_did_you_mean(name_or_path, shipped)})")


def _did_you_mean(name: str, shipped) -> str:
    """The closest shipped names to a misspelled one, or where to find them all."""
    close = difflib.get_close_matches(name, list(shipped), n=3, cutoff=0.6)
    every = f"`microrobot list` shows all {len(shipped)}"
    return f"did you mean {' or '.join(close)}? {every}" if close else every


def load(name_or_path: str | None = None, overrides: dict[str, Any] | None = None,
         labels: dict[str, str] | None = None) -> Scenario:
    """Read, override and validate a scenario. Raises ScenarioError on any bad input.

    labels: what to call the source of an override in messages (default "--set"; a sweep says "--vary")."""
    path = resolve_path(name_or_path)
    overrides = overrides or {}
    if "base" in overrides:
        raise ScenarioError((labels or {}).get("base", "--set"), "base", "a key of a scenario file (the scenario it "
                            "builds on), not an override: write a file with base = \"NAME\" and the keys that differ")
    raw, sources = read_with_bases(path)
    for key, value in overrides.items():
        _apply_override(raw, key, value, (labels or {}).get(key, "--set"))
    raw.setdefault("name", path.stem)
    return from_raw(raw, str(path), set(overrides), base_dir=path.parent, labels=labels, key_sources=sources)


def load_auto_tuned(name_or_path: str, overrides: dict[str, Any] | None = None,
                    layout_dir: Path | None = None) -> Scenario:
    """A scenario with the gains it gives dropped ([control.gains], [control.axes]) and control.tuning =
    "auto", then `overrides`: what the tuner makes of it (tests/test_tuning.py, scripts/tuning_table.py).
    layout_dir: where a layout file named in the overrides is looked up first (default: the scenario's)."""
    path = resolve_path(name_or_path)
    raw, sources = read_with_bases(path)
    control = raw.setdefault("control", {})
    control.pop("gains", None)
    control.pop("axes", None)
    control["tuning"] = "auto"
    overrides = overrides or {}
    for key, value in overrides.items():
        _apply_override(raw, key, value)
    raw.setdefault("name", path.stem)
    return from_raw(raw, str(path), set(overrides), base_dir=layout_dir or path.parent, key_sources=sources)


def resolve_base(base: str, here: Path, source: str) -> Path:
    """The file a `base = ...` names: a path (relative ones from `here`, the directory of the file
    that names it) or the name of a shipped scenario; a ScenarioError on `source`'s key `base` if none."""
    path = Path(base)
    candidate = path if path.is_absolute() else here / path
    if _is_file(candidate):
        return candidate
    shipped = shipped_scenarios()
    if path.suffix != ".toml" and path.name == base and base in shipped:
        return shipped[base]
    raise ScenarioError(source, "base", f"a shipped scenario ({_did_you_mean(base, shipped)}) or a scenario file (a "
                        f"relative path from {here.absolute()})", base)


def read_with_bases(path: Path, chain: tuple[Path, ...] = ()) -> tuple[dict[str, Any], dict[str, str]]:
    """A scenario file's raw table on top of its base's (and the base's base's ...), deep-merged:
    tables merge key by key, anything else (a value, an array, an array of tables such as [[moves]]
    or [[task.parts]]) replaces the base's as a whole. `name` is never inherited (it defaults to the
    file's own name); a relative layout.file of a base keeps resolving from the base's directory.

    Returns (raw, sources): sources maps each dotted key to the file that set it, for messages."""
    raw = read_toml(path)
    src = str(path)
    own = {k: src for k in _flat_keys(raw, "") if k != "base"}
    if "base" not in raw:
        return raw, own
    base = raw.pop("base")
    if not isinstance(base, str) or not base:
        raise ScenarioError(src, "base", "a shipped scenario name or a scenario file path", base)
    base_path = resolve_base(base, path.parent, src)
    chain = chain + (path.resolve(),)
    if base_path.resolve() in chain:
        loop = " -> ".join(str(p) for p in chain[chain.index(base_path.resolve()):] + (base_path.resolve(),))
        raise ScenarioError(src, "base", f"a base that does not lead back to this file (a cycle: {loop})", base)
    base_raw, sources = read_with_bases(base_path, chain)
    base_raw.pop("name", None)
    base_raw.pop("base", None)  # the base's own base is its business: this file records the one it names
    layout = base_raw.get("layout")
    if isinstance(layout, dict) and isinstance(layout.get("file"), str):
        file = Path(layout["file"])
        if not file.is_absolute() and _is_file(base_path.parent / file):  # the base's own layout file
            base_raw["layout"] = {**layout, "file": str(base_path.parent / file)}
    sources = {k: v for k, v in sources.items() if k != "name"}
    return {**_deep_merge(base_raw, raw), "base": base}, {**sources, **own, "base": src}


def read_toml(path: Path) -> dict[str, Any]:
    """A TOML file's contents; a ScenarioError naming the file when it cannot be read or parsed."""
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(str(path), "<syntax>", f"valid TOML ({exc})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(path), "<file>", f"a readable text file ({exc})") from None
    except ValueError as exc:  # Python's 4300-digit limit on integer literals
        raise ScenarioError(str(path), "<syntax>", f"numbers in float range ({exc.args[0].split(';')[0]})") from None


def resolve_layout(name_or_path: str, base_dir: Path | None = None) -> Path:
    """A layout file path (relative ones next to the scenario first), or the name of a
    shipped layout (scenarios/layouts/NAME.toml)."""
    path = Path(name_or_path)
    if base_dir is not None and not path.is_absolute() and _is_file(base_dir / path):
        return base_dir / path
    if _is_file(path):
        return path
    shipped = scenarios_dir() / "layouts" / f"{name_or_path}.toml"
    if path.suffix != ".toml" and _is_file(shipped):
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
             base_dir: Path | None = None, labels: dict[str, str] | None = None,
             key_sources: dict[str, str] | None = None) -> Scenario:
    """Validate a raw mapping (as read from TOML) into a Scenario.

    base_dir: where relative paths in the scenario (layout.file) are looked up first.
    key_sources: the file each dotted key came from (a scenario built on a base); others: source.
    """
    def origin(key: str) -> str:
        key = re.sub(r"\[\d+\]", "", key)  # moves[2].to.x comes from whoever set "moves"
        parts = key.split(".")
        setters = [".".join(parts[:i]) for i in range(1, len(parts) + 1) if ".".join(parts[:i]) in set_keys]
        setters += [k for k in set_keys if k.startswith(key + ".")]
        if setters:
            return (labels or {}).get(setters[0], "--set")
        if key.startswith("layout.") and key not in scenario_layout_keys:
            return layout_source
        if key_sources:
            for i in range(len(parts), 0, -1):
                if ".".join(parts[:i]) in key_sources:
                    return key_sources[".".join(parts[:i])]
        return source

    # The layout file underneath, the scenario's [layout] table and --set on top of it.
    table = raw.get("layout", {})
    if not isinstance(table, dict):
        raise ScenarioError("--set" if "layout" in set_keys else source, "layout",
                            "a table with file = \"NAME\" and layout overrides", table)
    scenario_layout_keys = {"layout." + k for k in _flat_keys(table, "")}
    name = table.get("file", DEFAULT_LAYOUT)
    try:
        layout_path = resolve_layout(str(name), base_dir)
    except FileNotFoundError as exc:
        key = "layout.file"
        raise ScenarioError("--set" if key in set_keys else source, key, str(exc), name) from None
    layout_source = str(layout_path)
    raw = {**raw, "layout": _deep_merge(read_toml(layout_path), table)}
    axis_gains = _axis_gains_keys(raw)
    raw = _merge_axis_gains(raw, origin)

    task = read_params(raw.get("task", {}), origin, replaced_key)  # by its kind
    scenario = from_mapping(Scenario, {k: v for k, v in raw.items() if k != "task"}, origin, replaced=replaced_key)
    control = raw.get("control", {})
    given = set(control.get("gains", {})) if isinstance(control, dict) and isinstance(control.get("gains"), dict) \
        else set()
    scenario = _leave_to_tuner(scenario, given, axis_gains)
    scenario = _check_consistency(dataclasses.replace(scenario, task=task), origin, axis_gains)
    force = raw.get("force")
    profile = force.get("profile") if isinstance(force, dict) else None
    check_profile(scenario.force.profile, set(profile) if isinstance(profile, dict) else set(),
                  scenario.force.desired_n, scenario.control.mode, scenario.control.sample_period_s, origin,
                  pull_allowed=scenario.layout.adhesion.tip_wafer.on)
    return scenario


def _leave_to_tuner(s: Scenario, given: set[str], axis_gains: dict[str, set[str]]) -> Scenario:
    """Every gain of an axis under tuning = "auto" that the scenario does not give (in [control.gains] or
    its [control.axes.A.gains]) set to NaN: design/tuning.py chooses it when the model is built."""
    fields = {f.name: toml_key(f) for f in dataclasses.fields(ControlGains) if f.name in AUTO_GAINS}
    axes = dict(s.control.axes)
    for name in s.layout.axes:
        if s.control.tuning_of(name) != "auto":
            continue
        named = given | axis_gains.get(name, set())
        nan = {f: math.nan for f, key in fields.items() if key not in named}
        if nan:
            tuning = axes[name].tuning if name in axes else ""
            axes[name] = AxisControlParams(gains=dataclasses.replace(s.control.gains_of(name), **nan), tuning=tuning)
    if axes == s.control.axes:
        return s
    return dataclasses.replace(s, control=dataclasses.replace(s.control, axes=axes))


def schema_keys():
    """(dotted key, type name, unit, default, doc) of every scenario key, [task] with every kind's keys
    (each kind's doc prefixed by its kind)."""
    for row in iter_keys(Scenario):
        if row[0] == "task.kind":
            yield from task_keys()
        elif not row[0].startswith("task."):
            yield row


def _axis_gains_keys(raw: dict) -> dict[str, set[str]]:
    """The gains each [control.axes.A.gains] table names itself (before _merge_axis_gains): a gain not
    among them came from [control.gains], and an error in it is reported there."""
    axes = raw.get("control", {}).get("axes") if isinstance(raw.get("control"), dict) else None
    if not isinstance(axes, dict):
        return {}
    return {axis: set(t["gains"]) for axis, t in axes.items()
            if isinstance(t, dict) and isinstance(t.get("gains"), dict)}


def gains_key(axis: str, name: str, axis_gains: dict[str, set[str]]) -> str:
    """The key a user wrote for gain `name` of `axis`: control.axes.A.gains.NAME if that axis's table
    names it, else control.gains.NAME (the value every other axis shares)."""
    return f"control.axes.{axis}.gains.{name}" if name in axis_gains.get(axis, ()) else f"control.gains.{name}"


def _merge_axis_gains(raw: dict, origin) -> dict:
    """[control.axes.A.gains] on top of [control.gains], so a per-axis table overrides only what it names.
    [control.gains] is validated on its own first, so that a bad value there is reported as the
    control.gains key of the file that wrote it, not as every axis's merged copy (which a base file's
    [control.axes.A.gains] table would attribute to the base)."""
    control = raw.get("control")
    if not isinstance(control, dict) or not isinstance(control.get("axes"), dict):
        return raw
    base = control.get("gains", {})
    from_mapping(ControlGains, base, origin, "control.gains.", replaced_key)
    axes = {}
    for axis, table in control["axes"].items():
        if isinstance(table, dict) and isinstance(table.get("gains", {}), dict) and isinstance(base, dict):
            table = {**table, "gains": _deep_merge(base, table.get("gains", {}))}
        axes[axis] = table
    return {**raw, "control": {**control, "axes": axes}}


def _check_consistency(s: Scenario, origin, axis_gains: dict[str, set[str]] | None = None) -> Scenario:
    """Checks that involve more than one value."""
    layout = check_layout(s.layout, origin)
    thermal_drift.check(s.thermal, layout.tool.approach, origin)
    names = tuple(layout.axes)
    if not names:
        raise ScenarioError(origin("layout.axes"), "layout.axes", "at least one stage")
    for i, move in enumerate(s.moves):
        if move.kind == "sine":
            key = f"moves[{i}].axis"
            if move.axis not in names:
                raise ScenarioError(origin(key), key, f"a stage of the layout ({', '.join(names)})", move.axis)
            st = layout.axes[move.axis]
            if not (st.min_pos < st.home - abs(move.amplitude) and st.home + abs(move.amplitude) < st.max_pos):
                key = f"moves[{i}].amplitude"
                raise ScenarioError(origin(key), key, f"a sine about home within the end stops ({st.min_pos}, "
                                    f"{st.max_pos}) of layout.axes.{move.axis}", move.amplitude)
        for axis, target in move.to.items():
            key = f"moves[{i}].to.{axis}"
            if axis not in names:
                raise ScenarioError(origin(key), key, f"a stage of the layout ({', '.join(names)})")
            st = layout.axes[axis]
            if not st.min_pos < target < st.max_pos:
                raise ScenarioError(origin(key), key, f"a target strictly within the end stops ({st.min_pos}, "
                                    f"{st.max_pos}) of layout.axes.{axis}", target)
    for axis in s.control.axes:
        if axis not in names:
            key = f"control.axes.{axis}"
            raise ScenarioError(origin(key), key, f"a stage of the layout ({', '.join(names)})")
    if not NAME_RE.fullmatch(s.name) or s.name in (".", ".."):
        raise ScenarioError(origin("name"), "name", "a plain file name (letters, digits, '.', '_', '-'; at most 100 "
                            "characters; it names the run directory runs/<name>/)", s.name)
    if s.duration_s / s.dt_s > MAX_STEPS:
        raise ScenarioError(origin("duration_s"), "duration_s", f"at most {MAX_STEPS:.0e} physics steps of "
                            f"dt_s = {s.dt_s:g} s", s.duration_s)
    steps = s.duration_s / s.dt_s
    if abs(steps - round(steps)) > 1e-6 * max(steps, 1.0):
        raise ScenarioError(origin("duration_s"), "duration_s", f"a whole multiple of dt_s = {s.dt_s:g} s (it would "
                            f"simulate {round(steps) * s.dt_s:g} s)", s.duration_s)
    if s.record.every_n_steps > MAX_STEPS:
        key = "record.every_n_steps"
        raise ScenarioError(origin(key), key, f"an integer <= {MAX_STEPS:.0e}", s.record.every_n_steps)
    if s.dt_s > s.duration_s:
        raise ScenarioError(origin("dt_s"), "dt_s", f"a time step <= duration_s = {s.duration_s}", s.dt_s)
    ratio = s.control.sample_period_s / s.dt_s
    if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
        key = "control.sample_period_s"
        raise ScenarioError(origin(key), key, f"a whole multiple (>= 1) of dt_s = {s.dt_s:g} s",
                            s.control.sample_period_s)
    dt_max = s.stepping.dt_max_s or s.control.sample_period_s
    big, per_sample = dt_max / s.dt_s, s.control.sample_period_s / dt_max
    if abs(big - round(big)) > 1e-9 * big or round(big) < 1 or abs(per_sample - round(per_sample)) > 1e-9 * per_sample \
            or round(per_sample) < 1:
        key = "stepping.dt_max_s"
        raise ScenarioError(origin(key), key, f"0, or a whole multiple of dt_s = {s.dt_s:g} s that divides "
                            f"control.sample_period_s = {s.control.sample_period_s:g} s", s.stepping.dt_max_s)
    if s.control.mode == "open_loop" and s.drive.axis not in names:
        raise ScenarioError(origin("drive.axis"), "drive.axis", f"a stage of the layout ({', '.join(names)})",
                            s.drive.axis)
    if s.control.mode == "open_loop" and s.drive.kind == "sine" and s.drive.frequency_hz * s.dt_s > 0.05:
        # 20 steps a period at least: a sine sampled coarser is not the drive it names (and at 1/(2 dt)
        # it is not a sine at all)
        key = "drive.frequency_hz"
        raise ScenarioError(origin(key), key, f"at most 0.05/dt_s = {0.05 / s.dt_s:g} Hz (20 steps a period)",
                            s.drive.frequency_hz)
    if s.control.mode == "force":
        axis = s.force_axis
        pressing = [n for n in names if layout.pressing_direction(n) != 0.0]
        if axis is None or axis not in names or layout.pressing_direction(axis) == 0.0:
            raise ScenarioError(origin("force.axis"), "force.axis", "a linear stage that moves the tip along the "
                                f"tool's approach ({', '.join(pressing) or 'none in this layout'})", s.force.axis)
    check_task = task_kind(s.task.kind).check
    if check_task is not None:
        check_task(s, origin)
    check_identify(s, layout, origin)
    if s.control.mode != "open_loop":
        if s.control.sample_period_s / s.control.estimator.tau > MAX_SAMPLES_PER_TAU:
            key = "control.estimator.tau"
            raise ScenarioError(origin(key), key, f"tau >= sample_period_s/{MAX_SAMPLES_PER_TAU:g} = "
                                f"{s.control.sample_period_s / MAX_SAMPLES_PER_TAU:g} s (a faster estimator has "
                                f"settled within one sample; its discretization is then only rounding)",
                                s.control.estimator.tau)
        for axis in names:
            if s.control.gains_of(axis).eta <= 1.0:
                key = gains_key(axis, "eta", axis_gains or {})
                raise ScenarioError(origin(key), key, "eta > 1 (the boundary-layer bound needs eta^2 - 1 > 0)",
                                    s.control.gains_of(axis).eta)
    return s
