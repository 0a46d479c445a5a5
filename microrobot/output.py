"""Plain result files: timeseries.csv (appended chunk by chunk, flushed) and metrics.json."""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

CSV_FORMAT = "%.12g"  # 12 significant digits: sub-nm resolution at 0.1 m, deterministic text


class CsvWriter:
    """timeseries.csv: a header row, then rows appended and flushed after every chunk,
    so a run that stops early leaves a complete, readable file."""

    def __init__(self, path: Path, columns: list[str]):
        self.path = path
        self._file = open(path, "w", newline="")
        self._file.write(",".join(columns) + "\n")
        self._file.flush()

    def append(self, rows: np.ndarray) -> None:
        if len(rows):
            np.savetxt(self._file, rows, fmt=CSV_FORMAT, delimiter=",")
            self._file.flush()

    def close(self) -> None:
        self._file.close()


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    """(column names, rows) of a timeseries.csv."""
    with open(path) as f:
        columns = f.readline().strip().split(",")
    rows = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return columns, rows


def _finite_or_none(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    return value


def write_json(path: Path, payload: dict[str, Any]) -> None:
    """JSON with non-finite floats written as null (JSON has no NaN)."""
    path.write_text(json.dumps(_finite_or_none(payload), indent=2, sort_keys=False) + "\n")
