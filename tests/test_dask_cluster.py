"""Sweeps on Dask clusters: a worker killed while it runs a case (the case is run again elsewhere, or
recorded failed with the reason; the sweep completes, every case stored once), TLS (the same table
as the local executor, certificates made with openssl), and the ports this project opens itself
stay on 127.0.0.1."""
import os
import signal
import subprocess
import threading
import time

import dask
import distributed
import psutil
import pytest
from distributed import Client, LocalCluster

from microrobot.interface import cli as cli_mod
from microrobot.sweeps import driver, execute, spec as spec_mod
from microrobot.sweeps.store import Store

SWEEP = """
name = "four"
scenarios = ["openloop_presliding"]
[set]
duration_s = 1.0
[grid]
"drive.amplitude_n" = [0.8, 0.9, 1.0, 1.1]
"""
# Slow shared CI machines: give Dask's own start-up and connections room.
SLOW = {"distributed.comm.timeouts.connect": "60s", "distributed.nanny.environ": {}, "distributed.worker.daemon": True}


def _spec(tmp_path):
    path = tmp_path / "sweep.toml"
    path.write_text(SWEEP)
    return spec_mod.load(path)


def _rows(out):
    store = Store(out)
    try:
        return store.table()[1]
    finally:
        store.close()


def _strip(rows):
    return {r["case_id"]: {k: v for k, v in r.items() if k != "wall_s"} for r in rows}


def _kill_a_worker_mid_case(client) -> str:
    """SIGKILL the process of a worker while it executes a case; returns the case's key."""
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        running = client.run(lambda dask_worker: (os.getpid(), [str(ts.key) for ts in dask_worker.state.executing]))
        for pid, keys in running.values():
            if keys:
                os.kill(pid, signal.SIGKILL)
                return keys[0]
        time.sleep(0.05)
    raise AssertionError("no worker ever ran a case")


@pytest.mark.parametrize("allowed_failures", [3, 0])
def test_a_worker_killed_while_running_a_case(tmp_path, allowed_failures):
    spec = _spec(tmp_path)
    out = tmp_path / "out"
    box = {}
    with dask.config.set({**SLOW, "distributed.scheduler.allowed-failures": allowed_failures}), \
            LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None,
                         scheduler_kwargs={"dashboard_address": "127.0.0.1:0"}) as cluster, Client(cluster) as client:
        sweep = threading.Thread(target=lambda: box.update(result=driver.run_sweep(
            spec, out, jobs=2, executor="dask", scheduler=cluster.scheduler_address, progress=False)))
        sweep.start()
        key = _kill_a_worker_mid_case(client)
        sweep.join(timeout=300)
        assert not sweep.is_alive()
        story = [t[2] for t in cluster.scheduler.story(key) if len(t) > 2]
    result = box["result"]
    rows = _rows(out)
    assert result.cases == result.ran == 4 and len(rows) == 4 and len({r["case_id"] for r in rows}) == 4
    killed = next(r for r in rows if f"case-{r['case_id']}" == key)
    if allowed_failures:  # handed to another worker and run again there, once stored
        assert story.count("processing") >= 2, story
        assert all(r["status"] == "ok" for r in rows) and result.failed == 0, [r["message"] for r in rows]
    else:  # Dask gives up on it at once: a failed case with the reason, the sweep goes on
        assert killed["status"] == "failed"
        # (a case already handed to that worker, waiting behind the killed one, dies with it)
        failed = [r for r in rows if r["status"] != "ok"]
        assert result.failed == len(failed) < 4
        for r in failed:
            assert "worker running it died 1 time" in r["message"] and "allowed-failures = 0" in r["message"]


CERT_EXTENSIONS = """basicConstraints = CA:FALSE
keyUsage = digitalSignature, keyEncipherment
extendedKeyUsage = serverAuth, clientAuth
subjectAltName = IP:127.0.0.1, DNS:localhost
authorityKeyIdentifier = keyid
"""


def make_certificates(folder):
    """A private CA and one certificate it signed, with openssl: the commands docs/sweeps.md shows."""
    (folder / "ext.cnf").write_text(CERT_EXTENSIONS)
    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]
    for cmd in (["openssl", "req", "-x509", *ec, "-keyout", "ca.key", "-out", "ca.pem", "-days", "30",
                 "-subj", "/CN=microrobot sweep CA"],
                ["openssl", "req", *ec, "-keyout", "node.key", "-out", "node.csr", "-subj", "/CN=microrobot sweep"],
                ["openssl", "x509", "-req", "-in", "node.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial",
                 "-out", "node.pem", "-days", "30", "-extfile", "ext.cnf"]):
        subprocess.run(cmd, cwd=folder, check=True, capture_output=True, timeout=60)
    return execute.Tls(str(folder / "ca.pem"), str(folder / "node.pem"), str(folder / "node.key"))


