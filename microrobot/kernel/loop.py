"""The compiled step loop: every component's record in, physics steps out, until something happens.

`run_until` advances the simulation one physics step at a time until one of
the current phase's stop conditions holds, the row buffer is full, the step
budget of the call is spent, or the state goes bad. It returns at the exact
step where that happens (before taking it), so the Python task layer can change
modes, references, gains or switches and call it again.

Each physics step k (time t = k*dt), in this fixed order:
  0. stop conditions: if one holds, return EVENT (the step is not taken);
  1. sensors, at control samples (k a multiple of steps_per_sample): each force
     sensor's measured value (tare, noise, resolution) from its register;
  2. per axis, from the same state (x, v, z): the encoder (at samples), the
     controller (control/registry.py: the open-loop drive every step, the
     closed-loop ones at samples, their current held in between), plant friction
     (LuGre) and ripple; qfrc_applied[dof] = -(f_f + f_r), ctrl = current;
     the bristle state z advanced by dt;
  2a. adhesion laws (physics/adhesion.py; runs with layout.adhesion pairs only): each pair's force
     from the gaps of the state before, into xfrc_applied of both its bodies;
  2b. thermal drift (physics/thermal.py; runs with a [thermal] history only): each thermal joint's
     target at the step's end time into its joint equality;
  3. mj_step; MuJoCo's instability warnings checked; its solver's iteration count
     (mjData.solver_niter, the largest over the islands) kept: the most of any step,
     and how many steps, and the first, used the whole of m.opt.iterations (the
     constraint solve stopped at the cap, not at its tolerance);
  4. sensors: every force sensor's register from the step just taken;
  5. contact monitors: forces and full-rate statistics (physics/monitors.py);
  6. every `every_n` steps, one row: each column gathered from the records
     (columns.py), into a preallocated buffer;
  7. every step, one metrics row (t, the step's length h, then the few columns
     the run's metrics need, gathered the same way) into a second buffer, so
     that the metrics (metrics.py) see the physics rate whatever `every_n` is.
Between events nothing Python runs, nothing is allocated, nothing is looked up by name.

Adaptive stepping (`stepping.adaptive`; RunRecord.big > 1). At a step k that is a
multiple of big (so a control sample falls only on its start: the sample period is
a multiple of big*dt), the kernel takes one large step H = big*dt instead of big
small ones when all of these hold (`_large_step_ok`):
  - the grid: the run's end, the call's step budget, the next row (k multiple of
    every_n) and every time stop condition lie at or after k + big, so rows and
    time stops fall on exactly the steps they fall on with fixed stepping (other
    stop conditions are checked at the large steps' ends);
  - no contact force on any monitor for the last settle_steps steps (`settle_s`);
  - every axis under a sampled controller (the open-loop drive is evaluated
    every step dt: its runs never take a large step) and every free body at rest
    (a parked part; a part in play is in contact or falling);
  - the separation bound: G > min_gap + S*(2*H + settle_s), where S bounds the
    speed along the approach direction a of any point of the model relative to
    any other, S = sum over the non-free joints of |qdot| times its lever: |a.u|
    for a slide of world axis u, R*|a x u| for a hinge (R: twice the model's
    extent; a point's velocity omega x r has the component r.(a x u)*omega along
    a), and G bounds the distance between tool and work from below: the tip-wafer geom distance (MuJoCo's distance sensor, the tip_gap
    column) and, for every other colliding geom of the tool, its separation along
    the approach direction a from every colliding geom of the work,
    (a.c_w - e_w) - (a.c_t + e_t), with c the centre of the geom's bounding box
    and e = sum_k |a.R[:,k]| * half_k its half extent along a (world frame, after
    the last step). A point travels at most S*H + A*H^2/2 in the step, so no
    contact can begin within it for accelerations A < 2*min_gap/H^2 (1e5 m/s^2 at
    0.5 mm and 1e-4 s), nor within settle_s after it while the speeds stay below 2 S.
The large step's positions are those of the big small steps it replaces, for a constant
acceleration within it: MuJoCo's semi-implicit Euler step gives x + H*v' (v' = v + a*H),
big steps of dt give x + H*v + a*H*(H + dt)/2, so after a large step every slide and hinge
joint's position is corrected by -(v' - v)*(H - dt)/2 (velocities are the same either way).
Without it the positions would lead by v*(H - dt)/2 during a move (a 0.3 um larger tracking
error on the corner tours), and the move's end state would differ.
The stiff elements are checked once (sim.py `_large_step`): a spring joint takes
the large step only if omega*H <= 0.2 or it is at least critically damped
(quasi-static: MuJoCo integrates joint damping implicitly), and each axis's
friction presliding mode sqrt(sigma_0/m)*H <= 0.2; the LuGre bristle update is
exact at any step, and a large step applies the mean of the friction forces of the
small steps it replaces at the held speed (lugre.py). Otherwise big is reduced until they hold. MuJoCo's
timestep (m.opt.timestep) is set for each step; the controllers keep their sample
period; each step's length is in the metrics rows (h).
"""
from __future__ import annotations

