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

En-route pair (report §7, MADDPG): :func:`enroute_terms`, ten terms, each <= 0, documented in
:mod:`skysep.envs.enroute_pair`. Each env's reward is :func:`total` of its terms, which it also
returns in ``infos["reward_terms"]``.
"""

from __future__ import annotations

import numpy as np

from skysep.conflicts.detection import Conflicts
from skysep.units import NM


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


def first_t_in(conflicts: Conflicts, shape: tuple[int, int]) -> np.ndarray:
    """(B, N) earliest predicted start of LoS [s] over each aircraft's conflicts (0 when already in
    LoS; inf where none)."""
    n = shape[1]
    out = np.full(shape[0] * n, np.inf)
    np.minimum.at(out, conflicts.batch * n + conflicts.i, np.maximum(conflicts.t_in, 0.0))
    np.minimum.at(out, conflicts.batch * n + conflicts.j, np.maximum(conflicts.t_in, 0.0))
    return out.reshape(shape)


def total(terms: dict[str, np.ndarray]) -> np.ndarray:
    """An env's reward: the sum of its weighted terms, in their order."""
    return sum(terms.values())


def uav_terms(cfg, n_conflicts: np.ndarray, dev_deg: np.ndarray, dcpa_m: np.ndarray) -> dict[str, np.ndarray]:
    """The multi-UAV reward's terms with ``cfg``'s weights (a ``UavCompoundConfig``): -w1 n_conf,
    w2 rho(dev), -w3 sigma(d_cpa / R)."""
    return {
        "conflicts": -cfg.w_conflicts * n_conflicts,
        "heading": cfg.w_heading * heading_term(dev_deg, cfg.heavy_penalty),
        "severity": -cfg.w_severity * severity_term(dcpa_m, cfg.minima.horizontal_m),
    }


def enroute_terms(
    cfg,
    n_conflicts,
    dcpa_m,
    t_in_s,
    los_s,
    cross_track_m,
    dev_deg,
    speed_change,
    extra_fuel_kg,
    nominal_fuel_flow,
    induced,
    strength,
    strength_nominal,
) -> dict[str, np.ndarray]:
    """The en-route pair reward's terms with ``cfg``'s weights (an ``EnroutePairConfig``), (B, 2)
    each: conflicts, severity of the most severe, urgency of the earliest (1 - t_in / look-ahead),
    the share of the interval in LoS, cross-track distance, heading deviation, speed change, extra
    fuel over the nominal fuel of the interval, induced conflicts and the strength increase."""
    span = max(-cfg.speed_min_frac, cfg.speed_max_frac)
    urgency = np.where(np.isfinite(t_in_s), 1.0 - np.clip(t_in_s / cfg.lookahead_s, 0.0, 1.0), 0.0)
    return {
        "conflicts": -cfg.w_conflicts * n_conflicts,
        "severity": -cfg.w_severity * severity_term(dcpa_m, cfg.rpz_nm * NM),
        "urgency": -cfg.w_urgency * urgency,
        "los": -cfg.w_los * los_s / cfg.decision_s,
        "track": -cfg.w_track * np.minimum(np.abs(cross_track_m) / (cfg.xtrack_norm_nm * NM), 1.0),
        "heading": cfg.w_heading * heading_term(dev_deg, cfg.heavy_penalty),
        "speed": -cfg.w_speed * np.abs(speed_change) / span,
        "fuel": -cfg.w_fuel * extra_fuel_kg / (nominal_fuel_flow * cfg.decision_s),
        "new_conflicts": -cfg.w_new_conflicts * induced,
        "complexity": -cfg.w_complexity * np.maximum(strength - strength_nominal, 0.0),
    }