def test_a_sweep_over_a_tls_local_cluster_gives_the_local_executors_table(tmp_path, monkeypatch):
    tls = make_certificates(tmp_path)
    built = []

    class Watched(LocalCluster):  # what run_dask builds, as it builds it
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            me = psutil.Process()
            listening = {c.laddr.ip for p in [me, *me.children(recursive=True)]
                         for c in p.net_connections(kind="tcp") if c.status == psutil.CONN_LISTEN}
            built.append((kwargs, self.scheduler_address, list(self.scheduler.workers),
                          self.security.require_encryption, listening))

    monkeypatch.setattr(distributed, "LocalCluster", Watched)
    spec = _spec(tmp_path)
    driver.run_sweep(spec, tmp_path / "local", jobs=1, progress=False)
    with dask.config.set(SLOW):
        driver.run_sweep(spec, tmp_path / "tls", jobs=2, executor="dask", progress=False, tls=tls)
    assert _strip(_rows(tmp_path / "local")) == _strip(_rows(tmp_path / "tls"))
    (kwargs, address, workers, encrypted, listening), = built
    assert address.startswith("tls://127.0.0.1:") and encrypted
    assert workers and all(w.startswith("tls://127.0.0.1:") for w in workers)
    assert kwargs["host"] == "127.0.0.1" and kwargs["dashboard_address"] is None
    assert listening == {"127.0.0.1"}  # the scheduler, its HTTP server, the nannies and the workers


def _sweep_args(tmp_path, *extra):
    path = tmp_path / "sweep.toml"
    path.write_text(SWEEP)
    return ["sweep", str(path), "--out", str(tmp_path / "out"), *extra]


@pytest.mark.parametrize("extra, words", [
    (["--executor", "dask", "--tls-ca-file", "ca.pem"], ["--tls-ca-file", "together", "--tls-cert, --tls-key"]),
    (["--tls-ca-file", "ca.pem", "--tls-cert", "node.pem", "--tls-key", "node.key"], ["--executor dask"]),
    (["--executor", "dask", "--scheduler", "tls://127.0.0.1:8786"], ["tls://", "--tls-ca-file"]),
    (["--executor", "dask", "--scheduler", "tcp://127.0.0.1:8786", "--tls-ca-file", "ca.pem", "--tls-cert",
      "node.pem", "--tls-key", "node.key"], ["--scheduler", "tls://", "tcp://127.0.0.1:8786"]),
    (["--executor", "dask", "--tls-ca-file", "missing.pem", "--tls-cert", "node.pem", "--tls-key", "node.key"],
     ["--tls-ca-file", "missing.pem", "no such file"]),
    (["--executor", "dask", "--tls-ca-file", "ca.pem", "--tls-cert", "node.key", "--tls-key", "ca.key"],
     ["--tls-cert/--tls-key", "node.key"]),
    (["--executor", "dask", "--tls-ca-file", "ext.cnf", "--tls-cert", "node.pem", "--tls-key", "node.key"],
     ["--tls-ca-file", "ext.cnf"]),
])
def test_bad_tls_options_are_one_line_exit_2_nothing_created(tmp_path, monkeypatch, capsys, extra, words):
    make_certificates(tmp_path)
    monkeypatch.chdir(tmp_path)
    capsys.readouterr()
    assert cli_mod.main(_sweep_args(tmp_path, *extra)) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and err.startswith("error: "), err
    assert all(w in err for w in words), err
    assert not (tmp_path / "out").exists() and not (tmp_path / "runs").exists()


def test_a_spawned_rerun_viewer_listens_on_localhost_only(monkeypatch):
    import rerun_bindings

    from microrobot.recording import recorder as recording

    calls = []
    monkeypatch.setattr(rerun_bindings, "spawn", lambda **kw: calls.append(kw))
    recording.spawn_viewer("/path/to/rerun")
    (kw,) = calls
    args = kw["extra_args"]
    assert args[args.index("--bind") + 1] == "127.0.0.1" and kw["port"] == 9876
    assert kw["executable_path"] == "/path/to/rerun" and recording.SPAWN_URL.startswith("rerun+http://127.0.0.1:")
