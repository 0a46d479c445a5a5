"""One scenario's plant, sensors, monitors and controllers as kernel records, advanced by the kernel.

`Simulation` turns a validated scenario and its compiled model into the
records kernel.run_until works on (schema/records.py generates their layouts from the
dataclasses), and offers the task layer (tasks/) what it may change between
events: an axis's mode and reference, a sensor's tare, the stop conditions.
It never imports Rerun and writes no files: the runner does that.
"""
from __future__ import annotations

import ctypes
import math

import mujoco
import numpy as np

from microrobot.kernel import columns as columns_mod
from microrobot.schema import records
from microrobot.control import registry as controllers
from microrobot.control.kind import AxisSetup
from microrobot.control.sliding_mode import MAX_COUPLED
from microrobot.design.tuning import needs_tuning, tuned
from microrobot.kernel.loop import (END, EVENT, JOINT_LIMIT, MAX_STOPS, MUJOCO_WARNING, NON_FINITE, ROWS_FULL, WHAT,
                               AxisRecord, RunRecord, StopRecord, run_until)
from microrobot.kernel.metrics import RunMetrics
from microrobot.plant.model import TIP_NORMAL_SENSOR, BuiltModel, build, satisfy_joint_equalities
from microrobot.physics import adhesion, monitors, thermal
from microrobot.physics.monitors import ContactMonitorRecord, summary
from microrobot.physics.sensors import CONTACT, SITE, SPRING, ForceSensorRecord, lateral_seed_state, quantize, seed_state
from microrobot.schema.scenario import Scenario
from microrobot.tasks.registry import task_kind

# How far a free body may go before it counts as having left the workspace [m], around the base.
WORKSPACE_MARGIN_M = 0.05
# Metrics rows (one per physics step) the kernel writes before they go to the metrics: ~1 ms of
# Python per call against the steps' ~0.1 s.
METRIC_ROWS = 32768
# Adaptive stepping (loop.py): the largest omega*H of a spring joint that is not at least critically
# damped, and of each axis's friction presliding mode, that a large step H may have.
STIFF_OMEGA_H = 0.2


# MuJoCo's warnings come here instead of stderr and MUJOCO_LOG.TXT in the user's directory (the
# handler is process-wide: it also sees the kernel's direct mj_step calls). The runner reports them.
MUJOCO_WARNINGS: list[str] = []


def _on_mujoco_warning(message: str) -> None:
    if len(MUJOCO_WARNINGS) < 1000:  # never raise here: an exception in the handler aborts the process
        MUJOCO_WARNINGS.append(message.strip())


mujoco.set_mju_user_warning(_on_mujoco_warning)


class SimulationError(RuntimeError):
    """The run went non-finite, hit a joint limit or MuJoCo flagged bad state."""

    def __init__(self, message: str, time_s: float):
        super().__init__(message)
        self.time_s = time_s


