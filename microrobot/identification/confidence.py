"""95 % confidence intervals of a least-squares fit, from its Jacobian.

    cov = s^2 * (J^T J)^-1 * (1 + rho) / (1 - rho),    s^2 = sum(r^2) / (n - p)

J is the Jacobian of the residuals at the optimum (scipy.optimize.least_squares's, in the units of
the parameters), n residuals, p parameters, and the interval is p_hat +- t_{0.975, n-p} * sqrt(diag
cov). rho, the lag-1 autocorrelation of the residuals in the order given (clipped to [0, 0.99]),
widens the interval for residuals that are not independent (a time series whose noise is filtered
by the plant, a controller's chatter): (1 + rho) / (1 - rho) is the variance factor of the mean of
an AR(1) sequence. The intervals are those of this stage's parameters with the earlier stages'
results held fixed (their uncertainty is not carried over).
"""
from __future__ import annotations

import numpy as np
from scipy import stats


def intervals(result, scale: np.ndarray | None = None) -> np.ndarray:
    """(p, 2) lower and upper 95 % bounds for a least_squares result; `scale` multiplies the fitted
    variables into the parameters' units (the fit ran on x / scale)."""
    r, J, p_hat = np.asarray(result.fun), np.asarray(result.jac), np.asarray(result.x)
    n, p = J.shape
    scale = np.ones(p) if scale is None else np.asarray(scale, dtype=float)
    dof = max(n - p, 1)
    s2 = float(r @ r) / dof
    rho = 0.0
    if n > 2 and float(r @ r) > 0:
        rho = float(np.clip(np.dot(r[1:], r[:-1]) / float(r @ r), 0.0, 0.99))
    cov = s2 * np.linalg.pinv(J.T @ J) * (1.0 + rho) / (1.0 - rho)
    half = stats.t.ppf(0.975, dof) * np.sqrt(np.clip(np.diag(cov), 0.0, None)) * np.abs(scale)
    centre = p_hat * scale
    return np.column_stack([centre - half, centre + half])
