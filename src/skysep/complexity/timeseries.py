"""Complexity indicators over a whole trajectory set: a sector table and an aircraft table.

Sector table: ``time, n_aircraft, n_edges, edge_density, strength, clustering, nnd, degree,
n_isolated`` (one row per step; ``time`` in seconds, or an ISO-8601 UTC timestamp when the
input's times were ISO). Aircraft table: ``time, flight_id, degree, strength, clustering, nnd``.
See :mod:`skysep.complexity.indicators` for definitions.
"""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

from skysep.complexity.graph import GraphThresholds, InterdependencyGraph, build_graph
from skysep.complexity.indicators import NodeIndicators, node_indicators, step_indicators
from skysep.traffic.trajectories import TrajectoryGrid


@dataclass(frozen=True, eq=False)
class ComplexityResult:
    """The graph, its per-node indicators and the two tables."""

    graph: InterdependencyGraph
    nodes: NodeIndicators
    sector: pd.DataFrame
    aircraft: pd.DataFrame


def complexity_timeseries(grid: TrajectoryGrid, thresholds: GraphThresholds | None = None) -> ComplexityResult:
    """Build the graph of every step and the sector/aircraft indicator tables."""
    g = build_graph(grid, thresholds)
    nodes = node_indicators(g)
    per_step = step_indicators(g, grid.n_steps, nodes)
    sector = pd.DataFrame({"time": grid.time_values(grid.times), **per_step})
    aircraft = pd.DataFrame({
        "time": grid.time_values(grid.times[grid.step]), "flight_id": grid.flight_ids[grid.flight],
        "degree": nodes.degree.astype("int64"), "strength": nodes.strength, "clustering": nodes.clustering,
        "nnd": nodes.nnd,
    })
    return ComplexityResult(g, nodes, sector, aircraft)


def summarize(sector: pd.DataFrame) -> pd.DataFrame:
    """Per indicator over the period: min, mean, max, the time of the max, and the Pearson
    correlation with occupancy (how much the indicator says beyond the aircraft count)."""
    rows = []
    occ = sector["n_aircraft"].astype(float)
    for col in ("n_aircraft", "edge_density", "strength", "clustering", "nnd", "degree"):
        v = sector[col].astype(float)
        ok = v.notna() & occ.notna()
        corr = float(v[ok].corr(occ[ok])) if ok.sum() > 2 and v[ok].std() > 0 and occ[ok].std() > 0 else float("nan")
        peak = sector["time"].iloc[int(v.fillna(-1).to_numpy().argmax())] if v.notna().any() else None
        rows.append({"indicator": col, "min": v.min(), "mean": v.mean(), "max": v.max(), "time_of_max": peak,
                     "corr_with_occupancy": corr})
    return pd.DataFrame(rows).set_index("indicator")
