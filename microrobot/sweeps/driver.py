"""`microrobot sweep SWEEP_FILE`: every case of a sweep file, resumable, into one results store.

The output directory (default runs/sweep_<name>/) holds results.sqlite (store.py), sweep.csv and
a `.microrobot-sweep` marker; a directory that is neither empty nor a sweep's is refused, and one
sweep at a time may write it (a lock). Running the same sweep file into it again resumes: cases
already there are not run again (a failed case stays failed, with its error: delete results.sqlite
to start over).

A sweep killed outright (SIGKILL, a lost machine) leaves results.sqlite saying "running" (the
sweep table's `status`) with no process holding the lock: `sweep_status` reports it "crashed"
(`compare` says so), and the next run of the sweep resumes it like any other.
"""
from __future__ import annotations

import dataclasses
import json
import os
import sqlite3
import time
from pathlib import Path

from tqdm import tqdm

from microrobot.results.rundir import claim, lock_is_held
from microrobot.sweeps import execute, stopping
from microrobot.sweeps.spec import SweepSpec
from microrobot.sweeps.store import Store, variant_labels
from microrobot.tasks.drive import RunInterrupted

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
    recovered: str = ""  # the earlier sweep into this directory had crashed: how far it got
    stop: stopping.Decision | None = None  # the stop rule's last verdict ([stop]; None without one or with all_cases)

    @property
    def cases_per_minute(self) -> float:
        return 60.0 * self.ran / self.wall_s if self.wall_s > 0 else 0.0


def sweep_status(out_dir: Path) -> dict | None:
    """A sweep directory's state as read back: {"status", "cases", "stored", "message"}; status is
    "running" (its process holds the lock), "crashed" (the store says running, nobody holds the
    lock), "done", "interrupted" or "failed" (the sweep ended on an internal error); None: no store."""
    path = Path(out_dir) / "results.sqlite"
    if not path.is_file():
        return None
    try:
        db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        try:
            info = dict(db.execute("SELECT key, value FROM sweep").fetchall())
            stored = db.execute("SELECT COUNT(*) FROM cases").fetchone()[0]
        finally:
            db.close()
    except sqlite3.Error:
        return None
    status, cases = info.get("status", "done"), int(info.get("cases", stored) or stored)
    message = f"{stored} of {cases} cases stored"
    if status == "running":
        if lock_is_held(out_dir, MARKER):
            message = f"is still running ({message})"
        else:
            status = "crashed"
            message = (f"crashed: results.sqlite says \"running\" but no process holds the sweep's lock (it was "
                       f"killed or its machine stopped); {message}; the same `microrobot sweep` command resumes it")
    return {"status": status, "cases": cases, "stored": stored, "message": message}


def run_sweep(spec: SweepSpec, out_dir: Path, jobs: int = 1, executor: str = "local",
              scheduler: str | None = None, progress: bool = True, reuse_models: bool = True,
              tls: execute.Tls | None = None, all_cases: bool = False) -> SweepResult:
    """Run the sweep's missing cases (in rounds until its stop rule decides, unless all_cases);
    returns counts and timing. KeyboardInterrupt (and the CLI's SIGTERM) stop it with every finished
    case kept: SweepResult.interrupted."""
    cases = spec.cases()  # validated before anything is created
    fd = claim(out_dir, MARKER, "sweep")  # RunDirError (one line) if it cannot hold this sweep
    store = Store(out_dir)
    ended = "failed"
    try:
        earlier = dict(store.db.execute("SELECT key, value FROM sweep").fetchall())
        recovered = ""
        if earlier.get("status") == "running":  # we hold the lock: its process is gone
            recovered = f"{len(store.done())} of {earlier.get('cases', '?')} cases stored before it crashed"
        store.set_info(name=spec.name, file=str(spec.path), text=spec.text, status="running", cases=str(len(cases)))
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

        def run(batch) -> None:
            if executor == "dask":
                execute.run_dask(batch, jobs, on_result, scheduler, reuse_models, tls)
            else:
                execute.run_local(batch, jobs, on_result, reuse_models, str(out_dir / "runs") if spec.keep_runs
                                  else None)

        rule = None if all_cases else spec.stop
        labels = variant_labels(spec.scenarios)  # the verdict names variants as sweep.csv and report.md do
        per_variant = len(cases) // len(spec.scenarios)
        decision = None
        start = time.perf_counter()
        interrupted = False
        try:
            if rule is None:
                store.drop_info("stop")  # an earlier stopped run's verdict is not this run's
                run(todo)
            else:
                remaining = list(todo)
                for look, samples in enumerate(rule.looks(), 1):
                    batch = [c for c in remaining if c.sample < samples]
                    if batch:  # (a resumed sweep may have this round's cases already)
                        run(batch)
                    remaining = [c for c in remaining if c.sample >= samples]
                    rows = [r | {"variant": labels[r["variant"]]} for r in store.results(per_variant)
                            if r["sample"] < samples]
                    decision = stopping.decide(rule, [labels[v] for v in spec.scenarios], rows, samples, look)
                    store.set_info(stop=json.dumps(decision.as_dict()))
                    if decision.decided:
                        break
        except (KeyboardInterrupt, RunInterrupted):
            interrupted = True
        finally:
            bar.close()
        wall = time.perf_counter() - start
        store.write_csv(out_dir / "sweep.csv")
        store.set_info(last_jobs=str(jobs), last_executor=executor, last_cases_run=str(counts["ran"]),
                       last_wall_s=f"{wall:.3f}")
        ended = "interrupted" if interrupted else "done"
        return SweepResult(out_dir, len(cases), counts["ran"], len(cases) - len(todo), counts["failed"],
                           counts["passed"] if spec.criteria else None, wall, interrupted, recovered, decision)
    finally:
        try:
            store.set_info(status=ended)
        except sqlite3.Error:
            pass
        store.close()
        os.close(fd)
