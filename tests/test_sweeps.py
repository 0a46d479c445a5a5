"""Sweep files (microrobot/sweeps/): cases equal lone runs, resume after a kill, failures kept, Dask gives
the same table, bad files are one-line errors, and the report."""
import os
import signal
import sqlite3
import subprocess
import sys
import time

import pytest

from conftest import cli, cli_in_process
from microrobot.schema import scenario
from microrobot.results.runner import run
from microrobot.sweeps import driver, spec as spec_mod
from microrobot.sweeps.store import Store

SMALL = """
name = "small"
scenarios = ["openloop_presliding", "openloop_ripple"]
[set]
duration_s = 1.0
[grid]
"drive.amplitude_n" = [0.8, 1.0]
[sample]
count = 2
seed = 7
[sample.uniform]
"layout.axes.*.friction.F_c" = {relative = 0.05}
"layout.axes.x.friction.sigma_0" = {low = 1.8e5, high = 2.2e5}
[pass]
"x.peak_abs_pos_m" = {max = 1.6e-5}
"""


def _write(tmp_path, text, name="sweep.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _table(out):
    store = Store(out)
    try:
        return store.table()[1]
    finally:
        store.close()


def test_eight_cases_give_exactly_the_metrics_of_running_each_alone(tmp_path):
    spec = spec_mod.load(_write(tmp_path, SMALL))
    cases = spec.cases()
    assert len(cases) == 2 * 2 * 2
    result = driver.run_sweep(spec, tmp_path / "out", jobs=2, progress=False)
    assert (result.ran, result.failed) == (8, 0)
    rows = {r["case_id"]: r for r in _table(tmp_path / "out")}
    for case in cases:
        alone = run(scenario.load(case.variant, case.overrides()), tmp_path / "alone" / case.case_id, record=False,
                    progress=False)
        row = rows[case.case_id]
        for key, value in alone.metrics.items():
            assert row[key] == value or (value is None and row[key] is None), (case.case_id, key)
        passed = alone.metrics["x.peak_abs_pos_m"] <= 1.6e-5
        assert row["passed"] == int(passed)
    # The same draw for both variants (a paired comparison), different draws per sample.
    fc = {(c.variant, c.sample, c.values["drive.amplitude_n"]): c.values["layout.axes.x.friction.F_c"] for c in cases}
    assert fc[("openloop_presliding", 0, 0.8)] == fc[("openloop_ripple", 0, 0.8)]
    assert fc[("openloop_presliding", 0, 0.8)] != fc[("openloop_presliding", 1, 0.8)]
    assert (tmp_path / "out" / "sweep.csv").read_bytes().count(b"\r") == 0
    assert not (tmp_path / "out" / "runs").exists(), "no per-case outputs unless keep_runs"


def test_a_killed_sweep_resumes_and_runs_only_the_missing_cases(tmp_path):
    text = SMALL.replace("count = 2", "count = 3")  # 12 cases of 1 s: killed after 2, well before the end
    path = _write(tmp_path, text)
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "microrobot", "sweep", str(path), "--out", str(out), "--jobs", "1"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        try:
            n = sqlite3.connect(out / "results.sqlite").execute("SELECT COUNT(*) FROM cases").fetchone()[0]
        except sqlite3.Error:
            n = 0
        if n >= 2:
            break
        time.sleep(0.2)
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    first = {r["case_id"]: r for r in _table(out)}
    assert 2 <= len(first) < 12
    r = cli("sweep", str(path), "--out", str(out), "--jobs", "2", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert f"{len(first)} already there" in r.stdout
    rows = _table(out)
    assert len(rows) == 12 and len({x["case_id"] for x in rows}) == 12
    for x in rows:  # the cases of the first run were not run again
        if x["case_id"] in first:
            assert x["wall_s"] == first[x["case_id"]]["wall_s"]


def test_a_diverging_case_is_kept_with_its_error_and_the_sweep_completes(tmp_path):
    text = """
scenarios = ["openloop_stickslip"]
[set]
duration_s = 0.5
"layout.axes.x.min_pos" = -0.002
"layout.axes.x.max_pos" = 0.002
[grid]
"drive.amplitude_n" = [1.0, 2.5]
"""
    spec = spec_mod.load(_write(tmp_path, text))
    result = driver.run_sweep(spec, tmp_path / "out", jobs=1, progress=False)
    rows = sorted(_table(tmp_path / "out"), key=lambda x: x["drive.amplitude_n"])
    assert result.ran == 2 and [x["status"] for x in rows] == ["ok", "failed"]
    assert "joint limit" in rows[1]["message"]


def test_the_dask_executor_gives_the_same_table_as_local_processes(tmp_path):
    spec = spec_mod.load(_write(tmp_path, SMALL))
    driver.run_sweep(spec, tmp_path / "local", jobs=2, progress=False)
    driver.run_sweep(spec, tmp_path / "dask", jobs=2, executor="dask", progress=False)  # a LocalCluster of its own
    strip = lambda rows: {r["case_id"]: {k: v for k, v in r.items() if k != "wall_s"} for r in rows}  # noqa: E731
    assert strip(_table(tmp_path / "local")) == strip(_table(tmp_path / "dask"))


@pytest.mark.parametrize("patch, words", [
    ('[grid]\n"bogus.key" = [1, 2]', ["bogus", "known keys"]),
    ('[grid]\n"drive.amplitude_n" = []', ["grid.drive.amplitude_n", "non-empty"]),
    ('[sample]\ncount = 2\n[sample.uniform]\n"drive.amplitude_n" = {relative = 2}', ["relative", "0 < r < 1"]),
    ('[sample]\ncount = 2\n[sample.uniform]\n"nothing.*" = {relative = 0.1}', ["nothing.*", "matching"]),
    ('[pass]\n"no_such_metric" = {max = 1}', ["pass.no_such_metric", "a metric of"]),
    ('[pass]\n"x.peak_abs_pos_m" = {under = 1}', ["pass.x.peak_abs_pos_m", "min = V"]),
    ('bogus_top = 1', ["bogus_top", "sweep keys"]),
])
def test_bad_sweep_files_are_one_line_errors_and_nothing_is_written(tmp_path, patch, words):
    path = _write(tmp_path, 'scenarios = ["openloop_presliding"]\n' + patch + "\n")
    r = cli_in_process("sweep", str(path), "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert all(w in r.stderr for w in words), r.stderr
    assert str(path) in r.stderr
    assert not (tmp_path / "out").exists()


def test_the_report_has_pass_rates_distributions_a_pass_map_and_a_ranking(tmp_path):
    # 40 cases: 0.3 s of drive each (the report reads the store, whatever the runs' length), count 5 for
    # the sensitivity ranking (SALib's delta needs >= 30 cases).
    text = SMALL.replace("duration_s = 1.0", "duration_s = 0.3").replace("count = 2", "count = 5").replace(
        '"drive.amplitude_n" = [0.8, 1.0]', '"drive.amplitude_n" = [0.8, 1.0]\n"layout.axes.x.friction.sigma_1" = [600.0, 700.0]')
    spec = spec_mod.load(_write(tmp_path, text))
    driver.run_sweep(spec, tmp_path / "out", jobs=2, progress=False)
    r = cli_in_process("compare", str(tmp_path / "out"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    report = (tmp_path / "out" / "report.md").read_text()
    assert "| openloop_presliding | 20 |" in report and "95 % CI" in report
    assert "passmap_openloop_ripple.png" in report and (tmp_path / "out" / "passmap_openloop_ripple.png").is_file()
    assert "dist_x.peak_abs_pos_m.png" in report and (tmp_path / "out" / "dist_x.peak_abs_pos_m.png").is_file()
    assert "`layout.axes.x.friction.sigma_0`" in report and "delta" in report
    assert cli_in_process("compare", str(tmp_path / "nowhere"), cwd=tmp_path).returncode == 2


def test_a_sweep_refuses_a_foreign_directory_and_a_busy_one(tmp_path):
    path = _write(tmp_path, SMALL)
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    r = cli_in_process("sweep", str(path), "--out", str(foreign), cwd=tmp_path)
    assert r.returncode == 2 and "holds no earlier sweep" in r.stderr
    assert sorted(p.name for p in foreign.iterdir()) == ["notes.txt"]
    from microrobot.results.rundir import claim

    fd = claim(tmp_path / "busy", driver.MARKER, "sweep")  # another sweep holds it
    try:
        r = cli_in_process("sweep", str(path), "--out", str(tmp_path / "busy"), cwd=tmp_path)
        assert r.returncode == 2 and "another sweep is writing" in r.stderr
    finally:
        os.close(fd)
