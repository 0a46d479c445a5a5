"""What the Rerun recording costs: one scenario run with and without recording, back to back.

    .venv/bin/python scripts/bench_recording.py [SCENARIO] [--duration S] [--repeats N] [--set k=v ...]

Both variants go through microrobot.runner.run() in this one process, alternating
(no-record, record, no-record, record, ...) after one warm-up of each (numba's
compiled loop, rerun's import), so both see the same machine state. The time is
the whole run() call: model build, simulation, timeseries.csv, metrics and, for
the recorded variant, the Recorder's set-up (scene geometry, blueprint), every
batch and close() (the .rrd footer). Prints one JSON object: best and median
wall times, the overhead in percent of the no-record time (best vs best), and
the recording's size. Target: overhead <= 10 %.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

from microrobot import scenario as scenario_mod
from microrobot.runner import run


def _timed(scenario, out_dir: Path, record: bool) -> float:
    t0 = time.perf_counter()
    result = run(scenario, out_dir, record=record, progress=False)
    wall = time.perf_counter() - t0
    if result.status != "ok":
        raise SystemExit(f"run failed: {result.message}")
    return wall


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenario", nargs="?", default="openloop_stickslip")
    p.add_argument("--duration", type=float, default=5.0, help="simulated seconds (default 5)")
    p.add_argument("--repeats", type=int, default=5, help="timed runs of each variant (default 5)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="scenario override")
    args = p.parse_args(argv)

    overrides = scenario_mod.parse_set(args.set + [f"duration_s={args.duration}"])
    scenario = scenario_mod.load(args.scenario, overrides)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        _timed(scenario, tmp / "warm_plain", record=False)
        _timed(scenario, tmp / "warm_rec", record=True)
        plain, rec = [], []
        for i in range(args.repeats):
            plain.append(_timed(scenario, tmp / f"plain{i}", record=False))
            rec.append(_timed(scenario, tmp / f"rec{i}", record=True))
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
            "recording_bytes": rrd.stat().st_size,
            "timeseries_csv_bytes": csv.stat().st_size,
        }
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
