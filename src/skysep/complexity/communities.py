"""Communities of complexity (the report's future work): where the complex areas are.

Per step, the interdependency graph is partitioned by Louvain modularity maximisation
(``networkx.community.louvain_communities``, weighted, seeded). Each community of two or more
aircraft gets its members and scores -- size, internal edge density (sum of internal weights over
size choose 2), total internal weight, mean strength and mean clustering of its members -- and
communities are ranked within the step by total internal weight (the most interdependent first).
"""

from __future__ import annotations

import networkx as nx
import numpy as np
import pandas as pd

from skysep.complexity.graph import InterdependencyGraph
from skysep.complexity.indicators import NodeIndicators
from skysep.traffic.trajectories import TrajectoryGrid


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
    rows = []
    for k in steps:  # per time step; networkx does the graph work
        a, b = edge_start[k], edge_start[k + 1]
        if b == a:
            continue
        G = nx.Graph()
        G.add_weighted_edges_from(zip(g.i[a:b].tolist(), g.j[a:b].tolist(), g.w[a:b].tolist()))
        parts = nx.community.louvain_communities(G, weight="weight", resolution=resolution, seed=seed)
        found = []
        ei, ej, ew = g.i[a:b], g.j[a:b], g.w[a:b]
        for members in parts:
            if len(members) < 2:
                continue
            m = np.array(sorted(members))
            # summed in the graph's edge order, not networkx's (set order follows the node labels,
            # so a window's local labels would change the last bits)
            internal = float(ew[np.isin(ei, m) & np.isin(ej, m)].sum())
            found.append((internal, m))
        found.sort(key=lambda x: (-x[0], x[1][0]))
        for rank, (internal, m) in enumerate(found, 1):
            size = m.size
            rows.append(
                {
                    "time": grid.times[k],
                    "rank": rank,
                    "size": size,
                    "members": " ".join(grid.flight_ids[grid.flight[m]].tolist()),
                    "internal_weight": internal,
                    "internal_density": internal / (size * (size - 1) / 2),
                    "mean_strength": float(nodes.strength[m].mean()),
                    "mean_clustering": float(nodes.clustering[m].mean()),
                }
            )
    cols = [
        "time",
        "rank",
        "size",
        "members",
        "internal_weight",
        "internal_density",
        "mean_strength",
        "mean_clustering",
    ]
    df = pd.DataFrame(rows, columns=cols)
    df["time"] = grid.time_values(df["time"].to_numpy(dtype=float))
    return df


def track_communities(df: pd.DataFrame, min_overlap: float = 0.5) -> pd.DataFrame:
    """Hotspots: communities followed across the sampled steps, so a persistent cluster appears
    once. A community continues a hotspot of the previous sampled step when their member sets
    overlap by at least ``min_overlap`` (Jaccard index), greedily, best overlap first; otherwise it
    starts a new hotspot. Columns: hotspot, start, end, steps, peak_time, peak_internal_weight,
    max_size, members_at_peak (one row per hotspot, strongest peak first)."""
    cols = ["hotspot", "start", "end", "steps", "peak_time", "peak_internal_weight", "max_size", "members_at_peak"]
    if df is None or not len(df):
        return pd.DataFrame(columns=cols)
    times = list(dict.fromkeys(df["time"].tolist()))
    live: dict[int, frozenset] = {}
    rec: dict[int, dict] = {}
    next_id = 0
    for t in times:  # sampled steps; a handful of communities each
        now = df[df["time"] == t]
        sets = [frozenset(m.split()) for m in now["members"]]
        pairs = sorted(
            ((len(s & p) / len(s | p), h, k) for k, s in enumerate(sets) for h, p in live.items()), reverse=True
        )
        taken_h, taken_k, assign = set(), set(), {}
        for j, h, k in pairs:
            if j >= min_overlap and h not in taken_h and k not in taken_k:
                assign[k] = h
                taken_h.add(h)
                taken_k.add(k)
        new_live = {}
        for k, (s, (_, row)) in enumerate(zip(sets, now.iterrows())):
            h = assign.get(k)
            if h is None:
                h, next_id = next_id, next_id + 1
                rec[h] = {"hotspot": h, "start": t, "steps": 0, "peak_internal_weight": -1.0, "max_size": 0}
            r = rec[h]
            r["end"] = t
            r["steps"] += 1
            r["max_size"] = max(r["max_size"], int(row["size"]))
            if row["internal_weight"] > r["peak_internal_weight"]:
                r.update(
                    peak_time=t, peak_internal_weight=float(row["internal_weight"]), members_at_peak=row["members"]
                )
            new_live[h] = s
        live = new_live
    out = pd.DataFrame(list(rec.values()), columns=cols)
    # (hotspot ids are unique: the two keys leave no ties, whatever the sort kind)
    return out.sort_values(["peak_internal_weight", "hotspot"], ascending=[False, True]).reset_index(drop=True)
