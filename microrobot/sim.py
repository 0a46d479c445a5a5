"""The per-step loop: controllers, friction, ripple and drive into MuJoCo, one physics step at a time.

Each physics step k (time t = k*dt), for every axis and from the same state (x, v, z):
  1. the command: the open-loop drive, or, every `steps_per_sample` steps, one
     controller sample (encoder, force sensor, force law, estimator, observer,
     sliding mode) whose current is held until the next sample (zero-order hold);
  2. plant friction f_f (LuGre) and ripple f_r; the bristle state z advanced by dt;
  3. qfrc_applied[dof] = -(f_f + f_r), ctrl[actuator] = u, then mj_step;
  4. the contact force from MuJoCo's contact sensor (evaluated by mj_step for
     the state the step started from) feeds the force sensor and the records;
  5. every `every_n_steps` steps, one row of the time series into a
     preallocated buffer, and full-rate contact statistics on every step.

The loop is compiled (numba) and calls libmujoco's mj_step directly, so it costs
little more than MuJoCo's own step (see `microrobot bench`). It stops at the
first non-finite value, joint-limit hit or MuJoCo instability warning and says where.
"""
from __future__ import annotations

import dataclasses
import math

import mujoco
import numba
import numpy as np

from microrobot._mujoco_c import mj_step
from microrobot.control import controller as ctl
from microrobot.control import trajectory as traj
from microrobot.model import BuiltModel, build
from microrobot.physics.contact import SENSOR_NORMAL_FORCE, spring_force
from microrobot.physics.lugre import lugre_force_and_update
from microrobot.physics.ripple import ripple_force
from microrobot.physics.sensors import quantize
from microrobot.scenario import Scenario

AXIS_COLUMNS = ("pos", "vel", "z", "f_friction", "f_ripple", "current", "f_motor")
AXIS_UNITS = ("m", "m/s", "m", "N", "N", "A", "N")
CONTROL_COLUMNS = ("pos_des", "vel_des", "acc_des", "s", "f_friction_est")
CONTROL_UNITS = ("m", "m/s", "m/s^2", "m/s", "N")

# Axes read by a linear encoder (sensors.encoder_resolution_m is a length); theta and grip are ideal.
LINEAR_ENCODER_AXES = ("x", "y", "z")

# Status codes returned by the compiled loop.
OK, NON_FINITE, JOINT_LIMIT, MUJOCO_WARNING = 0, 1, 2, 3
# Which quantity was bad, for NON_FINITE.
WHAT = ("position", "velocity", "friction force", "contact force", "motor current")

# Full-rate statistics kept by the loop (indices into Simulation.stats).
(ST_FIRST_CONTACT_T, ST_PEAK_AFTER_CONTACT, ST_CONTACT_LOSSES, ST_IN_CONTACT, ST_MAX_ABS_CURRENT,
 ST_PEAK_FORCE) = range(6)  # ST_PEAK_FORCE: the largest contact force of the whole run
