"""Summary numbers of a run, accumulated online at the physics rate (SI units; memory flat in run length).

The kernel writes one metrics row per physics step (t, the step's length h,
and the few columns the run's control mode needs: `RunMetrics.columns`),
whatever `record.every_n_steps` is; the simulation feeds every chunk of them to
the accumulator of the scenario's control mode as it comes out of the kernel
(sim.Simulation.run_until), and nothing of them is kept. Decimating the time
series (`record.*`) therefore changes what is written, never a metric.
Averages and fractions are time-weighted by each step's h (with a fixed step
every row weighs the same); extremes are over every step. The "last step" below
is the start time of the run's last physics step, (n_steps - 1) * dt_s.

Open loop (per axis A; units follow the stage kind, m or rad), over the drive's full cycles:
  A.peak_abs_pos_m            max |x - x(0)|
  A.max_abs_vel_m_per_s       max |v|
  A.loop_area_last_cycle_j    closed integral of f_motor dx over the last full cycle
                              (energy the motor put in = friction losses) [J]
  A.drift_per_cycle_m         (mean x over the last cycle - mean x over the first) / (cycles - 1)
  A.stuck_fraction            fraction of the time with |v| < v_s (the axis's Stribeck velocity)
  A.mean_half_cycle_stroke_m  mean over half cycles of (max x - min x) within the half cycle
  peak_contact_force_n, drive_cycles
Force control (tip-wafer contact force from MuJoCo):
  first_contact_s, peak_force_n (largest within 50 ms of first contact), max_force_n,
  contact_losses, max_current_a (full-rate, from the kernel's monitors);
  settle_time_s (from then on within +-5 % of the desired force; None if never),
  steady_force_mean_n, steady_force_std_n (over the last 0.2 s before the last step).
  With a [force.profile] other than constant (control/force_profile.py; f_d(t) its reference, t0 its
  start), over the rows from t0 + profile.settle_s on (time-weighted):
  force_tracking_rms_error_n  sqrt(mean (f_contact - f_d)^2);
  for a sine, from the least-squares fit f_contact ~ c + a sin(w (t - t0)) + b cos(w (t - t0)) at the
  reference's w = 2 pi frequency_hz:
  force_tracking_gain         sqrt(a^2 + b^2) / amplitude_n;
  force_tracking_phase_rad    atan2(b, a): the contact force's phase relative to the reference
                              (negative: it lags).
Motion control (per axis, e1 = pos - pos_des, at the control samples: the reference
pos_des is the controller's, held between its samples, so between them e1 would carry
a sawtooth of up to speed * sample period that is no tracking error; the samples
are steps of fixed and adaptive stepping alike):
  A.max_abs_tracking_error_m, A.max_abs_tracking_error_late_m (from half the last
  step's time on), A.rms_tracking_error_m; max_current_a, max_force_n.
"""
from __future__ import annotations

import math

import numba
import numpy as np

from microrobot.control.force_profile import profile_values, start_time
from microrobot.schema.scenario import Scenario

# No np.dot here: it calls BLAS, whose threads on a loaded machine made a 32768-row chunk take ~250 ns
# per row instead of ~2 (elementwise products and sums stay in numpy's own loops).

SETTLE_BAND = 0.05  # settle_time_s: within +-5 % of the desired force from then on
STEADY_WINDOW_S = 0.2  # steady_force_*: statistics over the last 0.2 s
TIME, STEP = "t", "h"  # the first two columns of every metrics row: time and the step's length [s]


def _suffix(unit: str) -> tuple[str, str]:
    """Metric-name suffixes of a position and a velocity in `unit` (m or rad)."""
    return f"_{unit}", f"_{unit}_per_s"


def last_step_time(s: Scenario) -> float:
    """Start time of a complete run's last physics step [s]."""
    return (s.n_steps - 1) * s.dt_s


class _Moments:
    """Weight, weighted mean and weighted sum of squared deviations, merged chunk by chunk (Chan et
    al.): exact enough for a std 1e-4 of the mean, where a running sum of squares is not."""

    def __init__(self):
        self.w, self.mean, self.m2 = 0.0, 0.0, 0.0

    def add(self, x: np.ndarray, w: np.ndarray) -> None:
        if not len(x):
            return
        w_b = float(np.sum(w))
        mean_b = float(np.sum(w * x)) / w_b
        m2_b = float(np.sum(w * (x - mean_b) ** 2))
        total = self.w + w_b
        delta = mean_b - self.mean
        self.mean += delta * w_b / total
        self.m2 += m2_b + delta * delta * self.w * w_b / total
        self.w = total

    @property
    def std(self) -> float:
        return math.sqrt(self.m2 / self.w)


