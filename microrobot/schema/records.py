"""Kernel records: numpy structured dtypes generated from plain dataclasses.

The compiled step loop (kernel/loop.py) reads and writes every component's parameters
and state by field name (`axis.friction.sigma_0`, `sensor.tare`), on numpy
structured arrays that numba compiles to plain loads and stores. The dtype of
each record is generated here from the component's dataclass, so the packing
(Python) and the indexing (compiled code) cannot drift apart: there are no
positional layouts kept by hand.

Field types: float -> float64, int and bool -> int64, np.uint64 -> uint64 (a
generator state), a nested dataclass -> a
nested record, and `array_field(shape)` -> a float64 sub-array. Every field is
8 bytes wide, so a record array can also be viewed as flat float64 (the column
registry reads outputs that way: kernel/columns.py).
"""
from __future__ import annotations

import dataclasses
import functools
import typing

import numpy as np


def array_field(shape: tuple[int, ...], doc: str = ""):
    """A float64 sub-array field of a record (e.g. a 3x3 matrix), zero by default."""
    return dataclasses.field(default_factory=lambda: np.zeros(shape), metadata={"shape": shape, "doc": doc})


@functools.cache
def dtype_of(cls: type) -> np.dtype:
    """The structured dtype of record dataclass `cls` (see module doc)."""
    hints = typing.get_type_hints(cls)
    fields = []
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        if "shape" in f.metadata:
            fields.append((f.name, np.float64, f.metadata["shape"]))
        elif dataclasses.is_dataclass(tp):
            fields.append((f.name, dtype_of(tp)))
        elif tp is float:
            fields.append((f.name, np.float64))
        elif tp in (int, bool):
            fields.append((f.name, np.int64))
        elif tp is np.uint64:
            fields.append((f.name, np.uint64))
        else:
            raise TypeError(f"{cls.__name__}.{f.name}: record fields are float, int, bool, a record or "
                            f"array_field(), not {tp!r}")
    return np.dtype(fields)


def fill(target, obj) -> None:
    """Copy dataclass instance `obj` into one record (an element of a structured array)."""
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            fill(target[f.name], value)
        else:
            target[f.name] = value


def array_of(cls: type, items: list) -> np.ndarray:
    """A structured array of `cls` records, one per item (dataclass instances of cls)."""
    out = np.zeros(len(items), dtype=dtype_of(cls))
    for i, item in enumerate(items):
        fill(out[i], item)
    return out


def flat_offset(dtype: np.dtype, path: str) -> int:
    """Index of the float64 at dotted field `path` within one record viewed as float64 (an element of an
    array field by its flat index: "vector.2")."""
    offset = 0
    for part in path.split("."):
        if dtype.subdtype is not None:  # an array field: its element `part`
            dtype = dtype.subdtype[0]
            offset += int(part) * dtype.itemsize
            continue
        field_dtype, field_offset = dtype.fields[part][:2]
        offset += field_offset
        dtype = field_dtype
    if dtype != np.float64:
        raise TypeError(f"{path} is not a float64 field")
    return offset // 8


def flat(array: np.ndarray) -> np.ndarray:
    """A structured record array viewed as one flat float64 array (shares memory)."""
    return array.view(np.float64).reshape(-1)


@dataclasses.dataclass(frozen=True)
class ColumnSpec:
    """An output column a record declares beside its dataclass (kernel/columns.py gathers them for a run).

    key: the column name (an axis column: A.key); quantity: a key of columns.UNITS (per stage kind),
    or a plain unit; field: the dotted path of the record's float64 field; group: the panel the
    recorder draws it in ("motion", "force", "force_vector", "grip", "gap"; recording/recorder.py); of: the
    named sensor or monitor whose record it reads ("" for an axis); scope: when a run has it (the
    reference table's note)."""

    key: str
    quantity: str
    field: str
    doc: str
    group: str = "signals"
    of: str = ""
    scope: str = ""

