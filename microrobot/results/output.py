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
# No dictionary encoding: float columns rarely repeat, and trying it cost 2.4 us per 20-column row
# against 0.95 us without (snappy-compressed either way; the file is also ~15 % smaller).
PARQUET_OPTIONS = {"use_dictionary": False}


class TimeseriesWriter:
    """timeseries.parquet (and timeseries.csv) of a run, appended chunk by chunk.

    Whatever stops a run, the files hold whole rows: the CSV is written a chunk at a time and cut
    back to the last whole chunk if a write fails (a full disk); the Parquet file gets its footer
    on close() (and is removed, with a message, if even that cannot be written)."""

    def __init__(self, out_dir: Path, columns: list[str], units: list[str], *, parquet: bool = True,
                 csv: bool = False):
        self.schema = pa.schema([pa.field(c, pa.float64(), metadata={"unit": u}) for c, u in zip(columns, units)])
        self._parquet_path = out_dir / PARQUET
        self._parquet = pq.ParquetWriter(self._parquet_path, self.schema, **PARQUET_OPTIONS) if parquet else None
        self._csv_path = out_dir / CSV
        self._csv_fd = os.open(self._csv_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644) if csv else None
        self._csv_size = 0  # bytes of whole rows written
        if csv:
            self._write_csv(pa.Table.from_batches([], schema=self.schema), header=True)
        self._warm_up(parquet, csv)

    def _warm_up(self, parquet: bool, csv: bool) -> None:
        """Write one row to memory the way append() writes to the files, so that what Arrow does only
        the first time (~30 ms: its writers' and codecs' set-up) is done before the run, in its set-up
        time, not in its first chunk."""
        table = self._table(np.zeros((1, len(self.schema))))
        if parquet:
            with pq.ParquetWriter(pa.BufferOutputStream(), self.schema, **PARQUET_OPTIONS) as w:
                w.write_table(table)
        if csv:
            pa_csv.write_csv(table, pa.BufferOutputStream(), pa_csv.WriteOptions(include_header=False))

    def _table(self, rows: np.ndarray) -> pa.Table:
        # Each column from its own contiguous copy, handed to Arrow as a buffer: pa.array() on a
        # numpy array would import pandas (~0.3 s, 380 modules) the first time it is called.
        columns = []
        for i in range(rows.shape[1]):
            c = np.ascontiguousarray(rows[:, i], dtype=np.float64)
            columns.append(pa.Array.from_buffers(pa.float64(), len(c), [None, pa.py_buffer(c)]))
        return pa.Table.from_arrays(columns, schema=self.schema)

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
        table = self._table(rows)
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
    path, csv_path = Path(run_dir) / PARQUET, Path(run_dir) / CSV
    table = None
    if path.is_file():
        try:
            table = pq.read_table(path)
        except (pa.ArrowInvalid, OSError):
            if not csv_path.is_file():
                raise
            # A run killed outright never wrote the Parquet footer; its CSV holds the rows to the last
            # whole one (a line cut by the kill is left out).
    if table is None:
        data = csv_path.read_bytes()
        table = pa_csv.read_csv(pa.BufferReader(data[: data.rfind(b"\n") + 1]))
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