@numba.njit(cache=True)
def _open_loop_scan(t, h, x, v, f, period, v_s, x0):
    """One pass over a chunk of one axis's full-rate rows (open loop): max |x - x0|, max |v|, the time
    with |v| < v_s and in all, and per drive cycle met in the chunk (first cycle c0 on) sum h*x, sum h, the
    trapezoid integral of f dx over the pairs of rows within the cycle, its first and last (f, x); per
    half cycle (first h0) the min and max of x. Cycles and halves as floor(t/period + 1e-9) and
    floor(2t/period + 1e-9): t is non-decreasing."""
    n = t.shape[0]
    c0 = int(math.floor(t[0] / period + 1e-9))
    h0 = int(math.floor(2.0 * t[0] / period + 1e-9))
    nc = int(math.floor(t[n - 1] / period + 1e-9)) - c0 + 1
    nh = int(math.floor(2.0 * t[n - 1] / period + 1e-9)) - h0 + 1
    cyc = np.zeros((nc, 7))  # sum h*x, sum h, integral, f_first, x_first, f_last, x_last
    seen = np.zeros(nc, dtype=np.bool_)
    halves = np.empty((nh, 2))
    half_seen = np.zeros(nh, dtype=np.bool_)
    peak, vmax, stuck, total = 0.0, 0.0, 0.0, 0.0
    prev_c = -1
    for i in range(n):
        d = abs(x[i] - x0)
        if d > peak:
            peak = d
        av = abs(v[i])
        if av > vmax:
            vmax = av
        if av < v_s:
            stuck += h[i]
        total += h[i]  # summed as stuck is, so that a run stuck throughout has a fraction of exactly 1
        c = int(math.floor(t[i] / period + 1e-9)) - c0
        if not seen[c]:
            seen[c] = True
            cyc[c, 3], cyc[c, 4] = f[i], x[i]
        elif c == prev_c:
            cyc[c, 2] += 0.5 * (f[i] + f[i - 1]) * (x[i] - x[i - 1])
        cyc[c, 0] += h[i] * x[i]
        cyc[c, 1] += h[i]
        cyc[c, 5], cyc[c, 6] = f[i], x[i]
        prev_c = c
        k = int(math.floor(2.0 * t[i] / period + 1e-9)) - h0
        if not half_seen[k]:
            half_seen[k] = True
            halves[k, 0], halves[k, 1] = x[i], x[i]
        else:
            if x[i] < halves[k, 0]:
                halves[k, 0] = x[i]
            if x[i] > halves[k, 1]:
                halves[k, 1] = x[i]
    return peak, vmax, stuck, total, c0, cyc, seen, h0, halves, half_seen


