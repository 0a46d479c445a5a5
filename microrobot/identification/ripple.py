"""The force ripple from a slow constant-velocity run over several magnet pitches.

On a steady stretch at speed v (above the Stribeck region) the motor force is a constant
friction level plus the ripple,

    f_motor - load = F(v) + A_r1 sin(omega x) + A_r2 cos(omega x)      [N; N*m on a rotary stage]

Each stretch's steady rows (from where its velocity has settled to SETTLED, data.settled_part, and
not before a tenth of the stretch) are averaged in BINS_PER_STRETCH consecutive groups (their
mean position and force), which leaves the controller's chatter and the current noise out and makes
the residuals close to independent. omega is found first on a grid (for each omega the rest is
linear: a level per stretch and the two amplitudes), from one period over the stroke to a quarter
of the bins' Nyquist limit; then all of it is refined with scipy's least_squares. A stroke shorter
than MIN_PERIODS of the layout's omega (a Z stage with a few millimetres of free travel) cannot
tell omega: it is then held at the layout's value (the magnet pitch is a datasheet number) and
only the amplitudes and levels are fitted.
"""
from __future__ import annotations

import dataclasses

import numpy as np
from scipy.optimize import least_squares

from microrobot.identification import confidence
from microrobot.identification.data import AxisData, DataError, settled_part, steady_part, stretches

BINS_PER_STRETCH = 300  # at most; at least 4 rows per bin
MIN_BINS = 20  # per stretch
GRID_POINTS = 4000
MIN_PERIODS = 1.5  # periods of the layout's omega the stroke must cover to fit omega
SETTLED = 0.005  # relative velocity error from which on a stretch counts as settled


@dataclasses.dataclass(frozen=True)
class RippleFit:
    """The ripple found (units of the axis) with 95 % intervals, and the binned data behind it."""

    A_r1: float  # N (N*m)
    A_r2: float  # N (N*m)
    omega: float  # rad/m (rad/rad)
    ci95: dict[str, tuple[float, float] | None]  # omega: None where it was held at the layout's
    rms: float  # N (N*m): residual of the binned forces
    x: np.ndarray  # bin positions
    f: np.ndarray  # bin forces less their stretch's friction level

    def force(self, x):
        """The fitted ripple at positions x."""
        return self.A_r1 * np.sin(self.omega * x) + self.A_r2 * np.cos(self.omega * x)


def binned(data: list[AxisData], load: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(x, f, stretch index) of every bin, and the longest stroke of a stretch."""
    xs, fs, idx, longest, used = [], [], [], 0.0, 0
    for d in data:
        for s in stretches(d.t, d.x):
            settled = settled_part(d.t, d.x, s, SETTLED)  # and not before a tenth of the stretch
            rows = slice(max(settled.start, steady_part(d.t, s, skip=0.1).start), settled.stop)
            bins = min(BINS_PER_STRETCH, (rows.stop - rows.start) // 4)
            if bins < MIN_BINS:
                continue
            edges = np.linspace(rows.start, rows.stop, bins + 1).astype(int)
            for a, b in zip(edges[:-1], edges[1:]):
                xs.append(d.x[a:b].mean())
                fs.append(d.f[a:b].mean() - load)
                idx.append(used)
            used += 1
            longest = max(longest, float(np.ptp(d.x[rows])))
    if not xs:
        raise DataError(", ".join(d.source for d in data), "ripple: expected a constant-velocity stretch of at "
                        f"least {4 * MIN_BINS} rows (the identify_ripple experiment)")
    return np.asarray(xs), np.asarray(fs), np.asarray(idx), longest


def _linear(x, f, idx, omega):
    k = idx.max() + 1
    A = np.column_stack([np.sin(omega * x), np.cos(omega * x)] + [(idx == i).astype(float) for i in range(k)])
    coef, *_ = np.linalg.lstsq(A, f, rcond=None)
    r = A @ coef - f
    return coef, float(r @ r)


def fit(data: list[AxisData], load: float, omega_layout: float) -> RippleFit:
    """The ripple of these ripple-experiment records (module doc). load: the static load [N];
    omega_layout: the layout's spatial frequency, held where the stroke is too short to find it."""
    x, f, idx, stroke = binned(data, load)
    k = idx.max() + 1
    unit = float(np.max(np.abs(f)))  # residuals in units of the largest force: tolerances mean the same on any stage
    if stroke * omega_layout / (2 * np.pi) < MIN_PERIODS:
        coef0, _ = _linear(x, f, idx, omega_layout)

        def residuals(p):
            return (p[0] * np.sin(omega_layout * x) + p[1] * np.cos(omega_layout * x) + p[2:][idx] - f) / unit

        result = least_squares(residuals, coef0, x_scale="jac", method="lm", xtol=1e-12, ftol=1e-12, gtol=1e-12)
        ci = confidence.intervals(result)
        a1, a2, w, levels = result.x[0], result.x[1], omega_layout, result.x[2:]
        ci95 = {"A_r1": tuple(ci[0]), "A_r2": tuple(ci[1]), "omega": None}
    else:
        bin_width = stroke / len(x) * k
        grid = np.geomspace(2 * np.pi / stroke, 0.25 * np.pi / bin_width, GRID_POINTS)
        rss = [_linear(x, f, idx, w)[1] for w in grid]
        omega0 = float(grid[int(np.argmin(rss))])
        coef0, _ = _linear(x, f, idx, omega0)

        def residuals(p):
            a1, a2, w = p[0], p[1], p[2]
            return (a1 * np.sin(w * x) + a2 * np.cos(w * x) + p[3:][idx] - f) / unit

        p0 = np.r_[coef0[:2], omega0, coef0[2:]]
        result = least_squares(residuals, p0, x_scale="jac", method="lm", xtol=1e-12, ftol=1e-12, gtol=1e-12)
        ci = confidence.intervals(result)
        a1, a2, w = result.x[:3]
        if w < 0:  # the same ripple written with a positive spatial frequency
            w, a1, ci = -w, -a1, ci.copy()
            ci[0], ci[2] = -ci[0][::-1], -ci[2][::-1]
        levels = result.x[3:]
        ci95 = {"A_r1": tuple(ci[0]), "A_r2": tuple(ci[1]), "omega": tuple(ci[2])}
    return RippleFit(A_r1=float(a1), A_r2=float(a2), omega=float(w), ci95=ci95,
                     rms=unit * float(np.sqrt(np.mean(result.fun ** 2))), x=x, f=f - levels[idx])
