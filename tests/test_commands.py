"""The command line's own descriptions: --help lists every command, `list` stays aligned, `model`
prints each motor's nominal moved mass (read from the compiled model) and a scenario's gains."""
import re

import pytest

from microrobot.interface import cli
from microrobot.plant import model
from microrobot.schema import scenario
from microrobot.schema.resources import shipped_scenarios


def _help(capsys) -> str:
    with pytest.raises(SystemExit) as exc:
        cli.main(["--help"])
    assert exc.value.code == 0
    return capsys.readouterr().out


def test_help_names_every_command_in_its_description(capsys):
    text = _help(capsys)
    commands = re.search(r"\{([a-z,]+)\}", text).group(1).split(",")  # argparse's list of subcommands
    assert {"run", "list", "sweep", "compare", "plot", "model", "view", "keys", "columns"} <= set(commands)
    description = text.split("\n\n")[1]  # the paragraph after the usage
    assert "positional arguments" not in description
    named = set(re.findall(r"[a-z]+", description))
    assert set(commands) <= named, set(commands) - named
    for name in commands:  # and each has its one-line help
        assert re.search(rf"^\s+{name}\s+\S", text, re.M), name


def test_list_keeps_one_column_for_any_name_length(capsys, monkeypatch, tmp_path):
    long_name = "a_scenario_with_a_name_longer_than_any_shipped_one_so_far"
    shipped = dict(shipped_scenarios())
    extra = tmp_path / f"{long_name}.toml"
    extra.write_text('description = "the long one"\n')
    monkeypatch.setattr(scenario, "shipped_scenarios", lambda: {**shipped, long_name: extra})
    capsys.readouterr()
    assert cli.main(["list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(shipped) + 1
    columns = set()
    for line in lines:
        name = line.split()[0]
        rest = line[len(name):]
        assert rest.startswith("  "), line  # at least two spaces after the longest name too
        columns.add(len(line) - len(rest.lstrip()))
    assert columns == {len(long_name) + 2}


def _motor_rows(text: str) -> dict[str, tuple[str, float, str]]:
    block = text.split("\nmotors:")[1].split("\ngains")[0].splitlines()[2:]
    return {row.split()[0]: (row.split()[1], float(row.split()[2]), row.split()[3]) for row in block}


def test_model_prints_each_motors_nominal_moved_mass_from_the_compiled_model(capsys):
    assert cli.main(["model", "gantry"]) == 0
    text = capsys.readouterr().out
    rows = _motor_rows(text)
    built = model.build(scenario.from_raw({"layout": {"file": "gantry"}}).layout, 1e-5)
    assert set(rows) == {a.name for a in built.axes} == {"x", "y", "z", "theta", "grip"}
    for a in built.axes:
        kind, value, unit = rows[a.name]
        assert kind == a.kind.name and value == pytest.approx(a.moving_mass, rel=1e-5)
        assert unit == ("kg*m^2" if a.kind.name == "rotary" else "kg")
    # What carries what: X carries Y, Z, theta and the gripper, so it moves the most.
    assert rows["x"][1] == pytest.approx(5.05, abs=0.01) and rows["y"][1] == pytest.approx(2.55, abs=0.01)
    assert rows["x"][1] > rows["y"][1] > rows["z"][1]
    assert "\ngains" not in text  # a layout has no controller


def test_model_of_a_scenario_prints_the_gains_it_would_use_per_axis(capsys):
    assert cli.main(["model", "pick_and_place_gantry", "--set", "control.gains.phi=150"]) == 0
    text = capsys.readouterr().out
    s = scenario.load("pick_and_place_gantry", {"control.gains.phi": 150.0})
    head, *rows = text.split("\ngains of scenario")[1].splitlines()[1:]
    names = head.split()
    assert names[:8] == ["axis", "phi", "lambda", "eps", "eta", "k", "K_p", "K_i"]
    seen = {}
    for row in rows:
        cells = row.split()
        seen[cells[0]] = dict(zip(names[1:8], map(float, cells[1:8])))
        assert cells[8] == ("control.axes.%s.gains" % cells[0] if cells[0] in s.control.axes else "control.gains")
    assert set(seen) == set(s.layout.axes)
    for axis, gains in seen.items():
        g = s.control.gains_of(axis)
        assert gains == pytest.approx({"phi": g.phi, "lambda": g.lambda_, "eps": g.eps, "eta": g.eta, "k": g.k,
                                       "K_p": g.K_p, "K_i": g.K_i}, rel=1e-5), axis
    assert seen["x"]["phi"] == 150.0 and seen["z"]["K_i"] != seen["x"]["K_i"]  # the z axis's own force gains


def test_list_into_a_closed_pipe_has_no_traceback(tmp_path):
    import subprocess
    import sys

    # `true` reads nothing and is gone before the interpreter has started: every write meets a closed pipe.
    r = subprocess.run(f"'{sys.executable}' -m microrobot list | true; echo $((PIPESTATUS[0]))", shell=True,
                       executable="/bin/bash", cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert "Traceback" not in r.stderr and "BrokenPipe" not in r.stderr, r.stderr
    assert r.stdout.strip() == "141"  # 128 + SIGPIPE, as a shell tool