class OpenLoopMetrics:
    """Open-loop drive metrics (module doc), per axis, over full drive cycles."""

    @staticmethod
    def columns(axes) -> list[str]:
        return ["f_contact"] + [f"{name}.{q}" for name, *_ in axes for q in ("pos", "vel", "f_motor")]

    def __init__(self, s: Scenario, columns: list[str], axes: list[tuple[str, str, float]]):
        """axes: (name, unit m or rad, Stribeck velocity v_s) per axis."""
        self.period = 1.0 / s.drive.frequency_hz
        col = {c: i for i, c in enumerate(columns)}
        self.t_col, self.h_col, self.f_col = col[TIME], col[STEP], col["f_contact"]
        self.axes = [(name, unit, v_s, col[f"{name}.pos"], col[f"{name}.vel"], col[f"{name}.f_motor"])
                     for name, unit, v_s in axes]
        n = len(axes)
        self.x0 = np.full(n, np.nan)
        self.peak = np.zeros(n)
        self.vmax = np.zeros(n)
        self.stuck = np.zeros(n)  # time with |v| < v_s [s]
        self.rows = 0
        self.time = 0.0  # total weight [s]
        self.t_end = None  # end of the latest row's step
        self.peak_contact = -np.inf
        self.prev = None  # the previous row's (cycle, f, x) per axis, for pairs across chunks
        # Per axis: {cycle: [sum h*x, sum h, integral, f_first, x_first, f_last, x_last]} for cycle 0 and
        # the latest two; per half cycle: [min x, max x] of the latest two; the older halves' stroke sum.
        self.cycles = [dict() for _ in axes]
        self.halves = [dict() for _ in axes]
        self.stroke_sum = np.zeros(n)
        self.stroke_n = np.zeros(n, dtype=np.int64)

    def add(self, rows: np.ndarray) -> None:
        if not len(rows):
            return
        t, h = rows[:, self.t_col], rows[:, self.h_col]
        self.t_end = float(t[-1] + h[-1])
        self.peak_contact = max(self.peak_contact, float(np.max(rows[:, self.f_col])))
        prev = []
        for a, (_, _, v_s, ci, vi, fi) in enumerate(self.axes):
            x, v, f = rows[:, ci], rows[:, vi], rows[:, fi]
            if self.rows == 0:
                self.x0[a] = x[0]
            peak, vmax, stuck, total, c0, cyc, seen, h0, halves, half_seen = _open_loop_scan(
                t, h, x, v, f, self.period, v_s, self.x0[a])
            self.peak[a] = max(self.peak[a], peak)
            self.vmax[a] = max(self.vmax[a], vmax)
            self.stuck[a] += stuck
            self._cycles(a, c0, cyc, seen, x, f)
            self._halves(a, h0, halves, half_seen)
            prev.append((int(c0 + np.flatnonzero(seen)[-1]), float(f[-1]), float(x[-1])))
        self.prev = prev
        self.rows += len(rows)
        self.time += total  # the same h for every axis

    def _cycles(self, a: int, c0: int, cyc: np.ndarray, seen: np.ndarray, x: np.ndarray, f: np.ndarray) -> None:
        stats = self.cycles[a]
        first = True
        for j in np.flatnonzero(seen):
            c = c0 + int(j)
            st = stats.get(c)
            if st is None:
                st = stats[c] = [0.0, 0.0, 0.0, float(cyc[j, 3]), float(cyc[j, 4]), 0.0, 0.0]
            st[0] += float(cyc[j, 0])
            st[1] += float(cyc[j, 1])
            st[2] += float(cyc[j, 2])  # the pairs within the cycle and the chunk
            if first and self.prev is not None and self.prev[a][0] == c:  # the pair across the chunks
                _, f0, x0 = self.prev[a]
                st[2] += 0.5 * (f0 + float(f[0])) * (float(x[0]) - x0)
            first = False
            st[5], st[6] = float(cyc[j, 5]), float(cyc[j, 6])
        latest = sorted(stats)[-2:]
        for c in list(stats):
            if c != 0 and c not in latest:
                del stats[c]

    def _halves(self, a: int, h0: int, halves: np.ndarray, half_seen: np.ndarray) -> None:
        hs = self.halves[a]
        for j in np.flatnonzero(half_seen):
            h = h0 + int(j)
            lo, hi = float(halves[j, 0]), float(halves[j, 1])
            if h in hs:
                hs[h] = [min(hs[h][0], lo), max(hs[h][1], hi)]
            else:
                hs[h] = [lo, hi]
        for h in sorted(hs)[:-2]:  # older halves are complete: their stroke goes to the sum
            lo, hi = hs.pop(h)
            self.stroke_sum[a] += hi - lo
            self.stroke_n[a] += 1

    def result(self) -> dict[str, float | None]:
        out: dict[str, float | None] = {}
        if not self.rows:
            return out
        full = int(math.floor(self.t_end / self.period + 1e-9))
        for a, (name, unit, *_rest) in enumerate(self.axes):
            pos, vel = _suffix(unit)
            out[f"{name}.peak_abs_pos{pos}"] = float(self.peak[a])
            out[f"{name}.max_abs_vel{vel}"] = float(self.vmax[a])
            out[f"{name}.stuck_fraction"] = self.stuck[a] / self.time
            st = self.cycles[a]
            last = st.get(full - 1)
            if full >= 1 and last is not None:
                _, _, integral, f_first, x_first, f_last, x_last = last
                out[f"{name}.loop_area_last_cycle_j"] = integral + 0.5 * (f_first + f_last) * (x_first - x_last)
            else:
                out[f"{name}.loop_area_last_cycle_j"] = None
            if full >= 2 and last is not None and 0 in st:
                out[f"{name}.drift_per_cycle{pos}"] = (last[0] / last[1] - st[0][0] / st[0][1]) / (full - 1)
            else:
                out[f"{name}.drift_per_cycle{pos}"] = None
            strokes, n = self.stroke_sum[a], int(self.stroke_n[a])
            for h, (lo, hi) in self.halves[a].items():
                if h < 2 * full:
                    strokes, n = strokes + (hi - lo), n + 1
            out[f"{name}.mean_half_cycle_stroke{pos}"] = float(strokes / n) if full >= 1 and n else None
        out["peak_contact_force_n"] = float(self.peak_contact)
        out["drive_cycles"] = float(full)
        return out


