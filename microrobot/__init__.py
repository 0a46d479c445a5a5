"""microrobot: a MuJoCo simulator of a linear-motor microassembly robot.

Physics (LuGre friction, force ripple, calibrated stiff contact) and control
live in plain modules; `microrobot.kernel.sim` owns the per-step loop; the recorder
(`microrobot.recording.recorder`) is the only module that imports Rerun.

numba's on-disk cache of a compiled function is keyed by its own file only: the step loop
(kernel/loop.py) inlines the physics and controllers of other files, so after an edit of, say,
physics/adhesion.py numba would load the old loop from its cache and the run would use the old
physics. So the package points numba's cache at a directory named by a hash of all its sources
(numba_cache_dir): an edit anywhere in the package compiles afresh, once. NUMBA_CACHE_DIR set by
the user wins.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

__version__ = "0.1.0"


def numba_cache_dir(package: Path = Path(__file__).resolve().parent, base: Path | None = None) -> Path:
    """numba's cache directory for this package's sources: base / a hash of every .py file under it
    (base: $XDG_CACHE_HOME/microrobot/numba, else ~/.cache/microrobot/numba)."""
    h = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        h.update(path.relative_to(package).as_posix().encode())
        h.update(path.read_bytes())
    if base is None:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "microrobot" / "numba"
    return base / h.hexdigest()[:16]


if "NUMBA_CACHE_DIR" not in os.environ:
    os.environ["NUMBA_CACHE_DIR"] = str(numba_cache_dir())
