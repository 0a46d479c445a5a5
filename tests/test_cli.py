"""The command line as a user meets it: bad input, failing runs, determinism, list, bench."""
import json

import numpy as np
import pytest

from conftest import REPO, cli, cli_in_process
from microrobot.results.output import read_timeseries

BAD_INPUT = [
    # (arguments, words the one-line message must contain)
    (["run", "no_such_dir/missing.toml"], ["missing.toml", "existing scenario file"]),
    (["run", "no_such_scenario"], ["no_such_scenario", "shipped scenarios", "`microrobot list` shows all"]),
    (["run", "pick_and_place_gantri"], ["pick_and_place_gantri", "did you mean pick_and_place_gantry"]),
    (["run", "openloop_stickslip", "--set", "layout.axes.x.friction.bogus=1"], ["--set", "layout.axes.x.friction.bogus",
                                                                               "known keys"]),
    (["run", "openloop_stickslip", "--set", "axes.x.mass_kg=1"], ["--set", "axes.x.mass_kg",
                                                                 "replaced by layout.axes.x.carriage_mass_kg"]),
    (["run", "openloop_stickslip", "--set", "contact.initial_gap_m=1e-3"], ["--set", "contact.initial_gap_m",
                                                                           "replaced by layout.tool.clearance_m"]),
    (["run", "openloop_stickslip", "--set", "model=\"robot\""], ["--set", "model", "replaced by layout.file"]),
    (["run", "openloop_stickslip", "--set", "duration_s=\"long\""], ["--set", "duration_s", "finite number"]),
    (["run", "openloop_stickslip", "--set", "dt_s=nan"], ["--set", "dt_s", "finite number"]),
    (["run", "openloop_stickslip", "--set", "layout.contact.k_e=inf"], ["--set", "layout.contact.k_e",
                                                                        "finite number"]),
    (["run", "openloop_stickslip", "--set", "layout.axes.x.carriage_mass_kg=0"],
     ["--set", "layout.axes.x.carriage_mass_kg", ">= 1e-9 kg"]),
    (["run", "openloop_stickslip", "--set", "layout.axes.x.carriage_mass_kg=1e-30"],
     ["--set", "layout.axes.x.carriage_mass_kg", ">= 1e-9 kg"]),
    (["run", "openloop_stickslip", "--set", "layout.contact.k_s=-1e7"], ["--set", "layout.contact.k_s", "> 0"]),
    (["run", "openloop_stickslip", "--set", "dt_s=-1e-5"], ["--set", "dt_s", "> 0"]),
    (["run", "openloop_stickslip", "--set", "layout.axes.y.carriage_mass_kg=1"], ["--set", "layout.axes.y",
                                                                                  "layout.stack"]),
    (["run", "openloop_stickslip", "--set", "novalue"], ["--set", "KEY=VALUE"]),
]


@pytest.mark.parametrize("args, words", BAD_INPUT)
def test_bad_input_one_line_exit_2_nothing_written(tmp_path, args, words):
    out = tmp_path / "out"
    r = cli_in_process(*args, "--out", str(out), cwd=tmp_path)  # (as a process: the tests below)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    for w in words:
        assert w in lines[0]
    assert not out.exists()
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("content, words", [
    ("duration_s = 1.0\n[layout.axes.x]\ncarriage_mass_kg = -2.0\n", ["bad.toml", "layout.axes.x.carriage_mass_kg",
                                                                      ">= 1e-9 kg"]),
    ("duration_s = 1.0\n[axes.x]\nmass_kg = -2.0\n", ["bad.toml", "axes.x.mass_kg", "replaced by"]),
    ("duration_s = 1.0\nbogus_key = 3\n", ["bad.toml", "bogus_key", "known keys"]),
    ("duration_s = [1, 2]\n", ["bad.toml", "duration_s", "finite number"]),
    ("[layout.contact]\nk_e = nan\n", ["bad.toml", "layout.contact.k_e", "finite number"]),
    ("dt_s = 0.0\n", ["bad.toml", "dt_s", "> 0"]),
    ("[record]\nevery_n_steps = 2.5\n", ["bad.toml", "record.every_n_steps", "integer"]),
    ("duration_s = \n", ["bad.toml", "valid TOML"]),
])
def test_bad_scenario_file(tmp_path, content, words):
    path = tmp_path / "bad.toml"
    path.write_text(content)
    out = tmp_path / "out"
    r = cli_in_process("run", str(path), "--out", str(out), cwd=tmp_path)
    assert r.returncode == 2
    line = r.stderr.strip()
    assert "\n" not in line
    for w in words:
        assert w in line
    assert not out.exists()


def test_joint_limit_stops_with_time_axis_value_and_keeps_outputs(tmp_path):
    out = tmp_path / "out"
    r = cli("run", "openloop_stickslip", "--set", "layout.axes.x.min_pos=-0.002", "--set",
            "layout.axes.x.max_pos=0.002", "--out", str(out), cwd=tmp_path)
    assert r.returncode == 1
    assert "joint limit" in r.stderr and "axis x" in r.stderr and "t = 0.3" in r.stderr
    cols, rows = read_timeseries(out)
    assert 1000 < len(rows) < 5000  # everything up to the hit, nothing after it
    assert abs(rows[-1, cols.index("x.pos")]) > 0.0019
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "failed" and "joint limit" in metrics["message"]
    assert (out / "recording.rrd").stat().st_size > 0


