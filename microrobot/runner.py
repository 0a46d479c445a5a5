"""Run one scenario end to end: simulate in chunks, write files, record, summarize.

Outputs in the run directory (see README): timeseries.csv, metrics.json,
scenario.json (the validated scenario, --set applied) and recording.rrd.
Rows are written and flushed after every chunk, so a run that stops on an
error keeps everything up to the failure.
"""
from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

from microrobot import metrics, output
from microrobot.scenario import Scenario
from microrobot.sim import Simulation, SimulationError

CHUNK_ROWS = 5000  # rows per chunk: the batch size for files and Rerun


@dataclasses.dataclass
class RunResult:
    out_dir: Path
    status: str  # "ok" or "failed"
    message: str
    metrics: dict
    wall_time_s: float


class _Progress:
    """A progress line on stderr, only once a run has taken more than a couple of seconds."""

    def __init__(self, name: str, total_s: float, enabled: bool):
        self.name, self.total_s, self.enabled = name, total_s, enabled
        self.start = time.perf_counter()
        self.last = self.start
        self.shown = False

    def update(self, t_s: float) -> None:
        now = time.perf_counter()
        if not self.enabled or now - self.start < 2.0 or now - self.last < 1.0:
            return
        self.last, self.shown = now, True
        print(f"[{self.name}] t = {t_s:.3f} / {self.total_s:.3f} s ({100 * t_s / self.total_s:.0f} %), "
              f"{now - self.start:.1f} s elapsed", file=sys.stderr, flush=True)


def run(scenario: Scenario, out_dir: Path, *, record: bool = True, spawn: bool = False,
        connect_url: str | None = None, progress: bool = True) -> RunResult:
    """Simulate `scenario`, writing outputs to out_dir. Never raises SimulationError:
    a failed run returns status "failed" with the message, its outputs kept."""
    out_dir.mkdir(parents=True, exist_ok=True)
    sim = Simulation(scenario)
    columns = sim.columns
    output.write_json(out_dir / "scenario.json", dataclasses.asdict(scenario))
    writer = output.CsvWriter(out_dir / "timeseries.csv", columns)
    recorder = None
    if record or spawn or connect_url:
        from microrobot.recording import Recorder  # the only place rerun is imported

        # recorder call site: the model goes along for the 3D views (the recorder keeps its own MjData)
        recorder = Recorder(columns, sim.units, path=(out_dir / "recording.rrd") if record else None,
                            spawn=spawn, connect_url=connect_url, recording_name=scenario.name,
                            built=sim.built, free_qpos_adr=sim.free_qpos_adr)
    chunk_steps = CHUNK_ROWS * scenario.record.every_n_steps
    buffer = np.empty((sim.rows_for(chunk_steps) + 1, len(columns)))
    # The micro-parts' poses with each row, for the recording only (not in timeseries.csv).
    free_buffer = np.empty((len(buffer), len(sim.free_qpos_adr))) if recorder is not None else None
    kept: list[np.ndarray] = []
    phases = list(sim.phases)
    status, message = "ok", ""
    bar = _Progress(scenario.name, scenario.duration_s, progress)
    start = time.perf_counter()
    try:
        remaining = scenario.n_steps
        while remaining > 0:
            n = min(chunk_steps, remaining)
            try:
                result = sim.advance(n, buffer, free_buffer)
            finally:
                done = buffer[: sim.last_result.rows].copy()
                writer.append(done)
                if recorder is not None:
                    recorder.log_rows(done, free_buffer[: len(done)])
                    # Scenario phases the simulation has now passed, as events at their sim times.
                    while phases and phases[0][0] <= sim.time_s:
                        recorder.log_event(*phases.pop(0))
                kept.append(done)
            remaining -= result.steps
            bar.update(sim.time_s)
    except SimulationError as exc:
        status, message = "failed", str(exc)
        if recorder is not None:
            recorder.log_event(exc.time_s, message, level="ERROR")
    finally:
        writer.close()
        if recorder is not None:
            recorder.close()
    wall = time.perf_counter() - start
    rows = np.concatenate(kept) if kept else np.empty((0, len(columns)))
    summary = metrics.summarize(scenario, columns, rows, sim.stats_dict())
    output.write_json(out_dir / "metrics.json", {
        "scenario": scenario.name,
        "status": status,
        "message": message,
        "t_end_s": sim.time_s,
        "steps": sim.step_index,
        "wall_time_s": wall,
        "metrics": summary,
    })
    return RunResult(out_dir=out_dir, status=status, message=message, metrics=summary, wall_time_s=wall)
