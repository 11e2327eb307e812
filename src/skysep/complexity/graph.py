r"""The interdependency graph of each time step (report §7, "Spatiotemporal Graph Indicators").

Aircraft are nodes; for every pair at one instant, with horizontal (great-circle) distance
:math:`d_h` and altitude difference :math:`d_v`:

.. math::
    w_h = \begin{cases}1 & d_h \le H\\ 0 & d_h \ge th_h\\ \frac{th_h - d_h}{th_h - H} & \text{else}\end{cases}\qquad
    w_v = \text{the same with } d_v, V, th_v\qquad
    w = \frac{w_h + w_v}{2} \text{ if } w_h > 0 \wedge w_v > 0 \text{ else no edge}

Defaults H = 5 NM, V = 1000 ft, th_h = 30 NM, th_v = 3000 ft. The graph of a whole trajectory
grid is built at once and kept sparse: nodes are the rows of the grid (one per aircraft and
step), edges only join nodes of the same step. Candidate pairs come from a compiled sweep, steps
in parallel (:func:`_step_candidates`): each step's aircraft in latitude rows of height th_h,
sorted by longitude, each one compared with the later ones of its row and all of the next row
within the longitude window that an arc of th_h can span at the rows' highest latitude (across
the antimeridian too), then kept where their Earth-centred chord is within th_h (a chord never
exceeds its arc, so no pair is missed) and the altitude filter passes; the exact haversine distance
decides. The ``brute`` build evaluates every pair of every step densely and gives the identical
graph. (The sweep replaced one scipy KD-tree over all nodes with the step as a fourth coordinate:
a third of a continental day's run, single-threaded.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from skysep import units
from skysep._jit import njit
from skysep.conflicts.sweep import lower_bound
from skysep.traffic.trajectories import TrajectoryGrid
from skysep.units import EARTH_RADIUS_M, FT, NM


@dataclass(frozen=True)
class GraphThresholds:
    """Interdependency ramps (SI): weight 1 inside (H, V), falling linearly to 0 at (th_h, th_v).

    Distances within :data:`skysep.units.LENGTH_TOL_M` of a threshold count as on it."""

    h_m: float = 5.0 * NM
    """H: horizontal separation minimum [m], full weight at or below."""
    v_m: float = 1000.0 * FT
    """V: vertical separation minimum [m], full weight at or below."""
    thresh_h_m: float = 30.0 * NM
    """th_h: horizontal distance [m] at and beyond which there is no interdependency."""
    thresh_v_m: float = 3000.0 * FT
    """th_v: vertical distance [m] at and beyond which there is no interdependency."""

    def __post_init__(self) -> None:
        if not (0 < self.h_m < self.thresh_h_m and 0 < self.v_m < self.thresh_v_m):
            raise ValueError("GraphThresholds: need 0 < H < thresh_h and 0 < V < thresh_v")


@njit(nogil=True)
def _ramp(d, full, zero):
    """:func:`ramp` of one distance (the one implementation: :func:`ramp`, :func:`pair_weights` and
    the graph's edges all come here)."""
    if abs(d - full) <= units.LENGTH_TOL_M:
        d = full
    if abs(d - zero) <= units.LENGTH_TOL_M:
        d = zero
    return min(max((zero - d) / (zero - full), 0.0), 1.0)


@njit(nogil=True)
def _pair_weight(dh, dv, h, th_h, v, th_v):
    """(wh, wv, w) of one pair (:func:`pair_weights`)."""
    wh, wv = _ramp(dh, h, th_h), _ramp(abs(dv), v, th_v)
    return wh, wv, (0.5 * (wh + wv) if (wh > 0.0 and wv > 0.0) else 0.0)


@njit(nogil=True, parallel=True)
def _weights(dh, dv, h, th_h, v, th_v, wh, wv, w):
    for k in numba.prange(dh.size):
        wh[k], wv[k], w[k] = _pair_weight(dh[k], dv[k], h, th_h, v, th_v)


@njit(nogil=True, parallel=True)
def _ramps(d, full, zero, out):
    for k in numba.prange(d.size):
        out[k] = _ramp(d[k], full, zero)


def ramp(d, full, zero):
    """1 for d <= full, 0 for d >= zero, linear in between (vectorised). A distance within
    :data:`skysep.units.LENGTH_TOL_M` of ``full`` or ``zero`` counts as on it: two aircraft exactly
    3000 ft apart, whatever the rounding of their conversion to metres, have w_v = 0 exactly."""
    d = np.asarray(d, dtype=np.float64)
    out = np.empty(d.size)
    _ramps(np.ascontiguousarray(d).ravel(), float(full), float(zero), out)
    return out.reshape(d.shape)


def pair_weights(dh, dv, th: GraphThresholds):
    """(wh, wv, w) of pairs with horizontal distance dh [m] and vertical distance dv [m];
    w is 0 where either ramp is 0 (no edge)."""
    dh, dv = np.broadcast_arrays(np.asarray(dh, dtype=np.float64), np.asarray(dv, dtype=np.float64))
    shape = dh.shape
    dh, dv = np.ascontiguousarray(dh).ravel(), np.ascontiguousarray(dv).ravel()
    wh, wv, w = np.empty(dh.size), np.empty(dh.size), np.empty(dh.size)
    _weights(dh, dv, th.h_m, th.thresh_h_m, th.v_m, th.thresh_v_m, wh, wv, w)
    return wh.reshape(shape), wv.reshape(shape), w.reshape(shape)


@dataclass(frozen=True, eq=False)
class InterdependencyGraph:
    """Weighted undirected graph of every step of a grid. Nodes are grid rows (``node_step`` gives
    each node's step); edges (i < j, same step) with weight w in (0, 1], sorted by (i, j)."""

    n_nodes: int
    node_step: np.ndarray
    i: np.ndarray
    j: np.ndarray
    w: np.ndarray
    dh: np.ndarray
    """Horizontal distance of each edge [m]."""
    dv: np.ndarray
    """Vertical distance of each edge [m]."""

    def __eq__(self, other):
        if not isinstance(other, InterdependencyGraph):
            return NotImplemented
        return self.n_nodes == other.n_nodes and all(
            np.array_equal(getattr(self, k), getattr(other, k)) for k in ("node_step", "i", "j", "w", "dh", "dv")
        )

    @property
    def edge_step(self) -> np.ndarray:
        return self.node_step[self.i]

    def matrix(self):
        """Symmetric sparse weight matrix (CSR, n_nodes x n_nodes)."""
        from scipy.sparse import csr_matrix

        return csr_matrix(
            (np.r_[self.w, self.w], (np.r_[self.i, self.j], np.r_[self.j, self.i])), shape=(self.n_nodes, self.n_nodes)
        )


def _finish(grid: TrajectoryGrid, i, j, th: GraphThresholds) -> InterdependencyGraph:
    """The graph of the candidate pairs (i, j), sorted by (i, j): the exact distances, the weights,
    the pairs with an edge (one compiled pass, pairs in parallel: numpy's haversine and ramps were
    twenty array passes over a day's 50 M candidates)."""
    dh, dv, w = np.empty(i.size), np.empty(i.size), np.empty(i.size)
    _edges(grid.lat, grid.lon, grid.alt, i, j, th.h_m, th.thresh_h_m, th.v_m, th.thresh_v_m, dh, dv, w)
    keep = w > 0  # the candidates come sorted by (i, j), so the edges are
    return InterdependencyGraph(int(grid.lat.size), grid.step, i[keep], j[keep], w[keep], dh[keep], dv[keep])


@njit(nogil=True, parallel=True)
def _edges(lat, lon, alt, i, j, h, th_h, v, th_v, dh, dv, w):
    """Each pair's great-circle distance (:func:`skysep.geo.distance`'s haversine, written out),
    altitude difference and weight (:func:`_ramp`)."""
    for k in numba.prange(i.size):
        a, b = i[k], j[k]
        hav = (
            math.sin((lat[b] - lat[a]) / 2.0) ** 2
            + math.cos(lat[a]) * math.cos(lat[b]) * math.sin((lon[b] - lon[a]) / 2.0) ** 2
        )
        dh[k] = 2.0 * EARTH_RADIUS_M * math.asin(math.sqrt(min(max(hav, 0.0), 1.0)))
        dv[k] = abs(alt[b] - alt[a])
        _, _, w[k] = _pair_weight(dh[k], dv[k], h, th_h, v, th_v)


@njit(nogil=True)
def _rows_by_lon(lat, lon, a, b, dlat, order):
    """Order nodes [a, b) by (latitude row, longitude) into order[a:b]; returns (the row of each in
    that order, their longitudes in that order, row starts relative to a, the rows' lowest latitude)."""
    m = b - a
    lat0 = lat[a]
    for k in range(a, b):
        lat0 = min(lat0, lat[k])
    row = np.empty(m, np.int64)
    key = np.empty(m, np.float64)
    for q in range(m):
        row[q] = int(math.floor((lat[a + q] - lat0) / dlat))
        key[q] = row[q] * 8.0 + (lon[a + q] + math.pi)  # lon + pi in [0, 2pi]: rows stay apart
    n_rows = row.max() + 1
    by = np.argsort(key, kind="mergesort")
    rows = np.empty(m, np.int64)
    slon = np.empty(m, np.float64)
    start = np.zeros(n_rows + 1, np.int64)
    for q in range(m):
        order[a + q] = a + by[q]
        rows[q] = row[by[q]]
        slon[q] = lon[a + by[q]]
        start[rows[q] + 1] += 1
    for t in range(n_rows):
        start[t + 1] += start[t]
    return rows, slon, start, lat0


@njit(nogil=True, parallel=True)
def _step_candidates(lat, lon, alt, offsets, r, dlat, v_lim, order, at, cap, out_i, out_j, got):
    """Candidate pairs of every step, steps in parallel: step k's first ``cap[k]``
    written from ``at[k]`` on into out_i/out_j (i < j, sorted by (i, j): a per-step sort while the
    block is in cache, where a global lexsort of a 4-hour continental window's 8 M candidates was a
    tenth of its graph's cost) and all of them counted into ``got[k]`` (more than ``cap[k]``: the
    block is incomplete, run the step again with room for them). A candidate: the same step,
    latitude rows r or r+1 (the later ones of its own row), within the longitude window that an arc
    of ``r`` spans at the rows' highest latitude (and its image across +-pi), Earth-centred chord
    <= r, and altitude difference < ``v_lim``."""
    n_steps = offsets.shape[0] - 1
    half = math.sin(0.5 * r / EARTH_RADIUS_M)
    r2 = r * r
    two_pi = 2.0 * math.pi
    for k in numba.prange(n_steps):
        a, b = offsets[k], offsets[k + 1]
        if b - a < 2:
            got[k] = 0
            continue
        rows, slon, start, lat0 = _rows_by_lon(lat, lon, a, b, dlat, order)
        n_rows = start.shape[0] - 1
        # each node's Earth-centred unit vector once (the same expressions as per candidate before:
        # the same bits), not four transcendentals per candidate pair
        ux, uy, uz = np.empty(b - a), np.empty(b - a), np.empty(b - a)
        for q in range(b - a):
            cq = math.cos(lat[a + q])
            ux[q], uy[q], uz[q] = cq * math.cos(lon[a + q]), cq * math.sin(lon[a + q]), math.sin(lat[a + q])
        found = 0
        pos = at[k]
        for q in range(b - a):
            p = order[a + q]
            rq = rows[q]
            lat_hi = min(max(abs(lat0 + rq * dlat), abs(lat0 + (rq + 2) * dlat)), 0.5 * math.pi)
            c = math.cos(lat_hi)
            # sin(dlon/2) <= sin(arc/2R) / cos(lat) for any arc at latitudes up to lat_hi (haversine)
            w = 2.0 * math.asin(half / c) * 1.01 + 1e-12 if half < c else 4.0 * math.pi
            xp, yp, zp = ux[p - a], uy[p - a], uz[p - a]
            lp = slon[q]
            for rr in range(rq, min(rq + 2, n_rows)):
                s0 = q + 1 if rr == rq else start[rr]
                s1 = start[rr + 1]
                for image in range(3):  # the window, then its images across -pi and +pi
                    if w >= math.pi:
                        if image > 0:
                            break
                        lo, hi = -np.inf, np.inf
                    elif image == 0:
                        lo, hi = lp - w, lp + w
                    elif image == 1:
                        if lp - w >= -math.pi:
                            continue
                        lo, hi = lp - w + two_pi, np.inf
                    else:
                        if lp + w < math.pi:
                            continue
                        lo, hi = -np.inf, lp + w - two_pi
                    for t in range(lower_bound(slon, s0, s1, lo), s1):
                        if slon[t] > hi:
                            break
                        o = order[a + t]
                        if not abs(alt[o] - alt[p]) < v_lim:
                            continue
                        dx = EARTH_RADIUS_M * (ux[o - a] - xp)
                        dy = EARTH_RADIUS_M * (uy[o - a] - yp)
                        dz = EARTH_RADIUS_M * (uz[o - a] - zp)
                        if dx * dx + dy * dy + dz * dz > r2:
                            continue
                        if found < cap[k]:
                            out_i[pos + found] = min(p, o)
                            out_j[pos + found] = max(p, o)
                        found += 1
        got[k] = found
        if 1 < found <= cap[k]:
            m = b - a
            key = np.empty(found, np.int64)
            for t in range(found):
                key[t] = (out_i[pos + t] - a) * m + (out_j[pos + t] - a)  # unique within the step
            srt = np.argsort(key)
            si, sj = out_i[pos : pos + found][srt], out_j[pos : pos + found][srt]
            out_i[pos : pos + found] = si
            out_j[pos : pos + found] = sj


CANDIDATES_PER_NODE = 6
"""Room for candidate pairs per node in :func:`build_graph`'s one pass (more: a second pass)."""


def build_graph(
    grid: TrajectoryGrid, thresholds: GraphThresholds | None = None, method: str = "sparse"
) -> InterdependencyGraph:
    """The interdependency graph of every step of ``grid`` (see the module docstring)."""
    th = thresholds or GraphThresholds()
    n = grid.lat.size
    if n < 2:
        z = np.zeros(0, np.int64)
        return InterdependencyGraph(int(n), grid.step, z, z, np.zeros(0), np.zeros(0), np.zeros(0))
    if method == "sparse":
        r = th.thresh_h_m * (1 + 1e-9) + 1e-3  # chord radius: a chord never exceeds its arc
        dlat = r / EARTH_RADIUS_M * (1.0 + 1e-6) + 1e-12  # row height: an arc of r spans at most this
        v_lim = th.thresh_v_m - units.LENGTH_TOL_M  # units.below
        args = (grid.lat, grid.lon, grid.alt, np.asarray(grid.offsets, np.int64), r, dlat, v_lim)
        # One pass with room for CANDIDATES_PER_NODE candidates a node (a continental day has ~2);
        # when a step needs more (a dense sector), every step runs again with exactly its count.
        order = np.empty(n, np.int64)
        cap = CANDIDATES_PER_NODE * np.diff(grid.offsets).astype(np.int64) + 16
        got = np.zeros(grid.n_steps, np.int64)
        for _ in range(2):
            at = np.cumsum(cap) - cap
            i, j = np.empty(int(cap.sum()), np.int64), np.empty(int(cap.sum()), np.int64)
            _step_candidates(*args, order, at, cap, i, j, got)
            if (got <= cap).all():
                break
            cap = got.copy()
        idx = np.repeat(at - (np.cumsum(got) - got), got) + np.arange(int(got.sum()))  # the filled blocks
        return _finish(grid, i[idx], j[idx], th)
    if method == "brute":
        ii, jj = [], []
        for k in range(grid.n_steps):  # steps, each vectorised over all its pairs
            a, b = grid.offsets[k], grid.offsets[k + 1]
            ti, tj = np.triu_indices(b - a, k=1)
            ii.append(ti + a)
            jj.append(tj + a)
        return _finish(grid, np.concatenate(ii).astype(np.int64), np.concatenate(jj).astype(np.int64), th)
    raise ValueError(f"build_graph: method must be 'sparse' or 'brute', got {method!r}")