class Simulation:
    """The records of one run, and the kernel that advances them (see module doc)."""

    def __init__(self, scenario: Scenario, built: BuiltModel | None = None):
        s = scenario
        self.scenario = s
        kind = task_kind(s.task.kind)
        self.built = built if built is not None else build(s.layout, s.dt_s, extend=kind.model_hook(s),
                                                           thermal_drift=s.thermal.on)
        # Gains left to the tuner (control.tuning = "auto") are chosen from the compiled model; the run
        # and everything it writes use the tuned scenario.
        self.tuning = None
        if needs_tuning(s):
            s, self.tuning = tuned(s, self.built)
            self.scenario = s
        self.model = self.built.model
        self.data = mujoco.MjData(self.model)
        self.axis_names = self.built.axis_names
        force_axis = s.force_axis or (s.layout.force_axis() if kind.handles_parts else None)
        self.force_axis = self.axis_names.index(force_axis) if force_axis else None
        if s.control.mode == "force" and force_axis:
            check_force_range(s, self.built, force_axis)
        self.axes = records.array_of(AxisRecord, [self._axis(a) for a in self.built.axes])
        self.monitor_names = [name for name, _, _ in self.built.monitors]
        self.contacts = records.array_of(ContactMonitorRecord, [
            ContactMonitorRecord(adr=adr, num=num, gap_adr=self.built.tip_gap_adr if name == "tip_wafer" else -1)
            for name, adr, num in self.built.monitors])
        monitors.configure(self.contacts, self.model, self.monitor_names)  # slot size, frame: from each sensor
        # The tool kind's force sensors, in declaration order ("tool", then "grip": plant/tool_kinds.py).
        self.sensor_names = list(self.built.tool.sensors)
        sensors = [self._force_sensor(i, h) for i, h in enumerate(self.built.tool.sensors.values())]
        self.sensors = records.array_of(ForceSensorRecord, sensors)
        self.axes["control"]["force"]["sensor"] = self.sensor_names.index("tool")  # what force control reads
        self.adhesion_names, self.adhesion = self._adhesion_pairs()
        self.stops = np.zeros(MAX_STOPS, dtype=records.dtype_of(StopRecord))
        self._stop_list: list = []
        self._geom_bits: dict[int, tuple[int, int]] = {}
        self._before_reset: dict[str, dict] = {}  # monitor -> its statistics before its latest reset
        self.run = records.array_of(RunRecord, [RunRecord(
            end_step=s.n_steps, dt=s.dt_s, every_n=s.record.every_n_steps, steps_per_sample=s.steps_per_sample)])
        r = self.run[0]
        r["workspace_lo"] = [-0.5, -0.5, -WORKSPACE_MARGIN_M]
        r["workspace_hi"] = [0.5, 0.5, 0.5]
        closed_loop = s.control.mode != "open_loop"
        self.column_registry = columns_mod.for_run(
            [(a.name, a.kind.unit) for a in self.built.axes], closed_loop, self.force_axis,
            [(n, int(self.sensors[i]["source"])) for i, n in enumerate(self.sensor_names)], self.monitor_names,
            part_in_play=kind.handles_parts, adhesion=self.adhesion_names)  # the part's forces: only in play
        self.columns = [c.name for c in self.column_registry]  # the rows' columns, in order
        self.units = [c.unit for c in self.column_registry]
        self._col_src = columns_mod.sources(self.column_registry)
        # The metrics, fed at the physics rate from their own rows (t, h, then the columns they need).
        metric_axes = [(a.name, a.kind.unit, s.layout.axes[a.name].friction.v_s) for a in self.built.axes]
        self.metric_columns = RunMetrics.columns(s, metric_axes)
        self.metrics = RunMetrics(s, self.metric_columns, metric_axes)
        by_name = {c.name: c for c in self.column_registry}
        self._mcol_src = np.array([[-1, 0], [-1, 0]] + [[by_name[c].flat, by_name[c].index]
                                                        for c in self.metric_columns[2:]], dtype=np.int64)
        self._mrows = np.empty((METRIC_ROWS, len(self.metric_columns)))
        self._rows_written = 0
        flats = {"axes": self.axes, "sensors": self.sensors, "contacts": self.contacts, "adhesion": self.adhesion}
        self._flats = tuple(records.flat(flats[name]) for name in columns_mod.FLATS)  # the columns' `flat` order
        # qpos addresses recorded beside the rows for the recording's 3D scene: the free bodies'
        # (micro-parts, 7 each) and every joint that is no stage's (the flexures, the second finger),
        # so that the recorded tip is where MuJoCo had it, to the flexure's deflection.
        m = self.model
        axis_adr = {a.qpos_adr for a in self.built.axes}
        free = mujoco.mjtJoint.mjJNT_FREE
        self.free_qpos_adr = np.array(
            [int(m.jnt_qposadr[j]) + k for j in range(m.njnt) if m.jnt_type[j] == free for k in range(7)]
            + [int(m.jnt_qposadr[j]) for j in range(m.njnt)
               if m.jnt_type[j] != free and int(m.jnt_qposadr[j]) not in axis_adr], dtype=np.int64)
        self._no_free = np.zeros(0, dtype=np.int64)
        self._no_free_rows = np.zeros((1, 0))
        self.data.qpos[[a.qpos_adr for a in self.built.axes]] = [s.layout.axes[a.name].home for a in self.built.axes]
        satisfy_joint_equalities(self.model, self.data)  # geometric errors start on their polynomials
        mujoco.mj_forward(self.model, self.data)
        d = self.data
        self._mj = (d.qpos, d.qvel, d.ctrl, d.qfrc_applied, d.sensordata, d.warning.number, d.solver_niter)
        # mjData.solver_niter counts the main solver's iterations and the noslip solver's after it
        # (layout.parts.noslip_iterations): with noslip on, the cap is their sum (both at their caps).
        r["solver_cap"] = int(self.model.opt.iterations) + int(self.model.opt.noslip_iterations)
        self._stepping = self._stepping_arrays()
        self._adhesion_arrays = (self.adhesion, d.xfrc_applied, d.geom_xpos, d.geom_xmat,
                                 np.ascontiguousarray(self.model.geom_size), d.xipos)
        self._thermal_arrays = self._thermal()
        r["big"] = self.large_step_steps = self._large_step()
        r["settle_steps"] = int(math.ceil(s.stepping.settle_s / s.dt_s - 1e-9))
        r["min_gap_m"], r["settle_s"] = s.stepping.min_gap_m, s.stepping.settle_s

    # --- building the records ----------------------------------------------------------

    def _adhesion_pairs(self):
        """The pairs with adhesion laws on (layout.adhesion; physics/adhesion.py): names, kernel records."""
        lay, m = self.scenario.layout, self.model
        out = []
        for name, p in lay.adhesion.pairs().items():
            gap = normal = -1
            if adhesion.PAIRS[name][0] == adhesion.SPHERE:
                gap, normal = int(self.built.tip_gap_adr), int(m.sensor(TIP_NORMAL_SENSOR).adr[0])
            out.append((name, adhesion.pair_record(name, p, lay.adhesion, m, self.monitor_names,
                                                   lay.tool.tip_radius_m, gap, normal,
                                                   adhesion.pair_stiffness(name, lay))))
        return [n for n, _ in out], records.array_of(adhesion.AdhesionPairRecord, [r for _, r in out])

    def _thermal(self):
        """The kernel's thermal arrays (loop.run_until's `thermal`; physics/thermal.py): the distinct
        temperature histories, each thermal joint's alpha * L per history along its axis (summed over the
        members that follow it), the joints' equality ids, m.eq_data."""
        s, b = self.scenario, self.built
        if s.thermal.on and not b.thermal_joints:
            raise ValueError("a [thermal] history needs a model built with thermal_drift=True (plant/model.py)")
        # One row per distinct temperature history (members sharing the machine's share one: the kernel
        # evaluates each once a step), its joints' sum of alpha * L over the members that follow it.
        rows: dict[tuple, int] = {}
        coef_rows: list[np.ndarray] = []
        for member in thermal.MEMBERS:
            h = s.thermal.history(member)
            c = np.array([sum(s.layout.thermal.alpha(member) * L[axis] for m, m_side, L in b.thermal_loop
                              if m == member and m_side == side) for side, axis, _, _ in b.thermal_joints])
            if h.delta_t_k == 0.0 or not np.any(c != 0.0):
                continue
            key = (h.delta_t_k, h.start_s, h.ramp_s, h.time_constant_s)
            if key not in rows:
                rows[key] = len(rows)
                coef_rows.append(np.zeros(len(b.thermal_joints)))
            coef_rows[rows[key]] += c
        history = np.array(list(rows), dtype=np.float64).reshape(-1, 4)
        coef = np.zeros((len(b.thermal_joints), len(rows)))
        for r, c in enumerate(coef_rows):
            coef[:, r] = c
        eq_ids = np.array([e for _, _, e, _ in b.thermal_joints], dtype=np.int64)
        if b.thermal_joints:
            self.model.eq_data[eq_ids, 0] = 0.0  # a model another run has driven starts at home
            self._thermal_home = self._root_positions()
        return history, coef, eq_ids, self.model.eq_data

    def _root_positions(self) -> np.ndarray:
        """World positions of the tool and work chains' roots (the thermal bodies) in the current state [m]."""
        d = mujoco.MjData(self.model)
        d.qpos[:] = self.data.qpos
        mujoco.mj_kinematics(self.model, d)
        return np.array([d.xpos[self.built.thermal_bodies[0]], d.xpos[self.built.thermal_bodies[1]]])

    def thermal_stats(self) -> dict[str, float | str | None] | None:
        """Thermal drift (physics/thermal.py), None without a [thermal] history. The drift is prescribed
        (`model`: physics/thermal.py MODEL): the kernel translates the tool and work chains' roots rigidly by
        the sum of alpha * dT(t) * L over each chain's members. Reported is MuJoCo's result of it: the tip's
        drift against the wafer from MuJoCo's poses, the tool chain root's displacement minus the work chain
        root's since the start (every stage sits above these roots, so the stages' own motion is not in it),
        world x, y, z [m]; the machine's temperature change then; and, where every member follows the
        machine's history, the drift per kelvin of it (drift_per_k_*; else None)."""
        if not self.built.thermal_joints:
            return None
        s, t = self.scenario, self.time_s
        now = self._root_positions()
        drift = (now[0] - self._thermal_home[0]) - (now[1] - self._thermal_home[1])
        h = s.thermal
        out: dict[str, float | str | None] = {
            "model": thermal.MODEL,
            "delta_t_k": float(thermal.member_temperature(t, h.delta_t_k, h.start_s, h.ramp_s, h.time_constant_s))}
        for i, axis in enumerate("xyz"):
            out[f"tip_wafer_drift_{axis}_m"] = float(drift[i])
        whole = not h.members and out["delta_t_k"] != 0.0  # one history for every member: drift per kelvin
        for i, axis in enumerate("xyz"):
            out[f"drift_per_k_{axis}_m_per_k"] = float(drift[i]) / out["delta_t_k"] if whole else None
        return out

    def _axis(self, a) -> AxisRecord:
        s, st = self.scenario, self.scenario.layout.axes[a.name]
        scale, c = s.uncertainty.scale, s.control
        rec = AxisRecord(qpos_adr=a.qpos_adr, dof_adr=a.dof_adr, actuator=a.actuator, range_lo=a.range_lo,
                         range_hi=a.range_hi, friction=st.friction.scaled(scale), ripple=st.ripple.record(scale),
                         K_f=st.motor.K_f)
        sens = s.sensors.effective()
        rec.encoder.resolution = getattr(sens, a.kind.encoder_key) if a.kind.encoder_key else 0.0
        # The reading before the first sample: the encoder at home (the first sample reads the same).
        rec.encoder.x_m = quantize(st.home, rec.encoder.resolution)
        # Every controller kind fills its own records (control/registry.py KINDS).
        controllers.fill_axis(rec.control, AxisSetup(
            scenario=s, axis=a, stage=st, gains=c.gains_of(a.name), load=a.load if c.gravity_feedforward else 0.0,
            tool_sensor=list(self.built.tool.sensors).index("tool")))
        if c.tuning_of(a.name) == "auto":
            self._couple(rec.control.servo, a)
            rec.control.servo.velocity_lag_s = 0.5 * c.sample_period_s
        return rec

    def _couple(self, sv, a) -> None:
        """The stages whose reference acceleration axis `a`'s servo feeds forward through the joint-space
        inertia M_ij (a fine stage on a coarse one along the same direction; design/tuning.py)."""
        names = [b.name for b in self.built.axes]
        i, M = names.index(a.name), self.built.axis_inertia
        for j, b in enumerate(self.built.axes):
            if j == i or b.kind.fingers or a.kind.fingers:
                continue
            if abs(M[i, j]) > 1e-9 * math.sqrt(abs(M[i, i] * M[j, j])) and sv.n_coupled < MAX_COUPLED:
                sv.coupled_axis[sv.n_coupled], sv.coupled_mass[sv.n_coupled] = j, M[i, j]
                sv.n_coupled += 1

    def _force_sensor(self, index: int, h) -> ForceSensorRecord:
        """Force sensor `index`'s kernel record from its handle (plant/tool_kinds.py ForceSensorHandle)."""
        s = self.scenario
        sens = s.sensors.effective()
        rec = ForceSensorRecord(source=h.source, adr=h.adr, stiffness_n_per_m=h.stiffness_n_per_m,
                                damping_ns_per_m=h.damping_ns_per_m,
                                monitor=self.monitor_names.index(h.monitor) if h.monitor else 0,
                                noise_std_n=getattr(sens, f"{h.params}_noise_std_n"),
                                resolution_n=getattr(sens, f"{h.params}_resolution_n"),
                                rng=np.uint64(seed_state(sens.seed, index)),
                                lateral=h.lateral, lat_adr=h.lat_adr, lat_adr2=h.lat_adr2, lat_k1=h.lat_k1,
                                lat_k2=h.lat_k2, quat_adr=h.quat_adr,
                                lateral_noise_std_n=getattr(sens, f"{h.params}_lateral_noise_std_n", 0.0),
                                lateral_resolution_n=getattr(sens, f"{h.params}_lateral_resolution_n", 0.0),
                                rng_lateral=np.uint64(lateral_seed_state(sens.seed, index)))
        rec.axis, rec.lat1, rec.lat2 = np.array(h.axis), np.array(h.lat1), np.array(h.lat2)
        rec.frame_quat, rec.lat_reading = np.array(h.static_quat), np.array(h.static_lateral)
        if h.source == SITE:
            # Until the first step the register holds the reading with the robot held still,
            # so a tare at t = 0 removes the weight below the sensor.
            rec.reading = h.static_n
        return rec

    def _stepping_arrays(self):
        """What the kernel's adaptive stepping reads (kernel.run_until's `stepping`)."""
        m, d = self.model, self.data
        free, hinge, slide = (int(k) for k in (mujoco.mjtJoint.mjJNT_FREE, mujoco.mjtJoint.mjJNT_HINGE,
                                               mujoco.mjtJoint.mjJNT_SLIDE))
        joints, free_dofs, unbounded = [], [], False
        for j in range(m.njnt):
            adr, kind = int(m.jnt_dofadr[j]), int(m.jnt_type[j])
            if kind == free:
                free_dofs += range(adr, adr + 6)
            elif kind in (hinge, slide):
                joints.append((j, adr, 2.0 * m.stat.extent if kind == hinge else 0.0, int(m.jnt_qposadr[j])))
            else:  # a ball joint: no axis to bound its speed by (none in the layouts): no large steps
                unbounded = True
        tip = m.geom("tip").id
        in_pair = set(m.pair_geom1.tolist()) | set(m.pair_geom2.tolist())
        wafer = m.geom("wafer").id
        tool_root, work_root = int(m.body_rootid[m.geom_bodyid[tip]]), int(m.body_rootid[m.geom_bodyid[wafer]])
        tool, work = [], []
        for g in range(m.ngeom):
            if not (m.geom_contype[g] or m.geom_conaffinity[g] or g in in_pair):
                continue
            root = int(m.body_rootid[m.geom_bodyid[g]])
            if root == tool_root and g != tip:
                tool.append(g)
            elif root == work_root:
                work.append(g)
        self.stepping_bounded = tool_root != work_root and not unbounded  # else no bound: no large step
        # MuJoCo's timestep, as a one-element array the kernel writes (mjModel holds it at a fixed offset:
        # found by writing two values through the bindings).
        probe = np.frombuffer((ctypes.c_double * 512).from_address(m._address), dtype=np.float64)
        old, found = m.opt.timestep, None
        for value in (0.000123456789, 0.000987654321):
            m.opt.timestep = value
            hits = set(np.flatnonzero(probe == value).tolist())
            found = hits if found is None else found & hits
        m.opt.timestep = old
        if len(found) == 1:
            i = found.pop()
            timestep = np.frombuffer((ctypes.c_double * 1).from_address(m._address + 8 * i), dtype=np.float64)
        else:  # not where it was looked for (another MuJoCo build): fixed stepping, the timestep untouched
            timestep = np.array([self.scenario.dt_s])
            self.stepping_bounded = False
        return (timestep, np.array(joints, dtype=np.float64).reshape(-1, 4), np.array(free_dofs, dtype=np.int64),
                np.array(tool, dtype=np.int64), np.array(work, dtype=np.int64), d.geom_xpos, d.geom_xmat,
                np.ascontiguousarray(m.geom_aabb), np.asarray(self.built.approach, dtype=np.float64), d.xaxis,
                np.zeros(len(joints)))

    def _large_step(self) -> int:
        """Physics steps in a large step: stepping.dt_max_s / dt_s, reduced (to a divisor) until every
        stiff element is integrated accurately at it (loop.py); 1 with adaptive stepping off, in open
        loop (whose drive is evaluated every step), and where rows come more often than large steps
        could end (record.every_n_steps not a multiple of it: the run then steps exactly as with
        stepping.adaptive = false, which self.stepping_note says)."""
        s, m = self.scenario, self.model
        big = s.steps_per_large_step
        self.stepping_note = "fixed" if big <= 1 else "adaptive"
        if big <= 1 or not self.stepping_bounded or s.control.mode == "open_loop":
            if big > 1:
                self.stepping_note = "fixed: " + ("open loop (the drive is evaluated every step)"
                                                  if self.stepping_bounded else "no separation bound (layout) or timestep handle (MuJoCo build)")
            return 1
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, self.data, M)
        omegas = []
        for j in range(m.njnt):
            k, dof = float(m.jnt_stiffness[j]), int(m.jnt_dofadr[j])
            if k > 0.0 and M[dof, dof] > 0.0:
                omega = math.sqrt(k / M[dof, dof])
                if float(m.dof_damping[dof]) < 2.0 * M[dof, dof] * omega:  # under-damped: it rings
                    omegas.append(omega)
        for a in self.built.axes:
            omegas.append(math.sqrt(s.layout.axes[a.name].friction.sigma_0 / a.moving_mass))
        while big > 1 and max(omegas, default=0.0) * big * s.dt_s > STIFF_OMEGA_H:
            big = max(b for b in range(1, big) if big % b == 0)
        if big > 1 and s.record.every_n_steps % big:
            self.stepping_note = (f"fixed: record.every_n_steps = {s.record.every_n_steps} is not a multiple of the "
                                  f"large step's {big} steps (rows would fall inside it)")
            return 1
        if big > 1:
            self.stepping_note = f"adaptive: large step {big} x dt_s = {big * s.dt_s:g} s"
        return big

    @property
    def large_steps(self) -> int:
        """Large steps taken so far (adaptive stepping)."""
        return int(self.run[0]["large_steps"])

    # --- what the task layer may change between events ---------------------------------

    @property
    def time_s(self) -> float:
        return int(self.run[0]["step"]) * self.scenario.dt_s

    @property
    def step_index(self) -> int:
        return int(self.run[0]["step"])

    def axis(self, name: str):
        """The kernel record of axis `name` (a numpy record: fields by name)."""
        return self.axes[self.axis_names.index(name)]

    def set_mode(self, axis: str, mode: str) -> None:
        """Switch axis `axis` to controller `mode` (control/registry.py MODES) from the next step; what
        entering a mode does is its kind's on_enter (force control takes over from where the axis is)."""
        controllers.set_mode(self.axis(axis)["control"], mode)

    def set_force_law(self, axis: str, sensor: int, desired_n: float, direction: float) -> None:
        """What force control on `axis` regulates: force sensor `sensor` to desired_n [N], pressing
        when the axis moves towards `direction` (+1 or -1)."""
        f = self.axis(axis)["control"]["force"]
        f["sensor"], f["desired_n"], f["direction"] = sensor, desired_n, direction

    def position(self, axis: str) -> float:
        """True position of `axis` now [m or rad]."""
        return float(self.data.qpos[self.built.axis(axis).qpos_adr])

    def reset_monitor(self, name: str) -> None:
        """Restart contact monitor `name`'s statistics (per-phase peaks), keeping its configuration
        (monitors.CONFIG_FIELDS: addresses, slot layout, frame, the ratio histogram's arming). What it
        had seen is folded into the run's statistics first (monitor_stats_over_run)."""
        i = self.monitor_names.index(name)
        self._before_reset[name] = monitors.combine(self._before_reset.get(name), monitors.summary(self.contacts[i]))
        monitors.reset(self.contacts[i])

    def request_tare(self, sensor: int) -> None:
        """Zero force sensor `sensor` at the next control sample."""
        self.sensors[sensor]["tare_pending"] = 1

    def set_stops(self, stops: list) -> None:
        """The conditions that end the current phase (any of them): objects with kind (kernel.STOP_*),
        index, value, tol and reason (kernel/stop.py Stop; a STOP_TOOL_MOVED one also index2,
        axis_adr, axis_tol and anchor)."""
        if len(stops) > MAX_STOPS:
            raise ValueError(f"at most {MAX_STOPS} stop conditions")
        self._stop_list = list(stops)
        for i, c in enumerate(stops):
            rec = StopRecord(kind=c.kind, index=c.index, value=c.value, tol=c.tol)
            if getattr(c, "anchor", None) is not None:  # STOP_TOOL_MOVED (world/obstacles.py)
                rec.index2, rec.axis_adr, rec.axis_tol, rec.anchor = c.index2, c.axis_adr, c.axis_tol, c.anchor
            records.fill(self.stops[i], rec)
        self.run[0]["n_stops"] = len(stops)

    @property
    def fired_stop(self):
        """The stop condition that ended the latest run_until with EVENT."""
        return self._stop_list[int(self.run[0]["event"])]

    # --- advancing ----------------------------------------------------------------------

    def run_until(self, rows: np.ndarray, free_rows: np.ndarray | None = None, max_steps: int = 1_000_000) -> int:
        """Advance until a stop condition holds, `rows` is full, max_steps steps are taken or the run
        ends (kernel.run_until); returns the status. Rows written: self.rows_written.

        Raises SimulationError (after everything before the failing step is in `rows`) when the
        state goes non-finite, an axis reaches its end stop or MuJoCo flags bad state.
        """
        d = self.data
        # MuJoCo's reset after a bad state zeroes every counter and sets the one that fired to 1:
        # start from 0 so that a second instability is seen as a change too.
        d.warning.number[:] = 0
        free_adr = self.free_qpos_adr if free_rows is not None else self._no_free
        run, written, left = self.run[0], 0, max_steps
        while True:
            # A full metrics buffer goes to the metrics and the kernel goes on, the rows continuing
            # where they stopped: to the caller a call ends only as it always did.
            start = int(run["step"])
            status = run_until(self.model._address, d._address, self._mj,
                               (self.axes, self.sensors, self.contacts, self.stops, self.run),
                               (rows[written:], self._col_src, self._flats, free_adr,
                                free_rows[written:] if free_rows is not None else self._no_free_rows,
                                self._mrows, self._mcol_src), left, self._stepping, self._adhesion_arrays,
                               self._thermal_arrays)
            written += int(run["rows"])
            n_metric = int(run["metric_rows"])
            self.metrics.add(self._mrows[:n_metric])
            left -= int(run["step"]) - start
            if not (status == ROWS_FULL and n_metric == METRIC_ROWS):
                break
        self._rows_written = written
        self._stepping[0][0] = self.scenario.dt_s  # between calls MuJoCo's timestep is dt_s
        if status in (NON_FINITE, JOINT_LIMIT, MUJOCO_WARNING):
            raise SimulationError(self._describe(status), self.time_s)
        return status

    def load_kernel(self) -> None:
        """Compile the kernel, or load it from numba's cache, without taking a step (a few tenths of a
        second on the first call in a process; nothing afterwards)."""
        rows = np.empty((1, len(self.columns)))
        n_stops = int(self.run[0]["n_stops"])
        self.run[0]["n_stops"] = 0
        try:
            self.run_until(rows, None, 0)
        finally:
            self.run[0]["n_stops"] = n_stops

    @property
    def rows_written(self) -> int:
        """Rows the latest run_until wrote, from rows[0]."""
        return self._rows_written

    def rows_for(self, n_steps: int) -> int:
        """Rows that n_steps steps from the current step index will write."""
        return multiples_in(self.step_index, n_steps, self.scenario.record.every_n_steps)

    # --- results ------------------------------------------------------------------------

    def contact_stats(self) -> dict[str, float | None]:
        """The tip-wafer monitor's full-rate statistics and the largest current (metrics.json)."""
        out = summary(self.contacts[self.monitor_names.index("tip_wafer")])
        out["max_current_a"] = float(self.run[0]["max_abs_current_a"])
        return out

    def solver_stats(self) -> dict:
        """MuJoCo's constraint solver over the run (metrics.json `solver`): its iteration cap
        (m.opt.iterations, plus m.opt.noslip_iterations where the noslip solver is on: MuJoCo's count
        includes its sweeps), the most iterations of any step, and the steps that reached the cap (their
        solve stopped unconverged) with the first one's time; `warning` is a sentence where any did."""
        r = self.run[0]
        capped = int(r["solver_capped_steps"])
        out = {"iterations_cap": int(r["solver_cap"]), "max_iterations": int(r["max_solver_niter"]),
               "capped_steps": capped, "first_capped_s": float(r["first_capped_s"]) if capped else None,
               "warning": ""}
        if capped:
            what = "m.opt.iterations + noslip_iterations" if self.model.opt.noslip_iterations else "m.opt.iterations"
            out["warning"] = (f"MuJoCo's solver reached its iteration cap ({what} = {out['iterations_cap']}) "
                              f"in {capped} of {self.step_index} steps, first at t = {out['first_capped_s']:.6g} s: "
                              "those steps' constraint forces are unconverged")
        return out

    def monitor_stats(self) -> dict[str, dict[str, float | None]]:
        """Every contact monitor's full-rate statistics since its last reset, by name (metrics.json
        `contacts`: a part's monitors are reset as each part comes into play, so theirs are the last part's),
        with the adhesion laws' statistics of a pair that has them (over the whole run)."""
        out = {name: summary(self.contacts[i]) for i, name in enumerate(self.monitor_names)}
        for i, name in enumerate(self.adhesion_names):  # the adhesion laws' pairs (physics/adhesion.py)
            out.setdefault(name, {}).update(adhesion.summary(self.adhesion[i]))
        return out

    def monitor_stats_over_run(self) -> dict[str, dict[str, float | None]]:
        """Every contact monitor's statistics over the whole run, whatever resets the task made (metrics.json
        `contacts_over_run`; monitors.combine: the first contact, the largest forces and penetration, the
        losses summed, peak_force_n the largest of the peaks after each reset's first contact)."""
        return {name: monitors.combine(self._before_reset.get(name), summary(self.contacts[i]))
                for i, name in enumerate(self.monitor_names)}

    # --- runtime switches of the model (task layer) ---------------------------------------

    def set_equality(self, name: str, active: bool) -> None:
        """Turn equality constraint `name` on or off from the next step."""
        self.data.eq_active[self.model.equality(name).id] = active

    def set_geom_contact(self, name: str, enabled: bool) -> None:
        """Let geom `name` collide (its compiled contype/conaffinity) or not, from the next step."""
        g = self.model.geom(name).id
        if g not in self._geom_bits:
            self._geom_bits[g] = (int(self.model.geom_contype[g]), int(self.model.geom_conaffinity[g]))
        bits = self._geom_bits[g] if enabled else (0, 0)
        self.model.geom_contype[g], self.model.geom_conaffinity[g] = bits

    def set_noslip_iterations(self, n: int) -> None:
        """MuJoCo's noslip solver from the next step on (m.opt.noslip_iterations; 0: off), and the cap the
        kernel judges a step's solve by (the main solver's iterations and the noslip sweeps together)."""
        self.model.opt.noslip_iterations = n
        self.run[0]["solver_cap"] = int(self.model.opt.iterations) + n

    def set_pair_enabled(self, name: str, enabled: bool) -> None:
        """Let explicit contact pair `name` make contacts (as compiled) or not, from the next step."""
        p = self.model.pair(name).id
        if ("pair", p) not in self._geom_bits:
            self._geom_bits[("pair", p)] = float(self.model.pair_margin[p])
        # A pair only makes contacts closer than its margin: a hugely negative one makes none.
        self.model.pair_margin[p] = self._geom_bits[("pair", p)] if enabled else -1e9

    def set_gains(self, axis: str, **gains: float) -> None:
        """Change controller gains of `axis` by record field name (the controller kinds' tunable records:
        SlidingModeRecord, ForceLawRecord, ...; control/registry.py set_gains)."""
        controllers.set_gains(self.axis(axis)["control"], gains)

    def _dof_description(self, dof: int) -> str:
        """What MuJoCo's DOF index is in this model, with its state before the failing step."""
        m = self.model
        if not 0 <= dof < m.nv:
            return f"DOF {dof}"
        for j, a in enumerate(self.built.axes):
            if a.dof_adr == dof:
                o = self.axes[j]["out"]
                unit = a.kind.unit
                return (f"DOF {dof} = axis {a.name}, which had position {float(o['pos']):.6g} {unit} and velocity "
                        f"{float(o['vel']):.6g} {unit}/s before the step")
        body = int(m.jnt_bodyid[m.dof_jntid[dof]])  # (its state is gone: MuJoCo has reset it)
        return f"DOF {dof} of body {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, body) or body}"

    def _describe(self, status: int) -> str:
        r = self.run[0]
        index, what, value = int(r["fail_index"]), int(r["fail_what"]), float(r["fail_value"])
        t = self.time_s
        if status == MUJOCO_WARNING:
            name = mujoco.mjtWarning(what).name
            dof = int(self.data.warning.lastinfo[what])
            return (f"MuJoCo warning {name} at t = {t:.6g} s: {self._dof_description(dof)} (unstable: MuJoCo "
                    f"reset the state; nothing after this step was recorded)")
        where = f"axis {self.axis_names[index]}" if index >= 0 else "contact"
        if status == JOINT_LIMIT:
            a = self.built.axes[index]
            unit = a.kind.unit
            return (f"joint limit at t = {t:.6g} s: {where} position {value:.6g} {unit} "
                    f"reached its end stop (range [{a.range_lo:.6g}, {a.range_hi:.6g}] {unit})")
        return f"non-finite value at t = {t:.6g} s: {where} {WHAT[what]} = {value}"


