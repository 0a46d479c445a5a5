import os
import subprocess
import sys
from pathlib import Path

import pytest

from microrobot.schema import scenario as scenario_mod
from microrobot.results.runner import run

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def run_scenario(tmp_path_factory):
    """Run a shipped scenario (with --set style overrides) in-process; cached per session."""
    cache = {}

    def _run(name: str, **overrides):
        key = (name, repr(sorted(overrides.items())))
        if key not in cache:
            s = scenario_mod.load(name, overrides)
            out = tmp_path_factory.mktemp(name)
            cache[key] = run(s, out, record=False, progress=False)
        return cache[key]

    return _run


def cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    """Run `microrobot ...` as a user would, in a given working directory."""
    env = dict(os.environ)
    return subprocess.run([sys.executable, "-m", "microrobot", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


def cli_in_process(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    """`microrobot ...` as cli() runs it, but in this process (microrobot.interface.cli.main, which
    `python -m microrobot` exits with): for the many input errors that must end in one line and exit 2,
    where a fresh interpreter per case costs a second and checks nothing more. cli() stays the check
    of the command as a user starts it."""
    import contextlib
    import io

    from microrobot.interface import cli as cli_mod

    out, err = io.StringIO(), io.StringIO()
    here = os.getcwd()
    os.chdir(cwd)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = cli_mod.main(list(args))
            except SystemExit as e:  # what the interpreter would exit with
                code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    finally:
        os.chdir(here)
    return subprocess.CompletedProcess(["microrobot", *args], code, out.getvalue(), err.getvalue())


# --- parallel workers (pytest-xdist: `-n auto --dist loadgroup` in pyproject.toml) -------------
# A cached run (run_scenario) or a module fixture lives in one worker process: the tests of a file
# that use one (or may, through request.getfixturevalue) are a single group (xdist_group), run by one
# worker, unless they name finer groups (the tests that share one cached run); the other tests are
# spread one by one. The groups
# and tests below hold the longest simulations (measured with --durations, a minute and more on the
# 2-core machine): they are handed out first, longest first, so that the workers finish together.
LONG_FIRST = [
    "control_minus5",  # force_sliding_minus5 from 60 um: 11.5 s at dt = 1e-6
    "insertion",  # two insertion runs of 4 pins
    "test_robot.py",  # the corners runs, one plotted (tests/test_cli.py)
    "test_adhesion.py",
    "control_plus5",
    "openloop_stickslip",  # 2 s at dt = 1e-6 (time-step convergence)
    "pick_and_place_ideal",  # two demo runs (ideal sensors, with a pitch of X) and one cycle at dt and dt / 2
    # sweeps of tens of cases, two processes each (first rather than last: the workers end together)
    "tests/test_sweeps.py::test_the_report_has_pass_rates_distributions_a_pass_map_and_a_ranking",
    "tests/test_sweeps.py::test_the_dask_executor_gives_the_same_table_as_local_processes",
    "tests/test_sweeps.py::test_a_killed_sweep_resumes_and_runs_only_the_missing_cases",
    "test_pick_and_place.py",
    "openloop_presliding",
    "openloop_ripple",
]


def _shares_a_fixture(item) -> bool:
    """Whether the test uses a fixture of this project's broader than one test (a cached run)."""
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return True  # cannot tell: keep the file together
    for defs in info.name2fixturedefs.values():
        d = defs[-1]
        if d.scope != "function" and d.baseid:  # baseid "": pytest's and plugins' own fixtures
            return True
    return False


def pytest_collection_modifyitems(config, items):
    shares = {item.nodeid: _shares_a_fixture(item) for item in items}
    shared_files = {item.path for item in items if shares[item.nodeid]}
    for item in items:
        asks = "request" in getattr(getattr(item, "_fixtureinfo", None), "argnames", ())  # getfixturevalue
        if item.get_closest_marker("xdist_group") is None and (
                shares[item.nodeid] or (item.path in shared_files and asks)):
            item.add_marker(pytest.mark.xdist_group(item.path.name))

    def rank(item):
        mark = item.get_closest_marker("xdist_group")
        key = mark.args[0] if mark is not None and mark.args else item.nodeid
        return next((i for i, name in enumerate(LONG_FIRST) if key.split("[")[0] == name), len(LONG_FIRST))

    items[:] = sorted(items, key=rank)  # stable: the order within a group and among the rest is kept