PEAK_WINDOW_S = 0.05  # peak_force_n is the largest contact force within this time after first contact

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
def _advance(m_addr, d_addr, qpos, qvel, ctrl, qfrc, sensordata, warnings, fatal_warnings,
             qadr, dadr, aadr, c_adr, k_contact, b_contact, lo, hi,
             lugre, ripple, K_f, i_limit, amplitude_n, frequency_hz,
             cparams, cstate, lugre_nom, ripple_nom, traj, segs, Ad, Bd, force_axis, steps_per_sample,
             noise, noise_std, force_res, sensor_state, fs_adr, fs_axis, force_start_s,
             z, stats, step0, n_steps, dt, every_n, closed_loop, rows, free_adr, free_rows, fail):
    """Advance n_steps physics steps from global step index step0.

    Rows: t, per axis AXIS_COLUMNS (+ CONTROL_COLUMNS when closed_loop), then
    f_contact (+ f_measured, f_desired when closed_loop), for every step whose
    index is a multiple of every_n. Returns (status, steps done, rows written);
    on failure fail[:] = (axis, what, value) (for a MuJoCo warning: -1, the
    mjtWarning index, its count). `warnings` is MjData.warning.number. With each row,
    free_rows gets qpos[free_adr] (the free bodies' poses, for the recorder).
    sensor_state = [last force-sensor reading (before noise), noise samples used in this
    chunk, tare, tared flag]. fs_adr < 0: the sensor reads the contact's spring force;
    else a site force sensor at fs_adr read along fs_axis, tared when force control starts.
    """
    n_axes = z.shape[0]
    per_axis = 12 if closed_loop else 7
    tail = 1 + n_axes * per_axis
    n_fatal = fatal_warnings.shape[0]
    warnings_before = np.empty(n_fatal, dtype=np.int64)
    for w in range(n_fatal):
        warnings_before[w] = warnings[fatal_warnings[w]]
    row = 0
    two_pi = 2.0 * math.pi
    noise_i = 0
    for i in range(n_steps):
        k = step0 + i
        t = k * dt
        record = (k % every_n) == 0
        sample = closed_loop and (k % steps_per_sample) == 0
        f_measured = 0.0
        if sample:
            # One force-sensor reading per control sample, shared by the axes.
            if fs_adr >= 0 and sensor_state[3] == 0.0 and t >= force_start_s:
                sensor_state[2] = sensor_state[0]  # tare: zero the sensor before touch-down
                sensor_state[3] = 1.0
            f_measured = sensor_state[0] - sensor_state[2] + noise_std * noise[noise_i]
            noise_i += 1
            f_measured = quantize(f_measured, force_res)
        if record:
            rows[row, 0] = t
            for q in range(free_adr.shape[0]):
                free_rows[row, q] = qpos[free_adr[q]]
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
            mode = int(cparams[j, ctl.CP_MODE])
            if mode == ctl.MODE_OPEN_LOOP:
                # amplitude_n[j] < 0 marks a ramp of slope frequency_hz[j] [N/s].
                if amplitude_n[j] >= 0.0:
                    f_drive = amplitude_n[j] * math.sin(two_pi * frequency_hz[j] * t)
                else:
                    f_drive = frequency_hz[j] * t
                u = (f_drive + cparams[j, ctl.CP_LOAD]) / K_f[j]
                u = min(max(u, -i_limit[j]), i_limit[j])
            else:
                if sample:
                    f_in = f_measured if j == force_axis else 0.0
                    ctl.control_sample(t, x, f_in, cparams[j], cstate[j], lugre_nom[j], ripple_nom[j],
                                       traj[j], segs[j], Ad[j], Bd[j])
                u = cstate[j, ctl.CS_U]
            f_fric, z_next = lugre_force_and_update(z[j], v, dt, lugre[j])
            if not (math.isfinite(f_fric) and math.isfinite(u)):
                fail[0] = j
                fail[1] = 2 if not math.isfinite(f_fric) else 4
                fail[2] = f_fric if not math.isfinite(f_fric) else u
                return NON_FINITE, i, row
            f_rip = ripple_force(x, ripple[j])
            qfrc[dadr[j]] = -(f_fric + f_rip)
            ctrl[aadr[j]] = u
            au = abs(u)
            if au > stats[ST_MAX_ABS_CURRENT]:
                stats[ST_MAX_ABS_CURRENT] = au
            if record:
                c = 1 + j * per_axis
                rows[row, c] = x
                rows[row, c + 1] = v
                rows[row, c + 2] = z[j]
                rows[row, c + 3] = f_fric
                rows[row, c + 4] = f_rip
                rows[row, c + 5] = u
                rows[row, c + 6] = K_f[j] * u
                if closed_loop:
                    rows[row, c + 7] = cstate[j, ctl.CS_XD]
                    rows[row, c + 8] = cstate[j, ctl.CS_VD]
                    rows[row, c + 9] = cstate[j, ctl.CS_AD]
                    rows[row, c + 10] = cstate[j, ctl.CS_S]
                    rows[row, c + 11] = cstate[j, ctl.CS_FHAT]
            z[j] = z_next
        mj_step(m_addr, d_addr)
        for w in range(n_fatal):
            if warnings[fatal_warnings[w]] != warnings_before[w]:
                # MuJoCo has reset the state: stop before anything of it is recorded.
                fail[0] = -1
                fail[1] = fatal_warnings[w]
                fail[2] = warnings[fatal_warnings[w]]
                return MUJOCO_WARNING, i, row
        fc = sensordata[c_adr + SENSOR_NORMAL_FORCE]
        if not math.isfinite(fc):
            fail[0] = -1
            fail[1] = 3
            fail[2] = fc
            return NON_FINITE, i + 1, row
        if fs_adr < 0:
            # The force sensor reads the contact's spring force (see physics/contact.py).
            sensor_state[0] = spring_force(sensordata, c_adr, k_contact, b_contact)
        else:
            sensor_state[0] = (sensordata[fs_adr] * fs_axis[0] + sensordata[fs_adr + 1] * fs_axis[1]
                               + sensordata[fs_adr + 2] * fs_axis[2])
        # Full-rate contact statistics.
        if fc > 0.0:
            if stats[ST_FIRST_CONTACT_T] < 0.0:
                stats[ST_FIRST_CONTACT_T] = t
            if t - stats[ST_FIRST_CONTACT_T] <= PEAK_WINDOW_S and fc > stats[ST_PEAK_AFTER_CONTACT]:
                stats[ST_PEAK_AFTER_CONTACT] = fc
            if fc > stats[ST_PEAK_FORCE]:
                stats[ST_PEAK_FORCE] = fc
            stats[ST_IN_CONTACT] = 1.0
        elif stats[ST_IN_CONTACT] != 0.0:
            stats[ST_CONTACT_LOSSES] += 1.0
            stats[ST_IN_CONTACT] = 0.0
        if record:
            rows[row, tail] = fc
            if closed_loop:
                fa = force_axis if force_axis >= 0 else 0
                rows[row, tail + 1] = cstate[fa, ctl.CS_FM]
                rows[row, tail + 2] = cparams[fa, ctl.CP_FD]
            row += 1
    sensor_state[1] = noise_i
    return OK, n_steps, row


