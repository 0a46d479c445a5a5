"""Scenarios that build on others (`base = ...`): the merged scenario equals the long form, arrays of
tables replace as a whole, a base may have a base, its layout file resolves from its own directory,
and a cycle or a missing base is one line naming the file and the key, exit 2, nothing written."""
import dataclasses
import json

import pytest

from conftest import cli, cli_in_process
from microrobot.schema import scenario
from microrobot.schema.resources import scenarios_dir


def test_a_two_line_file_equals_the_shipped_scenario_with_that_set(tmp_path):
    path = tmp_path / "softer_parts.toml"
    path.write_text('base = "pick_and_place_gantry"\nlayout.parts.friction = 0.55\n')
    derived = scenario.load(str(path))
    long_form = scenario.load("pick_and_place_gantry", {"layout.parts.friction": 0.55})
    assert derived.name == "softer_parts"  # its own file's name, not the base's
    assert derived != long_form
    assert derived.base == "pick_and_place_gantry" and long_form.base == ""  # scenario.json says what it built on
    assert dataclasses.replace(derived, name=long_form.name, base="") == long_form
    assert derived.layout.parts.friction == 0.55 != scenario.load("pick_and_place_gantry").layout.parts.friction


def test_arrays_of_tables_replace_the_bases_and_tables_merge(tmp_path):
    path = tmp_path / "two_parts.toml"
    path.write_text('base = "pick_and_place_gantry"\n[control.estimator]\ntau = 2e-3\n'
                    '[[task.parts]]\nslot = "0_0"\nsite = "a"\n[[task.parts]]\nslot = "0_1"\nsite = "c"\n')
    s = scenario.load(str(path))
    shipped = scenario.load("pick_and_place_gantry")
    assert [(p.slot, p.site) for p in s.task.parts] == [("0_0", "a"), ("0_1", "c")]  # not 4 parts, nor 4 + 2
    assert s.task.sites == shipped.task.sites  # the base's sites, untouched
    assert s.control.estimator.tau == 2e-3
    assert dataclasses.replace(s.control.estimator, tau=shipped.control.estimator.tau) == shipped.control.estimator
    assert s.control.sample_period_s == shipped.control.sample_period_s  # the rest of [control] stays the base's


