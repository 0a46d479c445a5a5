import os
import subprocess
import sys
from pathlib import Path

import pytest

from microrobot import scenario as scenario_mod
from microrobot.runner import run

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