import dataclasses
import math

import mujoco
import numba
import numpy as np

from microrobot.kernel._mujoco_c import mj_step
from microrobot.control.registry import OPEN_LOOP, AxisControlRecord, control_step
from microrobot.physics.adhesion import apply as apply_adhesion
from microrobot.physics.monitors import update as update_monitor
from microrobot.physics.thermal import apply as apply_thermal
from microrobot.physics.lugre import LuGreParams, lugre_force_and_update, lugre_mean_force_and_update
from microrobot.physics.ripple import RippleRecord, ripple_force
from microrobot.physics.sensors import EncoderRecord, encoder_sample, read_force, sample_force
from microrobot.schema.records import ColumnSpec, array_field

# What run_until returns (RunRecord.status).
RUNNING, EVENT, ROWS_FULL, BUDGET_SPENT, END, NON_FINITE, JOINT_LIMIT, MUJOCO_WARNING = range(8)
# Which quantity was bad, for NON_FINITE (RunRecord.fail_what).
WHAT = ("position", "velocity", "friction force", "contact force", "motor current")

# Stop-condition kinds (StopRecord.kind); each names what its index and value mean.
STOP_TIME = 0  # t >= value [s]
STOP_AXIS_NEAR = 1  # |encoder reading of axis `index` - value| <= tol (what the robot knows: its latest sample)
STOP_SENSOR_ABOVE = 2  # measured value of force sensor `index` >= value [N]
STOP_SENSOR_BELOW = 3  # measured value of force sensor `index` <= value [N]
STOP_BODY_OUTSIDE = 6  # free body with qpos address `index` outside the run's workspace box
STOP_CONTACT_ABOVE = 7  # contact monitor `index` force > value [N] (a guarded move's contact, a collision limit)
# Geom `index` (the tool's tip) has moved, in the frame of geom `index2` (one fixed to the chuck), from
# anchor[0:3] by more than `value` [m] horizontally or `tol` [m] vertically, or axis qpos axis_adr[i] (>= 0)
# by more than axis_tol[i] from anchor[3 + i]: the tool may have come near a part that is not simulated
# (world/obstacles.py).
STOP_TOOL_MOVED = 8
STOP_CONTACT_BELOW = 9  # contact monitor `index` force <= value [N] (the world's: a held part lifted off its support)
# (4 and 5 were a second name for STOP_CONTACT_ABOVE and an unused "no contact" kind; the numbers stay free.)
MAX_STOPS = 32

# MuJoCo warnings that mean the state is no longer trustworthy (MuJoCo resets
# the data on a bad acceleration and carries on, so they must be checked).
FATAL_WARNINGS = np.array([int(w) for w in (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS,
                                              mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADCTRL)],
                          dtype=np.int64)


@dataclasses.dataclass
class AxisOutputs:
    """What one axis did in the latest step (kernel record; the columns `A.pos` ... `A.f_motor`)."""

    pos: float = 0.0  # m (rad)
    vel: float = 0.0  # m/s (rad/s)
    z: float = 0.0  # bristle deflection used in the step [m (rad)]
    f_friction: float = 0.0  # N (N*m)
    f_ripple: float = 0.0  # N (N*m)
    current: float = 0.0  # A
    f_motor: float = 0.0  # K_f * current, N (N*m)


# Its columns, A.key for every axis A of a run (columns.py; quantities per stage kind: columns.UNITS).
AXIS_COLUMNS = (
    ColumnSpec("pos", "position", "out.pos", "position (true, from MuJoCo)", "motion"),
    ColumnSpec("vel", "velocity", "out.vel", "velocity (true)", "motion"),
    ColumnSpec("z", "position", "out.z", "LuGre bristle deflection of the plant", "motion"),
    ColumnSpec("f_friction", "force", "out.f_friction", "plant friction force (LuGre)", "motion"),
    ColumnSpec("f_ripple", "force", "out.f_ripple", "plant force ripple", "motion"),
    ColumnSpec("current", "current", "out.current", "motor current", "motion"),
    ColumnSpec("f_motor", "force", "out.f_motor", "motor force K_f * current", "motion"),
)


