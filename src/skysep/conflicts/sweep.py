"""The pruned path of :func:`skysep.conflicts.detection.detect`: a sweep over latitude (or y) rows
of the midpoints of each aircraft's look-ahead segment, numba, rows in parallel.

A pair can only be in conflict if those midpoints are within ``R + |v_r| T/2`` of each other, so
each aircraft is compared with the later aircraft of its own row and all of the next row within
the row's u (longitude or x) half-width; each candidate goes through
:func:`skysep.conflicts.pairs.pair_cpa`, the per-pair kernel every path shares, so the result is the
brute path's bit for bit (tested). :func:`index` builds the sorted traffic and its grid,
:func:`candidate_count` counts the work before any is done, :func:`run` sweeps.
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

SweepGrid = namedtuple(
    "SweepGrid",
    "orig key_u key_w row_h row_of row_start row_u_halfwidth wrap n_rows n_bands band_base band_h band_reach half_t few",
)
"""The pruned sweep's index of the aircraft in (layer, row, u) order: ``orig`` (caller's index of
each), ``key_u`` (midpoint longitude or x), ``key_w`` (midpoint latitude or y), ``row_h`` (row
height), ``row_of`` (each one's row, numbered ``layer * n_rows + row``), ``row_start`` (first index
of each row, and the end), ``row_u_halfwidth`` (the u window of rows r and r+1 of any layer) and
``wrap`` (u is a longitude: scan the window's images across +-pi).

Layers (:data:`LEVEL_FRACTION`): layer b < ``n_bands`` holds the level aircraft whose look-ahead
mid altitude is in band b (``band_base + b * band_h``, ``band_h`` at least H plus both level
extents), layer ``n_bands`` the others (with one band, every aircraft is in layer 0: no other);
``band_reach`` (H plus a level extent, plus slack) and ``half_t`` (T/2) give the bands a climbing
aircraft can meet (:func:`band_range`). ``few``: :data:`FEW_CANDIDATES` (a field, so that a test
can set it: a compiled kernel freezes globals)."""

LAYER_MIN_CANDIDATES = 200.0
"""The sweep uses layers only where a sweep without them would visit at least this many candidates
per aircraft (estimated from the traffic's density as if uniform): each layer an aircraft scans is
three more row searches, which only dense traffic repays. Measured (``random_box``, best of 15):
5,000 aircraft in 230 NM (about 600 candidates each) 14.6 ms without layers, 9.1 with; 20,000 in
1,414 NM (about 66) 10.4 ms without, 19.0 with; 10^6 drones over 10^6 km^2 (under one) 0.47 s
with layers in an early version, 0.15 s without."""

LEVEL_FRACTION = 0.125
"""An aircraft is level for the sweep when its altitude moves by at most this fraction of H over
half the look-ahead (|vz| T/2 <= H/8). Two level aircraft can only be in conflict within one band
of each other (bands of H plus both extents), so each level aircraft is compared with its own
band and the next one instead of every altitude: cruising traffic on flight levels is mostly
several bands apart, the work most of the sweep used to spend on the vertical reject. Climbing
and descending aircraft form a layer of their own and scan the bands their look-ahead crosses."""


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
def upper_bound(a, lo, hi, x):
    """First index k in [lo, hi) with a[k] > x (a sorted ascending on that range)."""
    while lo < hi:
        mid = (lo + hi) >> 1
        if a[mid] <= x:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(nogil=True)
def window(wi, ui, w, wrap):
    """The u interval [lo, hi] scanned for an aircraft at u = ``ui`` with half-width ``w``: image
    ``wi`` = 0 the window itself, 1 and 2 its images across -pi and +pi when u is a longitude
    (``wrap``; disjoint from the window while w < pi, and a window of w >= pi is the whole row).
    An image that is not scanned comes back empty (lo > hi). The sweep and the work estimate both
    scan exactly these intervals."""
    if wi == 0:
        if wrap and w >= math.pi:
            return -np.inf, np.inf
        return ui - w, ui + w
    if not wrap or w >= math.pi:
        return 1.0, 0.0
    if wi == 1:
        if ui - w >= -math.pi:
            return 1.0, 0.0
        return ui - w + 2.0 * math.pi, np.inf
    if ui + w < math.pi:
        return 1.0, 0.0
    return -np.inf, ui + w - 2.0 * math.pi


@njit(nogil=True)
def band_range(hk, vzk, half_t, reach, base, band_h, n_bands):
    """The level bands [lo, hi] a climbing or descending aircraft (altitude ``hk``, vertical speed
    ``vzk``) can be in conflict with: a pair the vertical pre-reject keeps has mid altitudes within
    H + both extents (+1 m) of each other, and a level aircraft's extent is at most the level one
    (the grid's ``band_reach`` adds it and 1 m more slack). Clipped to the bands, as the bands
    themselves are. Scalars, not the grid: numba counts references of every array of a record
    passed to a call, which per aircraft costs more than the call's work."""
    mk = hk + vzk * half_t
    ek = abs(vzk) * half_t
    top = n_bands - 1
    lo = math.floor((mk - ek - reach - base) / band_h)
    hi = math.floor((mk + ek + reach - base) / band_h)
    return int(max(0.0, min(lo, top))), int(max(0.0, min(hi, top)))


@njit(nogil=True)
def targets(layer, n_bands):
    """The layers [lo, hi] an aircraft of ``layer`` scans besides its own (empty: lo > hi): a level
    band the next band, the climbing layer every band (narrowed per aircraft by :func:`band_range`)."""
    if layer < n_bands:
        return layer + 1, min(layer + 1, n_bands - 1)
    return 0, n_bands - 1


@njit(nogil=True, inline="always")
def _near(dx, dy, dvx, dvy, R, Rd2, half):
    """:func:`_maybe`'s horizontal test of one pair (offset dx, dy; relative velocity dvx, dvy):
    |d + v_r T/2| <= R + |v_r| T/2 + 1 m and d_cpa |v_r| = |d x v_r| <= (R - tol) |v_r|, squared,
    each with a relative slack of 1e-9. Scalars only, so the window's loop still vectorises."""
    mx = dx + dvx * half
    my = dy + dvy * half
    vr2 = dvx * dvx + dvy * dvy
    bound = R + math.sqrt(vr2) * half + 1.0
    cross = dx * dvy - dy * dvx
    return (mx * mx + my * my <= bound * bound * (1.0 + 1e-9)) & (cross * cross <= Rd2 * vr2 * (1.0 + 1e-9))


FEW_CANDIDATES = 4
"""A window of at most this many candidates is tested one candidate at a time, a larger one at once
(:func:`_maybe`): for a window of one or two (10^6 drones over 10^6 km^2) the pass over the whole
window cost 7 % more than the branches it saves."""


@njit(nogil=True, inline="always")
def _maybe(tr, k, a, e, wk, key_w, row_h, mn, keep):
    """keep[q - a] for the candidates q in [a, e) of aircraft k: whether :func:`pair_cpa` can keep
    the pair -- its own vertical pre-reject, the rows' height, and its horizontal pre-reject
    |d + v_r T/2| <= R + |v_r| T/2 + 1 m, and its closest approach within R - tol (d_cpa |v_r| =
    |d x v_r|, squared: no root, no division), each with a relative slack of 1e-9 (a pair in LoS
    passes both: |d| < R - tol, so |d + v_r T/2| < R + |v_r| T/2 and d_cpa <= |d|) --
    computed for the whole window at once without branches, so that the compiler vectorises it:
    one scalar pass with a branch per test cost three times as much, most candidates being rejects
    whose outcome the branch predictor cannot guess. pair_cpa then decides each kept one exactly
    (the slack only lets more through)."""
    px, py, ch, sh, vx, vy, h, vz = tr.px, tr.py, tr.ch, tr.sh, tr.vx, tr.vy, tr.h, tr.vz
    R, H, T = mn.R, mn.H, mn.T
    Rd2 = mn.Rd * mn.Rd
    half = 0.5 * T
    pxk, pyk, chk, shk, vxk, vyk, hk, vzk = px[k], py[k], ch[k], sh[k], vx[k], vy[k], h[k], vz[k]
    two_pi = 2.0 * math.pi
    if tr.geodetic:
        for q in range(a, e):
            vert = not vertical_reject(h[q] - hk, vz[q] - vzk, H, T)
            rows = abs(key_w[q] - wk) <= row_h
            dlon = px[q] - pxk
            dlon = dlon - two_pi * (dlon > math.pi) + two_pi * (dlon < -math.pi)
            dx = EARTH_RADIUS_M * dlon * (chk * ch[q] - shk * sh[q])
            dy = EARTH_RADIUS_M * (py[q] - pyk)
            g = 0.5 * dlon * (shk * ch[q] + chk * sh[q])
            g2 = g * g
            sg = g * (1.0 - g2 * (1.0 / 6.0 - g2 * (1.0 / 120.0)))
            cg = 1.0 - g2 * (0.5 - g2 * (1.0 / 24.0))
            dvx = cg * (vx[q] - vxk) - sg * (vy[q] + vyk)
            dvy = cg * (vy[q] - vyk) + sg * (vx[q] + vxk)
            keep[q - a] = vert & rows & _near(dx, dy, dvx, dvy, R, Rd2, half)
    else:
        for q in range(a, e):
            vert = not vertical_reject(h[q] - hk, vz[q] - vzk, H, T)
            rows = abs(key_w[q] - wk) <= row_h
            dx = px[q] - pxk
            dy = py[q] - pyk
            dvx = vx[q] - vxk
            dvy = vy[q] - vyk
            keep[q - a] = vert & rows & _near(dx, dy, dvx, dvy, R, Rd2, half)


@njit(nogil=True)
def sweep_range(k0, k1, tr, grid, mn, oi, oj, ov, base, cap):
    """Candidate sweep for sorted aircraft k in [k0, k1), writing kept pairs to
    oi/oj/ov[base : base + cap]. Returns the number kept, or minus the number found when cap was too
    small (nothing past cap is written).

    Every per-aircraft array is in (layer, row, u) order so the inner loop reads contiguous memory;
    ``orig`` maps back to the caller's indices, which also orient each pair (i < j) so the floats
    match the brute path bit for bit. Aircraft k (layer L, row r) scans its own layer's row r
    (q > k) and row r+1 (all q) over |u_q - u_k| <= halfwidth(r), then the rows r-1..r+1 of each
    layer it :func:`targets` (a climbing aircraft only the bands of its :func:`band_range`) over
    halfwidth(min(r, r')): each pair once. u is the midpoint longitude or x, and in longitude the
    window's images across +-pi are scanned too (disjoint from it while w < pi; a window of
    w >= pi is the whole row). ``tr``: the :class:`~skysep.conflicts.pairs.PairTraffic` in that
    order; ``grid``: the :class:`SweepGrid`; ``mn``: the :class:`~skysep.conflicts.pairs.PairMinima`.
    The rows an aircraft scans are listed first and scanned in one loop, inline: a function call
    per row cost twice the whole sweep of sparse traffic (numba's reference counts of the records'
    arrays at every call)."""
    h, vz = tr.h, tr.vz
    orig, key_u, key_w, row_h, row_of = grid.orig, grid.key_u, grid.key_w, grid.row_h, grid.row_of
    row_start, halfwidth, wrap = grid.row_start, grid.row_u_halfwidth, grid.wrap
    n_rows, n_bands = grid.n_rows, grid.n_bands
    half_t, reach, band_base, band_h = grid.half_t, grid.band_reach, grid.band_base, grid.band_h
    H, T = mn.H, mn.T
    buf = np.empty(6, np.float64)
    scan_lo = np.empty(2 + 3 * n_bands, np.int64)
    scan_hi = np.empty(2 + 3 * n_bands, np.int64)
    scan_w = np.empty(2 + 3 * n_bands, np.float64)
    widest = 0
    for r in range(row_start.shape[0] - 1):
        widest = max(widest, row_start[r + 1] - row_start[r])
    keep = np.empty(widest, np.bool_)
    count = 0
    for k in range(k0, k1):
        layer = row_of[k] // n_rows
        r = row_of[k] - layer * n_rows
        own = layer * n_rows
        n_scan = 0
        for rr in range(r, min(r + 2, n_rows)):
            scan_lo[n_scan] = k + 1 if rr == r else row_start[own + rr]
            scan_hi[n_scan] = row_start[own + rr + 1]
            scan_w[n_scan] = halfwidth[r]
            n_scan += 1
        b0, b1 = targets(layer, n_bands)
        if layer == n_bands and b0 <= b1:
            b0, b1 = band_range(h[k], vz[k], half_t, reach, band_base, band_h, n_bands)
        for b in range(b0, b1 + 1):
            for rr in range(max(r - 1, 0), min(r + 2, n_rows)):
                dst = b * n_rows + rr
                if row_start[dst] < row_start[dst + 1]:
                    scan_lo[n_scan] = row_start[dst]
                    scan_hi[n_scan] = row_start[dst + 1]
                    scan_w[n_scan] = halfwidth[min(r, rr)]
                    n_scan += 1
        ui, hk, vzk, wk = key_u[k], h[k], vz[k], key_w[k]
        for t in range(n_scan):
            s0, s1, w = scan_lo[t], scan_hi[t], scan_w[t]
            if s0 >= s1:
                continue
            for wi in range(3):
                lo, hi = window(wi, ui, w, wrap)
                if lo > hi:
                    continue
                a = lower_bound(key_u, s0, s1, lo)
                e = a  # the window's end: a linear walk, as short as the window (a search costs more in sparse rows)
                while e < s1 and key_u[e] <= hi:
                    e += 1
                if e == a:
                    continue
                few = e - a <= grid.few
                if not few:
                    _maybe(tr, k, a, e, wk, key_w, row_h, mn, keep)
                for q in range(a, e):
                    if few:  # sparse traffic: the two cheapest rejects, one candidate at a time
                        if vertical_reject(h[q] - hk, vz[q] - vzk, H, T) or abs(key_w[q] - wk) > row_h:
                            continue
                    elif not keep[q - a]:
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
def _run_chunks(tr, grid, mn, bounds, cap, oi, oj, ov, counts):
    for c in numba.prange(counts.shape[0]):
        counts[c] = sweep_range(bounds[c], bounds[c + 1], tr, grid, mn, oi, oj, ov, c * cap, cap)


def run(tr, grid, mn, bounds, cap):
    """Parallel sweep over the chunks of aircraft [bounds[c], bounds[c + 1]) (:func:`chunk_bounds`),
    each with its own output block of ``cap`` rows. Returns (oi, oj, ov, counts); counts[c] < 0
    flags an overflowed chunk (-found). The blocks are numpy's (huge pages where the system has
    them; see :func:`_sorted`)."""
    n_chunks = bounds.shape[0] - 1
    oi = np.empty(n_chunks * cap, np.int64)
    oj = np.empty(n_chunks * cap, np.int64)
    ov = np.empty((n_chunks * cap, 6), np.float64)
    counts = np.zeros(n_chunks, np.int64)
    _run_chunks(tr, grid, mn, bounds, cap, oi, oj, ov, counts)
    return oi, oj, ov, counts


@njit(nogil=True)
def chunk_bounds(grid, per_row, n_chunks):
    """Chunks of sorted aircraft of about equal work for :func:`run`: each aircraft weighs its
    row's candidates (``per_row``, :func:`row_work`) shared out evenly, plus one. Equal numbers of
    aircraft are not equal work: the climbing layer's aircraft scan many bands each. A chunk ends
    after the aircraft whose cumulative work first reaches its share (found per row, not per
    aircraft: rows hold equal weights)."""
    row_start = grid.row_start
    n_all = row_start.shape[0] - 1
    total = 0.0
    for r in range(n_all):
        total += per_row[r] + (row_start[r + 1] - row_start[r])
    bounds = np.empty(n_chunks + 1, np.int64)
    bounds[0] = 0
    c = 1
    acc = 0.0
    for r in range(n_all):
        k0, k1 = row_start[r], row_start[r + 1]
        if k1 == k0:
            continue
        each = per_row[r] / (k1 - k0) + 1.0
        while c < n_chunks and acc + (k1 - k0) * each >= total * c / n_chunks:
            # first aircraft t of the row with acc + (t + 1) * each >= the share
            t = max(int(math.ceil((total * c / n_chunks - acc) / each)) - 1, 0)
            while t > 0 and acc + t * each >= total * c / n_chunks:  # rounding of the ceil
                t -= 1
            while acc + (t + 1) * each < total * c / n_chunks:
                t += 1
            bounds[c] = k0 + t + 1
            c += 1
        acc += (k1 - k0) * each
    while c <= n_chunks:
        bounds[c] = row_start[-1]
        c += 1
    return bounds


@njit(nogil=True)
def _count_own(key_u, k0, k1, s0, s1, same, w, wrap):
    """Candidates the sweep visits for the aircraft of row [k0, k1) in their own layer's row
    [s0, s1) with window half-width ``w`` (``same``: the same row, later aircraft only). Both rows
    are in u order, so each window's ends only move forward: two pointers instead of a binary
    search per aircraft (the images across +-pi, near the antimeridian only, by binary search)."""
    whole = wrap and w >= math.pi
    found = 0
    a = s0  # first q with u_q >= u_k - w (next row), monotone in k
    b = s0  # first q with u_q > u_k + w, monotone in k
    for k in range(k0, k1):
        lo_q = k + 1 if same else s0  # own row: only the later aircraft
        if lo_q >= s1:
            continue
        if whole:
            found += s1 - lo_q
            continue
        ui = key_u[k]
        while b < s1 and key_u[b] <= ui + w:
            b += 1
        if same:
            found += max(b - lo_q, 0)  # u_q >= u_k >= u_k - w for every later q
        else:
            while a < s1 and key_u[a] < ui - w:
                a += 1
            found += b - a
        if wrap:
            for wi in range(1, 3):
                lo, hi = window(wi, ui, w, wrap)
                if lo > hi:
                    continue
                a2 = lower_bound(key_u, lo_q, s1, lo)
                found += upper_bound(key_u, a2, s1, hi) - a2
    return found


@njit(nogil=True)
def _count_rows(key_u, k0, k1, s0, s1, w, wrap, band, h, vz, bands):
    """Candidates the sweep visits for the aircraft of row [k0, k1) in another layer's row [s0, s1)
    with window half-width ``w`` (``band`` >= 0: only the aircraft whose :func:`band_range` holds
    it). Two pointers as in :func:`_count_own`."""
    if s0 >= s1:
        return 0
    whole = wrap and w >= math.pi
    found = 0
    a = s0  # first q with u_q >= u_k - w, monotone in k
    b = s0  # first q with u_q > u_k + w, monotone in k
    for k in range(k0, k1):
        ui = key_u[k]
        while b < s1 and key_u[b] <= ui + w:
            b += 1
        while a < s1 and key_u[a] < ui - w:
            a += 1
        if band >= 0:
            lo, hi = band_range(h[k], vz[k], *bands)
            if band < lo or band > hi:
                continue
        if whole:
            found += s1 - s0
            continue
        found += b - a
        if wrap:
            for wi in range(1, 3):
                lo, hi = window(wi, ui, w, wrap)
                if lo > hi:
                    continue
                a2 = lower_bound(key_u, s0, s1, lo)
                found += upper_bound(key_u, a2, s1, hi) - a2
    return found


def candidate_count(tr, grid) -> int:
    """Number of candidates the sweep will visit, counted before any pair is evaluated: exactly the
    windows :func:`sweep_range` scans (before its vertical and row-height rejects), antimeridian
    images included (the sum of :func:`row_work`)."""
    return int(row_work(tr, grid).sum())


@njit(nogil=True, parallel=True)
def row_work(tr, grid):
    """The candidates the aircraft of each row will visit (see :func:`candidate_count`). Rows in
    parallel, each against the rows it scans (:func:`_count_rows`)."""
    key_u, row_start, halfwidth, wrap, n_rows = grid.key_u, grid.row_start, grid.row_u_halfwidth, grid.wrap, grid.n_rows
    n_all = row_start.shape[0] - 1
    bands = (grid.half_t, grid.band_reach, grid.band_base, grid.band_h, grid.n_bands)
    per_row = np.zeros(n_all, np.int64)
    for src in numba.prange(n_all):
        k0, k1 = row_start[src], row_start[src + 1]
        if k0 == k1:
            continue
        layer = src // n_rows
        r = src - layer * n_rows
        own = layer * n_rows
        found = 0
        for rr in range(r, min(r + 2, n_rows)):
            s0, s1 = row_start[own + rr], row_start[own + rr + 1]
            found += _count_own(key_u, k0, k1, s0, s1, rr == r, halfwidth[r], wrap)
        b0, b1 = targets(layer, grid.n_bands)
        climbing = layer == grid.n_bands
        for b in range(b0, b1 + 1):
            for rr in range(max(r - 1, 0), min(r + 2, n_rows)):
                dst = b * n_rows + rr
                s0, s1 = row_start[dst], row_start[dst + 1]
                w = halfwidth[min(r, rr)]
                found += _count_rows(key_u, k0, k1, s0, s1, w, wrap, b if climbing else -1, tr.h, tr.vz, bands)
        per_row[src] = found
    return per_row


@njit(nogil=True, parallel=True)
def _keys(px, py, vx, vy, h, vz, geodetic, half_t, level_e, w_key, u_key, stats):
    """Each aircraft's look-ahead midpoint into ``w_key`` (latitude or y) and ``u_key`` (longitude
    in [-pi, pi) or x) and, per chunk (a row of ``stats``), the largest speed^2, |py|, the smallest
    and largest w, the smallest and largest mid altitude of a level aircraft (|vz| T/2 <=
    ``level_e``) and the smallest and largest u (one parallel pass)."""
    n = px.shape[0]
    n_chunks = stats.shape[0]
    two_pi = 2.0 * math.pi
    for c in numba.prange(n_chunks):
        v2max, pymax, wmin, wmax, mmin, mmax, umin, umax = 0.0, 0.0, np.inf, -np.inf, np.inf, -np.inf, np.inf, -np.inf
        for k in range((n * c) // n_chunks, (n * (c + 1)) // n_chunks):
            level = abs(vz[k]) * half_t <= level_e  # selects, not a branch: half the traffic may climb
            mk = h[k] + vz[k] * half_t
            mmin = min(mmin, mk if level else np.inf)
            mmax = max(mmax, mk if level else -np.inf)
            if geodetic:
                wk = py[k] + vy[k] * half_t / EARTH_RADIUS_M  # exact in the pair metric (dy = R_E dlat)
                lon = px[k] + vx[k] * half_t / (EARTH_RADIUS_M * math.cos(py[k]))
                u_key[k] = (lon + math.pi) % two_pi - math.pi
            else:
                wk = py[k] + vy[k] * half_t
                u_key[k] = px[k] + vx[k] * half_t
            w_key[k] = wk
            umin = min(umin, u_key[k])
            umax = max(umax, u_key[k])
            v2max = max(v2max, vx[k] * vx[k] + vy[k] * vy[k])
            pymax = max(pymax, abs(py[k]))
            wmin = min(wmin, wk)
            wmax = max(wmax, wk)
        stats[c, 0] = v2max
        stats[c, 1] = pymax
        stats[c, 2] = wmin
        stats[c, 3] = wmax
        stats[c, 4] = mmin
        stats[c, 5] = mmax
        stats[c, 6] = umin
        stats[c, 7] = umax


@njit(nogil=True)
def _argsort_u(u):
    """The order of ``u`` ascending (ties in any order): a bucket sort, O(n) for spread values.

    One bucket per value over [min, max]; the bucket index is monotone in u (halving, subtracting,
    dividing, scaling and truncating all round monotonically), so sorting each bucket sorts the whole: insertion sort
    for the few values a bucket usually holds, numba's argsort for a crowded one (traffic at one
    point). A sweep row of ~500 aircraft sorts several times faster than by numba's argsort."""
    m = u.shape[0]
    out = np.empty(m, np.int64)
    if m == 0:
        return out
    lo = u[0]
    hi = u[0]
    for q in range(1, m):
        lo = min(lo, u[q])
        hi = max(hi, u[q])
    # position in [0, 1] from halves (finite even where hi - lo overflows), scaled to a bucket
    span = 0.5 * hi - 0.5 * lo
    start = np.zeros(m + 1, np.int64)
    bucket = np.empty(m, np.int64)
    for q in range(m):
        x = (0.5 * u[q] - 0.5 * lo) / span * (m - 1) if span > 0.0 else 0.0
        b = max(0, min(int(x), m - 1))
        bucket[q] = b
        start[b + 1] += 1
    for b in range(m):
        start[b + 1] += start[b]
    fill = start[:-1].copy()
    for q in range(m):
        b = bucket[q]
        out[fill[b]] = q
        fill[b] += 1
    for b in range(m):
        b0, b1 = start[b], start[b + 1]
        if b1 - b0 > 32:
            seg = out[b0:b1].copy()
            by = np.argsort(u[seg])
            for q in range(b1 - b0):
                out[b0 + q] = seg[by[q]]
        else:
            for q in range(b0 + 1, b1):  # insertion sort
                x = out[q]
                ux = u[x]
                t = q - 1
                while t >= b0 and u[out[t]] > ux:
                    out[t + 1] = out[t]
                    t -= 1
                out[t + 1] = x
    return out


@njit(nogil=True, parallel=True)
def _sorted(
    px, py, ch, sh, vx, vy, h, vz, u_key, w_key, w0, row_h, n_rows, layers, n_chunks, row, rec, out, orig, row_sorted
):
    """The aircraft in (layer, row, u) order, row = floor((w - w0) / row_h) numbered
    ``layer * n_rows + row``, written into ``orig`` (the caller's index of each), ``out`` (the 10
    per-aircraft arrays in that order) and ``row_sorted`` (the row of each); returns row_start.
    ``layers`` = (half_t, level extent, band base, band height, bands): a level aircraft's layer is
    its mid altitude's band (clipped to the bands), any other's the last. ``row`` and ``rec`` are
    work space.

    A stable counting sort on the row moves whole records (the 10 fields and the caller's index),
    chunks of aircraft in parallel, each writing into its own slots of every row: with one write
    stream per row the scatter stays in cache, where gathering ten arrays through a random
    permutation misses it ten times per aircraft. Each row, now a small contiguous block, is then
    sorted on u (:func:`_argsort_u`) and unpacked into the sweep's contiguous arrays, rows in parallel. Deterministic:
    the same order for any number of threads. The arrays come from numpy, whose large allocations
    are backed by huge pages: numba's own would take a page fault per 4 kB of the random scatter."""
    n = px.shape[0]
    half_t, level_e, band_base, band_h, n_bands = layers
    n_all = n_rows if n_bands == 1 else (n_bands + 1) * n_rows  # one layer: no climbing layer
    counts = np.zeros((n_chunks, n_all), np.int64)
    for c in numba.prange(n_chunks):
        for k in range((n * c) // n_chunks, (n * (c + 1)) // n_chunks):
            r = min(int(math.floor((w_key[k] - w0) / row_h)), n_rows - 1)
            if n_bands > 1:
                layer = n_bands
                if abs(vz[k]) * half_t <= level_e:
                    b = math.floor((h[k] + vz[k] * half_t - band_base) / band_h)
                    layer = int(max(0.0, min(b, n_bands - 1)))
                r += layer * n_rows
            row[k] = r
            counts[c, r] += 1
    row_start = np.zeros(n_all + 1, np.int64)
    fill = np.empty((n_chunks, n_all), np.int64)
    for r in range(n_all):  # chunk c's slots of row r follow those of chunks < c: stable
        at = row_start[r]
        for c in range(n_chunks):
            fill[c, r] = at
            at += counts[c, r]
        row_start[r + 1] = at
    for c in numba.prange(n_chunks):
        for k in range((n * c) // n_chunks, (n * (c + 1)) // n_chunks):
            r = row[k]
            q = fill[c, r]
            fill[c, r] = q + 1
            rec[q, 0] = px[k]
            rec[q, 1] = py[k]
            rec[q, 2] = ch[k]
            rec[q, 3] = sh[k]
            rec[q, 4] = vx[k]
            rec[q, 5] = vy[k]
            rec[q, 6] = h[k]
            rec[q, 7] = vz[k]
            rec[q, 8] = u_key[k]
            rec[q, 9] = w_key[k]
            rec[q, 10] = k  # exact in float64 (n < 2^53)
    for r in numba.prange(n_all):
        s0, s1 = row_start[r], row_start[r + 1]
        by_u = _argsort_u(rec[s0:s1, 8])
        for q in range(s1 - s0):
            src = s0 + by_u[q]
            for f in range(10):
                out[f, s0 + q] = rec[src, f]
            orig[s0 + q] = int(rec[src, 10])
            row_sorted[s0 + q] = r
    return row_start


def index(p: PairTraffic, m: SeparationMinima) -> tuple[PairTraffic, SweepGrid]:
    """The sweep's index of ``p`` under ``m``: (the traffic in (layer, row, u) order, its
    :class:`SweepGrid`).

    Compiled and parallel (:func:`_keys`, then :func:`_sorted`): at 10^6 aircraft the index cost
    several times the sweep itself in numpy (two argsorts and eleven gathers through a random
    permutation, single-threaded)."""
    n = p.px.shape[0]
    R, T = m.horizontal_m, m.lookahead_s
    half_t = 0.5 * T
    n_chunks = 4 * numba.get_num_threads()
    level_e = LEVEL_FRACTION * m.vertical_m
    w_key, u_key, stats = np.empty(n), np.empty(n), np.empty((n_chunks, 8))
    _keys(p.px, p.py, p.vx, p.vy, p.h, p.vz, bool(p.geodetic), half_t, level_e, w_key, u_key, stats)
    vmax = math.sqrt(float(stats[:, 0].max())) if n else 0.0
    # S bounds the midpoint separation of any conflict pair: R + |v_r| T/2 <= R + vmax T (+1 m slack)
    span = R + vmax * T + 2.0
    if p.geodetic:
        # The pair frame rotates each velocity by g = dlon/2 sin(lat_m) (meridian convergence), which
        # moves a midpoint by up to (T/2) v |g| relative to the per-aircraft midpoints indexed here:
        # widen the span by that for the largest dlon a candidate can have (iterated once: dlon
        # itself depends on the span).
        lat_abs = min(float(stats[:, 1].max()) + (span + vmax * T) / EARTH_RADIUS_M, math.radians(89.0))
        for _ in range(2):
            dlon_max = 2.0 * (span + vmax * T) / (EARTH_RADIUS_M * math.cos(lat_abs))
            span = R + vmax * T + 2.0 + vmax * T * (0.5 * dlon_max * math.sin(lat_abs)) * 1.5
        row_h = span / EARTH_RADIUS_M
    else:
        row_h = span
    w0, w1 = float(stats[:, 2].min()), float(stats[:, 3].max())
    n_rows = int(math.floor((w1 - w0) / row_h)) + 1
    if p.geodetic:
        # Longitude half-width for rows r and r+1. The pair metric uses cos of the pair's mean
        # *current* latitude c_ij, the midpoint longitude used each aircraft's own cos(lat_i);
        # the mismatch moves x by at most (T/2)(g_i+g_j)|c_ij/cos(lat_i) - 1| <= vmax T tan(lat*) dlat,
        # with dlat the largest latitude gap of a candidate pair. Window: (span + that) / (R_E cos lat*).
        # lat*: the largest |current latitude| of an aircraft whose midpoint is in rows r..r+1.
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
    # Level bands: H plus both level extents (+2 m) tall, so two level aircraft the vertical
    # pre-reject keeps are in one band or neighbours; as many as the rows allow (each layer has
    # n_rows rows: at most about 2n + 4096 rows in all), taller bands where they do not.
    m_lo, m_hi = float(stats[:, 4].min()), float(stats[:, 5].max())
    band_h = m.vertical_m + 2.0 * level_e + 2.0
    n_bands = int(math.floor((m_hi - m_lo) / band_h)) + 1 if m_hi >= m_lo else 0
    most = max((2 * n + 4096) // n_rows - 1, 1)
    if n_bands > most:
        n_bands = most
        band_h = max(band_h, (m_hi - m_lo) / n_bands)
    # Candidates per aircraft of a sweep without layers (uniform traffic): where they are few, the
    # layers' extra row scans per aircraft cost more than the candidates they save.
    u_extent = float(stats[:, 7].max() - stats[:, 6].min())
    flat = 1.5 * n / n_rows * min(1.0, 2.0 * float(halfwidth.mean()) / max(u_extent, 1e-300))
    if n_bands <= 1 or flat < LAYER_MIN_CANDIDATES:  # one layer: every aircraft, as a sweep without layers
        level_e, n_bands, m_lo = math.inf, 1, 0.0
    n_all = n_rows if n_bands == 1 else (n_bands + 1) * n_rows
    # per-chunk row counts cost n_chunks x rows: one chunk where rows outnumber the aircraft
    sort_chunks = n_chunks if n_all * n_chunks <= 4 * n + 4096 else 1
    order, g, row_sorted = np.empty(n, np.int64), np.empty((10, n)), np.empty(n, np.int64)
    row_start = _sorted(
        *(p.px, p.py, p.ch, p.sh, p.vx, p.vy, p.h, p.vz, u_key, w_key),
        *(w0, row_h, n_rows, (half_t, level_e, m_lo, band_h, n_bands), sort_chunks),
        *(np.empty(n, np.int64), np.empty((n, 11)), g, order, row_sorted),
    )
    tr = PairTraffic(p.geodetic, *g[:8])
    band_reach = m.vertical_m + level_e + 2.0
    grid = SweepGrid(
        *(order, g[8], g[9], float(row_h), row_sorted, row_start, halfwidth, p.geodetic),
        *(n_rows, n_bands, m_lo, float(band_h), float(band_reach), half_t, int(FEW_CANDIDATES)),
    )
    return tr, grid
