"""Where the shipped MJCF models and scenarios are, from any working directory.

A wheel carries them inside the package (`microrobot/_data/`, see
pyproject.toml); an editable install finds them at the repository root.
"""
from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent.parent  # microrobot/


def _data_dir(name: str) -> Path:
    for candidate in (_PACKAGE / "_data" / name, _PACKAGE.parent / name):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"shipped folder '{name}' not found next to the microrobot package")


def mjcf_dir() -> Path:
    return _data_dir("mjcf")


def scenarios_dir() -> Path:
    return _data_dir("scenarios")


def shipped_scenarios() -> dict[str, Path]:
    """Scenario name (file stem) -> path, for every shipped scenario."""
    return {p.stem: p for p in sorted(scenarios_dir().glob("*.toml"))}