def test_divergence_stops_with_time_and_keeps_outputs(tmp_path):
    # An absurdly stiff contact (1e25 N/m at a 1e-5 s step) blows up on first touch.
    out = tmp_path / "out"
    r = cli("run", "openloop_stickslip", "--no-record", "--set", "layout.contact.k_e=1e25", "--set",
            "layout.contact.k_s=1e25", "--set", "layout.tool.clearance_m=1e-6", "--out", str(out), cwd=tmp_path)
    assert r.returncode == 1
    assert "at t = 0.01" in r.stderr
    cols, rows = read_timeseries(out)
    assert len(rows) > 100 and np.all(np.isfinite(rows))
    assert json.loads((out / "metrics.json").read_text())["status"] == "failed"


def test_runs_are_byte_identical(tmp_path):
    outs = []
    for i in range(2):
        out = tmp_path / f"run{i}"
        r = cli("run", "openloop_ripple", "--no-record", "--set", "duration_s=1.0", "--out", str(out), cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        outs.append((out / "timeseries.parquet").read_bytes())
    assert outs[0] == outs[1]
    assert len(outs[0]) > 100_000


def test_a_shipped_scenario_runs_from_any_directory(tmp_path):
    # (the default run, the pick-and-place demo: tests/test_pick_and_place.py)
    r = cli("run", "openloop_stickslip", "--set", "duration_s=0.5", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    run_dir = tmp_path / "runs" / "openloop_stickslip"
    for name in ("timeseries.parquet", "metrics.json", "recording.rrd", "scenario.json"):
        assert (run_dir / name).is_file(), name
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["status"] == "ok" and metrics["t_end_s"] == pytest.approx(0.5)


def test_scenario_by_path_and_list(tmp_path):
    r = cli_in_process("list", cwd=tmp_path)
    assert r.returncode == 0
    names = [line.split()[0] for line in r.stdout.splitlines()]
    assert {"openloop_presliding", "openloop_ripple", "openloop_stickslip"} <= set(names)
    r = cli("run", str(REPO / "scenarios" / "openloop_presliding.toml"), "--no-record", "--set", "duration_s=0.2",
            "--out", str(tmp_path / "p"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr


def test_bench_prints_one_json_object_per_model(tmp_path):
    r = cli("bench", "--model", "single_stage", "--steps", "20000", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    rows = [json.loads(line) for line in r.stdout.splitlines()]
    assert [row["model"] for row in rows] == ["single_stage"]
    row = rows[0]
    assert {"model", "dt_s", "steps", "us_per_step", "bare_mj_step_us", "ratio", "real_time_factor", "parts"} == set(row)
    assert row["us_per_step"] > 0 and row["bare_mj_step_us"] > 0 and row["ratio"] > 0
    # What is deterministic: the model's set-up, and the real-time factor as the step over its cost
    # (the ratio is a median of paired ratios, not the ratio of the medians: no timing is compared).
    assert (row["dt_s"], row["steps"], row["parts"]) == (1e-5, 20000, 0)
    assert row["real_time_factor"] == pytest.approx(row["dt_s"] / (row["us_per_step"] * 1e-6), rel=1e-3)


def test_plot_writes_figures(tmp_path, run_scenario):
    r = run_scenario("openloop_presliding", **{"duration_s": 1.0})
    out = cli("plot", str(r.out_dir), cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    png = r.out_dir / "openloop.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    r = run_scenario("force_servo_10khz", **{"duration_s": 5.5})
    out = cli_in_process("plot", str(r.out_dir), cwd=tmp_path)  # the command as a user starts it: above
    assert out.returncode == 0, out.stderr
    assert (r.out_dir / "force.png").stat().st_size > 10_000
    assert (r.out_dir / "first_contact.png").stat().st_size > 10_000
    assert cli_in_process("plot", str(tmp_path / "nowhere"), cwd=tmp_path).returncode == 2


def _png_size(path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")


@pytest.mark.xdist_group("test_robot.py")  # the corners run of tests/test_robot.py, cached on its worker
def test_plot_of_the_robot_shows_the_force_axis_and_every_moving_axis(tmp_path, run_scenario):
    r = run_scenario("robot_corners_gantry", **{"layout.parts.rows": 0})  # x, y, z and theta have all moved
    out = cli_in_process("plot", str(r.out_dir), cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    width, height = _png_size(r.out_dir / "motion.png")
    assert height >= 5 * 2.2 * 110 * 0.95, "one row per moving axis (x, y, z, theta and the gripper's drift)"
    r = run_scenario("robot_touchdown_wafer_stage", **{"duration_s": 0.5})
    out = cli_in_process("plot", str(r.out_dir), cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert _png_size(r.out_dir / "force.png")[1] >= 3 * 2.6 * 110 * 0.95, "force, z position, tip-wafer gap"


@pytest.mark.parametrize("sets, words", [
    (["control.estimator.tau=1e-9"], ["--set", "control.estimator.tau", "tau >="]),
    (["record.every_n_steps=99999999999999999"], ["--set", "record.every_n_steps", "<="]),
    (["dt_s=1e-300", "duration_s=1e-280"], ["--set", "dt_s", "steps"]),
    (["moves=[{to = {z = \"a\"}}]"], ["--set", "moves[0].to.z", "finite number"]),
    (["layout=3"], ["--set", "layout", "a table"]),
])
def test_more_bad_input_names_the_source(tmp_path, sets, words):
    scen = "robot_touchdown_gantry" if any(s.startswith(("moves", "layout")) for s in sets) else "force_servo_10khz"
    args = [a for s in sets for a in ("--set", s)]
    r = cli_in_process("run", scen, *args, "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip()
    assert "\n" not in line
    for w in words:
        assert w in line


def test_layout_file_next_to_the_scenario_and_unreadable_layouts(tmp_path):
    from microrobot.schema.resources import scenarios_dir

    folder = tmp_path / "project"
    folder.mkdir()
    (folder / "mylayout.toml").write_text((scenarios_dir() / "layouts" / "gantry.toml").read_text())
    (folder / "s.toml").write_text('duration_s = 0.01\n[control]\nmode = "motion"\n'
                                   '[layout]\nfile = "mylayout.toml"\n[layout.parts]\nrows = 0\n')
    r = cli("run", str(folder / "s.toml"), "--no-record", "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    (folder / "binary.toml").write_bytes(b"\xff\xfe\x00bad")
    r = cli("run", str(folder / "s.toml"), "--set", "layout.file=\"binary.toml\"", "--out", str(tmp_path / "p"),
            cwd=tmp_path)
    assert r.returncode == 2 and "binary.toml" in r.stderr and "readable text file" in r.stderr


def test_bench_times_a_pick_and_place_cycle_on_a_tray_of_n_parts(tmp_path):
    from conftest import cli_in_process

    r = cli_in_process("bench", "--model", "pick_and_place", "--steps", "3000", "--parts", "9", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    row = json.loads(r.stdout.splitlines()[-1])
    assert (row["model"], row["parts"], row["steps"], row["dt_s"]) == ("pick_and_place", 9, 3000, 2e-5)
    assert row["bare_mj_step_us"] is None and row["ratio"] is None and row["us_per_step"] > 0
    # The demo's tray pitch: a disc of the open tool's reach holds 4 slots at most; nothing near so early.
    assert row["obstacle_bodies"] == 4 and row["obstacles_awake_max"] == 0 and row["obstacle_updates"] >= 1
    for bad, what in ((["--parts", "0"], "at least 1 part"), (["--set", "layout.parts.wake_distance_m=-1"], "wake_distance_m")):
        r = cli_in_process("bench", "--model", "pick_and_place", *bad, cwd=tmp_path)
        assert r.returncode == 2 and what in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_version_names_the_package_and_what_its_numbers_depend_on(tmp_path):
    from importlib import metadata

    r = cli("--version", cwd=tmp_path)
    assert r.returncode == 0
    out = " ".join(r.stdout.split())
    for dist in ("microrobot", "mujoco", "rerun-sdk", "numba", "numpy"):
        assert f"{dist} {metadata.version(dist)}" in out, (dist, out)


def test_a_thermal_run_prints_its_drift_beside_the_metrics(tmp_path):
    r = cli_in_process("run", "thermal_drift_gantry", "--no-record", "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())["thermal"]
    for key in ("delta_t_k", "tip_wafer_drift_z_m", "drift_per_k_z_m_per_k"):
        line = next(ln for ln in r.stdout.splitlines() if ln.strip().startswith(f"thermal.{key} = "))
        assert float(line.split("=")[1]) == pytest.approx(m[key], rel=1e-5)
    assert " = never" not in r.stdout


@pytest.mark.parametrize("name, largest", [("robot_touchdown_gantry", "33.32 N (axis z's motor"),
                                           ("robot_touchdown_compliant_gantry", "0.05 N (the gripper's flexure")])
def test_a_force_beyond_what_the_force_path_can_produce_is_refused_before_the_run(tmp_path, name, largest):
    """force.desired_n = 50 meant as 50 uN: the rigid tool's Z can press at most K_f * I_limit + its weight
    (6 N/A x 4 A + 9.32 N), the compliant gripper's flexure at most 50 N/m x 1 mm; one line naming the key and
    the largest possible value, exit 2, nothing written."""
    out = tmp_path / "out"
    r = cli_in_process("run", name, "--no-record", "--set", "force.desired_n=50", "--out", str(out), cwd=tmp_path)
    assert r.returncode == 2 and not out.exists()
    line = r.stderr.strip()
    assert len(line.splitlines()) == 1 and "force.desired_n" in line and f"at most {largest}" in line, line