@dataclasses.dataclass
class AxisRecord:
    """One axis: its joint in MuJoCo, plant physics, encoder, controller and outputs (kernel record)."""

    qpos_adr: int = 0
    dof_adr: int = 0
    actuator: int = 0
    range_lo: float = 0.0  # end stops (joint range)
    range_hi: float = 0.0
    friction: LuGreParams = dataclasses.field(default_factory=LuGreParams)  # the plant's (uncertainty applied)
    ripple: RippleRecord = dataclasses.field(default_factory=RippleRecord)  # the plant's
    K_f: float = 0.0  # motor constant N/A (N*m/A)
    z: float = 0.0  # plant bristle state
    encoder: EncoderRecord = dataclasses.field(default_factory=EncoderRecord)
    control: AxisControlRecord = dataclasses.field(default_factory=AxisControlRecord)
    out: AxisOutputs = dataclasses.field(default_factory=AxisOutputs)


@dataclasses.dataclass
class StopRecord:
    """One stop condition of the current phase (kernel record; kinds above)."""

    kind: int = STOP_TIME
    index: int = 0
    value: float = 0.0
    tol: float = 0.0
    index2: int = 0  # STOP_TOOL_MOVED: the reference geom
    axis_adr: np.ndarray = array_field((2,), "STOP_TOOL_MOVED: qpos addresses of two axes watched too (-1: none)")
    axis_tol: np.ndarray = array_field((2,), "STOP_TOOL_MOVED: how far each may move [m or rad]")
    anchor: np.ndarray = array_field((5,), "STOP_TOOL_MOVED: the tip in the reference frame (3), the axes (2)")


@dataclasses.dataclass
class RunRecord:
    """The loop's own state, settings and full-rate statistics (kernel record)."""

    step: int = 0  # physics steps taken so far
    end_step: int = 0  # the run ends before this step
    dt: float = 0.0  # s
    every_n: int = 1  # a row every every_n steps
    steps_per_sample: int = 1  # control sample period / dt
    n_stops: int = 0  # stop conditions in use
    status: int = RUNNING
    event: int = -1  # EVENT: the stop condition that held
    rows: int = 0  # rows written by the latest call
    metric_rows: int = 0  # metrics rows written by the latest call (one per step)
    fail_index: int = 0  # NON_FINITE / JOINT_LIMIT: the axis (-1: a contact monitor, -2: a free body)
    fail_what: int = 0  # which quantity (WHAT), or the MuJoCo warning
    fail_value: float = 0.0
    max_abs_current_a: float = 0.0
    big: int = 1  # physics steps in one large step (1: fixed stepping)
    settle_steps: int = 0  # contact-free steps before a large step
    last_contact_step: int = 0  # the step after the latest one with a contact force on a monitor
    min_gap_m: float = 0.0  # separation bound: the gap kept beyond the travel bound [m]
    settle_s: float = 0.0  # ... and the time at dt kept before contact at the speed bound [s]
    large_steps: int = 0  # large steps taken
    solver_cap: int = 0  # m.opt.iterations: a step whose solve used this many stopped there, unconverged
    max_solver_niter: int = 0  # the most solver iterations of any step (mjData.solver_niter, over islands)
    solver_capped_steps: int = 0  # steps whose solve reached solver_cap
    first_capped_s: float = -1.0  # the first of them, its start time [s] (-1: none)
    gap_bound_m: float = 0.0  # the latest separation bound G [m] (diagnostics)
    workspace_lo: np.ndarray = array_field((3,), "STOP_BODY_OUTSIDE box, world frame [m]")
    workspace_hi: np.ndarray = array_field((3,))


@numba.njit(cache=True, inline="always")
def _tool_moved(c, qpos, gxpos, gxmat) -> bool:
    """STOP_TOOL_MOVED (see its definition): geom_xpos/xmat are the poses of the latest step's start."""
    g, r = c.index, c.index2
    dx, dy, dz = gxpos[g, 0] - gxpos[r, 0], gxpos[g, 1] - gxpos[r, 1], gxpos[g, 2] - gxpos[r, 2]
    x = gxmat[r, 0] * dx + gxmat[r, 3] * dy + gxmat[r, 6] * dz - c.anchor[0]  # R^T (p_g - p_r) - anchor
    y = gxmat[r, 1] * dx + gxmat[r, 4] * dy + gxmat[r, 7] * dz - c.anchor[1]
    z = gxmat[r, 2] * dx + gxmat[r, 5] * dy + gxmat[r, 8] * dz - c.anchor[2]
    if x * x + y * y > c.value * c.value or abs(z) > c.tol:
        return True
    for i in range(2):
        adr = int(c.axis_adr[i])
        if adr >= 0 and abs(qpos[adr] - c.anchor[3 + i]) > c.axis_tol[i]:
            return True
    return False


