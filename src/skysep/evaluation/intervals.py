r"""95 % confidence intervals of the benchmark's rates: Wilson's score interval for shares, a
seeded percentile bootstrap for per-episode means.

Wilson (1927), for k successes of n at :math:`z = \Phi^{-1}(0.975)`:

.. math::
    \frac{\hat p + z^2/2n \pm z\sqrt{\hat p(1-\hat p)/n + z^2/4n^2}}{1 + z^2/n},\quad \hat p = k/n

(it stays inside [0, 1] and is not degenerate at 0 or n successes, where a normal interval is).
Means of counts per episode (LoS, NMAC, LoS seconds) are skewed and often mostly zero, so their
interval is the 2.5 and 97.5 percentiles of ``n_boot`` bootstrap means (episodes resampled with
replacement, seeded: the same seed, the same interval).
"""

from __future__ import annotations

import math
from statistics import NormalDist

import numpy as np

Z95 = NormalDist().inv_cdf(0.975)  # the standard library's: no scipy.stats import (0.3 s) for a constant
"""The normal quantile of a two-sided 95 % interval (1.959964...)."""


def wilson(k: int | float, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson's score interval (lo, hi) of the share ``k / n``; (nan, nan) when n = 0."""
    if n <= 0:
        return math.nan, math.nan
    p = k / n
    z2n = z * z / n
    centre = (p + z2n / 2) / (1 + z2n)
    half = z / (1 + z2n) * np.sqrt(p * (1 - p) / n + z2n / (4 * n))
    lo = 0.0 if k <= 0 else max(0.0, centre - half)  # exactly 0 and 1 at the ends (not 1 - 1 ulp)
    hi = 1.0 if k >= n else min(1.0, centre + half)
    return float(lo), float(hi)


def bootstrap_mean(x, seed: int = 0, n_boot: int = 2000) -> tuple[float, float]:
    """Percentile bootstrap interval (lo, hi) of the mean of ``x``; (nan, nan) when empty."""
    x = np.asarray(x, dtype=np.float64)
    if x.size == 0:
        return math.nan, math.nan
    rng = np.random.default_rng(seed)
    means = np.empty(n_boot)
    chunk = max(1, 4_000_000 // x.size)  # resamples at a time: bounded memory for large sets
    for b in range(0, n_boot, chunk):
        m = min(chunk, n_boot - b)
        means[b : b + m] = x[rng.integers(0, x.size, (m, x.size))].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return float(lo), float(hi)
