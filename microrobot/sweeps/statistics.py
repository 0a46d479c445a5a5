"""The statistics a sweep decides with: pass-rate intervals, paired comparisons, intervals of a mean,
multiple-testing corrections and rank correlations. Used by the report (`compare`) and by a sweep's
stop rule (stopping.py), so both answer a question the same way. Pure functions on arrays (SI in, SI
out); scipy does the distributions."""
from __future__ import annotations

import math

import numpy as np

Z95 = 1.959963984540054
PERMUTATIONS = 9999  # permutation test of Spearman's rho: p resolves 1e-4
PERMUTATION_SEED = 20261218  # the report is reproducible: the same permutations every time
MIN_PAIRS = 6  # fewer pairs than this: no Wilcoxon test (its smallest two-sided p at 5 pairs is 0.0625)


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """95 % Wilson score interval of a pass rate k/n."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def paired_wilcoxon(a, b) -> float | None:
    """Two-sided p of the Wilcoxon signed-rank test of the paired differences a - b (scipy's exact
    distribution up to 50 pairs without ties); None where it cannot be tested: fewer than MIN_PAIRS
    pairs, or every difference zero."""
    from scipy.stats import wilcoxon

    a, b = np.asarray(a, float), np.asarray(b, float)
    if len(a) < MIN_PAIRS or np.all(a == b):
        return None
    return float(wilcoxon(a, b).pvalue)


def paired_t(a, b) -> float | None:
    """Two-sided p of Student's paired t-test of a - b (scipy's ttest_rel): the differences taken as
    normal, so it decides from fewer pairs than the signed-rank test when they are consistent; None
    with fewer than 3 pairs or differences that do not spread (no variance to test against)."""
    from scipy.stats import ttest_rel

    a, b = np.asarray(a, float), np.asarray(b, float)
    d = a - b
    if len(d) < 3 or np.all(d == d[0]):
        return None
    return float(ttest_rel(a, b).pvalue)


def mean_half_width(x, alpha: float = 0.05) -> float:
    """Half-width of the two-sided (1 - alpha) Student-t confidence interval of the mean of x
    (infinite with fewer than two values)."""
    from scipy.stats import t

    x = np.asarray(x, float)
    if len(x) < 2:
        return math.inf
    return float(t.ppf(1.0 - alpha / 2.0, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x)))


def holm(p) -> np.ndarray:
    """Holm's step-down adjusted p-values (family-wise error rate across the tests)."""
    p = np.asarray(p, float)
    order = np.argsort(p)
    adj = np.empty_like(p)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, (len(p) - rank) * p[i])
        adj[i] = min(1.0, running)
    return adj


def spearman_permutation(X: np.ndarray, y: np.ndarray, n: int = PERMUTATIONS,
                         seed: int = PERMUTATION_SEED) -> tuple[np.ndarray, np.ndarray]:
    """Spearman's rho of each column of X with y, and its two-sided permutation p-value (y's ranks
    shuffled n times, the same shuffles for every column): p = (1 + #|rho*| >= |rho|) / (1 + n)."""
    from scipy.stats import rankdata

    rx = np.column_stack([rankdata(X[:, i]) for i in range(X.shape[1])])
    ry = rankdata(y)
    rx = (rx - rx.mean(0)) / np.where(rx.std(0) > 0, rx.std(0), 1.0)
    ry = (ry - ry.mean()) / (ry.std() or 1.0)
    rho = rx.T @ ry / len(y)
    rng = np.random.default_rng(seed)
    exceed = np.zeros(X.shape[1])
    for start in range(0, n, 1000):  # in chunks: memory flat in the number of cases
        perms = rng.permuted(np.tile(ry, (min(1000, n - start), 1)), axis=1)
        exceed += (np.abs(perms @ rx / len(y)) >= np.abs(rho) - 1e-12).sum(0)
    return rho, (1 + exceed) / (1 + n)
