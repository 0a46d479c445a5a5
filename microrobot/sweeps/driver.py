"""`microrobot sweep SWEEP_FILE`: every case of a sweep file, resumable, into one results store.

The output directory (default runs/sweep_<name>/) holds results.sqlite (store.py), sweep.csv and
a `.microrobot-sweep` marker; a directory that is neither empty nor a sweep's is refused, and one
sweep at a time may write it (a lock). Running the same sweep file into it again resumes: cases
already there are not run again (a failed case stays failed, with its error: delete results.sqlite
to start over).
"""
from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path

from tqdm import tqdm

from microrobot.rundir import claim
from microrobot.sweeps import execute
from microrobot.sweeps.spec import SweepSpec
from microrobot.sweeps.store import Store
from microrobot.task import RunInterrupted

MARKER = ".microrobot-sweep"
EXECUTORS = ("local", "dask")


@dataclasses.dataclass
class SweepResult:
    out_dir: Path
    cases: int
    ran: int
    skipped: int
    failed: int
    passed: int | None
    wall_s: float
    interrupted: bool = False

    @property
    def cases_per_minute(self) -> float:
        return 60.0 * self.ran / self.wall_s if self.wall_s > 0 else 0.0


def run_sweep(spec: SweepSpec, out_dir: Path, jobs: int = 1, executor: str = "local",
              scheduler: str | None = None, progress: bool = True, reuse_models: bool = True) -> SweepResult:
    """Run the sweep's missing cases; returns counts and timing. KeyboardInterrupt (and the CLI's
    SIGTERM) stop it with every finished case kept: SweepResult.interrupted."""
    cases = spec.cases()  # validated before anything is created
    fd = claim(out_dir, MARKER, "sweep")  # RunDirError (one line) if it cannot hold this sweep
    store = Store(out_dir)
    try:
        store.set_info(name=spec.name, file=str(spec.path), text=spec.text)
        done = store.done()
        todo = [c for c in cases if c.case_id not in done]
        counts = {"ran": 0, "failed": 0, "passed": 0}
        bar = tqdm(total=len(cases), initial=len(cases) - len(todo), desc=f"sweep {spec.name}", unit="case",
                   disable=None if progress else True, dynamic_ncols=True)

        def on_result(case, result: dict) -> None:
            if result["status"] == "interrupted":
                raise KeyboardInterrupt
            passed = None
            if spec.criteria:
                passed = result["status"] == "ok" and all(c.passes(result["metrics"].get(c.metric))
                                                          for c in spec.criteria)
                counts["passed"] += int(passed)
            store.add(case, result, passed)
            counts["ran"] += 1
            counts["failed"] += result["status"] != "ok"
            bar.update(1)

        start = time.perf_counter()
        interrupted = False
        try:
            if executor == "dask":
                execute.run_dask(todo, jobs, on_result, scheduler, reuse_models)
            else:
                execute.run_local(todo, jobs, on_result, reuse_models, str(out_dir / "runs") if spec.keep_runs
                                  else None)
        except (KeyboardInterrupt, RunInterrupted):
            interrupted = True
        finally:
            bar.close()
        wall = time.perf_counter() - start
        store.write_csv(out_dir / "sweep.csv")
        store.set_info(last_jobs=str(jobs), last_executor=executor, last_cases_run=str(counts["ran"]),
                       last_wall_s=f"{wall:.3f}")
        return SweepResult(out_dir, len(cases), counts["ran"], len(cases) - len(todo), counts["failed"],
                           counts["passed"] if spec.criteria else None, wall, interrupted)
    finally:
        store.close()
        os.close(fd)
