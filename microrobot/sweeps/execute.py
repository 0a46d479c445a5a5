"""Running a sweep's cases: in this process, in parallel local processes, or on a Dask cluster.

Every executor runs the same function, `run_case`, so a case gives the same metrics wherever it
runs (a case is deterministic: its scenario and its seed). The parent process alone writes the
results store, each case the moment it finishes; a sweep started again skips the cases the store
has (finished or failed) and runs the rest.

- `local` (default): `--jobs N` worker processes (concurrent.futures, forkserver); N = 1 runs in
  this process. Workers ignore Ctrl-C: the parent stops them and keeps what finished.
- `dask`: a Dask distributed cluster (`pip install -e '.[distributed]'`). With `--scheduler
  tcp://HOST:8786` (or tls://HOST:8786 with --tls-ca-file/--tls-cert/--tls-key) the sweep runs on
  that cluster (each worker needs this package installed, at the same version, and the scenario
  files at the same paths); without it, on a local cluster of `--jobs` worker processes started for
  the sweep, listening on 127.0.0.1 only and without a dashboard. A scheduler runs whatever code
  a client that reaches its port sends: an open tcp:// one lets anyone who reaches the port run
  code as the workers' user; TLS with a private CA admits only holders of a signed certificate
  (docs/sweeps.md, "Who can reach a sweep"). Dask rather than Ray: it installs as a small pure-Python
  extra, runs plain functions on a scheduler one starts with `dask scheduler` / `dask worker`
  (or on Kubernetes, SLURM and cloud VMs through dask-jobqueue and dask-kubernetes), and its
  `as_completed` hands results to the one writer here.

Model reuse: a worker keeps the compiled models it built, keyed by everything in the layout that
the MuJoCo model depends on (not friction, ripple or controller gains, which live in the kernel's
records), and gives each case a copy (a pick-and-place run changes its model's part settings).
"""
from __future__ import annotations

import concurrent.futures
import copy
import dataclasses
import multiprocessing
import signal
import tempfile
import time
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

from microrobot.plant import model as model_mod
from microrobot.schema import scenario as scenario_mod
from microrobot.physics.lugre import LuGreParams
from microrobot.physics.ripple import RippleParams
from microrobot.tasks.registry import task_kind

MODEL_CACHE_SIZE = 8  # compiled models a worker keeps
_models: dict[str, model_mod.BuiltModel] = {}
stats = {"built": 0, "reused": 0}  # this process's model cache counts


def model_key(s) -> str:
    """What the compiled model depends on: the layout without its friction and ripple, dt, and the task
    where its kind adds to the model (registry.TaskKind.extend_model)."""
    axes = {n: dataclasses.replace(st, friction=LuGreParams(), ripple=RippleParams()) for n, st in s.layout.axes.items()}
    task = s.task if task_kind(s.task.kind).extend_model is not None else None
    return repr((dataclasses.replace(s.layout, axes=axes), s.dt_s, task, s.thermal.on))


def _built(s) -> model_mod.BuiltModel:
    key = model_key(s)
    built = _models.get(key)
    if built is None:
        built = model_mod.build(s.layout, s.dt_s, extend=task_kind(s.task.kind).model_hook(s),
                                thermal_drift=s.thermal.on)
        if len(_models) >= MODEL_CACHE_SIZE:
            _models.pop(next(iter(_models)))
        _models[key] = built
        stats["built"] += 1
    else:
        stats["reused"] += 1
    return dataclasses.replace(built, model=copy.copy(built.model))


def run_case(case, reuse_models: bool = True, keep_dir: str | None = None) -> dict:
    """Run one case; returns {case_id, status, message, metrics, wall_s}. Never raises for a run that
    fails: a divergence, a bad value found only at run time, a model that does not build are its
    status 'failed' and message. 'interrupted' (Ctrl-C, SIGTERM) means: not done, run it again."""
    from microrobot.results.runner import SetupError, run

    start = time.perf_counter()
    try:
        s = scenario_mod.load(case.variant, case.overrides())
        s = dataclasses.replace(s, record=dataclasses.replace(s.record, timeseries=keep_dir is not None, csv=False))
        built = _built(s) if reuse_models else None
        with tempfile.TemporaryDirectory(prefix="microrobot-case-") as tmp:
            out = Path(keep_dir) / case.case_id if keep_dir else Path(tmp) / "run"
            r = run(s, out, record=False, progress=False, built=built)
        metrics = {**r.metrics, **r.summary}
        if s.control.mode == "force":
            from microrobot.design.analysis import analyze

            metrics["analysis_stable"] = 1.0 if analyze(s).stable else 0.0
        status, message = r.status, r.message
    except SetupError as exc:
        status, message, metrics = "failed", str(exc), {}
    except Exception as exc:  # a bug in one case must not lose the sweep: recorded as that case's failure
        status, message, metrics = "failed", f"internal error: {exc!r}", {}
    return {"case_id": case.case_id, "status": status, "message": message, "metrics": metrics,
            "wall_s": time.perf_counter() - start}


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


LOCAL_WORKER_DEATHS = 3  # a case whose worker process died this many times while running it: failed


def _run_tracked(case, reuse_models: bool, keep_dir: str | None, track_dir: str) -> dict:
    """run_case in a pool worker, leaving a mark while it runs: what a dead worker was running."""
    mark = Path(track_dir) / case.case_id
    mark.touch()
    try:
        return run_case(case, reuse_models, keep_dir)
    finally:
        mark.unlink(missing_ok=True)


