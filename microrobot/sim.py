"""The per-step loop: friction, ripple and drive into MuJoCo, one physics step at a time.

Each physics step, for every axis and from the same state (x, v, z):
  1. friction f_f (LuGre) and ripple f_r; the bristle state z advanced by dt,
  2. the motor current u of the drive, clipped at the current limit,
  3. qfrc_applied[dof] = -(f_f + f_r), ctrl[actuator] = u, then mj_step,
  4. every `every_n_steps` steps, one row of the time series into a
     preallocated buffer; the contact force comes from MuJoCo's contact sensor,
     which mj_step evaluates for the state the step started from.

The loop is compiled (numba) and calls libmujoco's mj_step directly, so it costs
little more than MuJoCo's own step (see `microrobot bench`). It stops at the
first non-finite value or joint-limit hit and says where.
"""
from __future__ import annotations

import dataclasses
import math

import mujoco
import numba
import numpy as np

from microrobot._mujoco_c import mj_step
from microrobot.model import BuiltModel, build
from microrobot.physics.lugre import lugre_force_and_update
from microrobot.physics.ripple import ripple_force
from microrobot.scenario import Scenario

AXIS_COLUMNS = ("pos", "vel", "z", "f_friction", "f_ripple", "current", "f_motor")
AXIS_UNITS = ("m", "m/s", "m", "N", "N", "A", "N")
COLS_PER_AXIS = len(AXIS_COLUMNS)

# Status codes returned by the compiled loop.
OK, NON_FINITE, JOINT_LIMIT, MUJOCO_WARNING = 0, 1, 2, 3
# Which quantity was bad, for NON_FINITE.
WHAT = ("position", "velocity", "friction force", "contact force")

# MuJoCo warnings that mean the state is no longer trustworthy (MuJoCo resets
# the data on a bad acceleration and carries on, so they must be checked).
_FATAL_WARNINGS = np.array([int(w) for w in (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS,
                                               mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADCTRL)],
                           dtype=np.int64)


class SimulationError(RuntimeError):
    """The run went non-finite, hit a joint limit or MuJoCo flagged bad state."""

    def __init__(self, message: str, time_s: float):
        super().__init__(message)
        self.time_s = time_s


@dataclasses.dataclass
class ChunkResult:
    steps: int  # physics steps taken
    rows: int  # rows written into the buffer


@numba.njit(cache=True)
def _advance(m_addr, d_addr, qpos, qvel, ctrl, qfrc, sensordata,
             qadr, dadr, aadr, f_adr, f_axis,
             lugre, ripple, K_f, i_limit, amplitude_n, frequency_hz, lo, hi, z,
             step0, n_steps, dt, every_n, rows, fail, warnings, fatal_warnings):
    """Advance n_steps physics steps from global step index step0.

    Writes rows (t, per-axis AXIS_COLUMNS..., f_contact) for every step whose
    index is a multiple of every_n. Returns (status, steps done, rows written);
    on failure fail[:] = (axis, what, value); for a MuJoCo warning, what is
    the mjtWarning index and value its count. `warnings` is MjData.warning.number.
    """
    n_axes = z.shape[0]
    n_fatal = fatal_warnings.shape[0]
    warnings_before = np.empty(n_fatal, dtype=np.int64)
    for w in range(n_fatal):
        warnings_before[w] = warnings[fatal_warnings[w]]
    row = 0
    two_pi = 2.0 * math.pi
    for i in range(n_steps):
        k = step0 + i
        t = k * dt
        record = (k % every_n) == 0
        if record:
            rows[row, 0] = t
        for j in range(n_axes):
            x = qpos[qadr[j]]
            v = qvel[dadr[j]]
            if not (math.isfinite(x) and math.isfinite(v)):
                fail[0] = j
                fail[1] = 0 if not math.isfinite(x) else 1
                fail[2] = x if not math.isfinite(x) else v
                return NON_FINITE, i, row
            if x <= lo[j] or x >= hi[j]:
                fail[0] = j
                fail[1] = 0
                fail[2] = x
                return JOINT_LIMIT, i, row
            f_fric, z_next = lugre_force_and_update(z[j], v, dt, lugre[j])
            if not math.isfinite(f_fric):
                fail[0] = j
                fail[1] = 2
                fail[2] = f_fric
                return NON_FINITE, i, row
            f_rip = ripple_force(x, ripple[j])
            u = amplitude_n[j] / K_f[j] * math.sin(two_pi * frequency_hz[j] * t)
            u = min(max(u, -i_limit[j]), i_limit[j])
            qfrc[dadr[j]] = -(f_fric + f_rip)
            ctrl[aadr[j]] = u
            if record:
                c = 1 + j * 7
                rows[row, c] = x
                rows[row, c + 1] = v
                rows[row, c + 2] = z[j]
                rows[row, c + 3] = f_fric
                rows[row, c + 4] = f_rip
                rows[row, c + 5] = u
                rows[row, c + 6] = K_f[j] * u
            z[j] = z_next
        mj_step(m_addr, d_addr)
        for w in range(n_fatal):
            if warnings[fatal_warnings[w]] != warnings_before[w]:
                # MuJoCo has reset the state: stop before anything of it is recorded.
                fail[0] = -1
                fail[1] = fatal_warnings[w]
                fail[2] = warnings[fatal_warnings[w]]
                return MUJOCO_WARNING, i, row
        if record:
            fc = (sensordata[f_adr] * f_axis[0] + sensordata[f_adr + 1] * f_axis[1]
                  + sensordata[f_adr + 2] * f_axis[2])
            rows[row, 1 + n_axes * 7] = fc
            row += 1
            if not math.isfinite(fc):
                fail[0] = -1
                fail[1] = 3
                fail[2] = fc
                return NON_FINITE, i + 1, row
    return OK, n_steps, row