@numba.njit(cache=True, inline="always")
def _stop_holds(c, t, qpos, axes, sensors, contacts, run, gxpos, gxmat) -> bool:
    k = c.kind
    if k == STOP_TIME:
        return t >= c.value
    if k == STOP_AXIS_NEAR:
        return abs(axes[c.index].encoder.x_m - c.value) <= c.tol
    if k == STOP_SENSOR_ABOVE:
        return sensors[c.index].measured >= c.value
    if k == STOP_SENSOR_BELOW:
        return sensors[c.index].measured <= c.value
    if k == STOP_CONTACT_ABOVE:
        return contacts[c.index].force_n > c.value
    if k == STOP_CONTACT_BELOW:
        return contacts[c.index].force_n <= c.value
    if k == STOP_BODY_OUTSIDE:
        for i in range(3):
            p = qpos[c.index + i]
            if p < run.workspace_lo[i] or p > run.workspace_hi[i] or not math.isfinite(p):
                return True
        return False
    if k == STOP_TOOL_MOVED:
        return _tool_moved(c, qpos, gxpos, gxmat)
    return False


@numba.njit(cache=True, inline="always")
def _along(g, xpos, xmat, aabb, a):
    """Geom g's bounding box projected on the direction a: (centre, half extent) along a [m]."""
    centre, half = 0.0, 0.0
    for r in range(3):
        c = xpos[g, r]
        for q in range(3):
            c += xmat[g, 3 * r + q] * aabb[g, q]
        centre += a[r] * c
    for q in range(3):
        half += abs(a[0] * xmat[g, q] + a[1] * xmat[g, 3 + q] + a[2] * xmat[g, 6 + q]) * aabb[g, 3 + q]
    return centre, half


@numba.njit(cache=True, inline="always")
def _separation(tool, work, xpos, xmat, aabb, a) -> float:
    """Lower bound on the distance between any tool geom and any work geom: their separation along
    the approach direction a, from their bounding boxes (module doc)."""
    gap = math.inf
    for ti in range(tool.shape[0]):
        centre, half = _along(tool[ti], xpos, xmat, aabb, a)
        front = centre + half
        for wi in range(work.shape[0]):
            centre_w, half_w = _along(work[wi], xpos, xmat, aabb, a)
            if centre_w - half_w - front < gap:
                gap = centre_w - half_w - front
    return gap


