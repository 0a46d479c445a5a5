"""Runs never lie: whatever ends a run, its directory holds only that run's files and a metrics.json
saying how it ended (done, failed, interrupted), with whole rows and a finalized recording."""
import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.csv as pa_csv
import pyarrow.parquet as pq
import pytest

from conftest import REPO, cli, cli_in_process
from microrobot.interface import cli as cli_mod
from microrobot.results import output

RERUN = Path(sys.executable).parent / "rerun"
SHORT = ["--set", "duration_s=0.2"]


def _metrics(run_dir: Path) -> dict:
    return json.loads((run_dir / "metrics.json").read_text())


def _files(run_dir: Path) -> set[str]:
    return {p.name for p in run_dir.iterdir()}


def _whole_rows(run_dir: Path) -> int:
    """Rows of timeseries.csv, read strictly (a cut line fails to parse); the Parquet file agrees."""
    table = pa_csv.read_csv(run_dir / "timeseries.csv")
    if (run_dir / "timeseries.parquet").exists():
        assert pq.read_table(run_dir / "timeseries.parquet").num_rows == table.num_rows
    return table.num_rows


def _verify_recording(path: Path) -> None:
    r = subprocess.run([str(RERUN), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr


def test_a_rerun_into_a_used_directory_leaves_no_file_of_the_old_run(tmp_path):
    out = tmp_path / "run"
    r = cli("run", "openloop_stickslip", "--set", "record.csv=true", *SHORT, "--out", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    (out / "stickslip_position.png").write_bytes(b"an old figure")  # what `plot` leaves
    assert {"recording.rrd", "timeseries.csv"} <= _files(out)
    r = cli("run", "openloop_presliding", "--no-record", *SHORT, "--out", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert _files(out) == {".microrobot-run", "metrics.json", "scenario.json", "timeseries.parquet"}
    assert _metrics(out)["scenario"] == "openloop_presliding"


def test_a_directory_that_holds_no_run_is_refused_and_left_alone(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("the user's")
    r = cli("run", "openloop_stickslip", *SHORT, "--out", str(out), cwd=tmp_path)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "not empty" in r.stderr
    assert _files(out) == {"notes.txt"}


@pytest.mark.parametrize("out, words", [("afile", "is a file"), ("afile/sub", "is a file"),
                                        ("n" * 300, "File name too long")])
def test_an_unusable_output_path_is_one_line_and_nothing_is_written(tmp_path, out, words):
    (tmp_path / "afile").write_text("x")
    before = set(tmp_path.rglob("*"))
    r = cli("run", "openloop_stickslip", *SHORT, "--out", str(tmp_path / out), cwd=tmp_path)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and words in r.stderr, r.stderr
    assert set(tmp_path.rglob("*")) == before


@pytest.mark.parametrize("name", ["", "../x", "/tmp/abs", "a/b", ".."])
def test_a_scenario_name_that_is_not_a_plain_file_name_is_refused(tmp_path, name):
    r = cli("run", "openloop_stickslip", "--set", f"name={json.dumps(name)}", *SHORT, cwd=tmp_path)
    assert r.returncode == 2 and "name" in r.stderr and "plain file name" in r.stderr
    assert not any(tmp_path.iterdir()) and not (tmp_path.parent / "x").exists()


def test_a_second_run_into_a_busy_directory_is_refused_and_the_first_is_unharmed(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "microrobot", "run", "openloop_stickslip", "--set", "duration_s=4",
           "--set", "record.csv=true", "--out", str(out)]
    first = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while not (out / "timeseries.csv").exists() and time.monotonic() < deadline:
            time.sleep(0.01)
        # Paused while the second command tries (SIGSTOP): the first is mid-run however fast the machine,
        # not racing the second to its end. It goes on afterwards (SIGCONT) and must end as if never paused.
        first.send_signal(signal.SIGSTOP)
        assert first.poll() is None, "the first run ended before it could be paused mid-run"
        try:
            second = cli("run", "openloop_stickslip", *SHORT, "--out", str(out), cwd=tmp_path)
        finally:
            first.send_signal(signal.SIGCONT)
    finally:
        _, err = first.communicate(timeout=300)
    assert second.returncode == 2 and "another run is writing" in second.stderr
    assert first.returncode == 0, err
    m = _metrics(out)
    assert m["status"] == "ok" and m["t_end_s"] == pytest.approx(4.0)
    assert _whole_rows(out) == m["steps"] // 10  # every row of the first run (one per 10 steps), once
    _verify_recording(out / "recording.rrd")


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_part_way_leaves_an_interrupted_run_with_whole_rows_and_a_valid_recording(tmp_path, sig, code):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "microrobot", "run", "openloop_stickslip", "--set", "duration_s=60",
           "--set", "record.csv=true", "--out", str(out)]
    p = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:  # well into the run: some chunks of rows are out
        if (out / "timeseries.csv").exists() and (out / "timeseries.csv").stat().st_size > 200_000:
            break
        time.sleep(0.05)
    p.send_signal(sig)
    _, err = p.communicate(timeout=120)
    assert p.returncode == code, err
    assert "Traceback" not in err
    m = _metrics(out)
    name = signal.Signals(sig).name
    assert m["status"] == "interrupted" and m["ending"] == name and name in m["message"]
    assert 0 < m["t_end_s"] < 60
    rows = _whole_rows(out)
    assert rows > 0
    assert pa_csv.read_csv(out / "timeseries.csv").column("t")[rows - 1].as_py() <= m["t_end_s"]
    _verify_recording(out / "recording.rrd")


def test_a_full_disk_fails_the_run_with_whole_rows_and_metrics(tmp_path, monkeypatch, capsys):
    # The CSV's fourth chunk of rows meets ENOSPC half-way: the file is cut back to whole rows, the
    # run stops, metrics.json (written within its reserve) says why, and the exit code is 3.
    real_write, calls = os.write, []

    def write(fd, data):
        if os.readlink(f"/proc/self/fd/{fd}").endswith("timeseries.csv"):
            calls.append(len(data))
            if len(calls) == 4:
                real_write(fd, bytes(data)[: len(data) // 2])
                raise OSError(errno.ENOSPC, "No space left on device")
        return real_write(fd, data)

    monkeypatch.setattr(output.os, "write", write)
    out = tmp_path / "run"
    code = cli_mod.main(["run", "openloop_stickslip", "--set", "duration_s=3", "--set", "record.csv=true",
                         "--set", "record.every_n_steps=1", "--no-record", "--out", str(out)])
    assert code == 3
    m = _metrics(out)
    assert m["status"] == "failed" and m["ending"] == "output" and "No space left" in m["message"]
    assert _whole_rows(out) > 0
    assert "No space left" in capsys.readouterr().err


def test_a_mujoco_instability_names_the_axis_and_writes_no_log_file(tmp_path):
    r = cli_in_process("run", "force_fast_estimator_bounce", "--no-record", "--set", "duration_s=0.01",
            "--set", "layout.axes.x.carriage_mass_kg=1e-6", "--out", str(tmp_path / "run"), cwd=tmp_path)
    assert r.returncode == 1
    m = _metrics(tmp_path / "run")
    assert "mjWARN_BADQACC" in m["message"] and "axis x" in m["message"] and "position" in m["message"]
    assert m["mujoco_warnings"] and "QACC" in m["mujoco_warnings"][0]
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists() and not (REPO / "MUJOCO_LOG.TXT").exists()


def test_a_crash_under_motion_control_fails_the_run(tmp_path):
    # 1 mm of clearance and a 10 mm move: the tip drives into the wafer.
    r = cli_in_process("run", "motion_point_to_point", "--no-record", "--set", "layout.tool.clearance_m=0.001",
            "--out", str(tmp_path / "run"), cwd=tmp_path)
    assert r.returncode == 1 and "collision" in r.stderr
    m = _metrics(tmp_path / "run")
    assert m["status"] == "failed" and "task.collision_limit_n" in m["message"] and m["t_end_s"] < 0.2
    assert m["metrics"]["max_force_n"] < 0.1  # stopped at the step it crossed the limit, not after 29 N


def test_validation_and_build_failures_create_no_directory(tmp_path):
    for args in (["--set", "duration_s=-1"], ["--set", "layout.axes.x.carriage_mass_kg=1e-30"]):
        r = cli("run", "openloop_stickslip", *args, cwd=tmp_path)
        assert r.returncode == 2
        assert not any(tmp_path.iterdir())


def test_the_viewer_is_found_without_path(tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", "/nonexistent")
    exe = cli_mod.viewer_executable()
    assert exe is not None and Path(exe).is_file() and os.access(exe, os.X_OK)
    r = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "rerun" in r.stdout.lower()