class Simulation:
    """One scenario's plant in MuJoCo, advanced in chunks by the compiled loop."""

    def __init__(self, scenario: Scenario, built: BuiltModel | None = None):
        self.scenario = scenario
        self.built = built if built is not None else build(scenario)
        self.model = self.built.model
        self.data = mujoco.MjData(self.model)
        axes = [scenario.axes[name] for name in self.built.axes.names]
        self.axis_names = self.built.axes.names
        self._lugre = np.array([a.friction.packed() for a in axes])
        self._ripple = np.array([a.ripple.packed() for a in axes])
        self._K_f = np.array([a.motor.K_f for a in axes])
        self._i_limit = np.array([a.motor.current_limit_a for a in axes])
        self._amplitude = np.full(len(axes), scenario.drive.amplitude_n)
        self._frequency = np.full(len(axes), scenario.drive.frequency_hz)
        self.z = np.zeros(len(axes))  # bristle states [m]
        self.step_index = 0  # physics steps taken so far
        self._fail = np.zeros(3)
        self.last_result = ChunkResult(steps=0, rows=0)

    @property
    def columns(self) -> list[str]:
        cols = ["t"]
        for name in self.axis_names:
            cols += [f"{name}.{c}" for c in AXIS_COLUMNS]
        return cols + ["f_contact"]

    @property
    def units(self) -> list[str]:
        return ["s"] + list(AXIS_UNITS) * len(self.axis_names) + ["N"]

    @property
    def time_s(self) -> float:
        return self.step_index * self.scenario.dt_s

    def rows_for(self, n_steps: int) -> int:
        """Rows that n_steps steps from the current step index will write."""
        every = self.scenario.record.every_n_steps
        first = -(-self.step_index // every)  # first multiple of `every` at or after step_index
        last = self.step_index + n_steps - 1
        return max(0, last // every - first + 1)

    def advance(self, n_steps: int, rows: np.ndarray) -> ChunkResult:
        """Take n_steps physics steps, writing rows into `rows` (shape >= rows_for(n_steps)).

        Raises SimulationError (after recording what came before it) when the
        state goes non-finite, an axis reaches its end stop or MuJoCo flags bad state.
        """
        d, a = self.data, self.built.axes
        status, steps, nrows = _advance(
            self.model._address, d._address, d.qpos, d.qvel, d.ctrl, d.qfrc_applied, d.sensordata,
            a.qpos_adr, a.dof_adr, a.actuator_id, a.contact_force_adr, a.contact_axis,
            self._lugre, self._ripple, self._K_f, self._i_limit, self._amplitude, self._frequency,
            a.range_lo, a.range_hi, self.z,
            self.step_index, n_steps, self.scenario.dt_s, self.scenario.record.every_n_steps, rows, self._fail,
            d.warning.number, _FATAL_WARNINGS)
        t_fail = (self.step_index + steps) * self.scenario.dt_s
        self.step_index += steps
        result = ChunkResult(steps=steps, rows=nrows)
        self.last_result = result
        if status != OK:
            raise SimulationError(self._describe(status, t_fail), t_fail)
        return result

    def _describe(self, status: int, t: float) -> str:
        axis_i, what_i, value = int(self._fail[0]), int(self._fail[1]), self._fail[2]
        where = f"axis {self.axis_names[axis_i]}" if axis_i >= 0 else "contact"
        if status == MUJOCO_WARNING:
            name = mujoco.mjtWarning(what_i).name
            return (f"MuJoCo warning {name} at t = {t:.6g} s (unstable: MuJoCo reset the state; "
                    f"nothing after this step was recorded)")
        if status == JOINT_LIMIT:
            lo, hi = self.built.axes.range_lo[axis_i], self.built.axes.range_hi[axis_i]
            return (f"joint limit at t = {t:.6g} s: {where} position {value:.6g} m "
                    f"reached its end stop (range [{lo:.6g}, {hi:.6g}] m)")
        return f"non-finite value at t = {t:.6g} s: {where} {WHAT[what_i]} = {value}"