class Simulation:
    """One scenario's plant and controllers in MuJoCo, advanced in chunks by the compiled loop."""

    def __init__(self, scenario: Scenario, built: BuiltModel | None = None):
        s = scenario
        self.scenario = s
        self.built = built if built is not None else build(s)
        self.model = self.built.model
        self.data = mujoco.MjData(self.model)
        self.axis_names = self.built.axes.names
        plants = self.built.plants
        n = len(plants)
        scale = s.uncertainty.scale
        # The plant is the nominal model times the uncertainty scale; the controller keeps the nominal one.
        self._lugre_nom = np.array([p.friction.packed() for p in plants])
        self._ripple_nom = np.array([p.ripple.packed() for p in plants])
        self._lugre = np.array([p.friction.scaled(scale).packed() for p in plants])
        self._ripple = self._ripple_nom.copy()
        self._ripple[:, :2] *= scale
        self._K_f = np.array([p.K_f for p in plants])
        self._i_limit = np.array([p.current_limit_a for p in plants])
        # Open-loop drive per axis: (amplitude, frequency) of a sine, or (-1, slope) of a ramp.
        driven = np.array([name == s.drive.axis for name in self.axis_names], dtype=float)
        if s.drive.kind == "sine":
            self._amplitude = driven * s.drive.amplitude_n
            self._frequency = np.full(n, s.drive.frequency_hz)
        else:
            self._amplitude = np.full(n, -1.0)
            self._frequency = driven * s.drive.ramp_rate_n_per_s
        self.closed_loop = s.control.mode != "open_loop"
        force_axis = self.axis_names.index(s.force.axis) if s.control.mode == "force" else -1
        self._force_axis = force_axis
        self._cparams = np.array([
            ctl.pack(s.control, s.force, p.moving_mass, p.K_f, p.current_limit_a, ln, rn,
                     s.sensors.encoder_resolution_m if p.name in LINEAR_ENCODER_AXES else 0.0, load_n=p.load if s.control.gravity_feedforward else 0.0,
                     force_controlled=(i == force_axis),
                     force_direction=self.built.force_direction, force_start_s=s.force.start_s)
            for i, (p, ln, rn) in enumerate(zip(plants, self._lugre_nom, self._ripple_nom))])
        self._cstate = np.zeros((n, ctl.N_CS))
        Ad, Bd = ctl.estimator_matrices(s.control)
        self._Ad = np.tile(Ad, (n, 1, 1))
        self._Bd = np.tile(Bd, (n, 1))
        self._traj, self._segs, self.moves_end_s = _references(s, plants)
        self.phases = _phases(s, self._segs, self.axis_names)  # (t [s], text), in time order
        self._noise_rng = np.random.default_rng(s.sensors.seed)
        self._sensor_state = np.zeros(4)
        # Until the first step is taken the site sensor's register holds its reading with the
        # robot held still, so a tare at t = 0 removes the weight below the sensor.
        self._sensor_state[0] = self.built.force_sensor_static_n
        self.z = np.zeros(n)  # plant bristle states [m]
        self.stats = np.zeros(6)
        self.stats[ST_FIRST_CONTACT_T] = -1.0
        self.step_index = 0  # physics steps taken so far
        self._fail = np.zeros(3)
        self.last_result = ChunkResult(steps=0, rows=0)
        # qpos addresses of the free bodies (micro-parts), 7 each, recorded beside the rows.
        m = self.model
        self.free_qpos_adr = np.array([int(m.jnt_qposadr[j]) + k for j in range(m.njnt)
                                       if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE for k in range(7)],
                                      dtype=np.int64)
        self._no_free = np.zeros(0, dtype=np.int64)
        self._no_free_rows = np.zeros((1, 0))
        # Start every axis at home (robot) or at the trajectory's start (bench, motion mode).
        self.data.qpos[self.built.axes.qpos_adr] = [p.home for p in plants]
        mujoco.mj_forward(self.model, self.data)

    @property
    def columns(self) -> list[str]:
        cols = ["t"]
        extra = CONTROL_COLUMNS if self.closed_loop else ()
        for name in self.axis_names:
            cols += [f"{name}.{c}" for c in AXIS_COLUMNS + extra]
        return cols + (["f_contact", "f_measured", "f_desired"] if self.closed_loop else ["f_contact"])

    @property
    def units(self) -> list[str]:
        extra = CONTROL_UNITS if self.closed_loop else ()
        return ["s"] + list(AXIS_UNITS + extra) * len(self.axis_names) + (["N"] * (3 if self.closed_loop else 1))

    @property
    def time_s(self) -> float:
        return self.step_index * self.scenario.dt_s

    def rows_for(self, n_steps: int) -> int:
        """Rows that n_steps steps from the current step index will write."""
        return _multiples_in(self.step_index, n_steps, self.scenario.record.every_n_steps)

    def advance(self, n_steps: int, rows: np.ndarray, free_rows: np.ndarray | None = None) -> ChunkResult:
        """Take n_steps physics steps, writing rows into `rows` (shape >= rows_for(n_steps)),
        and, if given, the free bodies' qpos (free_qpos_adr) of each row into free_rows.

        Raises SimulationError (after recording what came before it) when the
        state goes non-finite, an axis reaches its end stop or MuJoCo flags bad state.
        """
        d, a, s = self.data, self.built.axes, self.scenario
        n_samples = _multiples_in(self.step_index, n_steps, s.steps_per_sample) if self.closed_loop else 0
        # Noise drawn in Python from a seeded generator: the same run gives the same noise.
        noise = self._noise_rng.standard_normal(n_samples) if s.sensors.force_noise_std_n > 0 else np.zeros(n_samples)
        status, steps, nrows = _advance(
            self.model._address, d._address, d.qpos, d.qvel, d.ctrl, d.qfrc_applied, d.sensordata,
            d.warning.number, _FATAL_WARNINGS,
            a.qpos_adr, a.dof_adr, a.actuator_id, a.contact_adr, self.built.contact_stiffness_n_per_m,
            self.built.contact_damping_ns_per_m, a.range_lo, a.range_hi,
            self._lugre, self._ripple, self._K_f, self._i_limit, self._amplitude, self._frequency,
            self._cparams, self._cstate, self._lugre_nom, self._ripple_nom, self._traj, self._segs, self._Ad,
            self._Bd, self._force_axis, s.steps_per_sample, noise, s.sensors.force_noise_std_n,
            s.sensors.force_resolution_n, self._sensor_state, self.built.force_sensor_adr,
            self.built.force_sensor_axis, s.force.start_s, self.z, self.stats, self.step_index, n_steps, s.dt_s,
            s.record.every_n_steps, self.closed_loop, rows,
            self.free_qpos_adr if free_rows is not None else self._no_free,
            free_rows if free_rows is not None else self._no_free_rows, self._fail)
        t_fail = (self.step_index + steps) * s.dt_s
        self.step_index += steps
        self.last_result = ChunkResult(steps=steps, rows=nrows)
        if status != OK:
            raise SimulationError(self._describe(status, t_fail), t_fail)
        return self.last_result

    def stats_dict(self) -> dict[str, float | None]:
        """The loop's full-rate statistics, SI units (None where there was no contact)."""
        st = self.stats
        contact = st[ST_FIRST_CONTACT_T] >= 0.0
        return {
            "first_contact_s": float(st[ST_FIRST_CONTACT_T]) if contact else None,
            "peak_force_n": float(st[ST_PEAK_AFTER_CONTACT]) if contact else None,
            "contact_losses": float(st[ST_CONTACT_LOSSES]),
            "max_current_a": float(st[ST_MAX_ABS_CURRENT]),
            "max_force_n": float(st[ST_PEAK_FORCE]),
        }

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


