r"""Classical conflict resolution, the baselines every learned policy is compared against.

**MVP** -- the Modified Voltage Potential (Eby 1994; Hoekstra et al. 2002), BlueSky's working
default resolver. For each conflict of aircraft i with intruder j, with relative position
:math:`\mathbf d = \mathbf p_j - \mathbf p_i` and relative velocity
:math:`\mathbf u = \mathbf v_j - \mathbf v_i` on the plane, the predicted miss vector is
:math:`\mathbf m = \mathbf d + \mathbf u\,t_{cpa}` and the intrusion
:math:`\delta = f R - |\mathbf m|` (f = 1.05, BlueSky's ``resofach``). MVP moves i's velocity
directly away from the intruder's position at CPA, by just enough to clear the zone at CPA:

.. math::  \Delta\mathbf v_i = -\,c\,\frac{\delta}{\max(t_{cpa}, t_{min})}\,\frac{\mathbf m}{|\mathbf m|}

summed over i's conflicts; c = 1/2 when both aircraft resolve (cooperative, the default), 1 when
only one does. A head-on pair (|m| = 0) turns both right (m taken perpendicular to u). The new
velocity gives a target track and ground speed (:class:`~skysep.traffic.kinematics.Commands`);
each environment maps them onto its actions. Vectorised over the batch and the conflicts.
"""

from __future__ import annotations

import numpy as np

from skysep.conflicts.detection import Conflicts
from skysep.conflicts.pairs import THRESHOLD_TOL_M

RESO_FACTOR = 1.05
"""BlueSky's ``resofach``: resolve to 5 % beyond the protected radius."""


