"""The insertion task on the robot (gantry, real sensors): the chamfer's wedge relation from the true
pin-hole force, lateral compliance deciding success, the search, and bad input.

Runs (one per configuration, pins on the tray exactly in their slots, each pin sent off its hole by a
deliberate offset along x, the chamfer 30 um wide):
  wedge45  gamma = pi/4, mu = 0.3, lateral admittance: 15 um (on the chamfer), 60 um (outside it: the
           search), 150 um (beyond a 50 um search area, half the default: its whole spiral, a quarter of
           the default's, is searched and it fails)
  rigid    gamma = pi/4, mu = 0.3, the lateral axes held in position: 15 um
Other chamfer angles and frictions are the pin-plate bench's (tests/test_chamfer.py: 45 and 60 degrees).
"""
from __future__ import annotations

import json
import math

import pytest

from conftest import cli_in_process
from microrobot.schema import scenario as scenario_mod
from microrobot.results.runner import run

pytestmark = pytest.mark.xdist_group("insertion")

BASE = '''base = "insertion_gantry"
[layout.parts]
pocket_tolerance_m = 0.0
'''


def _pins(*offsets: float) -> str:
    sites = "".join(f'[[task.sites]]\nname = "h{k}"\nx_m = {-0.01 + 0.005 * k}\ny_m = 0.01\n'
                    for k in range(len(offsets)))
    pins = "".join(f'[[task.parts]]\nslot = "0_{k}"\nsite = "h{k}"\noffset_x_m = {dx}\n'
                   for k, dx in enumerate(offsets))
    return sites + pins


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    cases = {
        "wedge45": ("[task.hole]\nchamfer_angle_rad = 0.7853981633974483\nfriction = 0.3\n"
                    "[task.search]\nradius_m = 50e-6\n" + _pins(15e-6, 60e-6, 150e-6)),
        "rigid": "[task.insert]\nlateral = \"motion\"\n" + _pins(15e-6),
    }
    out = {}
    d = tmp_path_factory.mktemp("insertion")
    for name, body in cases.items():
        path = d / f"{name}.toml"
        path.write_text(BASE + body)
        out[name] = run(scenario_mod.load(str(path)), d / name, record=False, progress=False)
    return out


def _parts(result):
    return json.loads((result.out_dir / "metrics.json").read_text())["parts"]


def _wedge(gamma, mu):
    return math.tan(gamma - math.atan(mu))


def test_chamfer_force_ratio_is_the_wedge_relation(runs):
    pin = _parts(runs["wedge45"])[0]
    assert pin["inserted"], pin["failure_reason"]
    assert pin["chamfer_force_ratio"] == pytest.approx(_wedge(math.pi / 4, 0.3), rel=0.05)


def test_lateral_compliance_decides_success(runs):
    rigid, compliant = _parts(runs["rigid"])[0], _parts(runs["wedge45"])[0]
    assert not rigid["success"] and rigid["jammed"], rigid
    assert "blocked" in rigid["failure_reason"]
    assert compliant["success"] and compliant["insertion_depth_m"] >= 250e-6 - 1e-6


def test_search_finds_a_hole_outside_the_chamfer_and_not_beyond_its_area(runs):
    found, beyond = _parts(runs["wedge45"])[1:]
    assert found["success"] and found["search_time_s"] > 0
    assert not beyond["success"] and "search" in beyond["failure_reason"] and "area" in beyond["failure_reason"]


@pytest.mark.parametrize("body, key", [
    ("[task.hole]\nclearance_m = -5e-6\n", "task.hole.clearance_m"),  # a pin wider than its hole
    ("[task.hole]\nchamfer_width_m = 700e-6\n", "task.hole.chamfer_width_m"),
    ("[task.insert]\ndepth_m = 350e-6\n", "task.insert.depth_m"),
    ("[[task.sites]]\nname = \"a\"\nx_m = 0.037\ny_m = 0.0\n", "task.sites[0]"),
    ("[control.axes.x.gains]\nadmittance_mass_kg = 0.0\n", "control.axes.x.gains.admittance_mass_kg"),
    ("[control.axes.y.gains]\nadmittance_stiffness_n_per_m = -1.0\n", "control.axes.y.gains.admittance_stiffness_n_per_m"),
])
def test_bad_input_is_one_line_naming_file_and_key(tmp_path, body, key):
    path = tmp_path / "bad.toml"
    path.write_text('base = "insertion_gantry"\n' + body)
    r = cli_in_process("run", str(path), "--no-record", cwd=tmp_path)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = [ln for ln in r.stderr.strip().splitlines() if ln]
    assert len(lines) == 1 and "bad.toml" in lines[0] and key in lines[0], r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]  # nothing created



def test_pin_hole_force_columns_are_the_monitors_world_vector(tmp_path):
    """f_pin_hole_x, _y, _z (monitors.PIN_HOLE_COLUMNS) in a one-pin run that lands on the chamfer, a row every
    step: after every kernel call, the last row's three columns are the pin_hole monitor's force_world as the
    call left it; every step is a row, so the rows' largest |z| and |(x, y)| reach the monitor's full-rate
    peaks (the pin's peak_axial_force_n, peak_lateral_force_n); a run without the monitor has no such columns."""
    import numpy as np

    from microrobot.kernel.sim import Simulation
    from microrobot.tasks.drive import drive
    from microrobot.tasks.registry import make_task

    path = tmp_path / "one.toml"
    path.write_text(BASE.replace("[layout.parts]", "[record]\nevery_n_steps = 1\n[layout.parts]") + _pins(15e-6))
    s = scenario_mod.load(str(path))
    sim = Simulation(s)
    task = make_task(s, sim)
    names = [f"f_pin_hole_{a}" for a in "xyz"]
    cols = [sim.columns.index(n) for n in names]
    t_col = sim.columns.index("t")
    monitor = sim.contacts[sim.monitor_names.index("pin_hole")]
    group = {c.name: c.group for c in sim.column_registry}
    assert {group[n] for n in names} == {"grip"} and group["f_grip"] == "grip"  # the grip/part forces' panel
    compared, loaded, axial, lateral = [0], [0], [0.0], [0.0]

    def check(done):
        if not len(done):
            return
        assert done[-1, t_col] == pytest.approx(sim.time_s - s.dt_s, abs=1e-3 * s.dt_s)  # the last step's row
        assert list(done[-1, cols]) == list(monitor["force_world"]), (sim.time_s, done[-1, cols])
        compared[0] += 1
        loaded[0] += abs(done[-1, cols[2]]) > 1e-6
        axial[0] = max(axial[0], float(np.abs(done[:, cols[2]]).max()))
        lateral[0] = max(lateral[0], float(np.hypot(done[:, cols[0]], done[:, cols[1]]).max()))

    drive(sim, task, np.empty((1024, len(sim.columns))), on_rows=check)
    pin = task.results(sim.time_s)["parts"][0]
    assert pin["inserted"] and pin["peak_axial_force_n"] > 20e-6, pin
    assert compared[0] > 300 and loaded[0] > 10, (compared, loaded)
    assert axial[0] >= pin["peak_axial_force_n"] * (1 - 1e-12) and lateral[0] >= pin["peak_lateral_force_n"] * (1 - 1e-12)
    plain = Simulation(scenario_mod.load("robot_touchdown_gantry"))
    assert not any(n in plain.columns for n in names)
