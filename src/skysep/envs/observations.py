"""Observation features shared by the environments (vectorised over (B, N))."""

from __future__ import annotations

import numpy as np

from skysep.conflicts.detection import Conflicts

NEIGHBOUR_FEATURES = ("right", "ahead", "v_right", "v_ahead", "in_conflict", "tcpa", "dcpa", "mask")


def pair_matrix(conflicts: Conflicts, shape: tuple[int, int], values: np.ndarray, fill: float) -> np.ndarray:
    """(B, N, N) symmetric matrix with ``values`` at each conflict pair and ``fill`` elsewhere."""
    B, n = shape
    m = np.full((B, n, n), fill, dtype=np.float64)
    m[conflicts.batch, conflicts.i, conflicts.j] = values
    m[conflicts.batch, conflicts.j, conflicts.i] = values
    return m


def neighbour_features(x, y, trk, gs, active, conflicts: Conflicts, k: int, range_m: float, speed_ms: float,
                       lookahead_s: float, rpz_m: float, candidates: np.ndarray | None = None) -> np.ndarray:
    """(B, N, 8k) features of each aircraft's ``k`` nearest other active aircraft, in [-1, 1].

    Per neighbour (nearest first): position right of and ahead of the aircraft / ``range_m``,
    relative velocity in the same frame / ``speed_ms``, in-conflict flag, t_cpa / look-ahead and
    d_cpa / R of the pair (0 and 1 when not in conflict), and a mask (1 = a real neighbour);
    missing neighbours are all zeros. ``candidates`` (N,) bool limits the neighbours to a subset.
    """
    B, n = x.shape
    dx = x[:, None, :] - x[:, :, None]  # (B, i, j): j relative to i
    dy = y[:, None, :] - y[:, :, None]
    vx, vy = gs * np.sin(trk), gs * np.cos(trk)
    dvx = vx[:, None, :] - vx[:, :, None]
    dvy = vy[:, None, :] - vy[:, :, None]
    s, c = np.sin(trk)[:, :, None], np.cos(trk)[:, :, None]
    valid = active[:, None, :] & active[:, :, None] & ~np.eye(n, dtype=bool)[None]
    if candidates is not None:
        valid &= candidates[None, None, :]
    dist = np.where(valid, np.hypot(dx, dy), np.inf)
    kk = min(k, n - 1)
    order = np.argsort(dist, axis=2, kind="stable")[:, :, :kk]
    take = lambda a: np.take_along_axis(a, order, axis=2)  # noqa: E731
    ok = np.isfinite(take(dist))
    in_conf = pair_matrix(conflicts, (B, n), 1.0, 0.0)
    tcpa = pair_matrix(conflicts, (B, n), conflicts.tcpa / lookahead_s, 0.0)
    dcpa = pair_matrix(conflicts, (B, n), conflicts.dcpa / rpz_m, 1.0)
    feats = np.stack([
        take(dx * c - dy * s) / range_m, take(dx * s + dy * c) / range_m,
        take(dvx * c - dvy * s) / speed_ms, take(dvx * s + dvy * c) / speed_ms,
        take(in_conf), take(tcpa), take(dcpa), ok.astype(np.float64),
    ], axis=-1)
    feats = np.where(ok[..., None], np.clip(feats, -1.0, 1.0), 0.0)
    out = np.zeros((B, n, k, len(NEIGHBOUR_FEATURES)))
    out[:, :, :kk] = feats
    return out.reshape(B, n, k * len(NEIGHBOUR_FEATURES))
