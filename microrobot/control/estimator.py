"""High-gain trajectory estimator (Esfandiari-Khalil), the paper's Eq. 29.

    y1' = -b1/tau   * y1 + y2 + b1/tau   * x_d
    y2' = -b2/tau^2 * y1 + y3 + b2/tau^2 * x_d
    y3' = -b3/tau^3 * y1      + b3/tau^3 * x_d

y2 and y3 estimate xdot_d and xddot_d for the motion controller. The paper
gives no b1..b3 or tau. Default b = (3, 3, 1): s^3 + b1 s^2 + b2 s + b3 =
(s + 1)^3, all three estimator poles at -1/tau (no overshoot in the estimates).

Sampled implementation: the linear system is discretized exactly over the
sample period T with x_d held (zero-order hold), y[k+1] = Ad y[k] + Bd x_d[k].
Unlike forward Euler (unstable once T > ~tau), this is stable for every tau
and T, so any instability seen in a run is the loop's, not the integrator's.
The controller uses y[k] (inputs up to the previous sample) at sample k.
"""
from __future__ import annotations

import dataclasses

import numba
import numpy as np

from microrobot.schema.params import param


@dataclasses.dataclass(frozen=True)
class EstimatorParams:
    """High-gain trajectory estimator gains."""

    b1: float = param(3.0, "-", "estimator gain beta_1", "positive")
    b2: float = param(3.0, "-", "estimator gain beta_2", "positive")
    b3: float = param(1.0, "-", "estimator gain beta_3", "positive")
    tau: float = param(1e-3, "s", "estimator time scale (poles at -1/tau for the default b)", "positive")
    feedforward: bool = param(True, "-", "use the estimates xdot_d, xddot_d (false: set-point control)")


def continuous_matrices(p: EstimatorParams) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of y' = A y + B x_d."""
    t1, t2, t3 = p.b1 / p.tau, p.b2 / p.tau**2, p.b3 / p.tau**3
    A = np.array([[-t1, 1.0, 0.0], [-t2, 0.0, 1.0], [-t3, 0.0, 0.0]])
    B = np.array([t1, t2, t3])
    return A, B


def expm(M: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring with a Taylor series (small dense matrices)."""
    norm = np.max(np.sum(np.abs(M), axis=1))
    squarings = max(0, int(np.ceil(np.log2(norm / 0.25))) if norm > 0.25 else 0)
    A = M / (2.0**squarings)
    result = np.eye(M.shape[0])
    term = np.eye(M.shape[0])
    for k in range(1, 25):
        term = term @ A / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


def discretize(p: EstimatorParams, period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretization (Ad, Bd) over one sample period.

    Computed in the scaled states w = (y1, tau*y2, tau^2*y3), whose matrix has entries of
    order 1/tau only (y's has 1/tau^3), so the matrix exponential stays accurate for any T/tau.
    Raises ValueError if the result is not finite.
    """
    A, B = continuous_matrices(p)
    n = A.shape[0]
    D = np.diag([1.0, p.tau, p.tau**2])
    D_inv = np.diag([1.0, 1.0 / p.tau, 1.0 / p.tau**2])
    # expm of the augmented matrix [[A_w, B_w], [0, 0]] T gives Ad_w and Bd_w = int_0^T e^{A_w s} ds B_w.
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n] = D @ A @ D_inv * period_s
    aug[:n, n] = D @ B * period_s
    E = expm(aug)
    Ad = D_inv @ E[:n, :n] @ D
    Bd = D_inv @ E[:n, n]
    if not (np.all(np.isfinite(Ad)) and np.all(np.isfinite(Bd))):
        raise ValueError(f"estimator discretization not finite for tau = {p.tau:g} s, T = {period_s:g} s")
    return Ad, Bd


@numba.njit(cache=True, inline="always")
def estimator_update(y: np.ndarray, x_d: float, Ad: np.ndarray, Bd: np.ndarray) -> None:
    """y <- Ad y + Bd x_d, in place (y: the estimator state, length 3)."""
    y0 = Ad[0, 0] * y[0] + Ad[0, 1] * y[1] + Ad[0, 2] * y[2] + Bd[0] * x_d
    y1 = Ad[1, 0] * y[0] + Ad[1, 1] * y[1] + Ad[1, 2] * y[2] + Bd[1] * x_d
    y2 = Ad[2, 0] * y[0] + Ad[2, 1] * y[1] + Ad[2, 2] * y[2] + Bd[2] * x_d
    y[0] = y0
    y[1] = y1
    y[2] = y2
