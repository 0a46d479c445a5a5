"""README documents the public interface: every scenario key, every output column."""
from conftest import REPO
from microrobot.params import iter_keys
from microrobot.scenario import Scenario
from microrobot.sim import AXIS_COLUMNS

README = (REPO / "README.md").read_text()


def test_every_scenario_key_is_documented():
    missing = [key for key, *_ in iter_keys(Scenario) if f"`{key}`" not in README]
    assert not missing


def test_every_axis_column_is_documented():
    assert all(f"`A.{c}`" in README for c in AXIS_COLUMNS)


def test_readme_gives_the_two_commands_ci_runs():
    ci = (REPO / ".ci" / "run").read_text()
    setup = "python3 -m venv .venv && .venv/bin/pip install -e '.[dev]' && .venv/bin/microrobot run"
    test = ".venv/bin/python -m pytest"
    assert setup in README and test in README
    assert setup in ci and test in ci
