r"""Complexity indicators of the interdependency graph (report §7), per aircraft and per step.

For node i of the graph of one step with n nodes, weights :math:`w_{ij}`, adjacency
:math:`a_{ij} = [w_{ij} > 0]`, degree :math:`k_i = \sum_j a_{ij}`:

- **occupancy** :math:`n` -- the classical baseline the report compares with;
- **edge density** (global) :math:`ED = \sum_{(i,j)\in E} w_{ij} / \binom{n}{2}`, in [0, 1]; NaN for n < 2;
- **strength** :math:`s_i = \sum_j w_{ij}` (0 for an isolated aircraft);
- **clustering coefficient**, Barrat et al. (PNAS 2004) weighted form,
  :math:`CC_i = \frac{1}{s_i (k_i - 1)} \sum_{j,k} \frac{w_{ij} + w_{ik}}{2} a_{ij} a_{ik} a_{jk}`
  over ordered pairs j != k, in [0, 1]; 0 when :math:`k_i < 2`. The report prints
  :math:`w_{ij} + w_{jk}` in the numerator: a typo (with :math:`w_{jk}` the score is not bounded
  by 1 and is not Barrat's); skysep implements Barrat's :math:`w_{ij} + w_{ik}`. By symmetry of
  the sum, :math:`CC_i = \sum_j w_{ij} (A^2)_{ij} / (s_i (k_i - 1))`, where :math:`(A^2)_{ij}` of
  an edge is the number of common neighbours of i and j;
- **nearest-neighbour degree** (weighted average of the neighbours' degrees, Barrat et al.)
  :math:`NND_i = \sum_j w_{ij} k_j / s_i`, in [1, n - 1]; **NaN for an isolated aircraft** (no
  neighbour has a degree). The global NND of a step is the mean over its non-isolated aircraft,
  reported beside ``n_isolated`` so the share it speaks for is visible;
- **degree** :math:`k_i` (unweighted).

Global strength, clustering and degree are means over all the step's aircraft (isolated ones
count as 0, which they are). Everything is computed for all steps at once on the block-diagonal
graph of the whole grid, kept as sorted adjacency rows (compiled, nodes in parallel).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from skysep._jit import njit
from skysep.complexity.graph import InterdependencyGraph


@dataclass(frozen=True, eq=False)
class NodeIndicators:
    """Per-node (aircraft at a step) indicators, arrays over graph nodes."""

    degree: np.ndarray
    strength: np.ndarray
    clustering: np.ndarray
    nnd: np.ndarray


def node_indicators(g: InterdependencyGraph) -> NodeIndicators:
    """Degree, strength, Barrat clustering and NND of every node (see the module docstring)."""
    indptr, nbr, wt = _adjacency(int(g.n_nodes), g.i, g.j, g.w)
    k = np.diff(indptr).astype(np.float64)
    s, tri, wk = _node_sums(indptr, nbr, wt, k)
    denom = s * (k - 1.0)
    cc = np.where(k >= 2, tri / np.where(denom > 0, denom, 1.0), 0.0)
    nnd = np.where(s > 0, wk / np.where(s > 0, s, 1.0), np.nan)
    return NodeIndicators(k, s, cc, nnd)


# Written by hand rather than with scipy.sparse: W.multiply(A @ A) materialises the two-hop matrix
# of every step (3.6 s of a 4-hour continental window, single-threaded); counting each edge's
# common neighbours by merging two sorted rows needs no temporary and runs nodes in parallel.
@njit(nogil=True)
def _adjacency(n, i, j, w):
    """Sorted symmetric adjacency rows of the edges (i < j, sorted by (i, j)): (indptr, neighbour,
    weight). Row r holds its lower neighbours (edges (i, r), in edge order: increasing i), then its
    upper ones (edges (r, j): increasing j)."""
    lower = np.zeros(n, np.int64)
    indptr = np.zeros(n + 1, np.int64)
    for e in range(i.size):
        lower[j[e]] += 1
        indptr[i[e] + 1] += 1
        indptr[j[e] + 1] += 1
    for r in range(n):
        indptr[r + 1] += indptr[r]
    lo = indptr[:-1].copy()
    hi = indptr[:-1] + lower
    nbr = np.empty(indptr[n], np.int64)
    wt = np.empty(indptr[n], np.float64)
    for e in range(i.size):
        a, b = i[e], j[e]
        nbr[lo[b]], wt[lo[b]] = a, w[e]
        lo[b] += 1
        nbr[hi[a]], wt[hi[a]] = b, w[e]
        hi[a] += 1
    return indptr, nbr, wt


@njit(nogil=True, parallel=True)
def _node_sums(indptr, nbr, wt, k):
    """Per node: strength sum_j w_ij, the triangle sum sum_j w_ij |N(i) & N(j)| and sum_j w_ij k_j,
    each summed over the node's row in neighbour order."""
    n = indptr.size - 1
    s = np.zeros(n)
    tri = np.zeros(n)
    wk = np.zeros(n)
    for r in numba.prange(n):
        a0, a1 = indptr[r], indptr[r + 1]
        for e in range(a0, a1):
            c = nbr[e]
            s[r] += wt[e]
            wk[r] += wt[e] * k[c]
            p, q, q1, common = a0, indptr[c], indptr[c + 1], 0
            while p < a1 and q < q1:  # the common neighbours of r and c: a merge of two sorted rows
                if nbr[p] < nbr[q]:
                    p += 1
                elif nbr[p] > nbr[q]:
                    q += 1
                else:
                    common += 1
                    p += 1
                    q += 1
            tri[r] += wt[e] * common
    return s, tri, wk


def step_indicators(
    g: InterdependencyGraph, n_steps: int, nodes: NodeIndicators | None = None
) -> dict[str, np.ndarray]:
    """Per-step global indicators: n_aircraft, n_edges, edge_density, strength, clustering, nnd,
    degree, n_isolated (arrays of length n_steps)."""
    nodes = nodes or node_indicators(g)
    occ = np.bincount(g.node_step, minlength=n_steps).astype(np.float64)
    n_edges = np.bincount(g.edge_step, minlength=n_steps).astype(np.float64)
    w_sum = np.bincount(g.edge_step, weights=g.w, minlength=n_steps)
    pairs = occ * (occ - 1.0) / 2.0
    with np.errstate(invalid="ignore", divide="ignore"):
        ed = np.where(pairs > 0, w_sum / np.where(pairs > 0, pairs, 1.0), np.nan)
        mean = lambda v: np.bincount(g.node_step, weights=v, minlength=n_steps) / occ  # noqa: E731
        connected = ~np.isnan(nodes.nnd)
        n_conn = np.bincount(g.node_step, weights=connected.astype(float), minlength=n_steps)
        nnd = np.bincount(g.node_step, weights=np.where(connected, nodes.nnd, 0.0), minlength=n_steps) / n_conn
        return {
            "n_aircraft": occ.astype(np.int64),
            "n_edges": n_edges.astype(np.int64),
            "edge_density": ed,
            "strength": mean(nodes.strength),
            "clustering": mean(nodes.clustering),
            "nnd": nnd,
            "degree": mean(nodes.degree),
            "n_isolated": (occ - n_conn).astype(np.int64),
        }
