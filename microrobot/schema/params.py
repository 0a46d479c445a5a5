"""Typed, documented parameters and their validation.

Every scenario value is a field of a plain dataclass declared with `param()`,
which records its unit, meaning and allowed range. `from_mapping()` turns a
nested TOML mapping into those dataclasses, rejecting unknown keys, wrong
types, non-finite numbers and out-of-range values with one message naming
the source (file or --set), the dotted key and what was expected. The same
metadata generates the key reference in README (`microrobot keys`).
"""
from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Mapping
from typing import Any


class ScenarioError(ValueError):
    """Bad scenario input: the message names the source, the key and what was expected."""

    def __init__(self, source: str, key: str, expected: str, got: Any = dataclasses.MISSING):
        self.source, self.key, self.expected = source, key, expected
        tail = "" if got is dataclasses.MISSING else f", got {got!r}"
        super().__init__(f"{source}: {key}: expected {expected}{tail}")


# Range checks a field may carry: name -> (predicate, words for the message).
CHECKS: dict[str, tuple[typing.Callable[[float], bool], str]] = {
    "positive": (lambda v: v > 0, "> 0"),
    "nonnegative": (lambda v: v >= 0, ">= 0"),
    "fraction": (lambda v: 0 <= v <= 1, "in [0, 1]"),
    # MuJoCo's compiler would silently raise a smaller mass to its bound (and a 1e-30 kg carriage
    # diverges at once): a mass or inertia below a microgram's order is a typo, not a design.
    "mass": (lambda v: v >= 1e-9, ">= 1e-9 kg (a microgram; smaller is not a stage or tool part)"),
    "mass_or_zero": (lambda v: v == 0 or v >= 1e-9, "0 or >= 1e-9 kg (a microgram)"),
    "inertia": (lambda v: v >= 1e-15, ">= 1e-15 kg*m^2 (MuJoCo's smallest)"),
    "any": (lambda v: True, ""),
}


