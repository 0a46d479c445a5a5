"""MuJoCo's C entry points, callable from numba-compiled code.

The per-step loop runs a million times per scenario. Calling `mujoco.mj_step`
from Python costs about as much as the step itself for a model this small, so
the loop is compiled with numba and calls the C function in libmujoco (the one
the `mujoco` package loads) directly. MjModel/MjData are passed as their
addresses (`MjModel._address`); pointers and 64-bit integers travel in the same
registers in the x86-64 and AArch64 C calling conventions.
"""
from __future__ import annotations

from pathlib import Path

import llvmlite.binding
import mujoco
from numba import types


def _library_path() -> Path:
    pkg = Path(mujoco.__file__).parent
    candidates = sorted(pkg.glob("libmujoco.so*")) + sorted(pkg.glob("libmujoco*.dylib")) + sorted(pkg.glob("mujoco*.dll"))
    if not candidates:
        raise ImportError(f"libmujoco not found in {pkg}")
    return candidates[0]


llvmlite.binding.load_library_permanently(str(_library_path()))

# void mj_step(const mjModel* m, mjData* d)
mj_step = types.ExternalFunction("mj_step", types.void(types.uintp, types.uintp))
