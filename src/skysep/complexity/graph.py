r"""The interdependency graph of each time step (report §7, "Spatiotemporal Graph Indicators").

Aircraft are nodes; for every pair at one instant, with horizontal (great-circle) distance
:math:`d_h` and altitude difference :math:`d_v`:

.. math::
    w_h = \begin{cases}1 & d_h \le H\\ 0 & d_h \ge th_h\\ \frac{th_h - d_h}{th_h - H} & \text{else}\end{cases}\qquad
    w_v = \text{the same with } d_v, V, th_v\qquad
    w = \frac{w_h + w_v}{2} \text{ if } w_h > 0 \wedge w_v > 0 \text{ else no edge}

Defaults H = 5 NM, V = 1000 ft, th_h = 30 NM, th_v = 3000 ft. The graph of a whole trajectory
grid is built at once and kept sparse: nodes are the rows of the grid (one per aircraft and
step), edges only join nodes of the same step. Candidate pairs come from one KD-tree
(scipy.spatial.cKDTree) over the nodes' Earth-centred coordinates with the step as a fourth
coordinate spaced far apart, queried at the chord radius th_h (a chord never exceeds its arc,
so no pair is missed); the exact haversine distance and the altitude filter decide. The
``brute`` build evaluates every pair of every step densely and gives the identical graph.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from skysep import geo, units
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


def ramp(d, full, zero):
    """1 for d <= full, 0 for d >= zero, linear in between (vectorised). A distance within
    :data:`skysep.units.LENGTH_TOL_M` of ``full`` or ``zero`` counts as on it: two aircraft exactly
    3000 ft apart, whatever the rounding of their conversion to metres, have w_v = 0 exactly."""
    d = units.snap(d, full, zero)
    return np.clip((zero - d) / (zero - full), 0.0, 1.0)


def pair_weights(dh, dv, th: GraphThresholds):
    """(wh, wv, w) of pairs with horizontal distance dh [m] and vertical distance dv [m];
    w is 0 where either ramp is 0 (no edge)."""
    wh = ramp(dh, th.h_m, th.thresh_h_m)
    wv = ramp(np.abs(dv), th.v_m, th.thresh_v_m)
    w = np.where((wh > 0) & (wv > 0), 0.5 * (wh + wv), 0.0)
    return wh, wv, w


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
    dh = geo.distance(grid.lat[i], grid.lon[i], grid.lat[j], grid.lon[j])
    dv = np.abs(grid.alt[j] - grid.alt[i])
    _, _, w = pair_weights(dh, dv, th)
    keep = w > 0
    i, j, dh, dv, w = i[keep], j[keep], dh[keep], dv[keep], w[keep]
    order = np.lexsort((j, i))
    return InterdependencyGraph(int(grid.lat.size), grid.step, i[order], j[order], w[order], dh[order], dv[order])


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
        clat = np.cos(grid.lat)
        pts = np.empty((n, 4))
        pts[:, 0] = EARTH_RADIUS_M * clat * np.cos(grid.lon)
        pts[:, 1] = EARTH_RADIUS_M * clat * np.sin(grid.lon)
        pts[:, 2] = EARTH_RADIUS_M * np.sin(grid.lat)
        pts[:, 3] = grid.step * (10.0 * th.thresh_h_m)  # other steps are beyond reach
        pairs = cKDTree(pts).query_pairs(th.thresh_h_m * (1 + 1e-9) + 1e-3, output_type="ndarray")
        i = np.minimum(pairs[:, 0], pairs[:, 1]).astype(np.int64)
        j = np.maximum(pairs[:, 0], pairs[:, 1]).astype(np.int64)
        near_v = units.below(np.abs(grid.alt[j] - grid.alt[i]), th.thresh_v_m)
        return _finish(grid, i[near_v], j[near_v], th)
    if method == "brute":
        ii, jj = [], []
        for k in range(grid.n_steps):  # steps, each vectorised over all its pairs
            a, b = grid.offsets[k], grid.offsets[k + 1]
            ti, tj = np.triu_indices(b - a, k=1)
            ii.append(ti + a)
            jj.append(tj + a)
        return _finish(grid, np.concatenate(ii).astype(np.int64), np.concatenate(jj).astype(np.int64), th)
    raise ValueError(f"build_graph: method must be 'sparse' or 'brute', got {method!r}")
