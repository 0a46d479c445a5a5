"""Sweep files: what to run (base scenarios, a grid, random samples) and what passes.

A sweep file is TOML (shipped ones in scenarios/sweeps/):

    name = "layouts"                                   # the sweep's name (default: the file's)
    scenarios = ["pick_and_place_gantry", "pick_and_place_wafer_stage"]   # the variants to compare
    [set]                                              # applied to every case (dotted keys, as --set)
    "sensors.ideal" = false
    [grid]                                             # every combination of these
    "control.gains.K_p" = [1.0, 3.0]                   # values ...
    "control.sample_period_s" = {from = 1e-4, to = 1e-3, count = 3, log = true}   # ... or a range
    "control.gains.K_i" = {scale = [0.5, 1.0, 2.0]}    # ... or factors on each variant's own value
    [sample]                                           # random draws, the same draws for every variant
    count = 16
    seed = 1
    [sample.uniform]                                   # key (a * matches any part) -> distribution
    "layout.axes.*.friction.*" = {relative = 0.05}     # base value times U(0.95, 1.05)
    "layout.parts.friction" = {low = 0.4, high = 0.6}  # U(0.4, 0.6)
    "sensors.seed" = {seed = true}                     # an integer noise seed of its own per sample
    [pass]                                             # what a case must meet (metric -> bound)
    "worst_placement_error_x_m" = {max = 1e-6}
    "successes" = {min = 4}
    [stop]                                             # run the samples in rounds until answered (stopping.py)
    compare = ["worst_placement_error_x_m"]            # ... does each variant differ from the first on it
    min_samples = 8                                    # first look after 8 samples,
    round = 8                                          # then after every 8 more, up to sample.count

Cases: every variant x every grid combination x every sample (one sample of nothing when
`sample.count` is 0). Sample k draws each key from its own generator, seeded by (seed, k, the key),
so a variant sees the same friction draw as the other variants (a paired comparison) and adding
a key does not change the others' draws. `{seed = true}` draws an integer in [0, 2^31) the same
way: with `sensors.seed` each sample gets a noise realization of its own (the same on every
variant), so the sensor noise averages out over the samples instead of adding one fixed offset.
A case's id is a hash of its variant and its values: a resumed sweep recognises the cases it has.

Metrics a criterion can name: the run's metrics (README, Outputs) and, for pick-and-place, its
summary (`successes`, `worst_placement_error_x_m`, ...), and `analysis_stable` (1/0: the linearized
force loop of `microrobot analyze`, force scenarios only).
"""
from __future__ import annotations

import dataclasses
import fnmatch
import hashlib
import itertools
import json
import math
import tomllib
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from microrobot.schema import scenario as scenario_mod
from microrobot.schema.params import ScenarioError
from microrobot.sweeps import stopping

TOP_KEYS = ("name", "description", "scenarios", "set", "grid", "sample", "pass", "stop", "keep_runs")
MAX_CASES = 100_000
SEED_RANGE = 1 << 31  # {seed = true} draws an integer in [0, SEED_RANGE)


@dataclasses.dataclass(frozen=True)
class Criterion:
    metric: str
    low: float | None  # the metric must be >= low (None: no bound)
    high: float | None  # ... and <= high

    def passes(self, value) -> bool:
        if value is None or not isinstance(value, (int, float)) or not math.isfinite(value):
            return False
        return (self.low is None or value >= self.low) and (self.high is None or value <= self.high)

    def describe(self) -> str:
        parts = ([f">= {self.low:g}"] if self.low is not None else []) + ([f"<= {self.high:g}"] if self.high is not None
                                                                         else [])
        return f"{self.metric} {' and '.join(parts)}"


@dataclasses.dataclass(frozen=True)
class Case:
    case_id: str
    index: int
    variant: str  # the base scenario (name or path) this case runs
    sample: int  # -1: no random sample
    values: dict  # dotted key -> value: the set, grid and sample values of this case

    def overrides(self) -> dict:
        return dict(self.values)


