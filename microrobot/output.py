"""Plain result files: the time series (Parquet, optionally CSV too), metrics.json, scenario.json.

timeseries.parquet is the columnar binary format the data ecosystem reads
(pandas, polars, DuckDB, Arrow): one row group per chunk of rows, float64
columns with their SI unit in the field metadata. timeseries.csv (`record.csv =
true`) holds the same rows as text, written by Arrow's CSV writer (shortest
round-trip decimal of every float64). Both are appended chunk by chunk, so a
run that stops early leaves a readable file of whole rows.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.csv as pa_csv
import pyarrow.parquet as pq

PARQUET = "timeseries.parquet"
CSV = "timeseries.csv"


class TimeseriesWriter:
    """timeseries.parquet (and timeseries.csv) of a run, appended chunk by chunk."""

    def __init__(self, out_dir: Path, columns: list[str], units: list[str], *, parquet: bool = True,
                 csv: bool = False):
        self.schema = pa.schema([pa.field(c, pa.float64(), metadata={"unit": u}) for c, u in zip(columns, units)])
        self._parquet = pq.ParquetWriter(out_dir / PARQUET, self.schema) if parquet else None
        self._csv = pa_csv.CSVWriter(out_dir / CSV, self.schema) if csv else None

    def append(self, rows: np.ndarray) -> None:
        if not len(rows) or (self._parquet is None and self._csv is None):
            return
        table = pa.Table.from_arrays([pa.array(rows[:, i]) for i in range(rows.shape[1])], schema=self.schema)
        if self._parquet is not None:
            self._parquet.write_table(table)
        if self._csv is not None:
            self._csv.write_table(table)

    def close(self) -> None:
        for w in (self._parquet, self._csv):
            if w is not None:
                w.close()


def read_timeseries(run_dir: Path) -> tuple[list[str], np.ndarray]:
    """(column names, rows) of a run's timeseries.parquet (else its timeseries.csv)."""
    path = Path(run_dir) / PARQUET
    if path.is_file():
        table = pq.read_table(path)
    else:
        table = pa_csv.read_csv(Path(run_dir) / CSV)
    columns = table.column_names
    rows = np.column_stack([table.column(c).to_numpy().astype(np.float64) for c in columns]) if table.num_rows \
        else np.empty((0, len(columns)))
    return columns, rows


def _finite_or_none(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite_or_none(v) for v in value]
    return value


def write_json(path: Path, payload: dict[str, Any]) -> None:
    """JSON with non-finite floats written as null (JSON has no NaN)."""
    path.write_text(json.dumps(_finite_or_none(payload), indent=2, sort_keys=False) + "\n")
