"""control.tuning = "auto" (design/tuning.py): gains from the model, for every shipped layout (the
gantry_fine_z layout: a 0.15 kg fine Z stage with its own friction under the coarse one), at 10 kHz and 1 kHz.

Each check is a run of the plant: a motion tour that must stop within 1 um of every corner it was sent
to, and a touch-down that must settle at 50 uN within 5 %, with the linear analysis saying stable."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from microrobot.design.analysis import analyze
from microrobot.design.tuning import TuningError, resolve
from microrobot.results.runner import SetupError, run
from microrobot.schema import scenario as sm

def auto(name: str, sets: dict) -> sm.Scenario:
    """Shipped scenario `name` with every gain it gives removed and control.tuning = "auto", plus `sets`."""
    return sm.load_auto_tuned(name, sets)


# (case, shipped scenario, overrides): a touch-down from 0.5 um on the stiff contact, from 2 um on the
# compliant gripper (its flexure, 50 N/m, makes the approach 2000 times faster at the same force loop).
TOUCHDOWNS = {
    "gantry": ("robot_touchdown_gantry", {"moves": [{"to": {"z": -0.0049995}, "dwell_s": 0.2}],
                                          "duration_s": 2.5}),
    "wafer_stage": ("robot_touchdown_wafer_stage", {"moves": [{"to": {"z": -0.0049995}, "dwell_s": 0.2}],
                                                    "duration_s": 2.5}),
    "compliant_gantry": ("robot_touchdown_compliant_gantry", {"duration_s": 1.5}),
    "single_stage": ("force_servo_10khz", {"layout.tool.clearance_m": 2e-7, "duration_s": 2.5}),
    "fine_z": ("robot_touchdown_gantry", {"layout.file": "gantry_fine_z", "force.axis": "zf",
                                          "moves": [{"to": {"z": -0.0049995}, "dwell_s": 0.2}],
                                          "duration_s": 2.5}),
}


def _touchdown(case: str, period: float, tmp_path: Path, extra: dict | None = None) -> sm.Scenario:
    name, sets = TOUCHDOWNS[case]
    return auto(name, {**sets, "control.sample_period_s": period, **(extra or {})})


@pytest.mark.parametrize("period", [1e-4, 1e-3])
@pytest.mark.parametrize("case", list(TOUCHDOWNS))
def test_auto_touchdown_settles_at_the_desired_force(case, period, tmp_path):
    s = _touchdown(case, period, tmp_path)
    tuned, report = resolve(s)
    assert report is not None and report.force_bandwidth_rad_s > 0
    assert analyze(tuned).stable
    r = run(s, tmp_path / "run", record=False, progress=False)
    assert r.status == "ok", r.message
    m = r.metrics
    f_d = s.force.desired_n
    assert m["settle_time_s"] is not None, m
    assert abs(m["steady_force_mean_n"] - f_d) <= 0.05 * f_d, m
    assert m["peak_force_n"] <= 3.0 * f_d, m  # the approach does not hammer the contact


def test_auto_touchdown_with_real_sensors_on_the_compliant_gripper(tmp_path):
    """20 nm encoders and 0.1 uN force noise (the demo's): one count is 1 uN of flexure force there."""
    s = _touchdown("compliant_gantry", 1e-4, tmp_path, {"sensors.encoder_resolution_m": 20e-9,
                                                         "sensors.encoder_resolution_rad": 7.5e-7,
                                                         "sensors.force_noise_std_n": 0.1e-6})
    r = run(s, tmp_path / "run", record=False, progress=False)
    assert r.status == "ok", r.message
    m = r.metrics
    assert abs(m["steady_force_mean_n"] - 50e-6) <= 0.05 * 50e-6, m
    assert m["steady_force_std_n"] < 0.05 * 50e-6, m


TOURS = {  # (shipped motion scenario, layout file or None): two corners and back, synchronized
    "gantry": ("robot_corners_gantry", None),
    "wafer_stage": ("robot_corners_wafer_stage", None),
    "fine_z": ("robot_corners_gantry", "gantry_fine_z"),
}


@pytest.mark.parametrize("period", [1e-4, 1e-3])
@pytest.mark.parametrize("case", list(TOURS))
def test_auto_motion_reaches_every_corner(case, period, tmp_path):
    name, layout = TOURS[case]
    # Off the wafer's edge first, then down, then along the workspace's edge (as robot_corners_* do).
    moves = [{"to": {"x": -0.05, "y": -0.05, "z": 0.005}, "dwell_s": 0.15}, {"to": {"z": -0.02}, "dwell_s": 0.15},
             {"to": {"x": 0.05}, "dwell_s": 0.15}]
    if layout:
        moves[2]["to"]["zf"] = 5e-4
    sets = {"moves": moves, "duration_s": 2.4, "control.sample_period_s": period, "record.every_n_steps": 10}
    if layout:
        sets["layout.file"] = layout
    s = auto(name, sets)
    r = run(s, tmp_path / "run", record=False, progress=False)
    assert r.status == "ok", r.message
    table = pq.read_table(tmp_path / "run" / "timeseries.parquet")
    t = table.column("t").to_numpy()
    starts = [e["time_s"] for e in r.events if e["phase"].startswith("move")][1:] + [np.inf]
    here = {a: s.layout.axes[a].home for a in s.layout.axes}
    for move, next_start in zip(s.moves, starts):
        here.update(move.to)
        end = int(np.flatnonzero(t < next_start - 1e-9)[-1])  # the end of the dwell at this corner
        for a, v in here.items():
            assert table.column(f"{a}.pos_des").to_numpy()[end] == pytest.approx(v, abs=1e-15)
            if a in ("theta", "grip"):
                continue
            err = abs(table.column(f"{a}.pos").to_numpy()[end] - v)
            assert err < 1e-6, f"{a} at t = {t[end]:.3f} s: {err:.3g} m from {v}"


def test_explicit_gains_override_the_tuner(tmp_path):
    s = auto("robot_touchdown_gantry", {"control.gains.K_i": 123.0, "control.axes.z.gains.lambda": 200.0})
    tuned, report = resolve(s)
    g = tuned.control.gains_of("z")
    assert g.K_i == 123.0 and g.lambda_ == 200.0
    assert report.sources["z"]["K_i"] == "scenario" and report.sources["z"]["phi"] == "auto"
    assert tuned.control.gains_of("x").lambda_ == pytest.approx(2 * math.pi * 50.0)


def test_manual_scenarios_are_left_alone():
    s = sm.load("robot_touchdown_gantry")
    assert resolve(s) == (s, None)


@pytest.mark.parametrize("sets, words", [
    ({"layout.axes.z.motor.current_limit_a": 0.1}, "axis z's motor gives at most 0.6 N"),
    ({"control.sample_period_s": 2e-3}, "at most 27.85 Hz at this period"),
    ({"control.bandwidth_hz": 4.0, "control.sample_period_s": 1e-2, "dt_s": 1e-4}, "no force gains"),
])
def test_unreachable_targets_are_one_line_errors(sets, words, tmp_path):
    s = auto("robot_touchdown_gantry", {"duration_s": 1.0, **sets})
    with pytest.raises(TuningError, match="control.tuning") as exc:
        resolve(s)
    assert words in str(exc.value) and "\n" not in str(exc.value)
    with pytest.raises(SetupError, match=words):  # a run stops before it writes anything
        run(s, tmp_path / "run", record=False, progress=False)
    assert not (tmp_path / "run").exists()


def test_one_axis_under_auto_the_others_manual():
    """control.axes.A.tuning = "auto" tunes that axis only; the others keep the scenario's (the paper's) gains."""
    s = sm.load("robot_touchdown_fine_z_auto", {"control.tuning": "manual", "control.axes.zf.tuning": "auto"})
    tuned, report = resolve(s)
    assert tuned.control.gains_of("zf").lambda_ == pytest.approx(2 * math.pi * 50.0)
    assert tuned.control.gains_of("z") == s.control.gains_of("z")  # the paper's defaults, untouched
    assert report.sources["zf"]["K_i"] == "auto" and report.sources["z"]["K_i"] == "scenario"
