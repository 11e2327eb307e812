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
from dataclasses import dataclass, fields, replace
from typing import Literal

import numba
import numpy as np

from skysep._jit import njit
from skysep.conflicts import sweep
from skysep.conflicts.minima import SeparationMinima
from skysep.conflicts.pairs import (
    PairMinima,
    PairTraffic,
    pair_minima,
    pair_template,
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
def prepare_geodetic(lat, lon, alt, gs, trk, vs) -> PairTraffic:
    """The :class:`~skysep.conflicts.pairs.PairTraffic` of geodetic fields [rad, m, m/s] (contiguous float64)."""
    lat, lon, alt, gs, trk, vs = (np.ascontiguousarray(a, dtype=np.float64) for a in (lat, lon, alt, gs, trk, vs))
    trig = np.empty((4, lat.shape[0]))  # numpy's allocation: huge pages for large arrays
    _trig(lat, gs, trk, trig)
    return PairTraffic(True, lon, lat, trig[0], trig[1], trig[2], trig[3], alt, vs)


@njit(nogil=True, parallel=True)
def _trig(lat, gs, trk, out):
    """cos and sin of lat/2, and the east and north velocities, of every aircraft (in parallel:
    numpy's four transcendental passes were a fifth of a 10^6-aircraft call, single-threaded)."""
    for k in numba.prange(lat.shape[0]):
        half = 0.5 * lat[k]
        out[0, k] = math.cos(half)
        out[1, k] = math.sin(half)
        out[2, k] = gs[k] * math.sin(trk[k])
        out[3, k] = gs[k] * math.cos(trk[k])


def _check_finite(**arrays: np.ndarray) -> None:
    for name, a in arrays.items():
        if not np.all(np.isfinite(a)):
            bad = np.flatnonzero(~np.isfinite(np.asarray(a).ravel()))[0]
            raise ValueError(f"detect: field {name!r} has a non-finite value at aircraft index {bad}")


# ----------------------------------------------------------------------------------------
# Brute force: numpy over all pairs, in chunks of bounded memory
# ----------------------------------------------------------------------------------------
def _pairs_numpy(p: PairTraffic, ia: np.ndarray, ja: np.ndarray, m: SeparationMinima):
    """Evaluate pairs (ia, ja) elementwise; returns (keep, tcpa, dcpa, t_in, t_out, los, nmac)."""
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):  # a tiny dvz gives +-inf: meant
        return _pairs_numpy_body(p, ia, ja, m)


def _pair_offsets(p: PairTraffic, ia: np.ndarray, ja: np.ndarray, velocities: bool = True):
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


def _pairs_numpy_body(p: PairTraffic, ia: np.ndarray, ja: np.ndarray, m: SeparationMinima):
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
    p: PairTraffic,
    m: SeparationMinima,
    batch_shape: tuple[int, int] | None,
    chunk_pairs: int,
    agents: int | None = None,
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
def _pruned(p: PairTraffic, m: SeparationMinima) -> Conflicts:
    """The pruned path (:mod:`skysep.conflicts.sweep`) within the work and conflict limits."""
    n = p.px.shape[0]
    tr, grid = sweep.index(p, m)
    per_row = sweep.row_work(tr, grid)
    _too_much_work(int(per_row.sum()), "candidate pairs")
    mn = pair_minima(m)
    bounds = sweep.chunk_bounds(grid, per_row, 4 * numba.get_num_threads())
    cap = 8 * (int(np.diff(bounds).max()) + 1) + 256  # pairs kept per chunk; retried if exceeded
    while True:
        oi, oj, ov, counts = sweep.run(tr, grid, mn, bounds, cap)
        if (counts >= 0).all():
            break
        if int(np.abs(counts).sum()) > MAX_CONFLICTS:
            raise ValueError(
                f"detect: more than {MAX_CONFLICTS:,} conflict pairs (traffic this dense is not an "
                "airspace: check the input's positions, or detect on parts of it)"
            )
        cap = int(np.abs(counts).max())  # exactly what the fullest chunk needs
    blocks = [slice(c * cap, c * cap + int(k)) for c, k in enumerate(counts)]  # each chunk's kept rows
    oi, oj, ov = (np.concatenate([a[b] for b in blocks]) for a in (oi, oj, ov))
    if oi.size == 0:
        return _empty_conflicts()
    srt = np.argsort(oi * n + oj)  # (i, j) order; i, j < n so the key is unique
    oi, oj, ov = oi[srt], oj[srt], ov[srt]
    return Conflicts.from_values(np.zeros(oi.size, np.int64), oi, oj, ov)


# ----------------------------------------------------------------------------------------
# Public API
# ----------------------------------------------------------------------------------------
def _run(
    p: PairTraffic,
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
        p = PairTraffic(p.geodetic, *(a[idx] for a in (p.px, p.py, p.ch, p.sh, p.vx, p.vy, p.h, p.vz)))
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
        p = prepare_geodetic(*(getattr(state, k).ravel() for k in ("lat", "lon", "alt", "gs", "trk", "vs")))
        return _run(p, state.active, minima, method, state.shape, chunk_pairs, agents)
    p = prepare_geodetic(state.lat, state.lon, state.alt, state.gs, state.trk, state.vs)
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
    p = prepare_geodetic(*(getattr(state, k).ravel() for k in ("lat", "lon", "alt", "gs", "trk", "vs")))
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
    p = PairTraffic(False, flat[0], flat[1], zeros, zeros, flat[3], flat[4], flat[2], flat[5])
    return _run(p, active, minima, method, shape if len(shape) == 2 else None, chunk_pairs)


def warm_up() -> None:
    """Load (or compile, the first time) the numba kernels, so a timed call measures detection."""
    x = np.array([0.0, 1000.0, 2000.0])
    z = np.zeros(3)
    _pruned(PairTraffic(False, x, z, z, z, z, z, z, z), SeparationMinima())
