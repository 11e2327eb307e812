"""Observation features shared by the environments (vectorised over (B, K observers, N))."""

from __future__ import annotations

import numpy as np

from skysep.conflicts.detection import Conflicts
from skysep.envs.core import Relative

NEIGHBOUR_FEATURES = ("right", "ahead", "v_right", "v_ahead", "in_conflict", "tcpa", "dcpa", "mask")
"""Per-neighbour features of the horizontal (UAV) layout."""
NEIGHBOUR_FEATURES_3D = ("right", "ahead", "v_right", "v_ahead", "dalt", "in_conflict", "tcpa", "dcpa", "t_in", "mask")
"""Per-neighbour features with altitude and time to LoS (en-route layout)."""


def pair_matrix(conflicts: Conflicts, shape: tuple[int, int], values: np.ndarray, fill: float) -> np.ndarray:
    """(B, N, N) symmetric matrix with ``values`` at each conflict pair and ``fill`` elsewhere."""
    B, n = shape
    m = np.full((B, n, n), fill, dtype=np.float64)
    m[conflicts.batch, conflicts.i, conflicts.j] = values
    m[conflicts.batch, conflicts.j, conflicts.i] = values
    return m


def neighbour_features(
    rel: Relative,
    conflicts: Conflicts,
    k: int,
    range_m: float,
    speed_ms: float,
    lookahead_s: float,
    rpz_m: float,
    candidates: np.ndarray | None = None,
    alt_range_m: float | None = None,
    cpa_side: bool = False,
) -> np.ndarray:
    """(B, K, F k) features of each observer's ``k`` nearest other active aircraft, in [-1, 1].

    Per neighbour (nearest first), :data:`NEIGHBOUR_FEATURES`: position right of and ahead of the
    observer / ``range_m``, relative velocity in the same frame / ``speed_ms``, in-conflict flag,
    t_cpa / look-ahead and d_cpa / R of the pair (0 and 1 when not in conflict), and a mask (1 = a
    real neighbour); missing neighbours are all zeros. With ``alt_range_m``,
    :data:`NEIGHBOUR_FEATURES_3D`: also the altitude difference / ``alt_range_m`` and t_in (start of
    the predicted LoS, 0 if already in it) / look-ahead (1 when not in conflict). ``candidates``
    (N,) bool limits the neighbours to a subset of the slots. ``cpa_side`` appends (before the
    mask) the side the neighbour passes on: the sign of the relative motion's turn sense,
    z of (r x v_r) with r, v_r the neighbour's position and velocity relative to the observer (+1:
    it passes counter-clockwise -- on the observer's left when it comes head-on -- the same sign
    for both of a pair), when in conflict, else 0. Features are clipped to [-1, 1].
    """
    B, K, n = rel.dx.shape
    valid = rel.valid if candidates is None else rel.valid & candidates[None, None, :]
    dist = np.where(valid, np.hypot(rel.dx, rel.dy), np.inf)
    kk = min(k, n - 1)
    order = np.argsort(dist, axis=2, kind="stable")[:, :, :kk]
    take = lambda a: np.take_along_axis(a, order, axis=2)  # noqa: E731
    ok = np.isfinite(take(dist))
    s, c = np.sin(rel.trk)[:, :, None], np.cos(rel.trk)[:, :, None]
    pm = lambda v, fill: pair_matrix(conflicts, (B, n), v, fill)[:, :K]  # noqa: E731
    cols = [
        take(rel.dx * c - rel.dy * s) / range_m,
        take(rel.dx * s + rel.dy * c) / range_m,
        take(rel.dvx * c - rel.dvy * s) / speed_ms,
        take(rel.dvx * s + rel.dvy * c) / speed_ms,
    ]
    if alt_range_m is not None:
        cols.append(take(rel.dalt) / alt_range_m)
    cols += [take(pm(1.0, 0.0)), take(pm(conflicts.tcpa / lookahead_s, 0.0)), take(pm(conflicts.dcpa / rpz_m, 1.0))]
    if alt_range_m is not None:
        cols.append(take(pm(np.maximum(conflicts.t_in, 0.0) / lookahead_s, 1.0)))
    if cpa_side:
        cols.append(take(pm(1.0, 0.0) * np.sign(rel.dx * rel.dvy - rel.dy * rel.dvx)))
    cols.append(ok.astype(np.float64))
    feats = np.where(ok[..., None], np.clip(np.stack(cols, axis=-1), -1.0, 1.0), 0.0)
    out = np.zeros((B, K, k, len(cols)))
    out[:, :, :kk] = feats
    return out.reshape(B, K, k * len(cols))