def test_a_chain_of_bases_with_a_layout_file_beside_the_first(tmp_path):
    lib = tmp_path / "lib"
    lib.mkdir()
    layout = (scenarios_dir() / "layouts" / "gantry.toml").read_text()
    (lib / "my_gantry.toml").write_text(layout)
    (lib / "base.toml").write_text('duration_s = 0.05\n[control]\nmode = "motion"\n[layout]\nfile = "my_gantry.toml"\n'
                                   '[layout.parts]\nrows = 0\n[[moves]]\nto = {x = 0.001}\n')
    (tmp_path / "middle.toml").write_text('base = "lib/base.toml"\ndescription = "middle"\nduration_s = 0.04\n')
    (tmp_path / "top.toml").write_text('base = "middle.toml"\n[[moves]]\nto = {y = 0.002}\n')
    s = scenario.load(str(tmp_path / "top.toml"))
    assert (s.name, s.description, s.duration_s) == ("top", "middle", 0.04)
    assert [m.to for m in s.moves] == [{"y": 0.002}]
    assert s.layout.file == str(lib / "my_gantry.toml")  # resolved from the base's directory, not top's
    assert s.layout.parts.rows == 0 and set(s.layout.axes) == set(scenario.load("robot_corners_gantry").layout.axes)
    # scenario.json, written into the run directory, holds the merged result.
    out = tmp_path / "run"
    r = cli("run", str(tmp_path / "top.toml"), "--no-record", "--out", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    written = json.loads((out / "scenario.json").read_text())
    assert written["name"] == "top" and written["duration_s"] == 0.04 and written["control"]["mode"] == "motion"
    assert written["moves"][0]["to"] == {"y": 0.002} and written["layout"]["parts"]["rows"] == 0
    assert written["base"] == "middle.toml"  # the base as top.toml names it (middle's own base is middle's)


def test_a_bad_key_in_a_base_is_reported_against_the_base_file(tmp_path):
    (tmp_path / "b.toml").write_text('base = "openloop_stickslip"\n[drive]\namplitude_n = "strong"\n')
    (tmp_path / "t.toml").write_text('base = "b.toml"\nduration_s = 0.1\n')
    with pytest.raises(scenario.ScenarioError) as exc:
        scenario.load(str(tmp_path / "t.toml"))
    assert exc.value.source == str(tmp_path / "b.toml") and exc.value.key == "drive.amplitude_n"


@pytest.mark.parametrize("files, words", [
    ({"t.toml": 'base = "no_such_scenario"\n'}, ["t.toml: base:", "no_such_scenario", "`microrobot list` shows all"]),
    ({"t.toml": 'base = "pick_and_place_gantri"\n'}, ["t.toml: base:", "did you mean pick_and_place_gantry"]),
    ({"t.toml": 'base = "missing.toml"\n'}, ["t.toml: base:", "missing.toml", "a scenario file"]),
    ({"t.toml": 'base = 3\n'}, ["t.toml: base:", "a shipped scenario name"]),
    ({"t.toml": 'base = "t.toml"\n'}, ["t.toml: base:", "cycle"]),
    ({"t.toml": 'base = "u.toml"\n', "u.toml": 'base = "t.toml"\nduration_s = 1.0\n'}, ["u.toml: base:", "cycle"]),
    ({"t.toml": 'base = "u.toml"\n', "u.toml": 'duration_s = \n'}, ["u.toml", "valid TOML"]),
])
def test_a_missing_base_or_a_cycle_is_one_line_exit_2_nothing_written(tmp_path, files, words):
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    before = set(tmp_path.iterdir())
    r = cli_in_process("run", str(tmp_path / "t.toml"), "--no-record", cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in r.stderr, r.stderr
    assert all(w in lines[0] for w in words), lines[0]
    assert set(tmp_path.iterdir()) == before


def test_base_is_a_file_key_not_a_set_override(tmp_path):
    r = cli_in_process("run", "openloop_stickslip", "--set", 'base="pick_and_place_gantry"', "--out", str(tmp_path / "o"),
            cwd=tmp_path)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "--set: base:" in r.stderr and "scenario file" in r.stderr and not any(tmp_path.iterdir())



@pytest.mark.parametrize("top, key", [
    # insertion_gantry's file has [control.axes.z.gains] and [control.axes.grip.gains]: the common value
    # is merged into each before validation, and must still be reported as what the user wrote
    ('[control.gains]\nadmittance_stiffness_n_per_m = -1\n', "control.gains.admittance_stiffness_n_per_m"),
    ('[control.gains]\nadmittance_mass_kg = "heavy"\n', "control.gains.admittance_mass_kg"),
    ('[control.gains]\neta = 0.5\n[control.axes.x.gains]\nphi = 1e-6\n', "control.gains.eta"),
    ('[control.axes.z.gains]\nadmittance_stiffness_n_per_m = 0\n', "control.axes.z.gains.admittance_stiffness_n_per_m"),
])
def test_a_bad_common_gain_names_the_file_and_key_that_wrote_it(tmp_path, top, key):
    (tmp_path / "t.toml").write_text('base = "insertion_gantry"\n' + top)
    with pytest.raises(scenario.ScenarioError) as exc:
        scenario.load(str(tmp_path / "t.toml"))
    assert (exc.value.source, exc.value.key) == (str(tmp_path / "t.toml"), key), str(exc.value)
    r = cli_in_process("run", str(tmp_path / "t.toml"), "--no-record", cwd=tmp_path) if "stiffness" in key and "axes" not in key \
        else None
    if r is not None:  # as the user sees it: one line, exit 2
        assert r.returncode == 2 and r.stderr.strip() == f"error: {tmp_path / 't.toml'}: {key}: expected a finite " \
            "number > 0, got -1.0", r.stderr


def test_a_bad_per_axis_gain_of_the_base_stays_the_bases(tmp_path):
    text = (scenarios_dir() / "insertion_gantry.toml").read_text()
    (tmp_path / "b.toml").write_text(text.replace("[control.axes.z.gains]", "[control.axes.z.gains]\n"
                                                  "admittance_mass_kg = -3.0", 1))
    (tmp_path / "t.toml").write_text('base = "b.toml"\n[control.gains]\nadmittance_mass_kg = 1.0\n')
    with pytest.raises(scenario.ScenarioError) as exc:
        scenario.load(str(tmp_path / "t.toml"))
    assert (exc.value.source, exc.value.key) == (str(tmp_path / "b.toml"), "control.axes.z.gains.admittance_mass_kg")
