"""What the Rerun recording costs: one scenario run with and without recording, back to back.

    .venv/bin/python scripts/bench_recording.py [SCENARIO] [--duration S] [--repeats N] [--set k=v ...]

Both variants go through microrobot.results.runner.run() in this one process, alternating
(no-record, record, no-record, record, ...) after one warm-up of each (numba's
compiled loop, rerun's import), so both see the same machine state. The time is
the whole run() call: model build, simulation, timeseries.csv, metrics and, for
the recorded variant, the Recorder's set-up (scene geometry, blueprint), every
batch and close() (the .rrd footer). Prints one JSON object: best and median
wall times, the overhead in percent of the no-record time (best vs best), the
time spent inside the Recorder on the simulation's thread, the process CPU time
(which includes Rerun's encoder/writer threads) and the recording's size.
Target: overhead <= 10 %. On a loaded machine (2 cores shared with other jobs) the
wall-time overhead is noisy; the best-of-N and the main-thread time are the
stable numbers.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

from microrobot.schema import scenario as scenario_mod
from microrobot.recording.recorder import Recorder
from microrobot.results.runner import run


class _RecorderClock:
    """Sums the wall time spent inside the Recorder's methods on the caller's thread: the
    part of the overhead that delays the simulation loop directly (Rerun's encoder and
    file writer run on their own threads and show up in the process CPU time instead)."""

    def __init__(self):
        self.seconds = 0.0
        for name in ("__init__", "log_rows", "log_event", "close"):
            setattr(Recorder, name, self._timed(getattr(Recorder, name)))

    def _timed(self, fn):
        def wrapper(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - t0
        return wrapper


def _timed(scenario, out_dir: Path, record: bool, clock: _RecorderClock) -> tuple[float, float, float]:
    """(wall, process CPU, recorder main-thread) seconds of one whole run() call."""
    clock.seconds = 0.0
    t0, c0 = time.perf_counter(), time.process_time()
    result = run(scenario, out_dir, record=record, progress=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    if result.status != "ok":
        raise SystemExit(f"run failed: {result.message}")
    return wall, cpu, clock.seconds


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenario", nargs="?", default="openloop_stickslip")
    p.add_argument("--duration", type=float, default=5.0, help="simulated seconds (default 5)")
    p.add_argument("--repeats", type=int, default=5, help="timed runs of each variant (default 5)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="scenario override")
    args = p.parse_args(argv)

    overrides = scenario_mod.parse_set(args.set + [f"duration_s={args.duration}"])
    scenario = scenario_mod.load(args.scenario, overrides)
    clock = _RecorderClock()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        _timed(scenario, tmp / "warm_plain", False, clock)
        _timed(scenario, tmp / "warm_rec", True, clock)
        plain_runs, rec_runs = [], []
        for i in range(args.repeats):
            plain_runs.append(_timed(scenario, tmp / f"plain{i}", False, clock))
            rec_runs.append(_timed(scenario, tmp / f"rec{i}", True, clock))
        plain, rec = [r[0] for r in plain_runs], [r[0] for r in rec_runs]
        cpu_plain, cpu_rec = [r[1] for r in plain_runs], [r[1] for r in rec_runs]
        in_recorder = [r[2] for r in rec_runs]
        rrd = tmp / "rec0" / "recording.rrd"
        csv = tmp / "rec0" / "timeseries.csv"
        report = {
            "scenario": scenario.name,
            "duration_s": scenario.duration_s,
            "repeats": args.repeats,
            "no_record_best_s": round(min(plain), 4),
            "record_best_s": round(min(rec), 4),
            "no_record_median_s": round(statistics.median(plain), 4),
            "record_median_s": round(statistics.median(rec), 4),
            "overhead_best_pct": round(100 * (min(rec) / min(plain) - 1), 2),
            "overhead_median_pct": round(100 * (statistics.median(rec) / statistics.median(plain) - 1), 2),
            "recorder_main_thread_best_s": round(min(in_recorder), 4),
            "recorder_main_thread_pct": round(100 * min(in_recorder) / min(plain), 2),
            "cpu_no_record_best_s": round(min(cpu_plain), 4),
            "cpu_record_best_s": round(min(cpu_rec), 4),
            "recording_bytes": rrd.stat().st_size,
            "timeseries_csv_bytes": csv.stat().st_size,
        }
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
