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
import os
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.csv as pa_csv
import pyarrow.parquet as pq

PARQUET = "timeseries.parquet"
CSV = "timeseries.csv"


class TimeseriesWriter:
    """timeseries.parquet (and timeseries.csv) of a run, appended chunk by chunk.

    Whatever stops a run, the files hold whole rows: the CSV is written a chunk at a time and cut
    back to the last whole chunk if a write fails (a full disk); the Parquet file gets its footer
    on close() (and is removed, with a message, if even that cannot be written)."""

    def __init__(self, out_dir: Path, columns: list[str], units: list[str], *, parquet: bool = True,
                 csv: bool = False):
        self.schema = pa.schema([pa.field(c, pa.float64(), metadata={"unit": u}) for c, u in zip(columns, units)])
        self._parquet_path = out_dir / PARQUET
        self._parquet = pq.ParquetWriter(self._parquet_path, self.schema) if parquet else None
        self._csv_path = out_dir / CSV
        self._csv_fd = os.open(self._csv_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644) if csv else None
        self._csv_size = 0  # bytes of whole rows written
        if csv:
            self._write_csv(pa.Table.from_batches([], schema=self.schema), header=True)

    def _write_csv(self, table: pa.Table, header: bool = False) -> None:
        sink = pa.BufferOutputStream()
        pa_csv.write_csv(table, sink, pa_csv.WriteOptions(include_header=header))
        data = memoryview(sink.getvalue())
        try:
            while data:
                data = data[os.write(self._csv_fd, data):]
        except OSError:
            os.ftruncate(self._csv_fd, self._csv_size)  # back to the last whole row
            raise
        self._csv_size = os.lseek(self._csv_fd, 0, os.SEEK_CUR)

    def append(self, rows: np.ndarray) -> None:
        if not len(rows) or (self._parquet is None and self._csv_fd is None):
            return
        table = pa.Table.from_arrays([pa.array(rows[:, i]) for i in range(rows.shape[1])], schema=self.schema)
        if self._csv_fd is not None:
            self._write_csv(table)
        if self._parquet is not None:
            self._parquet.write_table(table)

    def close(self) -> list[str]:
        """Finish the files; returns what could not be finished (empty if all went well)."""
        problems = []
        if self._csv_fd is not None:
            try:
                os.ftruncate(self._csv_fd, self._csv_size)
            except OSError:
                pass
            os.close(self._csv_fd)
            self._csv_fd = None
        if self._parquet is not None:
            try:
                self._parquet.close()
            except OSError as exc:
                self._parquet_path.unlink(missing_ok=True)
                problems.append(f"{PARQUET} could not be finished and was removed ({exc})")
            self._parquet = None
        return problems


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


def json_text(payload: dict[str, Any]) -> str:
    """JSON with non-finite floats written as null (JSON has no NaN)."""
    return json.dumps(_finite_or_none(payload), indent=2, sort_keys=False) + "\n"


def write_json(path: Path, payload: dict[str, Any]) -> None:
    path.write_text(json_text(payload))
