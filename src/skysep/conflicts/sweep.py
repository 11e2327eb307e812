"""The pruned path of :func:`skysep.conflicts.detection.detect`: a sweep over latitude (or y) rows
of the midpoints of each aircraft's look-ahead segment, numba, rows in parallel.

A pair can only be in conflict if those midpoints are within ``R + |v_r| T/2`` of each other, so
each aircraft is compared with the later aircraft of its own row and all of the next row within
the row's u (longitude or x) half-width; each candidate goes through
:func:`skysep.conflicts.pairs.pair_cpa`, the per-pair kernel every path shares, so the result is the
brute path's bit for bit (tested). :func:`index` builds the sorted traffic and its grid,
:func:`candidate_estimate` counts the work before any is done, :func:`run` sweeps.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numba
import numpy as np

from skysep._jit import njit
from skysep.conflicts.minima import SeparationMinima
from skysep.conflicts.pairs import PairTraffic, pair_cpa, vertical_reject
from skysep.units import EARTH_RADIUS_M

SweepGrid = namedtuple("SweepGrid", "orig key_u key_w row_h row_of row_start row_u_halfwidth wrap")
"""The pruned sweep's index of the aircraft in (row, u) order: ``orig`` (caller's index of each),
``key_u`` (midpoint longitude or x), ``key_w`` (midpoint latitude or y), ``row_h`` (row height),
``row_of`` (each one's row), ``row_start`` (first index of each row, and the end), ``row_u_halfwidth``
(the u window of rows r and r+1) and ``wrap`` (u is a longitude: scan the window's images across +-pi)."""


@njit(nogil=True)
def lower_bound(a, lo, hi, x):
    """First index k in [lo, hi) with a[k] >= x (a sorted ascending on that range)."""
    while lo < hi:
        mid = (lo + hi) >> 1
        if a[mid] < x:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(nogil=True)
def sweep_range(k0, k1, tr, grid, mn, oi, oj, ov, base, cap):
    """Candidate sweep for sorted aircraft k in [k0, k1), writing kept pairs to
    oi/oj/ov[base : base + cap]. Returns the number kept, or minus the number found when cap was too
    small (nothing past cap is written).

    Every per-aircraft array is in (row, u) order so the inner loop reads contiguous memory;
    ``orig`` maps back to the caller's indices, which also orient each pair (i < j) so the
    floats match the brute path bit for bit. Aircraft k (row r) scans its own row (q > k) and
    row r+1 (all q) over |u_q - u_k| <= halfwidth(r) (u = midpoint longitude or x), and in
    longitude the window's images across +-pi (disjoint from it while w < pi; a window of
    w >= pi is the whole row). ``tr``: the :class:`~skysep.conflicts.pairs.PairTraffic` in that
    order; ``grid``: the :class:`SweepGrid`; ``mn``: the :class:`~skysep.conflicts.pairs.PairMinima`."""
    h, vz = tr.h, tr.vz
    orig, key_u, key_w, row_h, row_of = grid.orig, grid.key_u, grid.key_w, grid.row_h, grid.row_of
    row_start, row_u_halfwidth, wrap = grid.row_start, grid.row_u_halfwidth, grid.wrap
    H, T = mn.H, mn.T
    n_rows = row_start.shape[0] - 1
    buf = np.empty(6, np.float64)
    count = 0
    two_pi = 2.0 * math.pi
    for k in range(k0, k1):
        r = row_of[k]
        ui = key_u[k]
        w = row_u_halfwidth[r]
        hk = h[k]
        vzk = vz[k]
        wk = key_w[k]
        for rr in range(r, min(r + 2, n_rows)):
            s0 = row_start[rr]
            s1 = row_start[rr + 1]
            if rr == r:
                s0 = k + 1
            if s0 >= s1:
                continue
            for wi in range(3):
                if wi == 0:
                    if wrap and w >= math.pi:
                        lo = -np.inf
                        hi = np.inf
                    else:
                        lo = ui - w
                        hi = ui + w
                elif not wrap or w >= math.pi:
                    break
                elif wi == 1:
                    if ui - w >= -math.pi:
                        continue
                    lo = ui - w + two_pi
                    hi = np.inf
                else:
                    if ui + w < math.pi:
                        continue
                    lo = -np.inf
                    hi = ui + w - two_pi
                a = lower_bound(key_u, s0, s1, lo)
                for q in range(a, s1):
                    if key_u[q] > hi:
                        break
                    # the cheapest test inline: a call per candidate costs more than the test
                    # (it is antisymmetric-exact, so the orientation does not matter here)
                    if vertical_reject(h[q] - hk, vz[q] - vzk, H, T):
                        continue
                    if abs(key_w[q] - wk) > row_h:  # rows r and r+1 span 2 row heights; a pair needs 1
                        continue
                    if orig[k] < orig[q]:
                        ii = k
                        jj = q
                    else:
                        ii = q
                        jj = k
                    if pair_cpa(tr, ii, jj, mn, buf):
                        if count < cap:
                            oi[base + count] = orig[ii]
                            oj[base + count] = orig[jj]
                            for c in range(6):
                                ov[base + count, c] = buf[c]
                        count += 1  # counted on past cap, so one retry with the right cap suffices
    return count if count <= cap else -count


@njit(nogil=True, parallel=True)
def run(tr, grid, mn, n_chunks, cap):
    """Parallel sweep over ``n_chunks`` chunks of aircraft, each with its own output block of
    ``cap`` rows. Returns (oi, oj, ov, counts); counts[c] < 0 flags an overflowed chunk (-found)."""
    n = grid.orig.shape[0]
    oi = np.empty(n_chunks * cap, np.int64)
    oj = np.empty(n_chunks * cap, np.int64)
    ov = np.empty((n_chunks * cap, 6), np.float64)
    counts = np.zeros(n_chunks, np.int64)
    for c in numba.prange(n_chunks):
        k0 = (n * c) // n_chunks
        k1 = (n * (c + 1)) // n_chunks
        counts[c] = sweep_range(k0, k1, tr, grid, mn, oi, oj, ov, c * cap, cap)
    return oi, oj, ov, counts


def candidate_estimate(u: np.ndarray, row: np.ndarray, halfwidth: np.ndarray) -> int:
    """Number of candidates the sweep will visit (aircraft in (row, u) order): for each aircraft,
    the later ones of its row and all of the next row within the row's u half-width -- by binary
    search on one composite key (row G + u, G wider than any window), without the sweep's
    longitude wrap images (an estimate: exact away from the antimeridian)."""
    n = u.size
    if n < 2:
        return 0
    u = u - u.min()
    span_u = float(u.max())
    w = np.minimum(halfwidth[row], span_u)  # a window wider than the row's extent is the whole row
    g = 3.0 * span_u + 1.0
    key = row * g + u
    own = np.searchsorted(key, key + w, side="right") - np.arange(1, n + 1)
    nxt = key + g
    nxt_count = np.searchsorted(key, nxt + w, side="right") - np.searchsorted(key, nxt - w, side="left")
    return int(np.maximum(own, 0).sum() + nxt_count.sum())


def index(p: PairTraffic, m: SeparationMinima) -> tuple[PairTraffic, SweepGrid]:
    """The sweep's index of ``p`` under ``m``: (the traffic in (row, u) order, its :class:`SweepGrid`)."""
    n = p.px.shape[0]
    R, T = m.horizontal_m, m.lookahead_s
    gs = np.hypot(p.vx, p.vy)
    vmax = float(gs.max()) if n else 0.0
    # S bounds the midpoint separation of any conflict pair: R + |v_r| T/2 <= R + vmax T (+1 m slack)
    span = R + vmax * T + 2.0
    half_t = 0.5 * T
    if p.geodetic:
        # The pair frame rotates each velocity by g = dlon/2 sin(lat_m) (meridian convergence), which
        # moves a midpoint by up to (T/2) v |g| relative to the per-aircraft midpoints indexed here:
        # widen the span by that for the largest dlon a candidate can have (iterated once: dlon
        # itself depends on the span).
        lat_abs = min(float(np.abs(p.py).max()) + (span + vmax * T) / EARTH_RADIUS_M, math.radians(89.0))
        for _ in range(2):
            dlon_max = 2.0 * (span + vmax * T) / (EARTH_RADIUS_M * math.cos(lat_abs))
            span = R + vmax * T + 2.0 + vmax * T * (0.5 * dlon_max * math.sin(lat_abs)) * 1.5
    if p.geodetic:
        lat_m = p.py + p.vy * half_t / EARTH_RADIUS_M  # exact in the pair metric (dy = R_E dlat)
        cos_lat = np.cos(p.py)
        lon_m = p.px + p.vx * half_t / (EARTH_RADIUS_M * cos_lat)
        lon_m = np.mod(lon_m + math.pi, 2.0 * math.pi) - math.pi
        row_h = span / EARTH_RADIUS_M
        w_key, u_key = lat_m, lon_m
    else:
        w_key, u_key = p.py + p.vy * half_t, p.px + p.vx * half_t
        row_h = span
    row = np.floor((w_key - w_key.min()) / row_h).astype(np.int64)
    n_rows = int(row.max()) + 1
    # sort by (row, u): argsort on u, then a stable sort on the small row index (radix sort for
    # int16), the same order as np.lexsort at a sixth of its cost
    order_u = np.argsort(u_key)
    row_dtype = np.int16 if n_rows < 2**15 else np.int64
    order = order_u[np.argsort(row[order_u].astype(row_dtype), kind="stable")].astype(np.int64)
    row_sorted = row[order]
    row_start = np.searchsorted(row_sorted, np.arange(n_rows + 1)).astype(np.int64)
    if p.geodetic:
        # Longitude half-width for rows r and r+1. The pair metric uses cos of the pair's mean
        # *current* latitude c_ij, the midpoint longitude used each aircraft's own cos(lat_i);
        # the mismatch moves x by at most (T/2)(g_i+g_j)|c_ij/cos(lat_i) - 1| <= vmax T tan(lat*) dlat,
        # with dlat the largest latitude gap of a candidate pair. Window: (span + that) / (R_E cos lat*).
        # lat*: the largest |current latitude| of an aircraft whose midpoint is in rows r..r+1.
        w0 = w_key.min()
        dlat = (span + vmax * T) / EARTH_RADIUS_M
        r = np.arange(n_rows)
        lat_star = np.maximum(np.abs(w0 + r * row_h), np.abs(w0 + (r + 2) * row_h)) + vmax * half_t / EARTH_RADIUS_M
        lat_star = np.minimum(lat_star, 0.5 * math.pi)
        c = np.cos(lat_star)
        mismatch = vmax * half_t * np.tan(np.minimum(lat_star, math.radians(89.0))) * dlat
        with np.errstate(divide="ignore"):
            halfwidth = (span + mismatch) * 1.01 / (EARTH_RADIUS_M * c)
        halfwidth = np.where(c > 1e-9, halfwidth, 4.0 * math.pi)
    else:
        halfwidth = np.full(n_rows, span)
    tr = PairTraffic(
        p.geodetic, *(np.ascontiguousarray(a[order]) for a in (p.px, p.py, p.ch, p.sh, p.vx, p.vy, p.h, p.vz))
    )
    grid = SweepGrid(
        order,
        np.ascontiguousarray(u_key[order]),
        np.ascontiguousarray(w_key[order]),
        float(row_h),
        row_sorted,
        row_start,
        halfwidth,
        p.geodetic,
    )
    return tr, grid
