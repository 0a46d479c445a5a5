"""The bristles: sigma_0 and sigma_1 from small motions inside presliding (a time-domain fit).

Inside presliding the LuGre force is dynamic (its state z is the bristle deflection), so no
steady-state formula gives sigma_0 and sigma_1. The fit simulates the stage's own equation of
motion driven by the recorded motor force and compares the simulated position with the recorded
one:

    m * xdd = f_motor - load - f_f(z, v) - f_r(x),   f_f = sigma_0 z + sigma_1 zdot + sigma_2 v
    zdot = v - |v| / g(v) * z,   g(v) = (F_c + (F_s - F_c) exp(-(v/v_s)^2)) / sigma_0

with F_c, F_s, v_s, sigma_2 from the Stribeck stage, the ripple from the ripple stage, m and the
load from the layout (the moving mass and the static load of its compiled model). The motor force
is held between rows (a servo's zero-order hold); each row interval is integrated in sub-steps of
at most MAX_STEP_S the way the simulator steps (semi-implicit Euler, the bristle state advanced
exactly for the step's velocity: physics/lugre.py). Fitted: sigma_0, sigma_1, and two nuisances
of the record's start, the bristle deflection z0 and a position offset (an encoder reads the start
to within one count). The residuals are positions [m]; the intervals come from their Jacobian
(confidence.py).
"""
from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np
from scipy.optimize import least_squares

from microrobot.identification import confidence
from microrobot.identification.data import AxisData, velocity

MAX_STEP_S = 1e-5  # s: the integration sub-step (the simulator's time step)


@numba.njit(cache=True)
def simulate(t, f, x0, v0, z0, m, load, sigma_0, sigma_1, sigma_2, F_c, F_s, v_s, A_r1, A_r2, omega, out):
    """Positions at the rows' times t of the stage driven by motor force f (held over each interval)."""
    x, v, z = x0, v0, z0
    out[0] = x
    for k in range(t.shape[0] - 1):
        span = t[k + 1] - t[k]
        n = int(math.ceil(span / MAX_STEP_S - 1e-9))
        h = span / n
        for _ in range(n):
            r = v / v_s
            g = (F_c + (F_s - F_c) * math.exp(-r * r)) / sigma_0
            a = abs(v) / g
            f_f = sigma_0 * z + sigma_1 * (v - a * z) + sigma_2 * v
            f_r = A_r1 * math.sin(omega * x) + A_r2 * math.cos(omega * x)
            if a > 0.0:
                z_ss = g if v > 0.0 else -g
                z = z_ss + (z - z_ss) * math.exp(-a * h)
            v += h * (f[k] - load - f_f - f_r) / m
            x += h * v
        out[k + 1] = x
    return out


@dataclasses.dataclass(frozen=True)
class PreslidingFit:
    """The bristle stiffness and damping found (units of the axis) with 95 % intervals."""

    sigma_0: float  # N/m (N*m/rad)
    sigma_1: float  # N*s/m (N*m*s/rad)
    ci95: dict[str, tuple[float, float]]
    rms: float  # m (rad): residual of the positions
    t: np.ndarray  # the record fitted (the first one given)
    x: np.ndarray
    x_model: np.ndarray
    f: np.ndarray


def initial_stiffness(d: AxisData, mass: float) -> float:
    """A start for sigma_0: the force-displacement slope of the record, plus the inertia at its
    dominant frequency (m*omega^2), at least a tenth of the force over the stroke."""
    x, f = d.x - d.x.mean(), d.f - d.f.mean()
    k = float(np.dot(x, f) / np.dot(x, x))
    spectrum = np.abs(np.fft.rfft(x))
    freq = np.fft.rfftfreq(len(x), float(np.median(np.diff(d.t))))
    w = 2 * np.pi * freq[1 + int(np.argmax(spectrum[1:]))]
    return max(k + mass * w * w, 0.1 * float(np.ptp(d.f) / np.ptp(d.x)))


def fit(data: list[AxisData], mass: float, load: float, stribeck, ripple) -> PreslidingFit:
    """sigma_0, sigma_1 from presliding records (module doc). stribeck: (F_c, F_s, v_s, sigma_2);
    ripple: (A_r1, A_r2, omega)."""
    F_c, F_s, v_s, sigma_2 = stribeck
    A_r1, A_r2, omega = ripple
    records = [(d.t, d.f, d.x, float(velocity(d.t, d.x)[0]), np.empty_like(d.x)) for d in data]
    S0 = initial_stiffness(data[0], mass)
    S1 = 0.5 * math.sqrt(S0 * mass)  # a damping ratio of about a quarter
    Z, X = F_c / S0, 1e-6  # scales of the nuisances [m]
    unit = max(float(np.ptp(d.x)) for d in data)  # residuals in units of the stroke (tolerances mean the same anywhere)

    def residuals(p):
        out = []
        for i, (t, f, x, v0, buf) in enumerate(records):
            s0, s1 = p[0] * S0, p[1] * S1
            z0, dx = p[2 + 2 * i] * Z, p[3 + 2 * i] * X
            simulate(t, f, x[0] + dx, v0, z0, mass, load, s0, s1, sigma_2, F_c, F_s, v_s, A_r1, A_r2, omega, buf)
            out.append((buf - x) / unit)
        return np.concatenate(out)

    p0 = np.r_[1.0, 1.0, np.zeros(2 * len(records))]
    lower = np.r_[1e-3, 0.0, np.tile([-F_s / F_c, -np.inf], len(records))]
    upper = np.r_[np.inf, np.inf, np.tile([F_s / F_c, np.inf], len(records))]
    result = least_squares(residuals, p0, bounds=(lower, upper), method="trf", x_scale="jac", xtol=1e-10,
                           ftol=1e-12, gtol=1e-12)
    scale = np.r_[S0, S1, np.tile([Z, X], len(records))]
    ci = confidence.intervals(result, scale)
    t, f, x, _, buf = records[0]
    residuals(result.x)
    return PreslidingFit(sigma_0=float(result.x[0] * S0), sigma_1=float(result.x[1] * S1),
                         ci95={"sigma_0": tuple(ci[0]), "sigma_1": tuple(ci[1])},
                         rms=unit * float(np.sqrt(np.mean(result.fun ** 2))), t=t, x=x, x_model=buf.copy(), f=f)
