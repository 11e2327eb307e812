"""Communities of complexity (the report's future work): where the complex areas are.

Per step, the interdependency graph is partitioned by Louvain modularity maximisation (igraph's
compiled ``community_multilevel``, weighted, its random vertex order seeded per step from
``seed``). Each community of two or more aircraft gets its members and scores -- size, internal
edge density (sum of internal weights over size choose 2), total internal weight, mean strength and
mean clustering of its members -- and communities are ranked within the step by total internal
weight (the most interdependent first), ties by their lowest member.

igraph, not networkx: the same Louvain ~50x faster (benchmarks/complexity.py; a continental day samples a thousand
steps of thousands of aircraft, and networkx's pure-Python Louvain was half of its run time).
"""

from __future__ import annotations

import random
import threading

import numpy as np
import pandas as pd

from skysep.complexity.graph import InterdependencyGraph
from skysep.complexity.indicators import NodeIndicators
from skysep.traffic.trajectories import TrajectoryGrid

_IGRAPH_RNG = threading.Lock()
"""igraph's random number generator is one for the process: a partition sets it, runs, and puts it
back under this lock, so windows analysed on threads (``stream_complexity``) partition as alone."""

COLUMNS = ["time", "rank", "size", "members", "internal_weight", "internal_density", "mean_strength", "mean_clustering"]


def communities_table() -> pd.DataFrame:
    """The communities table with no row (its columns)."""
    return pd.DataFrame({c: [] for c in COLUMNS})


def partition(i: np.ndarray, j: np.ndarray, w: np.ndarray, resolution: float = 1.0, seed: int = 0):
    """Louvain communities of the weighted graph of edges (i, j, w): (nodes, membership) -- the
    distinct node indices ascending and each one's community label (0, 1, ...). Same edges and
    seed, same partition."""
    import igraph

    ends = np.concatenate([i, j])
    m = i.size
    lo, hi = int(ends.min()), int(ends.max())
    if hi - lo < 4 * ends.size:  # a step's nodes are one run of rows: a mask beats sorting
        present = np.zeros(hi - lo + 1, bool)
        present[ends - lo] = True
        nodes = np.flatnonzero(present) + lo
        local = (np.cumsum(present) - 1)[ends - lo]
    else:
        nodes, local = np.unique(ends, return_inverse=True)
    G = igraph.Graph(n=nodes.size, edges=np.column_stack([local[:m], local[m:]]).tolist())
    weights = w.tolist()
    with _IGRAPH_RNG:
        igraph.set_random_number_generator(random.Random(seed))
        try:
            part = G.community_multilevel(weights=weights, resolution=resolution)
        finally:
            igraph.set_random_number_generator(random)  # igraph's default (it does not say what it had)
    return nodes, np.asarray(part.membership, dtype=np.int64)


def communities(
    grid: TrajectoryGrid,
    g: InterdependencyGraph,
    nodes: NodeIndicators,
    steps=None,
    resolution: float = 1.0,
    seed: int = 0,
) -> pd.DataFrame:
    """Communities at the given steps (default: all). Columns: time, rank, size, members,
    internal_weight, internal_density, mean_strength, mean_clustering."""
    steps = range(grid.n_steps) if steps is None else steps
    est = g.edge_step
    edge_start = np.searchsorted(est, np.arange(grid.n_steps + 1))  # edges are sorted by i, hence by step
    # Per sampled step igraph partitions; every community of every step is then scored at once,
    # its global id the step's offset plus its label (each sum in the graph's order: the same bits
    # as a step alone).
    mem, gid, in_gid, in_w, c_step = [], [], [], [], []
    n_all = 0
    for k in steps:
        a, b = edge_start[k], edge_start[k + 1]
        if b == a:
            continue
        ei, ej, ew = g.i[a:b], g.j[a:b], g.w[a:b]
        members, label = partition(ei, ej, ew, resolution, seed)
        n_comm = int(label.max()) + 1
        glab = label + n_all
        lab_i, lab_j = glab[np.searchsorted(members, ei)], glab[np.searchsorted(members, ej)]
        same = lab_i == lab_j
        mem.append(members)
        gid.append(glab)
        in_gid.append(lab_i[same])
        in_w.append(ew[same])
        c_step.append(np.full(n_comm, k, np.int64))
        n_all += n_comm
    if not n_all:
        df = communities_table()
        df["time"] = grid.time_values(df["time"].to_numpy(dtype=float))
        return df[COLUMNS]
    members, label = np.concatenate(mem), np.concatenate(gid)
    c_step = np.concatenate(c_step)
    size = np.bincount(label, minlength=n_all)
    internal = np.bincount(np.concatenate(in_gid), weights=np.concatenate(in_w), minlength=n_all)
    first = np.full(n_all, np.iinfo(np.int64).max)
    np.minimum.at(first, label, members)
    keep = np.flatnonzero(size >= 2)
    # per step: heaviest first, ties by lowest member
    keep = keep[np.lexsort((first[keep], -internal[keep], c_step[keep]))]
    step_of = c_step[keep]
    new_step = np.r_[True, step_of[1:] != step_of[:-1]]
    rank = np.arange(keep.size) - np.maximum.accumulate(np.where(new_step, np.arange(keep.size), 0)) + 1
    order = np.lexsort((members, label))  # members grouped by community, ascending within each
    starts = np.r_[0, np.cumsum(size)]
    ids = grid.flight_ids[grid.flight[members[order]]].tolist()
    strength = np.bincount(label, weights=nodes.strength[members], minlength=n_all)
    clustering = np.bincount(label, weights=nodes.clustering[members], minlength=n_all)
    sz = size[keep]
    df = pd.DataFrame(
        {
            "time": grid.time_values(grid.times[step_of]),
            "rank": rank.astype(np.int64),
            "size": sz.astype(np.int64),
            "members": [" ".join(ids[starts[c] : starts[c + 1]]) for c in keep.tolist()],
            "internal_weight": internal[keep],
            "internal_density": internal[keep] / (sz * (sz - 1) / 2),
            "mean_strength": strength[keep] / sz,
            "mean_clustering": clustering[keep] / sz,
        }
    )
    return df[COLUMNS]