class ForceMetrics:
    """Force-control metrics (module doc)."""

    @staticmethod
    def columns(axes) -> list[str]:
        return ["f_contact"]

    def __init__(self, s: Scenario, columns: list[str]):
        col = {c: i for i, c in enumerate(columns)}
        self.t_col, self.h_col, self.f_col = col[TIME], col[STEP], col["f_contact"]
        self.f_d = s.force.desired_n
        self.window_start = last_step_time(s) - STEADY_WINDOW_S
        self.steady = _Moments()
        self.rows = 0
        self.first_t = None
        self.settle_t = None  # the end of the latest step outside the band
        self.ever_outside = False
        self.last_outside = False
        p = s.force.profile
        self.profile = None if p.kind == "constant" else p
        if self.profile is not None:
            self.t0 = start_time(p, s.force.start_s)
            self.track_start = self.t0 + p.settle_s
            self.force_start = s.force.start_s
            self.omega = 2.0 * math.pi * p.frequency_hz
            self.track_w, self.track_sq = 0.0, 0.0  # time in the window [s], integral of error^2 [N^2 s]
            self.normal = np.zeros((3, 3))  # sine fit: sum h g g^T and sum h g f_contact, g = (1, sin, cos)
            self.rhs = np.zeros(3)

    def _track(self, t: np.ndarray, h: np.ndarray, fc: np.ndarray) -> None:
        """The tracking sums over the rows in the window (module doc)."""
        on = t >= self.track_start
        if not on.any():
            return
        t, h, fc = t[on], h[on], fc[on]
        e = fc - profile_values(self.profile, self.f_d, self.force_start, t)
        self.track_w += float(np.sum(h))
        self.track_sq += float(np.sum(h * e * e))
        if self.profile.kind == "sine":
            ph = self.omega * (t - self.t0)
            g = (np.ones_like(t), np.sin(ph), np.cos(ph))
            for i in range(3):
                self.rhs[i] += float(np.sum(h * g[i] * fc))
                for j in range(3):
                    self.normal[i, j] += float(np.sum(h * g[i] * g[j]))

    def _tracking_result(self) -> dict[str, float | None]:
        out: dict[str, float | None] = {"force_tracking_rms_error_n": None}
        sine = self.profile.kind == "sine"
        if sine:
            out["force_tracking_gain"] = out["force_tracking_phase_rad"] = None
        if self.track_w <= 0:
            return out
        out["force_tracking_rms_error_n"] = math.sqrt(self.track_sq / self.track_w)
        if sine:
            _, a, b = np.linalg.solve(self.normal, self.rhs)
            out["force_tracking_gain"] = float(math.hypot(a, b) / self.profile.amplitude_n)
            out["force_tracking_phase_rad"] = float(math.atan2(b, a))
        return out

    def add(self, rows: np.ndarray) -> None:
        if not len(rows):
            return
        t, h, fc = rows[:, self.t_col], rows[:, self.h_col], rows[:, self.f_col]
        if self.profile is not None:
            self._track(t, h, fc)
        if self.first_t is None:
            self.first_t = float(t[0])
        outside = np.flatnonzero(np.abs(fc - self.f_d) > SETTLE_BAND * self.f_d)
        if len(outside):
            self.ever_outside = True
            last = int(outside[-1])
            self.last_outside = last == len(t) - 1
            self.settle_t = float(t[last] + h[last])
        else:
            self.last_outside = False
        steady = t >= self.window_start
        self.steady.add(fc[steady], h[steady])
        self.rows += len(rows)

    def result(self, stats: dict) -> dict[str, float | None]:
        out = {k: stats[k] for k in ("first_contact_s", "peak_force_n", "contact_losses", "max_current_a",
                                     "max_force_n")}
        if not self.rows or self.last_outside:
            out["settle_time_s"] = None
        else:
            out["settle_time_s"] = self.settle_t if self.ever_outside else self.first_t
        out["steady_force_mean_n"] = self.steady.mean if self.steady.w else None
        out["steady_force_std_n"] = self.steady.std if self.steady.w else None
        if self.profile is not None:
            out.update(self._tracking_result())
        return out


