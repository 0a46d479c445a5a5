"""Summary numbers of a run, computed from its recorded time series (SI units).

Open-loop metrics (per axis A, over the drive's full cycles):
  A.peak_abs_pos_m            max |x - x(0)|
  A.max_abs_vel_m_per_s       max |v|
  A.loop_area_last_cycle_j    closed integral of f_motor dx over the last full cycle
                              (energy the motor put in = friction losses) [J]
  A.drift_per_cycle_m         (mean x over the last cycle - mean x over the first) / (cycles - 1)
  A.stuck_fraction            fraction of samples with |v| < v_s (the axis's Stribeck velocity)
  A.mean_half_cycle_stroke_m  mean over half cycles of (max x - min x) within the half cycle
and for the contact: peak_contact_force_n.
"""
from __future__ import annotations

import math

import numpy as np

from microrobot.scenario import Scenario


def _closed_loop_integral(force: np.ndarray, pos: np.ndarray) -> float:
    """Trapezoidal closed integral of force d(pos), closing the path back to its start."""
    f = np.append(force, force[0])
    x = np.append(pos, pos[0])
    return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(x)))


def open_loop(scenario: Scenario, columns: list[str], rows: np.ndarray) -> dict[str, float | None]:
    """Metrics of an open-loop sine-drive run (see module doc). None where undefined."""
    col = {name: i for i, name in enumerate(columns)}
    t = rows[:, col["t"]]
    out: dict[str, float | None] = {}
    period = 1.0 / scenario.drive.frequency_hz
    # Cycle index of each sample; tiny tolerance so t = k*period lands in cycle k.
    cycle = np.floor(t / period + 1e-9).astype(np.int64)
    full_cycles = int(math.floor((t[-1] + scenario.dt_s * scenario.record.every_n_steps) / period + 1e-9)) if len(t) else 0
    half = np.floor(2.0 * t / period + 1e-9).astype(np.int64)
    for name, axis in scenario.axes.items():
        x = rows[:, col[f"{name}.pos"]]
        v = rows[:, col[f"{name}.vel"]]
        f_motor = rows[:, col[f"{name}.f_motor"]]
        out[f"{name}.peak_abs_pos_m"] = float(np.max(np.abs(x - x[0]))) if len(x) else None
        out[f"{name}.max_abs_vel_m_per_s"] = float(np.max(np.abs(v))) if len(v) else None
        out[f"{name}.stuck_fraction"] = float(np.mean(np.abs(v) < axis.friction.v_s)) if len(v) else None
        if full_cycles >= 1:
            last = cycle == full_cycles - 1
            out[f"{name}.loop_area_last_cycle_j"] = _closed_loop_integral(f_motor[last], x[last])
        else:
            out[f"{name}.loop_area_last_cycle_j"] = None
        if full_cycles >= 2:
            first_mean = float(np.mean(x[cycle == 0]))
            last_mean = float(np.mean(x[cycle == full_cycles - 1]))
            out[f"{name}.drift_per_cycle_m"] = (last_mean - first_mean) / (full_cycles - 1)
        else:
            out[f"{name}.drift_per_cycle_m"] = None
        n_half = 2 * full_cycles
        if n_half >= 1:
            strokes = [float(np.ptp(x[half == h])) for h in range(n_half) if np.any(half == h)]
            out[f"{name}.mean_half_cycle_stroke_m"] = float(np.mean(strokes))
        else:
            out[f"{name}.mean_half_cycle_stroke_m"] = None
    fc = rows[:, col["f_contact"]]
    out["peak_contact_force_n"] = float(np.max(fc)) if len(fc) else None
    out["drive_cycles"] = float(full_cycles)
    return out


SETTLE_BAND = 0.05  # settle_time_s: within +-5 % of the desired force from then on
STEADY_WINDOW_S = 0.2  # steady_force_*: statistics over the last 0.2 s


def force_control(scenario: Scenario, columns: list[str], rows: np.ndarray, stats: dict[str, float]) -> dict:
    """Metrics of a force-control run (true contact force from MuJoCo, SI units).

    first_contact_s, peak_force_n (largest force within 50 ms of first contact),
    max_force_n (largest of the whole run), contact_losses and max_current_a come
    from the loop's full-rate statistics;
    settle_time_s (first time after which the force stays within +-5 % of the
    desired force; None if it never does), steady_force_mean_n and
    steady_force_std_n (last 0.2 s) from the recorded rows.
    """
    col = {name: i for i, name in enumerate(columns)}
    t = rows[:, col["t"]]
    fc = rows[:, col["f_contact"]]
    f_d = scenario.force.desired_n
    out: dict[str, float | None] = {
        "first_contact_s": stats["first_contact_s"],
        "peak_force_n": stats["peak_force_n"],
        "contact_losses": stats["contact_losses"],
        "max_current_a": stats["max_current_a"],
        "max_force_n": stats["max_force_n"],
    }
    outside = np.abs(fc - f_d) > SETTLE_BAND * f_d
    if len(fc) and not outside[-1]:
        last_out = np.nonzero(outside)[0]
        out["settle_time_s"] = float(t[last_out[-1] + 1]) if len(last_out) else float(t[0])
    else:
        out["settle_time_s"] = None
    steady = t >= t[-1] - STEADY_WINDOW_S if len(t) else np.zeros(0, bool)
    out["steady_force_mean_n"] = float(np.mean(fc[steady])) if np.any(steady) else None
    out["steady_force_std_n"] = float(np.std(fc[steady])) if np.any(steady) else None
    return out


def motion_control(scenario: Scenario, columns: list[str], rows: np.ndarray, stats: dict[str, float]) -> dict:
    """Metrics of a motion-control run: tracking error e1 = pos - pos_des per axis (m; rad for theta)."""
    col = {name: i for i, name in enumerate(columns)}
    t = rows[:, col["t"]]
    # A motion run should not touch anything: any contact force is a crash into the wafer.
    out: dict[str, float | None] = {"max_current_a": stats["max_current_a"], "max_force_n": stats["max_force_n"]}
    for name in [c[: -len(".pos_des")] for c in columns if c.endswith(".pos_des")]:
        e1 = rows[:, col[f"{name}.pos"]] - rows[:, col[f"{name}.pos_des"]]
        late = t >= t[-1] / 2
        out[f"{name}.max_abs_tracking_error_m"] = float(np.max(np.abs(e1))) if len(e1) else None
        out[f"{name}.max_abs_tracking_error_late_m"] = float(np.max(np.abs(e1[late]))) if np.any(late) else None
        out[f"{name}.rms_tracking_error_m"] = float(np.sqrt(np.mean(e1**2))) if len(e1) else None
    return out


def summarize(scenario: Scenario, columns: list[str], rows: np.ndarray, stats: dict[str, float]) -> dict:
    """The metrics that fit the scenario's control mode."""
    if not len(rows):
        return {}
    if scenario.control.mode == "force":
        return force_control(scenario, columns, rows, stats)
    if scenario.control.mode == "motion":
        return motion_control(scenario, columns, rows, stats)
    return open_loop(scenario, columns, rows)