@numba.njit(cache=True)
def _large_step_ok(k, k_end, run, axes, contacts, stops, qvel, stepping) -> bool:
    """Whether the step at k may be one large step of run.big steps (module doc)."""
    timestep, joints, free_dofs, tool, work, xpos, xmat, aabb, approach, xaxis, v_before = stepping
    m, dt, every_n = run.big, run.dt, run.every_n
    if k + m > k_end or (k // every_n + 1) * every_n < k + m or k - run.last_contact_step < run.settle_steps:
        return False
    for c in range(run.n_stops):
        if stops[c].kind == STOP_TIME and (k + m - 1) * dt >= stops[c].value:
            return False
    for j in range(axes.shape[0]):
        if axes[j].control.mode == OPEN_LOOP:
            return False
    for i in range(free_dofs.shape[0]):
        if qvel[free_dofs[i]] != 0.0:
            return False
    speed = 0.0
    ax, ay, az = approach[0], approach[1], approach[2]
    for i in range(joints.shape[0]):  # (joint id, its DOF, lever: 0 for a slide, R for a hinge, qpos address)
        jid, dof, lever = int(joints[i, 0]), int(joints[i, 1]), joints[i, 2]
        ux, uy, uz = xaxis[jid, 0], xaxis[jid, 1], xaxis[jid, 2]
        if lever == 0.0:
            speed += abs(qvel[dof]) * abs(ax * ux + ay * uy + az * uz)
        else:
            cx, cy, cz = ay * uz - az * uy, az * ux - ax * uz, ax * uy - ay * ux
            speed += abs(qvel[dof]) * lever * math.sqrt(cx * cx + cy * cy + cz * cz)
    gap = _separation(tool, work, xpos, xmat, aabb, approach)
    if contacts.shape[0] > 0 and contacts[0].gap_adr >= 0 and contacts[0].gap_m < gap:
        gap = contacts[0].gap_m
    run.gap_bound_m = gap
    return gap > run.min_gap_m + speed * (2.0 * m * dt + run.settle_s)


@numba.njit(cache=True)
def run_until(m_addr, d_addr, mj, records, recording, max_steps, stepping, adhesion, thermal):
    """Advance until a stop condition, a full row buffer, max_steps steps, the end or a failure.

    m_addr, d_addr: MjModel/MjData addresses. mj = (qpos, qvel, ctrl, qfrc_applied, sensordata,
    warning counts, solver_niter (per island)). records = (axes, force sensors, contact monitors, stop conditions, run: the
    RunRecord, a length-1 array). recording = (rows, column sources (n, 2): which flat record
    array and where, the flat record arrays, free-body qpos addresses, their rows, metrics rows,
    their column sources (m, 2): columns 0 and 1 are t and the step's length h, the rest gathered).
    stepping = (MuJoCo's timestep (a length-1 view of m.opt.timestep), the non-free joints (n, 4):
    joint id, DOF, hinge lever (0: a slide), qpos address, the free DOFs, the tool's and the work's
    colliding geoms, geom_xpos, geom_xmat, geom_aabb, the approach direction, xaxis, a scratch
    array of n velocities): adaptive stepping (module doc; run.big). adhesion = (the adhesion pairs'
    records (none: no adhesion laws), xfrc_applied, geom_xpos, geom_xmat, geom_size, xipos).
    thermal = (the members' histories (M, 4), the joints' coefficients (J, M), their equality ids (J,),
    m.eq_data): physics/thermal.py apply (J = 0: no thermal drift).
    Returns the status (also in run.status); run.rows rows were written from rows[0] and
    run.metric_rows metrics rows from metrics rows[0]. ROWS_FULL: either buffer is full.
    """
    qpos, qvel, ctrl, qfrc, sensordata, warnings, solver_niter = mj
    axes, sensors, contacts, stops, runs = records
    rows, col_src, flats, free_adr, free_rows, mrows, mcol_src = recording
    run = runs[0]
    n_fatal = FATAL_WARNINGS.shape[0]
    warnings_before = np.empty(n_fatal, dtype=np.int64)
    for w in range(n_fatal):
        warnings_before[w] = warnings[FATAL_WARNINGS[w]]
    n_axes, n_sensors, n_contacts = axes.shape[0], sensors.shape[0], contacts.shape[0]
    n_cols, capacity = col_src.shape[0], rows.shape[0]
    n_mcols, mcapacity = mcol_src.shape[0], mrows.shape[0]
    dt, every_n, sps = run.dt, run.every_n, run.steps_per_sample
    timestep, joints, v_before = stepping[0], stepping[1], stepping[10]
    big = run.big
    row = 0
    mrow = 0
    run.rows = 0
    run.metric_rows = 0
    k_end = run.step + max_steps  # the budget
    timestep[0] = dt
    while True:
        k = run.step
        t = k * dt
        if k >= run.end_step:
            run.status = END
            return END
        for c in range(run.n_stops):
            if _stop_holds(stops[c], t, qpos, axes, sensors, contacts, run, stepping[5], stepping[6]):
                run.event = c
                run.status = EVENT
                return EVENT
        record = (k % every_n) == 0
        if (record and row >= capacity) or mrow >= mcapacity:
            run.status = ROWS_FULL
            return ROWS_FULL
        if k >= k_end:
            run.status = BUDGET_SPENT
            return BUDGET_SPENT
        n = 1
        if big > 1 and k % big == 0 and _large_step_ok(k, min(k_end, run.end_step), run, axes, contacts, stops,
                                                       qvel, stepping):
            n = big
        h = n * dt
        if timestep[0] != h:
            timestep[0] = h
        sample = (k % sps) == 0
        if sample:
            for s in range(n_sensors):
                sample_force(sensors[s])
        for j in range(n_axes):
            a = axes[j]
            x = qpos[a.qpos_adr]
            v = qvel[a.dof_adr]
            if not (math.isfinite(x) and math.isfinite(v)):
                run.fail_index, run.fail_what = j, (0 if not math.isfinite(x) else 1)
                run.fail_value = x if not math.isfinite(x) else v
                run.status = NON_FINITE
                return NON_FINITE
            if x <= a.range_lo or x >= a.range_hi:
                run.fail_index, run.fail_what, run.fail_value = j, 0, x
                run.status = JOINT_LIMIT
                return JOINT_LIMIT
            if sample:
                encoder_sample(a.encoder, x, a.control.servo.period_s)
                sv = a.control.servo
                if sv.n_coupled > 0:  # other stages' reference accelerations through M_ij (tuning = auto)
                    fc = 0.0
                    for c in range(sv.n_coupled):
                        fc += sv.coupled_mass[c] * axes[int(sv.coupled_axis[c])].control.out.a_d
                    sv.coupling = fc
            u = control_step(t, sample, a, sensors)
            if n == 1:
                f_fric, z_next = lugre_force_and_update(a.z, v, dt, a.friction)
            else:  # the mean force of the n small steps it stands for, the exact state after them
                f_fric, z_next = lugre_mean_force_and_update(a.z, v, dt, n, a.friction)
            if not (math.isfinite(f_fric) and math.isfinite(u)):
                run.fail_index, run.fail_what = j, (2 if not math.isfinite(f_fric) else 4)
                run.fail_value = f_fric if not math.isfinite(f_fric) else u
                run.status = NON_FINITE
                return NON_FINITE
            f_rip = ripple_force(x, a.ripple)
            qfrc[a.dof_adr] = -(f_fric + f_rip)
            ctrl[a.actuator] = u
            au = abs(u)
            if au > run.max_abs_current_a:
                run.max_abs_current_a = au
            o = a.out  # every step: the metrics rows read these too
            o.pos, o.vel, o.z, o.f_friction, o.f_ripple, o.current, o.f_motor = \
                x, v, a.z, f_fric, f_rip, u, a.K_f * u
            a.z = z_next
        if record:
            rows[row, 0] = t
            for q in range(free_adr.shape[0]):
                free_rows[row, q] = qpos[free_adr[q]]
        if n > 1:
            for q in range(joints.shape[0]):
                v_before[q] = qvel[int(joints[q, 1])]
        if adhesion[0].shape[0] > 0:
            apply_adhesion(adhesion[0], sensordata, contacts, adhesion[1], adhesion[2], adhesion[3], adhesion[4],
                           adhesion[5], t, h)
        if thermal[2].shape[0] > 0:
            apply_thermal(thermal[0], thermal[1], thermal[2], thermal[3], t + h)
        mj_step(m_addr, d_addr)
        if n > 1:  # positions as the small steps would have them (module doc)
            for q in range(joints.shape[0]):
                qpos[int(joints[q, 3])] -= (qvel[int(joints[q, 1])] - v_before[q]) * (0.5 * (h - dt))
        for w in range(n_fatal):
            if warnings[FATAL_WARNINGS[w]] != warnings_before[w]:
                # MuJoCo has reset the state: stop before anything of it is recorded.
                run.fail_index, run.fail_what = -1, FATAL_WARNINGS[w]
                run.fail_value = warnings[FATAL_WARNINGS[w]]
                run.status = MUJOCO_WARNING
                return MUJOCO_WARNING
        run.step = k + n
        if n > 1:
            run.large_steps += 1
        niter = 0
        for isl in range(solver_niter.shape[0]):
            if solver_niter[isl] > niter:
                niter = solver_niter[isl]
        if niter > run.max_solver_niter:
            run.max_solver_niter = niter
        if run.solver_cap > 0 and niter >= run.solver_cap:
            if run.solver_capped_steps == 0:
                run.first_capped_s = t
            run.solver_capped_steps += 1
        for s in range(n_sensors):
            read_force(sensors[s], sensordata, contacts)
        for c in range(n_contacts):
            f = update_monitor(contacts[c], sensordata, t)
            if f > 0.0:
                run.last_contact_step = k + n
            if not math.isfinite(f):
                run.fail_index, run.fail_what, run.fail_value = -1 - c, 3, f
                run.status = NON_FINITE
                return NON_FINITE
        if record:
            for col in range(1, n_cols):
                rows[row, col] = flats[col_src[col, 0]][col_src[col, 1]]
            row += 1
            run.rows = row
        mrows[mrow, 0] = t
        mrows[mrow, 1] = h
        for col in range(2, n_mcols):
            mrows[mrow, col] = flats[mcol_src[col, 0]][mcol_src[col, 1]]
        mrow += 1
        run.metric_rows = mrow
