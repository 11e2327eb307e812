r"""Reward terms: small pure functions on (B, N) arrays, combined by weights in each env's config.

Multi-UAV (report §7, DGN), per agent i:

.. math::
    r_i = -w_1\,n^{conf}_i + w_2\,\rho(|\mu_i - \mu'_i|) - w_3\,\sigma(d^{cpa}_i / d_{thr}),\quad
    \rho(\delta) = \begin{cases} -\delta/90 & \delta < 90^\circ \\ -h & \text{else}\end{cases},\quad
    \sigma(x) = 1 - e^{1 - 1/\sqrt{x}}

with :math:`n^{conf}_i` the number of i's conflicts, :math:`\mu_i` its track and :math:`\mu'_i`
its original track (degrees), :math:`d^{cpa}_i` the CPA distance of its most severe conflict
(smallest d_cpa) and :math:`d_{thr}` the protected radius; :math:`\sigma = 0` without a conflict
(and at d_cpa = d_thr), 1 at d_cpa = 0. The team reward is the sum over agents.
"""

from __future__ import annotations

import numpy as np

from skysep.conflicts.detection import Conflicts


def conflict_count(adjacency: np.ndarray) -> np.ndarray:
    """(B, N) number of conflicts of each aircraft, from a (B, N, N) adjacency without self-loops."""
    return adjacency.sum(axis=2).astype(np.float64)


def most_severe_dcpa(conflicts: Conflicts, shape: tuple[int, int]) -> np.ndarray:
    """(B, N) smallest predicted d_cpa [m] over each aircraft's conflicts (inf where none)."""
    out = np.full(shape[0] * shape[1], np.inf)
    n = shape[1]
    np.minimum.at(out, conflicts.batch * n + conflicts.i, conflicts.dcpa)
    np.minimum.at(out, conflicts.batch * n + conflicts.j, conflicts.dcpa)
    return out.reshape(shape)


def heading_deviation_deg(trk: np.ndarray, trk_nominal: np.ndarray) -> np.ndarray:
    """|mu - mu'| in degrees, the short way round, in [0, 180]."""
    d = np.mod(trk - trk_nominal + np.pi, 2 * np.pi) - np.pi
    return np.abs(np.degrees(d))


def heading_term(dev_deg: np.ndarray, heavy_penalty: float) -> np.ndarray:
    """rho: -dev/90 below 90 deg, ``-heavy_penalty`` at and beyond."""
    return np.where(dev_deg < 90.0, -dev_deg / 90.0, -heavy_penalty)


def severity_term(dcpa_m: np.ndarray, threshold_m: float) -> np.ndarray:
    """sigma(d_cpa / d_thr) = 1 - exp(1 - 1/sqrt(x)); 0 where there is no conflict (inf) or x >= 1."""
    x = np.clip(np.asarray(dcpa_m, dtype=np.float64) / threshold_m, 0.0, 1.0)
    with np.errstate(divide="ignore"):
        s = 1.0 - np.exp(1.0 - 1.0 / np.sqrt(x))
    return np.where(np.isfinite(dcpa_m), s, 0.0)