@dataclasses.dataclass
class SweepSpec:
    name: str
    path: Path
    text: str
    scenarios: list[str]
    fixed: dict[str, Any]
    grid: dict[str, list]
    sample_count: int
    seed: int
    uniform: dict[str, dict]
    criteria: list[Criterion]
    keep_runs: bool
    description: str = ""
    stop: stopping.StopRule | None = None  # [stop]: run the samples in rounds until the question is answered

    def varied_keys(self) -> list[str]:
        """The grid keys, then the sampled keys (expanded), in a stable order."""
        return list(self.grid) + sorted({k for v in self.scenarios for k in self._sampled_keys(v)} - set(self.grid))

    def _sampled_keys(self, variant: str) -> list[str]:
        flat = _flat_numbers(dataclasses.asdict(scenario_mod.load(variant, self.fixed, self._labels())))
        keys = []
        for pattern in self.uniform:
            matched = [k for k in flat if fnmatch.fnmatchcase(k, pattern)]
            keys += [k for k in matched if k not in keys]
        return keys

    def _labels(self) -> dict[str, str]:
        return {k: str(self.path) for k in self.fixed}

    def cases(self) -> list[Case]:
        """Every case, validated: each one's scenario loads (errors name the sweep file and the key)."""
        out = []
        axes = [v["scale"] if isinstance(v, dict) else v for v in self.grid.values()]
        scaled = {k for k, v in self.grid.items() if isinstance(v, dict)}
        samples = range(self.sample_count) if self.sample_count else [-1]
        n = len(self.scenarios) * math.prod(len(v) for v in axes) * len(samples)  # before making any of them
        if n > MAX_CASES:
            raise ScenarioError(str(self.path), "sample.count" if len(samples) > MAX_CASES else "grid",
                                f"at most {MAX_CASES} cases", n)
        combos = list(itertools.product(*axes)) if self.grid else [()]
        seen: dict[str, Case] = {}
        for variant in self.scenarios:
            base = scenario_mod.load(variant, self.fixed, self._labels())
            flat = _flat_numbers(dataclasses.asdict(base))
            sampled = self._sampled_keys(variant)
            for combo in combos:
                for k in samples:
                    values = dict(self.fixed)
                    for key, v in zip(self.grid, combo):
                        if key in scaled and key not in flat:
                            raise ScenarioError(str(self.path), f"grid.{key}", f"a numeric key of {variant} to scale",
                                                key)
                        values[key] = float(flat[key] * v) if key in scaled else v
                    if k >= 0:
                        for key in sampled:
                            if key not in self.grid:
                                values[key] = self._draw(key, k, values.get(key, flat[key]))
                    case_id = hashlib.sha1(json.dumps([variant, values], sort_keys=True, default=repr)
                                           .encode()).hexdigest()[:16]
                    labels = {key: str(self.path) for key in values}
                    try:
                        scenario_mod.load(variant, values, labels)  # fail before running anything
                    except ScenarioError as exc:
                        raise _named_here(exc, str(self.path), variant, values) from None
                    if case_id in seen:  # the same run twice: it would be stored once, and the count lie
                        twice = seen[case_id]
                        if self.scenarios.count(variant) > 1:
                            key, got = "scenarios", self.scenarios
                        elif twice.sample != k:
                            key, got = "sample.count", self.sample_count
                        else:
                            key, got = "grid", dict(self.grid)
                        raise ScenarioError(str(self.path), key, "values that make every case a different run "
                                            f"(two cases would both run {variant} with {values}; [sample] needs "
                                            f"[sample.uniform] keys to differ)" if key == "sample.count" else
                                            "values that make every case a different run (two cases would both "
                                            f"run {variant} with {values})", got)
                    seen[case_id] = Case(case_id, len(out), variant, k, values)
                    out.append(seen[case_id])
        return out

    def _draw(self, key: str, k: int, base_value: float) -> float:
        pattern = next(p for p in self.uniform if fnmatch.fnmatchcase(key, p))
        dist = self.uniform[pattern]
        rng = np.random.default_rng([self.seed, k, zlib.crc32(key.encode())])
        if "seed" in dist:
            return int(rng.integers(0, SEED_RANGE))
        u = float(rng.uniform(0.0, 1.0))
        if "relative" in dist:
            r = dist["relative"]
            return float(base_value * (1.0 - r + 2.0 * r * u))
        return float(dist["low"] + (dist["high"] - dist["low"]) * u)