def _references(s: Scenario, plants) -> tuple[np.ndarray, np.ndarray, float]:
    """Per-axis reference rows and segment tables; and when the last move ends [s]."""
    n = len(plants)
    if s.model != "robot":
        row, segs = traj.bench_reference(s.trajectory)
        return row[None, :], segs[None, :, :], float(segs[-1, traj.SEG_T0] + segs[-1, traj.SEG_T])
    names = [p.name for p in plants]
    targets = [np.array([m.to.get(name, np.nan) for name in names]) for m in s.moves]
    limits = np.array([p.limits for p in plants])
    segs, t_end = traj.plan_moves(np.array([p.home for p in plants]), targets, [m.dwell_s for m in s.moves], limits)
    rows = np.zeros((n, traj.N_PARAMS))
    rows[:, traj.TP_KIND] = traj.KIND_SEGMENTS
    rows[:, traj.TP_START] = [p.home for p in plants]
    rows[:, traj.TP_NSEG] = segs.shape[1]
    return rows, segs, t_end


def _phases(s: Scenario, segs: np.ndarray, names) -> list[tuple[float, str]]:
    """The scenario's phases: each robot move's start, and the switch to force control."""
    out = []
    for k, move in enumerate(s.moves):
        targets = ", ".join(f"{a} -> {v:g}" for a, v in move.to.items())
        out.append((float(segs[0, k, traj.SEG_T0]), f"move {k + 1}/{len(s.moves)}: {targets}"))
    if s.control.mode == "force":
        out.append((s.force.start_s, f"force control on {s.force.axis}: {s.force.desired_n:g} N desired"))
    return sorted(out)


def _multiples_in(start: int, count: int, every: int) -> int:
    """How many of the integers start .. start+count-1 are multiples of `every`."""
    if count <= 0:
        return 0
    first = -(-start // every)
    last = (start + count - 1) // every
    return max(0, last - first + 1)
