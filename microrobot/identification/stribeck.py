"""The Stribeck curve from constant-velocity plateaus: F_c, F_s, v_s, sigma_2.

On a steady plateau at speed v the bristles have reached steady sliding and

    f_motor - load - f_r(x) - m*a = sign(v) * (F_c + (F_s - F_c) exp(-(v/v_s)^2)) + sigma_2 * v

Each one-direction stretch of the data is one plateau; its steady part (from 60 % of its duration
to 90 %: the loop's transient after a reversal has decayed to a few per cent) gives one point: v
and the mean a from least-squares fits through its positions (data.plateau_fit; no
differentiated encoder), the force as the mean of f_motor less the static load and the ripple
found before (ripple.py) at each row's position, less m*a (what the plateau still accelerated).
A stretch whose central-difference velocity strays more than data.STEADY_TOLERANCE from the
plateau's speed (a reversal, a stop) is no plateau and left out. The points of both directions
are fitted together with scipy's least_squares; the Jacobian's intervals use the points' scatter
about the curve (confidence.py).
"""
from __future__ import annotations

import dataclasses

import numpy as np
from scipy.optimize import least_squares

from microrobot.identification import confidence
from microrobot.identification.data import AxisData, DataError
from microrobot.identification.data import plateaus as steady_plateaus

MIN_POINTS = 6  # plateaus needed for the four parameters


@dataclasses.dataclass(frozen=True)
class StribeckFit:
    """The steady sliding friction found (units of the axis) with 95 % intervals, and its plateaus."""

    F_c: float  # N (N*m)
    F_s: float  # N (N*m)
    v_s: float  # m/s (rad/s)
    sigma_2: float  # N*s/m (N*m*s/rad)
    ci95: dict[str, tuple[float, float]]
    rms: float  # N (N*m): residual of the plateau forces
    v: np.ndarray  # plateau speeds
    f: np.ndarray  # plateau friction forces

    def force(self, v):
        """The steady sliding friction at speeds v."""
        return curve(np.asarray(v, dtype=float), self.F_c, self.F_s, self.v_s, self.sigma_2)


def curve(v, F_c, F_s, v_s, sigma_2):
    return np.sign(v) * (F_c + (F_s - F_c) * np.exp(-((v / v_s) ** 2))) + sigma_2 * v


def plateaus(data: list[AxisData], load: float, mass: float, ripple) -> tuple[np.ndarray, np.ndarray]:
    """(speed, friction force) of every steady plateau. ripple(x): the ripple force to take off."""
    vs, fs = [], []
    for d in data:
        for p in steady_plateaus(d.t, d.x):
            vs.append(p.v)
            fs.append(float(np.mean(d.f[p.rows] - load - ripple(d.x[p.rows]))) - mass * p.a)
    if len(vs) < MIN_POINTS:
        raise DataError(", ".join(d.source for d in data), f"stribeck: {len(vs)} steady constant-velocity plateaus: "
                        f"expected at least {MIN_POINTS} (the identify_stribeck experiment)")
    return np.asarray(vs), np.asarray(fs)


def initial(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """A start for the fit read off the points: the fast third's line gives F_c and sigma_2, the slowest
    point F_s, and v_s where the Stribeck excess has fallen to 1/e."""
    speed, force = np.abs(v), np.abs(f)
    order = np.argsort(speed)
    fast = order[-max(3, len(order) // 3):]
    sigma_2, F_c = np.polyfit(speed[fast], force[fast], 1)
    sigma_2, F_c = max(sigma_2, 0.0), max(F_c, 1e-12)
    excess = force - F_c - sigma_2 * speed
    F_s = max(F_c + excess[order[0]], 1.01 * F_c)
    below = order[excess[order] < (F_s - F_c) / np.e]
    v_s = float(speed[below[0]]) if len(below) else float(np.sqrt(speed.min() * speed.max()))
    return np.array([F_c, F_s, v_s, sigma_2])


def fit(data: list[AxisData], load: float, mass: float, ripple) -> StribeckFit:
    """F_c, F_s, v_s, sigma_2 from these Stribeck-experiment records (module doc)."""
    v, f = plateaus(data, load, mass, ripple)
    p0 = initial(v, f)
    scale = np.maximum(np.abs(p0), 1e-300)
    unit = float(np.max(np.abs(f)))  # residuals in units of the largest force: tolerances mean the same on any stage

    def residuals(p):
        return (curve(v, *(p * scale)) - f) / unit

    result = least_squares(residuals, p0 / scale, bounds=(np.r_[0.0, 0.0, 1e-6, 0.0], np.inf), method="trf",
                           x_scale="jac", xtol=1e-12, ftol=1e-12, gtol=1e-12)
    ci = confidence.intervals(result, scale)
    F_c, F_s, v_s, sigma_2 = result.x * scale
    names = ("F_c", "F_s", "v_s", "sigma_2")
    return StribeckFit(F_c=float(F_c), F_s=float(F_s), v_s=float(v_s), sigma_2=float(sigma_2),
                       ci95={n: tuple(ci[i]) for i, n in enumerate(names)},
                       rms=unit * float(np.sqrt(np.mean(result.fun ** 2))), v=v, f=f)
