"""Rerun recording of a run: the only module that imports rerun.

It reads the simulation's time-series rows as they are produced (one batch
per chunk, through `send_columns`) and never drives the simulation. Every
column of timeseries.csv becomes a scalar series on the `sim_time` timeline,
in SI units: `axes/<axis>/<quantity>` and `contact/f_contact`.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr

APP_ID = "microrobot"


def entity_path(column: str) -> str:
    """timeseries.csv column -> Rerun entity path ("x.pos" -> "axes/x/pos")."""
    if "." in column:
        axis, quantity = column.split(".", 1)
        return f"axes/{axis}/{quantity}"
    return f"contact/{column}"


class Recorder:
    """Streams time-series batches to a .rrd file and/or a viewer."""

    def __init__(self, columns: list[str], units: list[str], *, path: Path | None = None,
                 spawn: bool = False, connect_url: str | None = None, recording_name: str = ""):
        self.columns = columns
        self._paths = [entity_path(c) for c in columns[1:]]
        self.stream = rr.RecordingStream(APP_ID, recording_id=recording_name or None)
        if path is not None:
            self.stream.save(path)
        if spawn:
            self.stream.spawn(connect=path is None)
        if connect_url is not None:
            self.stream.connect_grpc(connect_url)
        for p, unit in zip(self._paths, units[1:]):
            rr.log(p, rr.SeriesLines(names=f"{p.rsplit('/', 1)[-1]} [{unit}]"), static=True, recording=self.stream)

    def log_rows(self, rows: np.ndarray) -> None:
        """One batch of rows (column 0 is t [s]) as one send_columns call per series."""
        if not len(rows):
            return
        index = [rr.TimeColumn("sim_time", duration=rows[:, 0])]
        for i, p in enumerate(self._paths, start=1):
            rr.send_columns(p, indexes=index, columns=rr.Scalars.columns(scalars=rows[:, i]),
                            recording=self.stream)

    def log_event(self, time_s: float, text: str, level: str = "INFO") -> None:
        self.stream.set_time("sim_time", duration=time_s)
        rr.log("events", rr.TextLog(text, level=level), recording=self.stream)

    def close(self) -> None:
        """Flush and close; writes the file footer so the .rrd is complete."""
        self.stream.flush()
        self.stream.disconnect()