def run_local(cases, jobs: int, on_result, reuse_models: bool = True, keep_dir: str | None = None) -> None:
    """Run cases in `jobs` processes (1: this one), calling on_result(case, result) in this process.

    A worker process that dies (killed, out of memory) breaks the pool: the cases it had not
    finished go to a fresh pool; a case that was running each time its worker died, LOCAL_WORKER_DEATHS
    times, is recorded as failed with the reason instead of being tried again."""
    if jobs == 1:
        for case in cases:
            on_result(case, run_case(case, reuse_models, keep_dir))
        return
    ctx = multiprocessing.get_context("forkserver")
    todo, deaths = list(cases), {}
    with tempfile.TemporaryDirectory(prefix="microrobot-sweep-") as track_dir:
        while todo:
            pool = concurrent.futures.ProcessPoolExecutor(max_workers=jobs, mp_context=ctx,
                                                          initializer=_ignore_sigint)
            finished = set()
            try:
                futures = {pool.submit(_run_tracked, c, reuse_models, keep_dir, track_dir): c for c in todo}
                for fut in concurrent.futures.as_completed(futures):
                    if isinstance(fut.exception(), BrokenProcessPool):
                        continue  # every case not finished when a worker died: below
                    on_result(futures[fut], fut.result())
                    finished.add(futures[fut].case_id)
            except BaseException:
                for proc in list(getattr(pool, "_processes", {}).values()):  # stop the cases in flight now
                    proc.terminate()
                pool.shutdown(wait=True, cancel_futures=True)
                raise
            pool.shutdown(wait=True)
            running = {m.name for m in Path(track_dir).iterdir()}  # what the dead worker(s) were running
            for mark in Path(track_dir).iterdir():
                mark.unlink()
            todo = [c for c in todo if c.case_id not in finished]
            for case in [c for c in todo if c.case_id in running]:
                deaths[case.case_id] = deaths.get(case.case_id, 0) + 1
                if deaths[case.case_id] >= LOCAL_WORKER_DEATHS:
                    on_result(case, {"case_id": case.case_id, "status": "failed", "metrics": {}, "wall_s": 0.0,
                                     "message": f"its worker process died {deaths[case.case_id]} times while "
                                                f"running it (killed, or out of memory)"})
                    finished.add(case.case_id)
            todo = [c for c in todo if c.case_id not in finished]


def _dask_result(case, fut) -> dict:
    """A finished future's result; a case the cluster could not finish is that case's failure, with
    the reason. A worker that dies running a case (killed, out of memory, its machine gone) hands the
    case to another worker; a case that has killed `distributed.scheduler.allowed-failures` + 1
    workers (Dask's KilledWorker) is recorded as failed rather than tried forever."""
    from distributed import KilledWorker

    try:
        return fut.result()
    except KilledWorker as exc:
        import dask

        tries = int(dask.config.get("distributed.scheduler.allowed-failures")) + 1
        message = (f"the Dask worker running it died {tries} time(s) (killed, out of memory or its machine "
                   f"gone; distributed.scheduler.allowed-failures = {tries - 1}): {exc}")
    except Exception as exc:  # the cluster lost the case another way: still one failed case, not a lost sweep
        message = f"the Dask cluster did not finish it: {type(exc).__name__}: {exc}"
    return {"case_id": case.case_id, "status": "failed", "message": message, "metrics": {}, "wall_s": 0.0}


LOCAL_HOST = "127.0.0.1"  # the local cluster's scheduler, workers and nannies listen here only


@dataclasses.dataclass(frozen=True)
class Tls:
    """Dask TLS: the certificate authority that signs every party's certificate, and this party's own
    certificate and key (PEM files). One certificate signed by the CA may serve the scheduler, the
    workers and the client alike (docs/sweeps.md shows how to make them with openssl)."""

    ca_file: str
    cert: str
    key: str

    def security(self):
        from distributed.security import Security

        return Security(tls_ca_file=self.ca_file, tls_client_cert=self.cert, tls_client_key=self.key,
                        tls_scheduler_cert=self.cert, tls_scheduler_key=self.key, tls_worker_cert=self.cert,
                        tls_worker_key=self.key, require_encryption=True)


def run_dask(cases, jobs: int, on_result, scheduler: str | None = None, reuse_models: bool = True,
             tls: Tls | None = None) -> None:
    """Run cases on a Dask cluster: the one at `scheduler`, or a local one of `jobs` worker processes
    (listening on 127.0.0.1 only, no dashboard). tls: talk TLS with these certificates (a tls://
    scheduler; the local cluster then listens on tls://127.0.0.1 and refuses unencrypted peers)."""
    from distributed import Client, LocalCluster, as_completed

    security = tls.security() if tls is not None else None
    cluster = None
    if scheduler:
        client = Client(scheduler, security=security) if security is not None else Client(scheduler)
    else:
        extra = {"protocol": "tls://", "security": security} if security is not None else {}
        # No dashboard; the scheduler's HTTP server (Dask's /health and /metrics) on a free port of
        # 127.0.0.1 instead of 8787, which a second sweep or another Dask user may hold.
        cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True, host=LOCAL_HOST,
                               dashboard_address=None, scheduler_kwargs={"dashboard_address": f"{LOCAL_HOST}:0"},
                               **extra)
        client = Client(cluster, security=security) if security is not None else Client(cluster)
    try:
        futures = {client.submit(run_case, c, reuse_models, key=f"case-{c.case_id}", pure=False): c for c in cases}
        for fut in as_completed(list(futures)):
            on_result(futures[fut], _dask_result(futures[fut], fut))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
