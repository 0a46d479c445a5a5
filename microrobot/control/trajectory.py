"""Reference trajectories for free-space motion control: (x_d, xdot_d, xddot_d) at time t.

kinds:
  hold            x_d = start_m
  sine            x_d = start_m + amplitude_m * sin(2*pi*frequency_hz*t)
  point_to_point  from start_m to target_m with a trapezoidal velocity profile
                  (max_vel_m_per_s, max_acc_m_per_s2; a triangle when the move
                  is too short to reach max velocity)
"""
from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np

from microrobot.params import param

KINDS = ("hold", "sine", "point_to_point")
TP_KIND, TP_START, TP_AMPLITUDE, TP_FREQUENCY, TP_TARGET, TP_VMAX, TP_AMAX = range(7)
N_PARAMS = 7


@dataclasses.dataclass(frozen=True)
class TrajectoryParams:
    """Desired motion of a motion-controlled axis."""

    kind: str = param("hold", "-", "reference kind", choices=KINDS)
    start_m: float = param(0.0, "m", "start (and hold) position")
    amplitude_m: float = param(0.0, "m", "sine amplitude")
    frequency_hz: float = param(1.0, "Hz", "sine frequency", "positive")
    target_m: float = param(0.0, "m", "point-to-point target position")
    max_vel_m_per_s: float = param(0.1, "m/s", "point-to-point velocity limit", "positive")
    max_acc_m_per_s2: float = param(1.0, "m/s^2", "point-to-point acceleration limit", "positive")

    def packed(self) -> np.ndarray:
        return np.array([KINDS.index(self.kind), self.start_m, self.amplitude_m, self.frequency_hz,
                         self.target_m, self.max_vel_m_per_s, self.max_acc_m_per_s2])


@numba.njit(cache=True)
def reference(t: float, p: np.ndarray) -> tuple[float, float, float]:
    """(position [m], velocity [m/s], acceleration [m/s^2]) of the reference at time t."""
    kind = int(p[TP_KIND])
    x0 = p[TP_START]
    if kind == 1:
        w = 2.0 * math.pi * p[TP_FREQUENCY]
        a = p[TP_AMPLITUDE]
        return x0 + a * math.sin(w * t), a * w * math.cos(w * t), -a * w * w * math.sin(w * t)
    if kind == 2:
        dist = p[TP_TARGET] - x0
        sign = 1.0 if dist >= 0.0 else -1.0
        d = abs(dist)
        v_max, a_max = p[TP_VMAX], p[TP_AMAX]
        t_acc = v_max / a_max
        if a_max * t_acc * t_acc > d:  # triangle: never reaches v_max
            t_acc = math.sqrt(d / a_max)
            v_max = a_max * t_acc
        t_flat = (d - a_max * t_acc * t_acc) / v_max
        t_end = 2.0 * t_acc + t_flat
        if t <= 0.0:
            return x0, 0.0, 0.0
        if t < t_acc:
            return x0 + sign * 0.5 * a_max * t * t, sign * a_max * t, sign * a_max
        if t < t_acc + t_flat:
            return x0 + sign * (0.5 * a_max * t_acc * t_acc + v_max * (t - t_acc)), sign * v_max, 0.0
        if t < t_end:
            r = t_end - t
            return x0 + sign * (d - 0.5 * a_max * r * r), sign * a_max * r, -sign * a_max
        return x0 + dist, 0.0, 0.0
    return x0, 0.0, 0.0
