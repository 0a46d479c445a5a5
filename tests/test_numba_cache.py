"""numba's cache follows the package's sources (microrobot/__init__.py): an edit of any module the
compiled step loop inlines must not load the old loop."""
from __future__ import annotations

import os
import subprocess
import sys

from microrobot import numba_cache_dir


def test_the_cache_directory_changes_with_any_source_file(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "physics").mkdir(parents=True)
    (pkg / "kernel.py").write_text("x = 1\n")
    (pkg / "physics" / "adhesion.py").write_text("F = 1.0\n")
    a = numba_cache_dir(pkg, tmp_path / "cache")
    assert a == numba_cache_dir(pkg, tmp_path / "cache")  # stable
    (pkg / "physics" / "adhesion.py").write_text("F = 2.0\n")  # a callee edited, not the loop's file
    b = numba_cache_dir(pkg, tmp_path / "cache")
    assert a != b and a.parent == b.parent == tmp_path / "cache"


def test_numba_uses_it_unless_the_user_set_one(tmp_path):
    code = "import microrobot, numba; print(numba.config.CACHE_DIR)"
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
    assert out.strip() == str(numba_cache_dir(base=tmp_path / "microrobot" / "numba"))
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "mine")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
    assert out.strip() == str(tmp_path / "mine")
