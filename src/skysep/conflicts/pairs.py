"""The per-pair kernels every path shares, on named records.

The closest point of approach of one pair (:func:`pair_cpa`) is written once, scalar and
compiled: detection's pruned sweep calls it for each candidate and the environments' fused
decision kernel (:mod:`skysep.envs.core`) for each pair of a row, so both detect exactly as
:func:`skysep.conflicts.detection.detect` does (its numpy path is the same operations in the same
order: identical floats, tested). The kernels take two records instead of long argument lists:

* :class:`PairTraffic`: per-aircraft arrays on the pair's local flat earth -- ``px``/``py``
  (lon/lat [rad] when ``geodetic``, else x/y [m]), ``ch``/``sh`` (cos and sin of lat/2: the cos of
  a pair's mean latitude is ch_i ch_j - sh_i sh_j), ``vx``/``vy`` (east/north [m/s]), ``h`` [m]
  and ``vz`` [m/s];
* :class:`PairMinima`: the thresholds with the tolerance applied in one place, :func:`pair_minima`
  (``R`` exact for the entry/exit times, every decision on ``R - tol``, ``H - tol``, ``Rn - tol``,
  ``Hn - tol``: :data:`~skysep.conflicts.detection.THRESHOLD_TOL_M`).
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from skysep._jit import njit
from skysep.conflicts.minima import SeparationMinima
from skysep.units import EARTH_RADIUS_M, LENGTH_TOL_M

THRESHOLD_TOL_M = LENGTH_TOL_M
"""Every threshold is compared as ``R - tol``, ``H - tol`` (and the NMAC ones likewise) with
``tol = skysep.units.LENGTH_TOL_M`` (1 um): altitudes differing by exactly H (adjacent flight
levels) and positions exactly R apart are separated, whatever the rounding of their unit
conversion. The protected zone is the open cylinder of radius R and half height H; a conflict is
a visit to the cylinder of R - tol, H - tol within (0, T) (so a pair exactly R apart and moving
apart is none), its reported entry/exit times those of the exact R."""

PairTraffic = namedtuple("PairTraffic", "geodetic px py ch sh vx vy h vz")
"""Per-aircraft arrays of the pair kernels (the module docstring gives each field)."""

PairMinima = namedtuple("PairMinima", "R Rd H T Rn Hn")
"""Thresholds of the pair kernels [m, s]: ``R`` exact, ``Rd`` = R - tol, ``H`` = H - tol, ``T`` the
look-ahead, ``Rn`` and ``Hn`` the NMAC radius and half height less tol (:func:`pair_minima`)."""

PAIR_VALUES = ("tcpa", "dcpa", "t_in", "t_out", "los", "nmac")
"""What :func:`pair_cpa` writes per kept pair, in order (flags as 1.0 / 0.0)."""


def pair_minima(m: SeparationMinima) -> PairMinima:
    """The kernels' thresholds of ``m``, the tolerance applied to every decision threshold."""
    tol = THRESHOLD_TOL_M
    return PairMinima(
        float(m.horizontal_m),
        m.horizontal_m - tol,
        m.vertical_m - tol,
        float(m.lookahead_s),
        m.nmac_horizontal_m - tol,
        m.nmac_vertical_m - tol,
    )


