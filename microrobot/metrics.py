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