def _flat_numbers(table: dict, prefix: str = "") -> dict[str, float]:
    out = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flat_numbers(v, key + "."))
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            out[key] = float(v)
    return out


def is_sweep_file(path_or_name: str) -> bool:
    """A .toml file with a `scenarios` list at the top: a sweep file, not a scenario."""
    p = Path(path_or_name)
    if p.suffix != ".toml" or not p.is_file():
        return False
    try:
        return isinstance(tomllib.loads(p.read_text()).get("scenarios"), list)
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return False


def load(path: Path) -> SweepSpec:
    """Read and validate a sweep file; ScenarioError names the file and the key."""
    src = str(path)
    try:
        text = path.read_text()
        raw = tomllib.loads(text)
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(src, "<file>", "a readable UTF-8 sweep file", str(exc)) from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(src, "<syntax>", "valid TOML", str(exc)) from None
    for key in raw:
        if key not in TOP_KEYS:
            raise ScenarioError(src, key, f"one of the sweep keys ({', '.join(TOP_KEYS)})", key)
    scenarios = raw.get("scenarios")
    if not isinstance(scenarios, list) or not scenarios or not all(isinstance(v, str) for v in scenarios):
        raise ScenarioError(src, "scenarios", "a non-empty array of scenario names or files", scenarios)
    here = path.parent
    scenarios = [str(here / v) if (here / v).is_file() else v for v in scenarios]
    fixed = _table(raw, "set", src)
    grid = {}
    for key, spec in _table(raw, "grid", src).items():
        grid[key] = _values(spec, f"grid.{key}", src)
    sample = _table(raw, "sample", src)
    for key in sample:
        if key not in ("count", "seed", "uniform"):
            raise ScenarioError(src, f"sample.{key}", "one of count, seed, uniform", key)
    count, seed = sample.get("count", 0), sample.get("seed", 0)
    for key, v in (("count", count), ("seed", seed)):
        if not isinstance(v, int) or isinstance(v, bool) or v < 0:
            raise ScenarioError(src, f"sample.{key}", "an integer >= 0", v)
    uniform = {}
    for key, dist in sample.get("uniform", {}).items():
        uniform[key] = _distribution(dist, f"sample.uniform.{key}", src)
    if uniform and not count:
        raise ScenarioError(src, "sample.count", "> 0 with sample.uniform", count)
    criteria = []
    for metric, bound in _table(raw, "pass", src).items():
        if not isinstance(bound, dict) or not bound or set(bound) - {"min", "max"} or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in bound.values()):
            raise ScenarioError(src, f"pass.{metric}", "a table {min = V} and/or {max = V} of finite numbers", bound)
        criteria.append(Criterion(metric, bound.get("min"), bound.get("max")))
    keep = raw.get("keep_runs", False)
    if not isinstance(keep, bool):
        raise ScenarioError(src, "keep_runs", "true or false", keep)
    name = raw.get("name", path.stem)
    if not isinstance(name, str) or not scenario_mod.NAME_RE.fullmatch(name) or name in (".", ".."):
        raise ScenarioError(src, "name", "a plain file name (letters, digits, '.', '_', '-')", name)
    stop = stopping.parse(raw.get("stop"), src, count, len(scenarios))
    spec = SweepSpec(name=name, path=path, text=text, scenarios=scenarios, fixed=fixed, grid=grid,
                     sample_count=count, seed=seed, uniform=uniform, criteria=criteria, keep_runs=keep,
                     description=str(raw.get("description", "")), stop=stop)
    for variant in scenarios:
        try:
            base = scenario_mod.load(variant, fixed, spec._labels())
        except ScenarioError as exc:
            if exc.key == "<scenario>" or exc.key == "<file>" and exc.source == variant:  # not found
                raise ScenarioError(src, "scenarios", "shipped scenario names or existing scenario files",
                                    variant) from None
            raise _named_here(exc, src, variant, fixed) from None
        flat = _flat_numbers(dataclasses.asdict(base))
        for pattern in uniform:
            if not any(fnmatch.fnmatchcase(k, pattern) for k in flat):
                raise ScenarioError(src, f"sample.uniform.{pattern}", f"a pattern matching numeric keys of {variant}",
                                    pattern)
        known = metric_names(base)
        for c in criteria:
            if c.metric not in known:
                raise ScenarioError(src, f"pass.{c.metric}", f"a metric of {variant} ({', '.join(sorted(known))})",
                                    c.metric)
        for m in stop.metrics() if stop else ():
            if m not in known:
                where = "stop.compare" if stop.compare else f"stop.half_width.{m}"
                raise ScenarioError(src, where, f"a metric of {variant} ({', '.join(sorted(known))})", m)
    return spec


