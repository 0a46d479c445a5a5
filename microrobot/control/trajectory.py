"""Reference trajectories for motion control: (x_d, xdot_d, xddot_d) at time t, per axis.

An axis's reference (its ReferenceRecord, set by the task at phase boundaries) is:
  hold            x_d = start
  sine            x_d = start + amplitude * sin(2*pi*frequency*(t - t_start))
  ramp            x_d = x0 + rate*(t - t0) from t0 on (a guarded descent at constant speed)
  point-to-point  one rest-to-rest move along the quintic
                      x = x0 + (x1 - x0) * (10 r^3 - 15 r^4 + 6 r^5),  r = (t - t0)/T
                  whose duration T is the shortest that keeps |v| <= v_max,
                  |a| <= a_max and |jerk| <= j_max (peaks 1.875 D/T, 5.7735 D/T^2,
                  60 D/T^3 for a distance D). Smooth in acceleration, not time-optimal.
Multi-axis moves (`plan_move`) are synchronized: every axis of one move uses the
duration of the slowest, so the tool travels a straight line in joint space.
"""
from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np

HOLD, SINE, SEGMENT, RAMP = range(4)

# Peak |v|, |a|, |jerk| of the quintic for unit distance and unit duration.
_PEAK_V, _PEAK_A, _PEAK_J = 1.875, 5.773502691896258, 60.0


@dataclasses.dataclass
class ReferenceRecord:
    """One axis's motion reference (kernel record; units of the axis: m or rad)."""

    kind: int = HOLD
    start: float = 0.0  # hold position / sine centre
    amplitude: float = 0.0  # sine amplitude
    frequency_hz: float = 0.0  # sine frequency [Hz]
    t_start: float = 0.0  # sine phase origin [s]
    t0: float = 0.0  # segment start time [s]
    T: float = 0.0  # segment duration [s]
    x0: float = 0.0  # segment from
    x1: float = 0.0  # segment to
    rate: float = 0.0  # ramp speed [m/s or rad/s]


@dataclasses.dataclass(frozen=True)
class Segment:
    """A planned point-to-point move of one axis."""

    t0: float  # s
    T: float  # s
    x0: float
    x1: float


def move_duration(distance: float, v_max: float, a_max: float, j_max: float) -> float:
    """Shortest quintic duration [s] within the velocity, acceleration and jerk limits."""
    d = abs(distance)
    if d == 0.0:
        return 0.0
    return max(_PEAK_V * d / v_max, math.sqrt(_PEAK_A * d / a_max), (_PEAK_J * d / j_max) ** (1.0 / 3.0))


def plan_move(t0: float, here: np.ndarray, target: np.ndarray, limits: np.ndarray) -> list[Segment]:
    """One synchronized rest-to-rest move from `here` to `target` (NaN = stay) starting at t0.

    limits: (n_axes, 3) of v_max, a_max, j_max. Every axis gets the slowest axis's duration.
    """
    goal = np.where(np.isnan(target), here, target)
    T = max(move_duration(g - h, *lim) for g, h, lim in zip(goal, here, limits))
    return [Segment(t0=t0, T=T, x0=float(h), x1=float(g)) for h, g in zip(here, goal)]


def set_segment(r, seg: Segment) -> None:
    """Make reference record r follow a planned segment."""
    r["kind"], r["t0"], r["T"], r["x0"], r["x1"] = SEGMENT, seg.t0, seg.T, seg.x0, seg.x1


def set_ramp(r, t0: float, x0: float, rate: float) -> None:
    """Make reference record r a constant-speed ramp from x0 at time t0."""
    r["kind"], r["t0"], r["x0"], r["rate"] = RAMP, t0, x0, rate


def set_hold(r, x: float) -> None:
    """Make reference record r hold position x."""
    r["kind"], r["start"] = HOLD, x


@numba.njit(cache=True)
def reference(t: float, r) -> tuple[float, float, float]:
    """(position, velocity, acceleration) of reference record r at time t."""
    if r.kind == SINE:
        w = 2.0 * math.pi * r.frequency_hz
        a = r.amplitude
        tt = t - r.t_start
        return r.start + a * math.sin(w * tt), a * w * math.cos(w * tt), -a * w * w * math.sin(w * tt)
    if r.kind == SEGMENT:
        t0, T, x0, x1 = r.t0, r.T, r.x0, r.x1
        if t <= t0 or T <= 0.0:
            return (x0 if t <= t0 else x1), 0.0, 0.0
        if t >= t0 + T:
            return x1, 0.0, 0.0
        s = (t - t0) / T
        d = x1 - x0
        s2 = s * s
        pos = x0 + d * s2 * s * (10.0 - 15.0 * s + 6.0 * s2)
        vel = d / T * 30.0 * s2 * (1.0 - 2.0 * s + s2)
        acc = d / (T * T) * 60.0 * s * (1.0 - 3.0 * s + 2.0 * s2)
        return pos, vel, acc
    if r.kind == RAMP:
        return r.x0 + r.rate * (t - r.t0), r.rate, 0.0
    return r.start, 0.0, 0.0