def track_communities(df: pd.DataFrame, min_overlap: float = 0.5) -> pd.DataFrame:
    """Hotspots: communities followed across the sampled steps, so a persistent cluster appears
    once. A community continues a hotspot of the previous sampled step when their member sets
    overlap by at least ``min_overlap`` (Jaccard index), greedily, best overlap first; otherwise it
    starts a new hotspot. Columns: hotspot, start, end, steps, peak_time, peak_internal_weight,
    max_size, members_at_peak (one row per hotspot, strongest peak first)."""
    cols = ["hotspot", "start", "end", "steps", "peak_time", "peak_internal_weight", "max_size", "members_at_peak"]
    if df is None or not len(df):
        return pd.DataFrame(columns=cols)
    times = df["time"].to_numpy()
    starts = np.flatnonzero(np.r_[True, times[1:] != times[:-1]])  # the table is in time order
    bounds = np.r_[starts, times.size]
    members, sizes, weights = df["members"].tolist(), df["size"].to_numpy(), df["internal_weight"].to_numpy()
    # Members as integer codes, so the overlaps of a step are one join on codes in numpy (a Python
    # loop over every member of every community was a fifth of a continental day's run). A member
    # may appear in several communities of a step (not in a partition, but the table allows it).
    text = [str(x) for x in members]
    lens = np.array([len(x.split()) for x in text], np.int64)
    codes, uniques = pd.factorize(np.array(" ".join(text).split(), dtype=object))  # every member, row by row
    n_codes = max(len(uniques), 1)
    moff = np.r_[0, np.cumsum(lens)]
    row_of = np.repeat(np.arange(len(df)), lens)
    live_codes = live_h = np.zeros(0, np.int64)  # the live hotspots' members, sorted by code
    live = np.zeros(0, np.int64)  # the live hotspots (the previous sampled step's), ascending
    size_of = np.zeros(len(df), np.int64)  # distinct members of each hotspot when last seen
    row_hot = np.empty(len(df), np.int64)  # each row's hotspot
    next_id = 0
    for a, b in zip(bounds[:-1], bounds[1:]):  # sampled steps
        m = b - a
        key = np.unique((row_of[moff[a] : moff[b]] - a) * n_codes + codes[moff[a] : moff[b]])  # distinct per community
        k_of, code = key // n_codes, key % n_codes
        n_distinct = np.bincount(k_of, minlength=m)
        lo = np.searchsorted(live_codes, code, "left")
        cnt = np.searchsorted(live_codes, code, "right") - lo
        at = np.repeat(lo, cnt) + (np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt))
        pair = np.repeat(k_of, cnt) + m * live_h[at]  # (hotspot, community) of each shared member
        pk, shared = np.unique(pair, return_counts=True)
        ph, pc = pk // m, pk % m
        if min_overlap <= 0:  # pairs sharing nobody (Jaccard 0) count too
            full = np.zeros((live.size, m), np.int64)
            full[np.searchsorted(live, ph), pc] = shared
            ph, pc, shared = np.repeat(live, m), np.tile(np.arange(m), live.size), full.ravel()
        jac = shared / np.maximum(n_distinct[pc] + size_of[ph] - shared, 1)
        ok = np.flatnonzero(jac >= min_overlap)
        hot = np.full(m, -1, np.int64)
        taken = set()
        # best overlap first; ties: the later hotspot, then the later community
        for q in ok[np.lexsort((-pc[ok], -ph[ok], -jac[ok]))].tolist():
            h, k = int(ph[q]), int(pc[q])
            if h not in taken and hot[k] < 0:
                hot[k] = h
                taken.add(h)
        fresh = np.flatnonzero(hot < 0)  # a new hotspot each, numbered in the table's order
        hot[fresh] = next_id + np.arange(fresh.size)
        next_id += fresh.size
        row_hot[a:b] = hot
        by_code = np.argsort(code, kind="stable")
        live_codes, live_h = code[by_code], hot[k_of][by_code]
        size_of[hot] = n_distinct
        live = np.sort(hot)
    # Each hotspot over its rows (in time order): first and last time, rows, largest size, and the
    # row of its strongest internal weight (the first such row)
    n_h = next_id
    rows = np.arange(len(df))
    steps = np.bincount(row_hot, minlength=n_h)
    first = np.full(n_h, len(df))
    np.minimum.at(first, row_hot, rows)
    last = np.zeros(n_h, np.int64)
    np.maximum.at(last, row_hot, rows)
    max_size = np.zeros(n_h, np.int64)
    np.maximum.at(max_size, row_hot, sizes.astype(np.int64))
    by = np.lexsort((rows, -weights, row_hot))
    peak = by[np.r_[0, np.flatnonzero(np.diff(row_hot[by])) + 1]]  # the first of each hotspot's group
    out = pd.DataFrame(
        {
            "hotspot": np.arange(n_h),
            "start": times[first],
            "end": times[last],
            "steps": steps,
            "peak_time": times[peak],
            "peak_internal_weight": weights[peak].astype(float),
            "max_size": max_size,
            "members_at_peak": [members[r] for r in peak.tolist()],
        },
        columns=cols,
    )
    # (hotspot ids are unique: the two keys leave no ties, whatever the sort kind)
    return out.sort_values(["peak_internal_weight", "hotspot"], ascending=[False, True]).reset_index(drop=True)
