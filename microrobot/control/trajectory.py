"""Reference trajectories for motion control: (x_d, xdot_d, xddot_d) at time t, per axis.

Every axis's reference is a table of segments, evaluated in the compiled loop:
  hold            x_d = start
  sine            x_d = start + amplitude * sin(2*pi*frequency*t)   (bench)
  point-to-point  rest-to-rest moves along the quintic
                      x = x0 + (x1 - x0) * (10 r^3 - 15 r^4 + 6 r^5),  r = (t - t0)/T
                  whose duration T is the shortest that keeps |v| <= v_max,
                  |a| <= a_max and |jerk| <= j_max (peaks 1.875 D/T, 5.7735 D/T^2,
                  60 D/T^3 for a distance D). Smooth in acceleration, not time-optimal.
Multi-axis moves (`plan_moves`) are synchronized: every axis of one move uses the
duration of the slowest, so the tool travels a straight line in joint space.
"""
from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np

from microrobot.params import param

KINDS = ("hold", "sine", "point_to_point")
KIND_HOLD, KIND_SINE, KIND_SEGMENTS = range(3)
# Per-axis reference row: kind, start, sine amplitude, sine frequency, number of segments.
TP_KIND, TP_START, TP_AMPLITUDE, TP_FREQUENCY, TP_NSEG = range(5)
N_PARAMS = 5
# Segment columns: start time [s], duration [s], from, to.
SEG_T0, SEG_T, SEG_X0, SEG_X1 = range(4)

# Peak |v|, |a|, |jerk| of the quintic for unit distance and unit duration.
_PEAK_V, _PEAK_A, _PEAK_J = 1.875, 5.773502691896258, 60.0


@dataclasses.dataclass(frozen=True)
class TrajectoryParams:
    """Desired motion of a motion-controlled bench axis."""

    kind: str = param("hold", "-", "reference kind", choices=KINDS)
    start_m: float = param(0.0, "m", "start (and hold) position")
    amplitude_m: float = param(0.0, "m", "sine amplitude")
    frequency_hz: float = param(1.0, "Hz", "sine frequency", "positive")
    target_m: float = param(0.0, "m", "point-to-point target position")
    max_vel_m_per_s: float = param(0.1, "m/s", "point-to-point velocity limit", "positive")
    max_acc_m_per_s2: float = param(1.0, "m/s^2", "point-to-point acceleration limit", "positive")
    max_jerk_m_per_s3: float = param(100.0, "m/s^3", "point-to-point jerk limit", "positive")


def move_duration(distance: float, v_max: float, a_max: float, j_max: float) -> float:
    """Shortest quintic duration [s] within the velocity, acceleration and jerk limits."""
    d = abs(distance)
    if d == 0.0:
        return 0.0
    return max(_PEAK_V * d / v_max, math.sqrt(_PEAK_A * d / a_max), (_PEAK_J * d / j_max) ** (1.0 / 3.0))


def plan_moves(start: np.ndarray, targets: list[np.ndarray], dwells: list[float], limits: np.ndarray,
               t_start: float = 0.0) -> tuple[np.ndarray, float]:
    """Synchronized rest-to-rest moves through `targets` (one array per move, NaN = stay).

    limits: (n_axes, 3) of v_max, a_max, j_max. Returns (segments (n_axes, n_moves, 4), end time [s]).
    """
    n_axes = len(start)
    segs = np.zeros((n_axes, max(1, len(targets)), 4))
    here = np.array(start, dtype=float)
    t = t_start
    for k, (target, dwell) in enumerate(zip(targets, dwells)):
        goal = np.where(np.isnan(target), here, target)
        T = max(move_duration(g - h, *lim) for g, h, lim in zip(goal, here, limits))
        segs[:, k, SEG_T0] = t
        segs[:, k, SEG_T] = T
        segs[:, k, SEG_X0] = here
        segs[:, k, SEG_X1] = goal
        here = goal
        t += T + dwell
    if not targets:
        segs[:, 0, SEG_T0], segs[:, 0, SEG_X0], segs[:, 0, SEG_X1] = t_start, here, here
    return segs, t


def bench_reference(p: TrajectoryParams) -> tuple[np.ndarray, np.ndarray]:
    """(reference row, segments (1, 4)) of one bench axis."""
    row = np.zeros(N_PARAMS)
    row[TP_START], row[TP_AMPLITUDE], row[TP_FREQUENCY] = p.start_m, p.amplitude_m, p.frequency_hz
    if p.kind == "sine":
        row[TP_KIND] = KIND_SINE
        segs = np.zeros((1, 4))
    elif p.kind == "point_to_point":
        row[TP_KIND], row[TP_NSEG] = KIND_SEGMENTS, 1
        limits = np.array([[p.max_vel_m_per_s, p.max_acc_m_per_s2, p.max_jerk_m_per_s3]])
        segs = plan_moves(np.array([p.start_m]), [np.array([p.target_m])], [0.0], limits)[0][0]
    else:
        row[TP_KIND] = KIND_HOLD
        segs = np.zeros((1, 4))
    return row, segs


@numba.njit(cache=True)
def reference(t: float, p: np.ndarray, segs: np.ndarray) -> tuple[float, float, float]:
    """(position, velocity, acceleration) of the reference at time t (SI, per axis units)."""
    kind = int(p[TP_KIND])
    if kind == KIND_SINE:
        w = 2.0 * math.pi * p[TP_FREQUENCY]
        a = p[TP_AMPLITUDE]
        return p[TP_START] + a * math.sin(w * t), a * w * math.cos(w * t), -a * w * w * math.sin(w * t)
    if kind == KIND_SEGMENTS:
        n = int(p[TP_NSEG])
        # The last segment that has started; before the first, its start point.
        k = 0
        while k + 1 < n and t >= segs[k + 1, SEG_T0]:
            k += 1
        t0, T, x0, x1 = segs[k, SEG_T0], segs[k, SEG_T], segs[k, SEG_X0], segs[k, SEG_X1]
        if t <= t0 or T <= 0.0:
            return (x0 if t <= t0 else x1), 0.0, 0.0
        if t >= t0 + T:
            return x1, 0.0, 0.0
        r = (t - t0) / T
        d = x1 - x0
        r2 = r * r
        pos = x0 + d * r2 * r * (10.0 - 15.0 * r + 6.0 * r2)
        vel = d / T * 30.0 * r2 * (1.0 - 2.0 * r + r2)
        acc = d / (T * T) * 60.0 * r * (1.0 - 3.0 * r + 2.0 * r2)
        return pos, vel, acc
    return p[TP_START], 0.0, 0.0
