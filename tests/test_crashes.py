"""Runs and sweeps killed outright (SIGKILL: no handler runs): reported "crashed", not "running", by
what reads their directories, with the last row written; a rerun or a resumed sweep takes them over."""
import os
import signal
import sqlite3
import subprocess
import sys
import time

import pyarrow.csv as pa_csv
import pytest

from conftest import cli
from microrobot.results.rundir import read_status
from microrobot.sweeps import driver, spec as spec_mod


def _start_run(tmp_path, out, *sets):
    cmd = [sys.executable, "-m", "microrobot", "run", "openloop_stickslip", "--no-record", "--set", "duration_s=60",
           *[a for s in sets for a in ("--set", s)], "--out", str(out)]
    return subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _wait_for_rows(p, out, t_min: float = 0.5) -> None:
    """Until the run has written rows past t_min (its progress note says so), and is still going."""
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        state = read_status(out)
        if state is not None and (state["last_row_t_s"] or 0.0) > t_min:
            return
        assert p.poll() is None, p.communicate()
        time.sleep(0.1)
    raise AssertionError("the run wrote no rows")


def test_a_sigkilled_run_is_reported_crashed_with_its_last_row_and_a_rerun_takes_it_over(tmp_path):
    out = tmp_path / "run"
    p = _start_run(tmp_path, out, "record.csv=true")
    try:
        _wait_for_rows(p, out)
        live = read_status(out)
        assert live["status"] == "running" and "still running" in live["message"]  # its lock is held
    finally:
        os.kill(p.pid, signal.SIGKILL)
        p.communicate(timeout=60)
    assert b'"status": "running"' in (out / "metrics.json").read_bytes()  # nothing rewrote it
    dead = read_status(out)
    assert dead["status"] == "crashed", dead
    table = pa_csv.read_csv(out / "timeseries.csv")
    assert dead["last_row_t_s"] == table.column("t")[table.num_rows - 1].as_py() > 0.5
    assert "timeseries.csv" in dead["message"] and dead["last_written"].endswith("Z")
    # plot reads the directory: it plots the whole rows and says the run crashed.
    r = cli("plot", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "crashed" in r.stderr and f"t = {dead['last_row_t_s']:.6g} s" in r.stderr
    # A rerun into it treats it as crashed, not live: it replaces it, and says so.
    r = cli("run", "openloop_stickslip", "--no-record", "--set", "duration_s=0.2", "--out", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "replaced a run that had crashed" in r.stderr
    assert read_status(out)["status"] == "ok"


def test_a_sigkilled_run_without_csv_reports_the_progress_note_and_plot_says_why_it_cannot(tmp_path):
    out = tmp_path / "run"
    p = _start_run(tmp_path, out)
    try:
        _wait_for_rows(p, out, t_min=1.0)
    finally:
        os.kill(p.pid, signal.SIGKILL)
        p.communicate(timeout=60)
    dead = read_status(out)
    assert dead["status"] == "crashed" and dead["last_row_t_s"] > 1.0
    assert "progress note" in dead["message"]  # the Parquet file never got its footer
    r = cli("plot", str(out), cwd=tmp_path)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "crashed" in r.stderr and "record.csv" in r.stderr and "Traceback" not in r.stderr


SWEEP = """
name = "killed"
scenarios = ["openloop_presliding"]
[set]
duration_s = 1.0
[grid]
"drive.amplitude_n" = [0.8, 0.85, 0.9, 0.95, 1.0]
"""


def test_a_sigkilled_sweep_is_reported_crashed_and_resumes(tmp_path):
    path = tmp_path / "sweep.toml"
    path.write_text(SWEEP)
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "microrobot", "sweep", str(path), "--out", str(out), "--jobs", "1"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            state = driver.sweep_status(out)
            if state is not None and state["stored"] >= 1:
                # Paused (--jobs 1 runs the cases in this process) so that it is caught part-way however
                # fast the machine: the remaining cases cannot finish before the kill.
                os.kill(p.pid, signal.SIGSTOP)
                break
            assert p.poll() is None, p.communicate()
            time.sleep(0.02)
        live = driver.sweep_status(out)
        assert live["status"] == "running" and live["cases"] == 5
    finally:
        os.kill(p.pid, signal.SIGKILL)
        p.communicate(timeout=60)
    dead = driver.sweep_status(out)
    assert dead["status"] == "crashed" and 1 <= dead["stored"] < 5, dead
    stored = dead["stored"]
    r = cli("compare", str(out), cwd=tmp_path)  # compare reads it: a report of what is stored, and a note
    assert r.returncode == 0, r.stderr
    assert "the sweep crashed" in r.stderr and f"{stored} of 5 cases stored" in r.stderr
    result = driver.run_sweep(spec_mod.load(path), out, jobs=1, progress=False)
    assert result.recovered.startswith(f"{stored} of 5 cases") and result.skipped == stored
    assert driver.sweep_status(out) == {"status": "done", "cases": 5, "stored": 5, "message": "5 of 5 cases stored"}
    ids = [r[0] for r in sqlite3.connect(out / "results.sqlite").execute("SELECT case_id FROM cases")]
    assert len(ids) == len(set(ids)) == 5


@pytest.mark.parametrize("status", ["ok", "failed", "interrupted"])
def test_an_ended_run_reads_back_as_it_ended(tmp_path, status):
    out = tmp_path / "run"
    out.mkdir()
    (out / ".microrobot-run").write_text("pid 1\n")
    (out / "metrics.json").write_text('{"status": "%s"}' % status)
    assert read_status(out)["status"] == status
    assert read_status(tmp_path / "nowhere") is None


def test_a_local_worker_process_killed_mid_case_the_sweep_completes_every_case_once(tmp_path):
    import threading

    import psutil

    path = tmp_path / "sweep.toml"
    path.write_text(SWEEP)
    out = tmp_path / "out"
    box = {}
    sweep = threading.Thread(target=lambda: box.update(result=driver.run_sweep(spec_mod.load(path), out, jobs=2,
                                                                               progress=False)))
    sweep.start()
    killed = None
    deadline = time.monotonic() + 120
    while killed is None and time.monotonic() < deadline:  # a pool worker (a child of the forkserver), busy
        state = driver.sweep_status(out)
        for server in psutil.Process().children():
            if "forkserver" in " ".join(server.cmdline()) and state is not None and 1 <= state["stored"] <= 2:
                workers = server.children()
                if workers:
                    workers[0].kill()
                    killed = workers[0].pid
        time.sleep(0.05)
    sweep.join(timeout=300)
    assert killed is not None and not sweep.is_alive()
    result = box["result"]
    ids = [r[0] for r in sqlite3.connect(out / "results.sqlite").execute("SELECT case_id FROM cases")]
    assert result.cases == result.ran == 5 and len(ids) == len(set(ids)) == 5
    statuses = [r[0] for r in sqlite3.connect(out / "results.sqlite").execute("SELECT status FROM cases")]
    assert statuses == ["ok"] * 5  # the cases the dead worker and its pool had not finished ran again
