r"""State-based conflict detection (closest point of approach), exact and fast.

For every pair (i < j) flying straight at constant velocity, with relative position
:math:`\mathbf d = \mathbf p_j - \mathbf p_i` and relative velocity
:math:`\mathbf v_r = \mathbf v_j - \mathbf v_i` on the local tangent plane:

.. math::

    t_{cpa} &= -\frac{\mathbf d\cdot\mathbf v_r}{|\mathbf v_r|^2}, \qquad
    d_{cpa} = \frac{|\mathbf d\times\mathbf v_r|}{|\mathbf v_r|}
      \;\big(= \sqrt{|\mathbf d|^2 - t_{cpa}^2|\mathbf v_r|^2}\big)\\
    [t^h_{in}, t^h_{out}] &= t_{cpa} \mp \frac{\sqrt{R^2 - d_{cpa}^2}}{|\mathbf v_r|}
      \quad (d_{cpa} < R)\\
    [t^v_{in}, t^v_{out}] &= \text{sorted}\left(\frac{\Delta h \pm H}{-\Delta v_s}\right)
      \quad(\Delta v_s \ne 0),\ \text{else } (-\infty, \infty) \text{ if } |\Delta h| < H \text{ else } \emptyset\\
    t_{in} &= \max(t^h_{in}, t^v_{in}),\quad t_{out} = \min(t^h_{out}, t^v_{out})\\
    \text{conflict} &\iff d_{cpa} < R \wedge t_{in} \le t_{out} \wedge t_{out} > 0 \wedge t_{in} < T_{la}\\
    \text{LoS} &\iff |\mathbf d| < R \wedge |\Delta h| < H, \qquad
    \text{NMAC} \iff |\mathbf d| < R_{nmac} \wedge |\Delta h| < H_{nmac}

(the form of BlueSky's ``StateBased`` detector, report §6; d_cpa by the cross product, which
does not cancel catastrophically at long range). Unlike BlueSky, a zero vertical-speed
difference is handled exactly (no 1e-6 substitute), so level aircraft on adjacent flight levels
are separated; every threshold is compared as ``R - 1e-6 m``, ``H - 1e-6 m`` (skysep.units.LENGTH_TOL_M)
so that 1000 ft or 5 NM computed from two converted values never flips on rounding. A pair with
zero relative velocity has
``t_cpa = 0`` and ``d_cpa = |d|``.

Geometry. For geodetic states each pair is solved on the tangent plane at its midpoint: the
relative position is equirectangular at the pair's mean latitude (as BlueSky),
``dx = R_E * wrap(lon_j - lon_i) * cos(lat_m)``, ``dy = R_E * (lat_j - lat_i)``, and -- unlike
BlueSky -- each aircraft's (east, north) velocity is rotated into the midpoint's north by the
meridian convergence ``g = +-(lon_j - lon_i)/2 * sin(lat_m)`` (two aircraft flying north on
meridians 50 NM apart at 52 N do converge: BlueSky sees them parallel). To first order this is
the geometry of two great circles, the straight flight of the kinematics; sin/cos of g are
5th-order Taylor polynomials (error < 1e-9 for pairs within 600 NM), so no transcendental is
evaluated per pair. The result is symmetric by construction (swapping a pair negates d and
v_r exactly) and has no antimeridian seam. Planar inputs (``detect_enu``) use x/y directly.

Two paths give identical results (tested): ``brute`` evaluates every pair with numpy in
chunks of bounded memory; ``pruned`` (numba) finds candidate pairs by sweeping latitude rows
of the midpoints of each aircraft's look-ahead segment. A pair can only be in conflict if
those midpoints are within ``R + |v_r| T/2`` of each other (``|d + v_r t| < R`` for some
``t`` in ``[0, T]`` implies ``|d + v_r T/2| < R + |v_r| T/2``), roughly half the naive radius
``R + 2 v_max T`` (45 NM instead of 88 NM en-route).
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass, fields, replace
from typing import Literal

import numba
import numpy as np

from skysep._jit import njit
from skysep.conflicts.minima import SeparationMinima
from skysep.conflicts.pairs import (
    PairMinima,
    PairTraffic,
    pair_cpa,
    pair_minima,
    pair_template,
    vertical_reject,
)
from skysep.traffic.state import TrafficState
from skysep.units import EARTH_RADIUS_M

MAX_CONFLICTS = 20_000_000
"""Most conflict pairs one call returns (~64 B each): beyond, a ValueError instead of exhausting
memory -- 30,000 aircraft at one point are 450 million pairs in LoS, no airspace."""

MAX_PAIR_WORK = 1_000_000_000
"""Most aircraft pairs one call evaluates, estimated before any work: every pair on the brute
path, the sweep's candidates (pairs within the look-ahead window of each other) on the pruned one.
Beyond, one ValueError instead of minutes to hours of work (the pruned sweep evaluates about 2e7
candidates/s on 2 cores, so the limit is under a minute); real traffic is far below it (10,000
aircraft over Europe: ~1e7 candidates)."""

PRUNE_MIN_N = 200
"""``method="auto"`` uses the pruned path from this many aircraft on (benchmarks/detect.py)."""

_PRUNE_MAX_LAT = math.radians(80.0)
"""Above this latitude the longitude sweep window degenerates; the brute path is used."""

Method = Literal["auto", "brute", "pruned"]


@dataclass(frozen=True, eq=False)
class Conflicts:
    """Pairs in conflict (or in loss of separation), as equal-length named arrays.

    Each pair appears once with ``i < j`` (indices into the state's aircraft axis), sorted by
    ``(batch, i, j)``. Times are seconds from now; ``dcpa`` is metres. ``t_in``/``t_out`` may
    be ``-inf``/``inf`` when a window is unbounded (zero relative velocity, level pair).
    """

    batch: np.ndarray
    """Scenario index (all zeros for an unbatched state), int64."""
    i: np.ndarray
    """First aircraft index, int64."""
    j: np.ndarray
    """Second aircraft index (> i), int64."""
    tcpa: np.ndarray
    """Time to closest point of approach [s] (negative when diverging)."""
    dcpa: np.ndarray
    """Horizontal distance at closest approach [m]."""
    t_in: np.ndarray
    """Predicted start of the loss of separation [s]."""
    t_out: np.ndarray
    """Predicted end of the loss of separation [s]."""
    los: np.ndarray
    """Loss of separation now (bool)."""
    nmac: np.ndarray
    """Inside the near-mid-air-collision volume now (bool)."""

    @classmethod
    def from_values(cls, batch: np.ndarray, i: np.ndarray, j: np.ndarray, values: np.ndarray) -> Conflicts:
        """From the pair kernels' output: ``values`` (K, 6) rows as
        :func:`~skysep.conflicts.pairs.pair_cpa` writes them (:data:`~skysep.conflicts.pairs.PAIR_VALUES`,
        the LoS and NMAC flags as 1.0 / 0.0)."""
        return cls(
            batch=batch,
            i=i,
            j=j,
            tcpa=values[:, 0].copy(),
            dcpa=values[:, 1].copy(),
            t_in=values[:, 2].copy(),
            t_out=values[:, 3].copy(),
            los=values[:, 4] > 0.5,
            nmac=values[:, 5] > 0.5,
        )

    def __len__(self) -> int:
        return int(self.i.shape[0])

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Conflicts):
            return NotImplemented
        return all(np.array_equal(getattr(self, f.name), getattr(other, f.name)) for f in fields(self))

    @property
    def n_los(self) -> int:
        """Number of pairs in loss of separation now."""
        return int(self.los.sum())

    def in_conflict(self, n: int) -> np.ndarray:
        """Per-aircraft bool (length n) for an unbatched state: is the aircraft in any conflict."""
        mask = np.zeros(n, dtype=bool)
        mask[self.i] = True
        mask[self.j] = True
        return mask

    def adjacency(self, n: int, n_batch: int | None = None) -> np.ndarray:
        """Conflict-graph adjacency, symmetric bool (n, n), or (B, n, n) with ``n_batch``."""
        if n_batch is None:
            a = np.zeros((n, n), dtype=bool)
            a[self.i, self.j] = a[self.j, self.i] = True
            return a
        a = np.zeros((n_batch, n, n), dtype=bool)
        a[self.batch, self.i, self.j] = a[self.batch, self.j, self.i] = True
        return a


def _empty_conflicts() -> Conflicts:
    z = np.zeros(0, dtype=np.int64)
    f = np.zeros(0, dtype=np.float64)
    b = np.zeros(0, dtype=bool)
    return Conflicts(batch=z, i=z, j=z, tcpa=f, dcpa=f, t_in=f, t_out=f, los=b, nmac=b)


# ----------------------------------------------------------------------------------------
# Per-aircraft arrays shared by both paths (so both see bit-identical inputs)
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Prepared:
    geodetic: bool
    px: np.ndarray  # lon [rad] or x [m]
    py: np.ndarray  # lat [rad] or y [m]
    ch: np.ndarray  # cos(lat/2) (geodetic) -- cos of a pair's mean latitude is ch_i ch_j - sh_i sh_j
    sh: np.ndarray  # sin(lat/2)
    vx: np.ndarray  # east velocity [m/s]
    vy: np.ndarray  # north velocity [m/s]
    h: np.ndarray  # altitude [m]
    vz: np.ndarray  # vertical speed [m/s]


def _prepare_geodetic(lat, lon, alt, gs, trk, vs) -> _Prepared:
    half = 0.5 * lat
    return _Prepared(
        True,
        np.ascontiguousarray(lon, dtype=np.float64),
        np.ascontiguousarray(lat, dtype=np.float64),
        np.cos(half),
        np.sin(half),
        gs * np.sin(trk),
        gs * np.cos(trk),
        np.ascontiguousarray(alt, dtype=np.float64),
        np.ascontiguousarray(vs, dtype=np.float64),
    )


def _check_finite(**arrays: np.ndarray) -> None:
    for name, a in arrays.items():
        if not np.all(np.isfinite(a)):
            bad = np.flatnonzero(~np.isfinite(np.asarray(a).ravel()))[0]
            raise ValueError(f"detect: field {name!r} has a non-finite value at aircraft index {bad}")


# ----------------------------------------------------------------------------------------
# Brute force: numpy over all pairs, in chunks of bounded memory
# ----------------------------------------------------------------------------------------
def _pairs_numpy(p: _Prepared, ia: np.ndarray, ja: np.ndarray, m: SeparationMinima):
    """Evaluate pairs (ia, ja) elementwise; returns (keep, tcpa, dcpa, t_in, t_out, los, nmac)."""
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):  # a tiny dvz gives +-inf: meant
        return _pairs_numpy_body(p, ia, ja, m)


def _pair_offsets(p: _Prepared, ia: np.ndarray, ja: np.ndarray, velocities: bool = True):
    """(dx, dy, dvx, dvy) of j relative to i [m, m/s] on the pair's local flat earth (geodetic:
    equirectangular at the mean latitude, j's velocity rotated into i's frame)."""
    if p.geodetic:
        dlon = p.px[ja] - p.px[ia]
        dlon = np.where(dlon > math.pi, dlon - 2.0 * math.pi, np.where(dlon < -math.pi, dlon + 2.0 * math.pi, dlon))
        cosm = p.ch[ia] * p.ch[ja] - p.sh[ia] * p.sh[ja]
        dx = EARTH_RADIUS_M * dlon * cosm
        dy = EARTH_RADIUS_M * (p.py[ja] - p.py[ia])
        if not velocities:
            return dx, dy, None, None
        sinm = p.sh[ia] * p.ch[ja] + p.ch[ia] * p.sh[ja]
        g = 0.5 * dlon * sinm
        g2 = g * g
        sg = g * (1.0 - g2 * (1.0 / 6.0 - g2 * (1.0 / 120.0)))
        cg = 1.0 - g2 * (0.5 - g2 * (1.0 / 24.0))
        dvx = cg * (p.vx[ja] - p.vx[ia]) - sg * (p.vy[ja] + p.vy[ia])
        dvy = cg * (p.vy[ja] - p.vy[ia]) + sg * (p.vx[ja] + p.vx[ia])
        return dx, dy, dvx, dvy
    dx = p.px[ja] - p.px[ia]
    dy = p.py[ja] - p.py[ia]
    if not velocities:
        return dx, dy, None, None
    return dx, dy, p.vx[ja] - p.vx[ia], p.vy[ja] - p.vy[ia]


def _los_nmac(d2: np.ndarray, adh: np.ndarray, mn: PairMinima) -> tuple[np.ndarray, np.ndarray]:
    """LoS and NMAC now from the squared horizontal distance and |dh| (the threshold convention)."""
    return (d2 < mn.Rd * mn.Rd) & (adh < mn.H), (d2 < mn.Rn * mn.Rn) & (adh < mn.Hn)


def _pairs_numpy_body(p: _Prepared, ia: np.ndarray, ja: np.ndarray, m: SeparationMinima):
    mn = pair_minima(m)
    R, Rd, H, T = mn.R, mn.Rd, mn.H, mn.T  # decisions on Rd = R - tol; the entry/exit times use the exact R
    dx, dy, dvx, dvy = _pair_offsets(p, ia, ja)
    dh = p.h[ja] - p.h[ia]
    dvz = p.vz[ja] - p.vz[ia]
    d2 = dx * dx + dy * dy
    vr2 = dvx * dvx + dvy * dvy
    moving = vr2 > 0.0
    safe_vr2 = np.where(moving, vr2, 1.0)
    vr = np.sqrt(safe_vr2)
    tcpa = np.where(moving, -(dx * dvx + dy * dvy) / safe_vr2, 0.0)
    dcpa = np.where(moving, np.abs(dx * dvy - dy * dvx) / vr, np.sqrt(d2))
    hor = dcpa < Rd
    dth = np.sqrt(np.where(hor, R * R - dcpa * dcpa, 0.0)) / vr
    h_in = np.where(moving, tcpa - dth, -np.inf)
    h_out = np.where(moving, tcpa + dth, np.inf)
    # the decision uses the cylinder of radius R - tol (a pair exactly R apart and diverging has
    # left it: its exact-R exit time may round to +1e-15 s); the reported times use the exact R
    dth_d = np.sqrt(np.where(hor, Rd * Rd - dcpa * dcpa, 0.0)) / vr
    hd_in = np.where(moving, tcpa - dth_d, -np.inf)
    hd_out = np.where(moving, tcpa + dth_d, np.inf)
    level = dvz == 0.0
    safe_dvz = np.where(level, 1.0, dvz)
    t1 = (-H - dh) / safe_dvz
    t2 = (H - dh) / safe_dvz
    adh = np.abs(dh)
    inside_v = adh < H
    v_in = np.where(level, np.where(inside_v, -np.inf, np.inf), np.minimum(t1, t2))
    v_out = np.where(level, np.where(inside_v, np.inf, -np.inf), np.maximum(t1, t2))
    t_in = np.maximum(h_in, v_in)
    t_out = np.minimum(h_out, v_out)
    td_in = np.maximum(hd_in, v_in)
    td_out = np.minimum(hd_out, v_out)
    conflict = hor & (td_in <= td_out) & (td_out > 0.0) & (td_in < T)
    los, nmac = _los_nmac(d2, adh, mn)
    keep = conflict | los
    return keep, tcpa, dcpa, t_in, t_out, los, nmac


def _too_much_work(pairs: int, what: str) -> None:
    if pairs > MAX_PAIR_WORK:
        raise ValueError(
            f"detect: about {pairs:,} {what} to evaluate, more than {MAX_PAIR_WORK:,} in one call "
            "(traffic this dense or this large is not one airspace): detect on parts of it "
            "(a region, fewer scenarios at once) or with a shorter look-ahead"
        )


def _brute(
    p: _Prepared, m: SeparationMinima, batch_shape: tuple[int, int] | None, chunk_pairs: int, agents: int | None = None
) -> Conflicts:
    if batch_shape is None:
        _too_much_work(p.px.shape[0] * (p.px.shape[0] - 1) // 2, "aircraft pairs")
    else:
        ti, tj = pair_template(batch_shape[1], agents)
        _too_much_work(batch_shape[0] * ti.size, "aircraft pairs")
    parts = []
    kept = [0]

    def run(ia, ja, bidx):
        keep, *vals = _pairs_numpy(p, ia, ja, m)
        sel = np.flatnonzero(keep)
        kept[0] += sel.size
        if kept[0] > MAX_CONFLICTS:
            raise ValueError(
                f"detect: more than {MAX_CONFLICTS:,} conflict pairs (traffic this dense is not an "
                "airspace: check the input's positions, or detect on parts of it)"
            )
        if sel.size:
            parts.append(
                (
                    bidx[sel] if bidx is not None else np.zeros(sel.size, np.int64),
                    ia[sel],
                    ja[sel],
                    *(v[sel] for v in vals),
                )
            )

    if batch_shape is None:
        n = p.px.shape[0]
        row = 0
        while row < n - 1:
            # rows [row, stop) paired with every later aircraft: at most ~chunk_pairs pairs
            width = n - row - 1
            stop = min(n - 1, row + max(1, chunk_pairs // max(width, 1)))
            ii, jj = [], []
            for r in range(row, stop):  # rows of the block, not pairs: vectorised over j
                jj.append(np.arange(r + 1, n, dtype=np.int64))
                ii.append(np.full(n - r - 1, r, dtype=np.int64))
            run(np.concatenate(ii), np.concatenate(jj), None)
            row = stop
    else:
        nb, n = batch_shape
        per = max(1, chunk_pairs // max(ti.size, 1))
        for b0 in range(0, nb, per):
            bs = np.arange(b0, min(nb, b0 + per), dtype=np.int64)
            bidx = np.repeat(bs, ti.size)
            ia = (bidx * n + np.tile(ti, bs.size)).astype(np.int64)
            ja = (bidx * n + np.tile(tj, bs.size)).astype(np.int64)
            run(ia, ja, bidx)
    if not parts:
        return _empty_conflicts()
    batch, i, j, tcpa, dcpa, t_in, t_out, los, nmac = (np.concatenate(c) for c in zip(*parts))
    return Conflicts(batch=batch, i=i, j=j, tcpa=tcpa, dcpa=dcpa, t_in=t_in, t_out=t_out, los=los, nmac=nmac)


# ----------------------------------------------------------------------------------------
# Pruned: sweep of latitude (or y) rows of look-ahead midpoints, numba
# ----------------------------------------------------------------------------------------
SweepGrid = namedtuple("SweepGrid", "orig key_u key_w row_h row_of row_start row_u_halfwidth wrap")
"""The pruned sweep's index of the aircraft in (row, u) order: ``orig`` (caller's index of each),
``key_u`` (midpoint longitude or x), ``key_w`` (midpoint latitude or y), ``row_h`` (row height),
``row_of`` (each one's row), ``row_start`` (first index of each row, and the end), ``row_u_halfwidth``
(the u window of rows r and r+1) and ``wrap`` (u is a longitude: scan the window's images across +-pi)."""


@njit(nogil=True)
def _lower_bound(a, lo, hi, x):
    """First index k in [lo, hi) with a[k] >= x (a sorted ascending on that range)."""
    while lo < hi:
        mid = (lo + hi) >> 1
        if a[mid] < x:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(nogil=True)
def _sweep_range(k0, k1, tr, grid, mn, oi, oj, ov, base, cap):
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
                a = _lower_bound(key_u, s0, s1, lo)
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
def _sweep(tr, grid, mn, n_chunks, cap):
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
        counts[c] = _sweep_range(k0, k1, tr, grid, mn, oi, oj, ov, c * cap, cap)
    return oi, oj, ov, counts


def _candidate_estimate(u: np.ndarray, row: np.ndarray, halfwidth: np.ndarray) -> int:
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


def _pruned(p: _Prepared, m: SeparationMinima) -> Conflicts:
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
    _too_much_work(_candidate_estimate(u_key[order], row_sorted, halfwidth), "candidate pairs")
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
    mn = pair_minima(m)
    n_chunks = 4 * numba.get_num_threads()
    cap = 8 * (n // n_chunks + 1) + 256  # pairs kept per chunk; doubled and retried if exceeded
    while True:
        oi, oj, ov, counts = _sweep(tr, grid, mn, n_chunks, cap)
        if (counts >= 0).all():
            break
        if int(np.abs(counts).sum()) > MAX_CONFLICTS:
            raise ValueError(
                f"detect: more than {MAX_CONFLICTS:,} conflict pairs (traffic this dense is not an "
                "airspace: check the input's positions, or detect on parts of it)"
            )
        cap = int(np.abs(counts).max())  # exactly what the fullest chunk needs
    keep = (np.arange(cap)[None, :] < counts[:, None]).ravel()
    oi, oj, ov = oi[keep], oj[keep], ov[keep]
    if oi.size == 0:
        return _empty_conflicts()
    srt = np.argsort(oi * n + oj)  # (i, j) order; i, j < n so the key is unique
    oi, oj, ov = oi[srt], oj[srt], ov[srt]
    return Conflicts.from_values(np.zeros(oi.size, np.int64), oi, oj, ov)


# ----------------------------------------------------------------------------------------
# Public API
# ----------------------------------------------------------------------------------------
def _run(
    p: _Prepared,
    active: np.ndarray,
    minima: SeparationMinima,
    method: Method,
    batch_shape,
    chunk_pairs,
    agents: int | None = None,
):
    if method not in ("auto", "brute", "pruned"):
        raise ValueError(f"detect: method must be 'auto', 'brute' or 'pruned', got {method!r}")
    if batch_shape is not None:
        if method == "pruned":
            raise ValueError("detect: the pruned path takes one scenario; use method='brute' or 'auto' for a batch")
        flat = _brute(p, minima, batch_shape, chunk_pairs, agents)
        n = batch_shape[1]
        c = replace(flat, i=flat.i - flat.batch * n, j=flat.j - flat.batch * n)
        keep = active.ravel()[flat.i] & active.ravel()[flat.j]
        return _select(c, keep)
    idx = np.flatnonzero(active)
    if idx.size < active.size:
        p = _Prepared(p.geodetic, *(a[idx] for a in (p.px, p.py, p.ch, p.sh, p.vx, p.vy, p.h, p.vz)))
    n = idx.size
    if method == "auto":
        polar = p.geodetic and n > 0 and float(np.abs(p.py).max()) > _PRUNE_MAX_LAT
        method = "pruned" if (n >= PRUNE_MIN_N and not polar) else "brute"
    if n < 2:
        c = _empty_conflicts()
    elif method == "pruned":
        c = _pruned(p, minima)
    else:
        c = _brute(p, minima, None, chunk_pairs)
    if idx.size < active.size:
        c = replace(c, i=idx[c.i], j=idx[c.j])
    if agents is not None:
        c = _select(c, c.i < agents)
    return c


def _select(c: Conflicts, keep: np.ndarray) -> Conflicts:
    return Conflicts(**{f.name: getattr(c, f.name)[keep] for f in fields(c)})


def detect(
    state: TrafficState,
    minima: SeparationMinima | None = None,
    method: Method = "auto",
    chunk_pairs: int = 1 << 20,
    agents: int | None = None,
) -> Conflicts:
    """State-based conflict detection on a (possibly batched) geodetic traffic state.

    ``method``: ``"brute"`` (numpy, all pairs, memory bounded by ``chunk_pairs``), ``"pruned"``
    (numba sweep, one scenario) or ``"auto"`` (pruned from :data:`PRUNE_MIN_N` aircraft on).
    ``agents``: only the pairs that involve one of the first ``agents`` aircraft (the batched brute
    path then evaluates only those pairs: an environment's agents among surrounding traffic).
    Inactive aircraft slots are ignored. Returns :class:`Conflicts`.
    """
    if agents is not None and not (isinstance(agents, (int, np.integer)) and agents >= 1):
        raise ValueError(f"detect: agents must be an integer >= 1, got {agents!r}")
    minima = minima or SeparationMinima.enroute()
    _check_finite(lat=state.lat, lon=state.lon, alt=state.alt, gs=state.gs, trk=state.trk, vs=state.vs)
    if state.batched:
        p = _prepare_geodetic(*(getattr(state, k).ravel() for k in ("lat", "lon", "alt", "gs", "trk", "vs")))
        return _run(p, state.active, minima, method, state.shape, chunk_pairs, agents)
    p = _prepare_geodetic(state.lat, state.lon, state.alt, state.gs, state.trk, state.vs)
    return _run(p, state.active, minima, method, None, chunk_pairs, agents)


@dataclass(frozen=True, eq=False)
class Separation:
    """Every pair of active aircraft of a batched state now (named equal-length arrays)."""

    batch: np.ndarray
    """Scenario index, int64."""
    i: np.ndarray
    """First aircraft index (< j), int64."""
    j: np.ndarray
    """Second aircraft index, int64."""
    dist_m: np.ndarray
    """Horizontal distance [m] (the detector's local flat earth)."""
    dalt_m: np.ndarray
    """|altitude difference| [m]."""
    los: np.ndarray
    """Loss of separation now: exactly :func:`detect`'s ``los`` rule."""
    nmac: np.ndarray
    """Inside the NMAC volume now: exactly :func:`detect`'s ``nmac`` rule."""


def separation(state: TrafficState, minima: SeparationMinima | None = None, agents: int | None = None) -> Separation:
    """Distances, LoS and NMAC of every pair of a batched (B, N) state now -- no prediction, so
    far cheaper than :func:`detect` (environments sample LoS with it between decisions).
    ``agents``: only the pairs that involve one of the first ``agents`` slots."""
    minima = minima or SeparationMinima.enroute()
    if not state.batched:
        raise ValueError("separation takes a batched (B, N) state")
    nb, n = state.shape
    p = _prepare_geodetic(*(getattr(state, k).ravel() for k in ("lat", "lon", "alt", "gs", "trk", "vs")))
    ti, tj = pair_template(n, agents)
    bidx = np.repeat(np.arange(nb, dtype=np.int64), ti.size)
    ia = bidx * n + np.tile(ti, nb)
    ja = bidx * n + np.tile(tj, nb)
    dx, dy, _, _ = _pair_offsets(p, ia, ja, velocities=False)
    d2 = dx * dx + dy * dy
    adh = np.abs(p.h[ja] - p.h[ia])
    los, nmac = _los_nmac(d2, adh, pair_minima(minima))
    act = state.active.ravel()
    ok = act[ia] & act[ja]
    return Separation(bidx[ok], (ia - bidx * n)[ok], (ja - bidx * n)[ok], np.sqrt(d2[ok]), adh[ok], los[ok], nmac[ok])


def detect_enu(
    x,
    y,
    alt,
    vx,
    vy,
    vs,
    minima: SeparationMinima | None = None,
    method: Method = "auto",
    active=None,
    chunk_pairs: int = 1 << 20,
) -> Conflicts:
    """Conflict detection on planar local coordinates: x/y east/north [m], alt [m],
    velocities vx/vy/vs [m/s]; arrays (N,) or (B, N). Same formulas and paths as :func:`detect`."""
    minima = minima or SeparationMinima.enroute()
    arrs = [np.asarray(a, dtype=np.float64) for a in (x, y, alt, vx, vy, vs)]
    shape = arrs[0].shape
    if any(a.shape != shape for a in arrs) or len(shape) not in (1, 2):
        raise ValueError(
            f"detect_enu: x, y, alt, vx, vy, vs must share one shape (N,) or (B, N); got {[a.shape for a in arrs]}"
        )
    _check_finite(**dict(zip(("x", "y", "alt", "vx", "vy", "vs"), arrs)))
    active = np.ones(shape, bool) if active is None else np.broadcast_to(np.asarray(active, bool), shape)
    flat = [np.ascontiguousarray(a.ravel()) for a in arrs]
    zeros = np.zeros_like(flat[0])
    p = _Prepared(False, flat[0], flat[1], zeros, zeros, flat[3], flat[4], flat[2], flat[5])
    return _run(p, active, minima, method, shape if len(shape) == 2 else None, chunk_pairs)


def warm_up() -> None:
    """Load (or compile, the first time) the numba kernels, so a timed call measures detection."""
    x = np.array([0.0, 1000.0, 2000.0])
    z = np.zeros(3)
    _pruned(_Prepared(False, x, z, z, z, z, z, z, z), SeparationMinima())