def param(default: Any, unit: str, doc: str, check: str = "any", key: str | None = None,
          choices: tuple[str, ...] | None = None):
    """A dataclass field with its unit ('-' if none), meaning and range check.

    key: the TOML key when it differs from the field name (e.g. "lambda", a Python keyword).
    choices: the allowed values of a string field.
    """
    if check not in CHECKS:
        raise KeyError(check)
    meta = {"unit": unit, "doc": doc, "check": check, "key": key, "choices": choices}
    if isinstance(default, (list, dict)):
        return dataclasses.field(default_factory=lambda: type(default)(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def section(cls: type, doc: str = ""):
    """A nested dataclass field (a TOML table)."""
    return dataclasses.field(default_factory=cls, metadata={"doc": doc})


def _describe(tp: Any, check: str) -> str:
    words = {float: "a finite number", int: "an integer", bool: "true or false", str: "a string"}
    base = words.get(tp, str(tp))
    extra = CHECKS[check][1]
    return f"{base} {extra}".strip()


def _convert(tp: Any, check: str, value: Any, source: str, key: str) -> Any:
    expected = _describe(tp, check)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(source, key, expected, value)
        try:
            value = float(value)
        except OverflowError:  # an integer literal beyond float range (1 followed by 400 zeros)
            raise ScenarioError(source, key, expected, _Said(f"an integer of {len(str(value))} digits")) from None
        if not math.isfinite(value):
            raise ScenarioError(source, key, expected, value)
    elif tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(source, key, expected, value)
        if abs(value) > 2 ** 62:  # the kernel's records hold int64
            raise ScenarioError(source, key, f"{expected} (at most 2**62)", _Said(f"an integer of {len(str(value))} digits"))
    elif tp is bool or tp is str:
        if not isinstance(value, tp):
            raise ScenarioError(source, key, expected, value)
    else:  # pragma: no cover - a programming error in a schema, not user input
        raise TypeError(f"unsupported parameter type {tp!r} for {key}")
    if tp in (float, int) and not CHECKS[check][0](value):
        raise ScenarioError(source, key, expected, value)
    return value


class _Said(str):
    """A description standing in for a value too large to print (its repr is the text itself)."""

    def __repr__(self) -> str:
        return str(self)


class ReplacedKeyError(ScenarioError):
    """A key that an earlier version had: the message names the key that replaces it."""

    def __init__(self, source: str, key: str, new: str):
        ValueError.__init__(self, f"{source}: {key}: this key was replaced by {new}")
        self.source, self.key, self.expected = source, key, new


def _first_leaf(key: str, value: Any) -> str:
    """The dotted key of the first plain value under `value` (a table), or key itself."""
    while isinstance(value, Mapping) and value:
        name, value = next(iter(value.items()))
        key = f"{key}.{name}"
    return key


def from_mapping(cls: type, data: Mapping[str, Any], origin: typing.Callable[[str], str], prefix: str = "",
                 replaced: typing.Callable[[str], str | None] | None = None):
    """Build dataclass `cls` from a nested mapping, validating every value.

    origin(dotted_key) names where a value came from (a file path or "--set"),
    so that an error points at the right place. replaced(dotted_key) names what
    replaced a key that is no longer part of the schema (None: never was).
    """
    if not isinstance(data, Mapping):
        raise ScenarioError(origin(prefix.rstrip(".")), prefix.rstrip(".") or "<top level>", "a table", data)
    hints = typing.get_type_hints(cls)
    fields = {toml_key(f): f for f in dataclasses.fields(cls) if f.init}
    for name in data:
        if name not in fields:
            key = prefix + name
            leaf = _first_leaf(key, data[name])
            new = (replaced(leaf) or replaced(key)) if replaced else None
            if new:
                raise ReplacedKeyError(origin(leaf), leaf, new)
            known = ", ".join(sorted(fields))
            raise ScenarioError(origin(key), key, f"one of the known keys ({known})")
    kwargs = {}
    for name, value in data.items():
        key = prefix + name
        f = fields[name]
        tp = hints[f.name]
        if dataclasses.is_dataclass(tp):
            kwargs[f.name] = from_mapping(tp, value, origin, key + ".", replaced)
        elif typing.get_origin(tp) is dict:
            kwargs[f.name] = _dict_of(tp, value, origin, key, replaced)
        elif typing.get_origin(tp) is list:
            kwargs[f.name] = _list_of(tp, value, origin, key, f.metadata.get("check", "any"), replaced)
        else:
            kwargs[f.name] = _convert(tp, f.metadata.get("check", "any"), value, origin(key), key)
            choices = f.metadata.get("choices")
            if choices and kwargs[f.name] not in choices:
                raise ScenarioError(origin(key), key, f"one of {', '.join(map(repr, choices))}", value)
    return cls(**kwargs)


def toml_key(f: dataclasses.Field) -> str:
    """The key a field has in scenario files."""
    return f.metadata.get("key") or f.name


def _dict_of(tp: Any, value: Any, origin, key: str, replaced=None) -> dict:
    """A TOML table of named sub-tables ([axes.x] -> {"x": StageParams}) or of named numbers."""
    _, item_type = typing.get_args(tp)
    if not isinstance(value, Mapping):
        raise ScenarioError(origin(key), key, "a table", value)
    if dataclasses.is_dataclass(item_type):
        return {name: from_mapping(item_type, sub, origin, f"{key}.{name}.", replaced) for name, sub in value.items()}
    return {name: _convert(item_type, "any", sub, origin(f"{key}.{name}"), f"{key}.{name}")
            for name, sub in value.items()}


def _list_of(tp: Any, value: Any, origin, key: str, check: str, replaced=None) -> list:
    """A TOML array: of tables ([[moves]]) or of plain values."""
    (item_type,) = typing.get_args(tp)
    if not isinstance(value, list):
        what = "an array of tables" if dataclasses.is_dataclass(item_type) else f"an array of {_describe(item_type, check)}"
        raise ScenarioError(origin(key), key, what, value)
    if dataclasses.is_dataclass(item_type):
        return [from_mapping(item_type, item, origin, f"{key}[{i}].", replaced) for i, item in enumerate(value)]
    return [_convert(item_type, check, item, origin(key), f"{key}[{i}]") for i, item in enumerate(value)]


def iter_keys(cls: type, prefix: str = ""):
    """(dotted key, type name, unit, default, doc) for every leaf of a parameter tree.

    Dict-valued fields (named sub-tables such as axes) are documented with the
    placeholder name `A` standing for the axis name.
    """
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        tp = hints[f.name]
        key = prefix + toml_key(f)
        if dataclasses.is_dataclass(tp):
            yield from iter_keys(tp, key + ".")
        elif typing.get_origin(tp) is dict and dataclasses.is_dataclass(typing.get_args(tp)[1]):
            yield from iter_keys(typing.get_args(tp)[1], key + ".A.")
        elif typing.get_origin(tp) is list and dataclasses.is_dataclass(typing.get_args(tp)[0]):
            yield from iter_keys(typing.get_args(tp)[0], key + "[].")
        else:
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            doc = f.metadata.get("doc", "")
            if f.metadata.get("choices"):
                doc += " (" + " / ".join(f.metadata["choices"]) + ")"
            yield key, getattr(tp, "__name__", str(tp)), f.metadata.get("unit", "-"), default, doc