def check_force_range(s: Scenario, built: BuiltModel, axis: str) -> None:
    """A desired force (or the largest of its profile) beyond what the force path can produce is refused
    before the run, naming the key and the largest possible value: the motor's K_f * current limit plus the
    static load it carries (the most the motor and the weight can press with together), and through a
    compliant gripper's flexure at most its stiffness times its travel (FLEXURE_RANGE_M). (A force given in
    uN as if in N, 50 for 50e-6, would otherwise press with the current at its limit.)"""
    from microrobot.plant.tool_kinds import FLEXURE_RANGE_M
    from microrobot.schema.params import ScenarioError

    f, p = s.force, s.force.profile
    peaks = [("force.desired_n", f.desired_n)]
    if p.kind == "ramp":
        peaks.append(("force.profile.to_n", p.to_n))
    elif p.kind == "steps":
        peaks += [("force.profile.forces_n", v) for v in p.forces_n]
    elif p.kind == "sine":
        peaks.append(("force.profile.amplitude_n", abs(f.desired_n) + abs(p.amplitude_n)))
    st = s.layout.axes[axis]
    motor = st.motor.K_f * st.motor.current_limit_a + abs(built.axis(axis).load)
    largest, why = motor, (f"axis {axis}'s motor: K_f {st.motor.K_f:g} N/A x current limit "
                           f"{st.motor.current_limit_a:g} A + the {abs(built.axis(axis).load):.4g} N it carries")
    tool = s.layout.tool
    if tool.kind == "gripper" and tool.stiffness_n_per_m > 0:
        path = tool.stiffness_n_per_m * FLEXURE_RANGE_M
        if path < largest:
            largest, why = path, (f"the gripper's flexure: {tool.stiffness_n_per_m:g} N/m x its "
                                  f"{FLEXURE_RANGE_M * 1e3:g} mm travel")
    for key, value in peaks:
        if abs(value) > largest:
            raise ScenarioError(f"scenario {s.name}", key, f"a force of at most {largest:.4g} N ({why}); "
                                "forces are in N (50 uN is 50e-6)", value)


def multiples_in(start: int, count: int, every: int) -> int:
    """How many of the integers start .. start+count-1 are multiples of `every`."""
    if count <= 0:
        return 0
    first = -(-start // every)
    last = (start + count - 1) // every
    return max(0, last - first + 1)


__all__ = ["Simulation", "SimulationError", "EVENT", "END", "CONTACT", "SPRING", "SITE"]