def pair_template(n: int, agents: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(i, j), i < j, of one scenario of n slots; only pairs with one of the first ``agents`` slots
    (i < j, so i < agents) when given."""
    ti, tj = np.triu_indices(n, k=1)
    if agents is not None:
        mine = ti < agents
        ti, tj = ti[mine], tj[mine]
    return ti.astype(np.int64), tj.astype(np.int64)


@njit(nogil=True)
def vertical_reject(dh, dvz, H, T):
    """Exact vertical pre-reject: |dh + dvz t| < H for some t in [0, T] implies
    |dh + dvz T/2| < H + |dvz| T/2 (1 m slack against rounding)."""
    return abs(dh + dvz * (0.5 * T)) > H + abs(dvz) * (0.5 * T) + 1.0


@njit(nogil=True)
def geodetic_offset(tr, i, j):
    """(dlon, dx, dy) of aircraft j from i in the :class:`PairTraffic` ``tr``: the longitude
    difference wrapped to [-pi, pi] and the equirectangular offset at the pair's mean latitude [m]
    (detection's brute path, scalar; the environments' LoS sampling uses it too)."""
    px, py, ch, sh = tr.px, tr.py, tr.ch, tr.sh
    dlon = px[j] - px[i]
    if dlon > math.pi:
        dlon = dlon - 2.0 * math.pi
    elif dlon < -math.pi:
        dlon = dlon + 2.0 * math.pi
    return dlon, EARTH_RADIUS_M * dlon * (ch[i] * ch[j] - sh[i] * sh[j]), EARTH_RADIUS_M * (py[j] - py[i])


@njit(nogil=True)
def pair_cpa(tr, i, j, mn, out):
    """The pair (i, j) of the :class:`PairTraffic` ``tr`` under the :class:`PairMinima` ``mn``:
    the scalar twin of detection's numpy path (same operations in the same order -> identical
    floats). Writes :data:`PAIR_VALUES` (tcpa, dcpa, t_in, t_out, los, nmac; the flags as 1.0/0.0)
    into out[0:6]; returns True when the pair is kept (in conflict or in LoS).
    """
    px, py, ch, sh, vx, vy, h, vz = tr.px, tr.py, tr.ch, tr.sh, tr.vx, tr.vy, tr.h, tr.vz
    R, Rd, H, T = mn.R, mn.Rd, mn.H, mn.T
    dh = h[j] - h[i]
    dvz = vz[j] - vz[i]
    if vertical_reject(dh, dvz, H, T):
        return False
    if tr.geodetic:
        dlon, dx, dy = geodetic_offset(tr, i, j)
        sinm = sh[i] * ch[j] + ch[i] * sh[j]
        g = 0.5 * dlon * sinm
        g2 = g * g
        sg = g * (1.0 - g2 * (1.0 / 6.0 - g2 * (1.0 / 120.0)))
        cg = 1.0 - g2 * (0.5 - g2 * (1.0 / 24.0))
        dvx = cg * (vx[j] - vx[i]) - sg * (vy[j] + vy[i])
        dvy = cg * (vy[j] - vy[i]) + sg * (vx[j] + vx[i])
    else:
        dx = px[j] - px[i]
        dy = py[j] - py[i]
        dvx = vx[j] - vx[i]
        dvy = vy[j] - vy[i]
    d2 = dx * dx + dy * dy
    vr2 = dvx * dvx + dvy * dvy
    adh = abs(dh)
    inside_v = adh < H
    los = (d2 < Rd * Rd) and inside_v  # decisions on R - tol; the entry/exit times use the exact R
    # cheap exact reject (no sqrt): a conflict needs |d + v_r T/2| < R + |v_r| T/2 and the
    # vertical analogue; both are implied by the conflict condition, so results are unchanged.
    if not los:
        mx = dx + dvx * (0.5 * T)
        my = dy + dvy * (0.5 * T)
        bound = R + math.sqrt(vr2) * (0.5 * T) + 1.0
        if mx * mx + my * my > bound * bound:
            return False
    moving = vr2 > 0.0
    if moving:
        safe_vr2 = vr2
    else:
        safe_vr2 = 1.0
    vr = math.sqrt(safe_vr2)
    if moving:
        tcpa = -(dx * dvx + dy * dvy) / safe_vr2
        dcpa = abs(dx * dvy - dy * dvx) / vr
    else:
        tcpa = 0.0
        dcpa = math.sqrt(d2)
    hor = dcpa < Rd
    if not (hor or los):  # neither a conflict (it needs hor) nor LoS: the rest cannot keep it
        return False
    if hor:
        dth = math.sqrt(R * R - dcpa * dcpa) / vr
        dth_d = math.sqrt(Rd * Rd - dcpa * dcpa) / vr  # the decision's cylinder (R - tol)
    else:
        dth = 0.0 / vr
        dth_d = 0.0 / vr
    if moving:
        h_in = tcpa - dth
        h_out = tcpa + dth
        hd_in = tcpa - dth_d
        hd_out = tcpa + dth_d
    else:
        h_in = -np.inf
        h_out = np.inf
        hd_in = -np.inf
        hd_out = np.inf
    if dvz == 0.0:
        if inside_v:
            v_in = -np.inf
            v_out = np.inf
        else:
            v_in = np.inf
            v_out = -np.inf
    else:
        t1 = (-H - dh) / dvz
        t2 = (H - dh) / dvz
        v_in = min(t1, t2)
        v_out = max(t1, t2)
    t_in = max(h_in, v_in)
    t_out = min(h_out, v_out)
    td_in = max(hd_in, v_in)
    td_out = min(hd_out, v_out)
    conflict = hor and (td_in <= td_out) and (td_out > 0.0) and (td_in < T)
    if not (conflict or los):
        return False
    out[0] = tcpa
    out[1] = dcpa
    out[2] = t_in
    out[3] = t_out
    out[4] = 1.0 if los else 0.0
    out[5] = 1.0 if ((d2 < mn.Rn * mn.Rn) and (adh < mn.Hn)) else 0.0
    return True