def mvp_velocity(
    x,
    y,
    vx,
    vy,
    conflicts: Conflicts,
    rpz_m: float,
    cooperative: bool = True,
    factor: float = RESO_FACTOR,
    t_min_s: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """New (vx, vy) [m/s] of every aircraft after MVP (see the module docstring).

    ``x, y, vx, vy``: (B, N) plane positions [m] and velocities [m/s] (east, north); ``conflicts``
    as from :func:`~skysep.conflicts.detection.detect` on the same (B, N) traffic.
    """
    B, n = x.shape
    b, i, j = conflicts.batch, conflicts.i, conflicts.j
    dx, dy = x[b, j] - x[b, i], y[b, j] - y[b, i]
    ux, uy = vx[b, j] - vx[b, i], vy[b, j] - vy[b, i]
    u2 = ux * ux + uy * uy
    tcpa = np.where(u2 > 0, -(dx * ux + dy * uy) / np.where(u2 > 0, u2, 1.0), 0.0)
    mx, my = dx + ux * tcpa, dy + uy * tcpa
    m = np.hypot(mx, my)
    head_on = m < 1e-6
    un = np.sqrt(np.where(u2 > 0, u2, 1.0))
    # head-on: the miss vector perpendicular to u such that -m points to i's right (and +m to j's)
    mx = np.where(head_on, uy / un, mx / np.where(head_on, 1.0, m))
    my = np.where(head_on, -ux / un, my / np.where(head_on, 1.0, m))
    intrusion = np.maximum(factor * rpz_m - m, 0.0)
    share = 0.5 if cooperative else 1.0
    k = share * intrusion / np.maximum(tcpa, t_min_s)
    dvx = np.zeros(B * n)
    dvy = np.zeros(B * n)
    # i moves away from j's CPA position (-m), j away from i's (+m)
    np.add.at(dvx, b * n + i, -k * mx)
    np.add.at(dvy, b * n + i, -k * my)
    np.add.at(dvx, b * n + j, k * mx)
    np.add.at(dvy, b * n + j, k * my)
    return vx + dvx.reshape(B, n), vy + dvy.reshape(B, n)


def vo_track(
    dx,
    dy,
    vx_j,
    vy_j,
    vx,
    vy,
    gs,
    trk_now,
    trk_pref,
    intruders,
    reciprocal,
    rpz_m: float,
    horizon_s: float,
    offsets_deg,
    factor: float = RESO_FACTOR,
    preferred: bool = True,
) -> np.ndarray:
    r"""The track of a velocity-obstacle resolution (Fiorini & Shiller 1998; reciprocal: van den
    Berg et al. 2008 -- the family of BlueSky's SSD resolver and of the UAV literature), for each
    of K observers among N aircraft, as (B, K) tracks [rad].

    Observer i keeps its speed ``gs`` and picks a track among ``trk_now`` + ``offsets_deg`` (and,
    with ``preferred``, its preferred track ``trk_pref`` clipped into their span). A candidate
    velocity v is blocked by intruder j when the relative motion
    :math:`\mathbf d + \mathbf u t`, :math:`\mathbf u = \mathbf v_j - \mathbf v'`, enters the disc of
    radius ``factor`` R within ``horizon_s`` (the truncated velocity obstacle; inside the disc now:
    blocked while closing), with :math:`\mathbf v' = \mathbf v` against a non-cooperative intruder
    and :math:`\mathbf v' = 2\mathbf v - \mathbf v_i` against a ``reciprocal`` one (the reciprocal
    velocity obstacle: each of the two takes half of the avoidance). The chosen track is the
    unblocked candidate nearest the preferred track (ties: to the right, the rules of the air); when
    every candidate is blocked, the one that penetrates the zone least at its closest point within
    the horizon (over all intruders), then the nearest. Exact for
    straight flight; one vectorised pass over (B, K, candidates, N).

    ``dx, dy`` (B, K, N): position of j relative to i [m] (east, north); ``vx_j, vy_j`` (B, K, N):
    j's velocity; ``vx, vy``, ``gs``, ``trk_now``, ``trk_pref`` (B, K): i's velocity, speed, track
    and preferred track; ``intruders`` (B, K, N) bool: the pairs that count (active, not i, within
    the vertical minimum over the horizon); ``reciprocal`` (B, K, N) bool: intruders that resolve too.
    """
    offsets = np.radians(np.asarray(offsets_deg, np.float64))
    cand = trk_now[..., None] + np.broadcast_to(offsets, trk_now.shape + offsets.shape)
    if preferred:  # the preferred track itself, where it lies within the offsets' span
        wrap = np.mod(trk_pref - trk_now + np.pi, 2 * np.pi) - np.pi
        cand = np.concatenate([cand, (trk_now + np.clip(wrap, offsets.min(), offsets.max()))[..., None]], axis=-1)
    cvx, cvy = gs[..., None] * np.sin(cand), gs[..., None] * np.cos(cand)
    rec = np.asarray(reciprocal, bool)[..., None, :]  # (B, K, 1, N)
    own_x = np.where(rec, 2 * cvx[..., None] - vx[..., None, None], cvx[..., None])
    own_y = np.where(rec, 2 * cvy[..., None] - vy[..., None, None], cvy[..., None])
    ux, uy = vx_j[..., None, :] - own_x, vy_j[..., None, :] - own_y  # (B, K, C, N)
    px, py = dx[..., None, :], dy[..., None, :]
    r = factor * rpz_m
    a = ux * ux + uy * uy
    b = px * ux + py * uy
    c = px * px + py * py - r * r
    disc = b * b - a * c
    closing = b < 0
    t_in = np.where(
        c <= 0,
        np.where(closing, 0.0, np.inf),
        np.where(
            closing & (disc > 0) & (a > 0), (-b - np.sqrt(np.maximum(disc, 0.0))) / np.where(a > 0, a, 1.0), np.inf
        ),
    )
    counts = np.asarray(intruders, bool)[..., None, :]
    blocked = (counts & (t_in <= horizon_s)).any(axis=-1)  # (B, K, C)
    # blocked everywhere: the least penetration of the zone at the closest point within the horizon
    t_cpa = np.clip(-b / np.where(a > 0, a, 1.0), 0.0, horizon_s)
    miss = np.where(counts, np.hypot(px + ux * t_cpa, py + uy * t_cpa), np.inf).min(axis=-1)
    dev = np.abs(np.mod(cand - trk_pref[..., None] + np.pi, 2 * np.pi) - np.pi)
    left = (np.mod(cand - trk_now[..., None] + np.pi, 2 * np.pi) - np.pi) < 0
    score = dev + 1e-6 * left + np.where(blocked, 10.0 + 1e3 * np.maximum(0.0, 1.0 - miss / r), 0.0)
    pick = np.argmin(score, axis=-1)
    return np.take_along_axis(cand, pick[..., None], axis=-1)[..., 0]


def vertical_overlap(dalt, dvs, hpz_m: float, horizon_s: float) -> np.ndarray:
    """True where an altitude difference ``dalt`` [m] changing at ``dvs`` [m/s] is within ±``hpz_m``
    at some time in [0, ``horizon_s``] (straight-line vertical motion), compared as detection
    compares: ``hpz_m - tol`` (adjacent flight levels, exactly H apart, never overlap)."""
    # the interval [dalt, dalt + dvs T] meets (-h, h): its centre within h plus its half width (the
    # test of detection's scalar pre-reject, conflicts.pairs.vertical_reject, here exact and on arrays)
    half = 0.5 * dvs * horizon_s
    return np.abs(dalt + half) < (hpz_m - THRESHOLD_TOL_M) + np.abs(half)