def sensed_neighbour_features(
    rel: Relative,
    conflicts: Conflicts,
    offset: np.ndarray,
    k: int,
    sensing_m: float,
    speed_ms: float,
    horizon_s: float,
) -> np.ndarray:
    """(B, K, F k) features of each observer's ``k`` nearest other active aircraft within
    ``sensing_m`` (horizontally), in [-1, 1]: what it could know from its own navigation and their
    broadcast state and route, nothing of the scenario.

    Per neighbour (nearest first; missing ones all zeros), in the order of
    ``skysep.envs.uav_compound.GRAPH_NEIGHBOUR_FEATURES``: position right of and ahead of the
    observer / ``sensing_m``; relative velocity in that frame / ``speed_ms``; the closest approach
    under the present velocities within ``horizon_s`` -- time / ``horizon_s`` (0 when they already
    diverge) and distance / ``sensing_m``; the look-ahead's conflict flag (``conflicts``); the side
    it passes on (the sign of z of r x v_r, as :func:`neighbour_features`'s ``cpa_side``, here for
    every sensed neighbour); the sine and cosine of its own track off its reference (``offset``
    (B, N) [rad]: is it deviating, and which way will it come back); and a mask (1 = a neighbour).
    """
    B, K, n = rel.dx.shape
    dist = np.hypot(rel.dx, rel.dy)
    dist = np.where(rel.valid & (dist <= sensing_m), dist, np.inf)
    kk = min(k, n - 1)
    order = np.argsort(dist, axis=2, kind="stable")[:, :, :kk]
    take = lambda a: np.take_along_axis(np.broadcast_to(a, (B, K, n)), order, axis=2)  # noqa: E731
    ok = np.isfinite(take(dist))
    s, c = np.sin(rel.trk)[:, :, None], np.cos(rel.trk)[:, :, None]
    v2 = rel.dvx**2 + rel.dvy**2
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(v2 > 0, -(rel.dx * rel.dvx + rel.dy * rel.dvy) / v2, 0.0)
    t = np.clip(t, 0.0, horizon_s)
    dcpa = np.hypot(rel.dx + rel.dvx * t, rel.dy + rel.dvy * t)
    conf = pair_matrix(conflicts, (B, n), 1.0, 0.0)[:, :K]
    cols = [
        take(rel.dx * c - rel.dy * s) / sensing_m,
        take(rel.dx * s + rel.dy * c) / sensing_m,
        take(rel.dvx * c - rel.dvy * s) / speed_ms,
        take(rel.dvx * s + rel.dvy * c) / speed_ms,
        take(t) / horizon_s,
        take(dcpa) / sensing_m,
        take(conf),
        take(np.sign(rel.dx * rel.dvy - rel.dy * rel.dvx)),
        take(np.sin(offset)[:, None, :]),
        take(np.cos(offset)[:, None, :]),
        ok.astype(np.float64),
    ]
    feats = np.where(ok[..., None], np.clip(np.stack(cols, axis=-1), -1.0, 1.0), 0.0)
    out = np.zeros((B, K, k, len(cols)))
    out[:, :, :kk] = feats
    return out.reshape(B, K, k * len(cols))