class MotionMetrics:
    """Motion-control metrics (module doc): tracking error e1 = pos - pos_des per axis."""

    @staticmethod
    def columns(axes) -> list[str]:
        return [f"{name}.{q}" for name, *_ in axes for q in ("pos", "pos_des")]

    def __init__(self, s: Scenario, columns: list[str], axes: list[tuple[str, str]]):
        col = {c: i for i, c in enumerate(columns)}
        self.t_col, self.h_col = col[TIME], col[STEP]
        self.dt, self.sps, self.period = s.dt_s, s.steps_per_sample, s.control.sample_period_s
        self.late_start = last_step_time(s) / 2
        self.axes = [(name, unit, col[f"{name}.pos"], col[f"{name}.pos_des"]) for name, unit in axes]
        n = len(axes)
        self.max_e = np.zeros(n)
        self.max_late = np.full(n, np.nan)
        self.sum_sq = np.zeros(n)  # integral of e^2 dt
        self.rows = 0
        self.time = 0.0

    def add(self, rows: np.ndarray) -> None:
        rows = rows[np.rint(rows[:, self.t_col] / self.dt).astype(np.int64) % self.sps == 0]  # the samples
        if not len(rows):
            return
        h = np.full(len(rows), self.period)
        late = rows[:, self.t_col] >= self.late_start
        any_late = bool(late[-1])  # t is increasing
        for a, (_, _, pi, di) in enumerate(self.axes):
            e = np.abs(rows[:, pi] - rows[:, di])
            self.max_e[a] = max(self.max_e[a], float(np.max(e)))
            if any_late:
                m = float(np.max(e[late]))
                self.max_late[a] = m if np.isnan(self.max_late[a]) else max(self.max_late[a], m)
            self.sum_sq[a] += float(np.sum(h * e * e))
        self.rows += len(rows)
        self.time += float(np.sum(h))

    def result(self, stats: dict) -> dict[str, float | None]:
        # A motion run should not touch anything: any contact force is a crash into the wafer.
        out: dict[str, float | None] = {"max_current_a": stats["max_current_a"], "max_force_n": stats["max_force_n"]}
        if not self.rows:
            return out
        for a, (name, unit, *_rest) in enumerate(self.axes):
            out[f"{name}.max_abs_tracking_error_{unit}"] = float(self.max_e[a])
            late = self.max_late[a]
            out[f"{name}.max_abs_tracking_error_late_{unit}"] = None if np.isnan(late) else float(late)
            out[f"{name}.rms_tracking_error_{unit}"] = math.sqrt(self.sum_sq[a] / self.time)
        return out


_KINDS = {"force": ForceMetrics, "motion": MotionMetrics, "open_loop": OpenLoopMetrics}


class RunMetrics:
    """The accumulator that fits the scenario's control mode."""

    @staticmethod
    def columns(s: Scenario, axes) -> list[str]:
        """The columns of the metrics rows a run of `s` needs: t, h, then the mode's (axes as below)."""
        return [TIME, STEP] + _KINDS[s.control.mode].columns(axes)

    def __init__(self, s: Scenario, columns: list[str], axes):
        """columns: those of the rows add() gets (they include `columns(s, axes)`); axes: (name, unit,
        Stribeck velocity v_s) per axis."""
        self.mode = s.control.mode
        if self.mode == "force":
            self.acc = ForceMetrics(s, columns)
        elif self.mode == "motion":
            self.acc = MotionMetrics(s, columns, [(n, u) for n, u, _ in axes])
        else:
            self.acc = OpenLoopMetrics(s, columns, axes)

    def add(self, rows: np.ndarray) -> None:
        self.acc.add(rows)

    def result(self, stats: dict) -> dict:
        if not self.acc.rows:
            return {}
        return self.acc.result() if self.mode == "open_loop" else self.acc.result(stats)