def _named_here(exc: ScenarioError, src: str, variant: str, values: dict) -> ScenarioError:
    """A scenario's error caused by the sweep's values, naming the sweep file first: a cross-check
    (F_s >= F_c) may name the base's key although the sweep's value broke it."""
    if exc.source == src:
        return exc
    shown = ", ".join(f"{k} = {v!r}" for k, v in values.items())
    return ScenarioError(src, "scenarios", f"values {variant} accepts ({shown or 'none set'}: {exc})")


def _table(raw: dict, key: str, src: str) -> dict:
    v = raw.get(key, {})
    if not isinstance(v, dict):
        raise ScenarioError(src, key, "a table", v)
    return v


def _values(spec, key: str, src: str) -> list:
    if isinstance(spec, list):
        if not spec:
            raise ScenarioError(src, key, "a non-empty array of values", spec)
        return spec
    if isinstance(spec, dict) and {"from", "to", "count"} <= set(spec) and set(spec) <= {"from", "to", "count", "log"}:
        a, b, n, log = spec["from"], spec["to"], spec["count"], spec.get("log", False)
        if not (isinstance(n, int) and not isinstance(n, bool) and 1 <= n <= MAX_CASES) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in (a, b)):
            raise ScenarioError(src, key, f"from and to finite numbers, count an integer in [1, {MAX_CASES}]", spec)
        if log and not (a > 0 and b > 0):
            raise ScenarioError(src, key, "from and to > 0 for a log range", spec)
        if n == 1:
            return [float(a)]
        vals = np.geomspace(a, b, n) if log else np.linspace(a, b, n)
        return [float(v) for v in vals]
    if isinstance(spec, dict) and set(spec) == {"scale"}:
        f = spec["scale"]
        if isinstance(f, list) and f and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                             and math.isfinite(v) for v in f):
            return {"scale": [float(v) for v in f]}
    raise ScenarioError(src, key, "an array of values, {from, to, count[, log]} or {scale = [factors]}", spec)


def _distribution(dist, key: str, src: str) -> dict:
    if isinstance(dist, dict) and set(dist) == {"seed"} and dist["seed"] is True:
        return {"seed": True}
    if isinstance(dist, dict) and set(dist) == {"relative"}:
        r = dist["relative"]
        if isinstance(r, (int, float)) and not isinstance(r, bool) and 0 < r < 1:
            return {"relative": float(r)}
    if isinstance(dist, dict) and set(dist) == {"low", "high"}:
        a, b = dist["low"], dist["high"]
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in (a, b)) and a < b:
            return {"low": float(a), "high": float(b)}
    raise ScenarioError(src, key, "{relative = r} with 0 < r < 1, {low = a, high = b} with a < b, or {seed = true}",
                        dist)


def metric_names(s) -> set[str]:
    """The metric names a run of scenario s reports (its mode's metrics, a pick-and-place summary,
    analysis_stable for force scenarios), found by running the metric accumulators on two blank rows."""
    from microrobot.kernel.sim import Simulation
    from microrobot.tasks.registry import make_task

    sim = Simulation(s)
    s = sim.scenario  # tuned
    m = sim.metrics
    rows = np.zeros((2, len(sim.metric_columns)))  # t, h, then the metrics' columns
    rows[1, 0] = rows[:, 1] = s.dt_s
    m.add(rows)
    names = set(m.result(sim.contact_stats()))
    task = make_task(s, sim)
    names |= set((task.results(0.0) or {}).get("summary", {}))
    if s.control.mode == "force":
        names.add("analysis_stable")
    return names
