"""Complexity indicators over a whole trajectory set: a sector table and an aircraft table.

Sector table: ``time, n_aircraft, n_edges, edge_density, strength, clustering, nnd, degree,
n_isolated`` (one row per step; ``time`` in seconds, or an ISO-8601 UTC timestamp when the
input's times were ISO), and with conflict ``minima`` the engine's state-based detection at each
step: ``conflicts`` (pairs predicted to lose separation within the look-ahead, LoS included),
``los_pairs``, ``nmac_pairs``, and ``new_conflicts``, ``new_los``, ``new_nmac`` (pairs in that
state now that were not at the previous step: an event counted once, where it begins). Aircraft table: ``time, flight_id, degree, strength,
clustering, nnd``. See :mod:`skysep.complexity.indicators` for definitions.
:func:`conflict_correlation` answers the report's open question over a period: how each
indicator, and occupancy, goes with the number of conflicts, per step and per window.

:func:`windowed_complexity` cuts a long period (a day of continental traffic) into windows of
whole time steps and computes each on an executor (``local``, ``process``, ``ray``). Every edge
of the graph joins two aircraft of one step, so a window edge cuts no edge: the merged result is
the single-run one exactly (tested), whatever the window length or engine. Resampling happens
before the cut, on the whole set, so interpolation at a window edge sees samples on both sides.
:func:`stream_complexity` goes further for a period too long to hold at once: each window is
resampled from only the samples it needs (the segments around its instants, so the points are the
whole-period ones exactly) and its tables handed out as it is done -- what ``skysep complexity``
runs.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, fields

import numpy as np
import pandas as pd

from skysep._jit import map_threads
from skysep.complexity.communities import communities
from skysep.complexity.graph import GraphThresholds, InterdependencyGraph, build_graph
from skysep.complexity.indicators import NodeIndicators, node_indicators, step_indicators
from skysep.conflicts.detection import detect
from skysep.conflicts.minima import SeparationMinima
from skysep.traffic.state import TrafficState
from skysep.traffic.trajectories import (
    Filters,
    Samples,
    TrajectoryGrid,
    check_period,
    instant_span,
    resample,
    window_samples,
)


@dataclass(frozen=True, eq=False)
class ComplexityResult:
    """The graph, its per-node indicators and the two tables."""

    graph: InterdependencyGraph
    nodes: NodeIndicators
    sector: pd.DataFrame
    aircraft: pd.DataFrame


def complexity_timeseries(
    grid: TrajectoryGrid, thresholds: GraphThresholds | None = None, minima: SeparationMinima | None = None
) -> ComplexityResult:
    """Build the graph of every step and the sector/aircraft indicator tables (with ``minima``,
    the conflict columns too)."""
    g = build_graph(grid, thresholds)
    nodes = node_indicators(g)
    per_step = step_indicators(g, grid.n_steps, nodes)
    if minima is not None:
        per_step.update(step_conflicts(grid, minima).columns())
    return _tables(grid, g, nodes, per_step)


KINDS = ("conflicts", "los", "nmac")
"""What :func:`step_conflicts` counts: predicted conflicts (LoS included), losses of separation, NMAC."""


@dataclass(frozen=True, eq=False)
class StepConflicts:
    """Conflicts of every step of a grid: per step, the pairs in conflict, in LoS and in NMAC, and
    those that began there (not so at the step before); with the pairs of the first and last step
    (flight-index keys per kind), with which the windows of a period join exactly (:meth:`after`)."""

    counts: dict
    """kind -> (n_steps,) pairs of that kind at each step."""
    new: dict
    """kind -> (n_steps,) pairs of that kind at the step that were not at the step before."""
    first_keys: dict
    last_keys: dict

    @property
    def conflicts(self) -> np.ndarray:
        return self.counts["conflicts"]

    @property
    def los_pairs(self) -> np.ndarray:
        return self.counts["los"]

    @property
    def new_conflicts(self) -> np.ndarray:
        return self.new["conflicts"]

    def columns(self) -> dict:
        """The sector table's columns: ``conflicts, los_pairs, nmac_pairs, new_conflicts, new_los, new_nmac``."""
        return {
            "conflicts": self.counts["conflicts"],
            "los_pairs": self.counts["los"],
            "nmac_pairs": self.counts["nmac"],
            "new_conflicts": self.new["conflicts"],
            "new_los": self.new["los"],
            "new_nmac": self.new["nmac"],
        }

    def after(self, previous_last_keys: dict) -> dict:
        """The ``new_*`` columns with the first step's counted against the previous window's last step."""
        out = {}
        for kind in KINDS:
            new = self.new[kind].copy()
            if new.size:
                new[0] = int((~np.isin(self.first_keys[kind], previous_last_keys[kind])).sum())
            out["new_conflicts" if kind == "conflicts" else f"new_{kind}"] = new
        return out


BATCH_MAX_N = 256
"""Steps of at most this many aircraft are detected many at once (a padded batch, numpy's all-pairs
path); larger ones one at a time (the pruned sweep)."""
BATCH_PAIR_CELLS = 1 << 21
"""Most padded pair slots (steps x width^2) of one batched detection."""


def _step_pairs(grid: TrajectoryGrid, minima: SeparationMinima):
    """(step, flight_i, flight_j, los, nmac) of every conflict pair of every step of ``grid``."""
    sizes = np.diff(grid.offsets)
    parts = []
    small = np.flatnonzero((sizes >= 2) & (sizes <= BATCH_MAX_N))
    if small.size:  # batches of small steps: one call each (a per-step call costs more than its pairs)
        per = max(1, BATCH_PAIR_CELLS // int(sizes[small].max()) ** 2)
        for c0 in range(0, small.size, per):
            steps = small[c0 : c0 + per]
            n = sizes[steps]
            width = int(n.max())
            b = np.repeat(np.arange(steps.size), n)
            slot = np.arange(b.size) - np.repeat(np.cumsum(n) - n, n)
            src = np.repeat(grid.offsets[steps], n) + slot
            cols = {}
            for f in ("lat", "lon", "alt", "gs", "trk", "vs"):
                cols[f] = np.zeros((steps.size, width))
                cols[f][b, slot] = getattr(grid, f)[src]
            active = np.zeros((steps.size, width), bool)
            active[b, slot] = True
            blank = np.full((steps.size, width), "")
            c = detect(TrafficState(id=blank, type=blank, active=active, **cols), minima)
            row0 = grid.offsets[steps][c.batch]
            parts.append((steps[c.batch], grid.flight[row0 + c.i], grid.flight[row0 + c.j], c.los, c.nmac))

    def large(k):  # one pruned detection per large step, steps on parallel threads
        a = int(grid.offsets[k])
        c = detect(grid.state_at(int(k)), minima)
        return np.full(len(c), k), grid.flight[a + c.i], grid.flight[a + c.j], c.los, c.nmac

    parts += map_threads(large, np.flatnonzero(sizes > BATCH_MAX_N))
    if not parts:
        z = np.zeros(0, np.int64)
        return z, z, z, np.zeros(0, bool), np.zeros(0, bool)
    return tuple(np.concatenate([p[q] for p in parts]) for q in range(5))


def step_conflicts(grid: TrajectoryGrid, minima: SeparationMinima) -> StepConflicts:
    """State-based detection (:func:`~skysep.conflicts.detection.detect`) of the traffic of every
    step of ``grid``; a pair is keyed by its two flights, so the ``new`` counts are the pairs not
    in that state at the step before (at the grid's first step: all of them)."""
    n = grid.n_steps
    step, fi, fj, los, nmac = _step_pairs(grid, minima)
    n_flights = np.int64(max(grid.flight_ids.size, 1))
    key = np.minimum(fi, fj) * n_flights + np.maximum(fi, fj)
    span = n_flights * n_flights
    counts, new, first, last = {}, {}, {}, {}
    for kind, sel in (("conflicts", np.ones(key.size, bool)), ("los", los), ("nmac", nmac)):
        st, ky = step[sel], key[sel]
        counts[kind] = np.bincount(st, minlength=n).astype(np.int64)
        here = st * span + ky  # (step, pair) as one number
        began = ~np.isin(here - span, here)  # not so at the step before
        new[kind] = np.bincount(st[began], minlength=n).astype(np.int64)
        first[kind] = np.sort(ky[st == 0])
        last[kind] = np.sort(ky[st == n - 1])
    return StepConflicts(counts, new, first, last)


def window_grid(grid: TrajectoryGrid, k0: int, k1: int) -> TrajectoryGrid:
    """Steps [k0, k1) of ``grid`` as a grid of its own (times kept; flight ids and types shared)."""
    a, b = int(grid.offsets[k0]), int(grid.offsets[k1])
    return TrajectoryGrid(
        grid.times[k0:k1],
        grid.offsets[k0 : k1 + 1] - a,
        grid.flight[a:b],
        grid.flight_ids,
        grid.types,
        *(getattr(grid, k)[a:b] for k in ("lat", "lon", "alt", "gs", "trk", "vs")),
        grid.time_kind,
    )


def _check_window_steps(who: str, window_steps) -> None:
    if not (isinstance(window_steps, (int, np.integer)) and window_steps >= 1):
        raise ValueError(f"{who}: window_steps must be an integer >= 1, got {window_steps!r}")


def _window(grid: TrajectoryGrid, th: GraphThresholds | None, community_steps, seed: int, minima=None):
    """One window: graph, node indicators, step indicators (with ``minima``: and the step
    conflicts, their keys under ``"_conflicts"``) and communities at ``community_steps`` (local
    step indices)."""
    g = build_graph(grid, th)
    nodes = node_indicators(g)
    comm = communities(grid, g, nodes, community_steps, seed=seed) if len(community_steps) else None
    per_step = step_indicators(g, grid.n_steps, nodes)
    if minima is not None:
        sc = step_conflicts(grid, minima)
        per_step.update(sc.columns(), _conflicts=sc)
    return g, nodes, per_step, comm


def _join_conflicts(per_steps: list[dict]) -> None:
    """Consecutive windows' ``new_conflicts``, their first steps counted against the window before."""
    prev = None
    for d in per_steps:
        sc = d.pop("_conflicts", None)
        if sc is None:
            continue
        if prev is not None:
            d.update(sc.after(prev))
        prev = sc.last_keys


def windowed_complexity(
    grid: TrajectoryGrid,
    thresholds: GraphThresholds | None = None,
    window_steps: int = 360,
    community_every: int = 0,
    seed: int = 0,
    engine: str = "local",
    workers: int | None = None,
    progress=None,
    minima: SeparationMinima | None = None,
) -> tuple[ComplexityResult, pd.DataFrame | None]:
    """:func:`complexity_timeseries` (and communities every ``community_every`` steps, counted from
    step 0; 0: none) over windows of ``window_steps`` steps run on ``engine``. Returns the result
    and the communities table (None without communities)."""
    from skysep.parallel import executor, map_ordered

    _check_window_steps("windowed_complexity", window_steps)
    bounds = [(k0, min(k0 + int(window_steps), grid.n_steps)) for k0 in range(0, grid.n_steps, int(window_steps))]
    items = []
    for k0, k1 in bounds:
        local = [k - k0 for k in range(k0, k1) if community_every and k % community_every == 0]
        items.append((window_grid(grid, k0, k1), thresholds, local, seed, minima))
    with executor(engine, workers) as ex:
        parts = map_ordered(ex, _window, items, progress=progress)
    _join_conflicts([p[2] for p in parts])
    row0 = [int(grid.offsets[k0]) for k0, _ in bounds]
    cat = lambda arrays, dtype=None: np.concatenate(arrays) if arrays else np.zeros(0, dtype)  # noqa: E731
    g = InterdependencyGraph(
        int(grid.lat.size),
        grid.step,
        cat([p[0].i + r for p, r in zip(parts, row0)], np.int64),
        cat([p[0].j + r for p, r in zip(parts, row0)], np.int64),
        *(cat([getattr(p[0], k) for p in parts]) for k in ("w", "dh", "dv")),
    )
    nodes = NodeIndicators(*(cat([getattr(p[1], f.name) for p in parts]) for f in fields(NodeIndicators)))
    per_step = {k: cat([p[2][k] for p in parts]) for k in parts[0][2]} if parts else step_indicators(g, 0, nodes)
    comm = [p[3] for p in parts if p[3] is not None]
    comm = pd.concat(comm, ignore_index=True) if comm else None
    if community_every and comm is None:
        comm = communities(grid, g, nodes, [])  # the empty table with its columns
    return _tables(grid, g, nodes, per_step), comm


@dataclass(frozen=True)
class StreamTotals:
    """What a streamed analysis (:func:`stream_complexity`) kept of the whole period."""

    sector: pd.DataFrame
    """The sector table, first to last instant with traffic."""
    communities: pd.DataFrame | None
    n_nodes: int
    n_edges: int


WINDOW_THREADS = 2
"""The local engine of :func:`stream_complexity` analyses this many windows at once on threads (at
most one per core): the compiled kernels and numpy's large operations release the GIL, so two
windows overlap where one leaves a core idle (a 24-hour continental day at 98274eb: 85.9 s on one
thread, 83.0 s on two, 2 cores; three were no faster than two later: 69.8 against 68.4 s;
``benchmarks/complexity.py --day``)."""


def _stream_window(samples: Samples, step_s, filters, max_gap_s, span, th, community_steps, seed, minima=None):
    grid = resample(samples, step_s, filters, max_gap_s, span=span)
    g, nodes, per_step, comm = _window(grid, th, community_steps, seed, minima)
    sc = per_step.pop("_conflicts", None)
    res = _tables(grid, g, nodes, per_step)
    return res.sector, res.aircraft, comm, int(grid.lat.size), int(g.w.size), sc


def stream_complexity(
    samples: Samples,
    step_s: float,
    filters: Filters | None = None,
    max_gap_s: float | None = 600.0,
    thresholds: GraphThresholds | None = None,
    window_steps: int = 360,
    community_every: int = 0,
    seed: int = 0,
    engine: str = "local",
    workers: int | None = None,
    on_aircraft=None,
    progress=None,
    minima: SeparationMinima | None = None,
) -> StreamTotals:
    """The analysis of a period too long to hold at once (a continental day): windows of
    ``window_steps`` instants, each resampled from only the samples it needs, analysed (graph,
    indicators, communities every ``community_every`` instants counted from the period's first) and
    dropped, a few at a time on ``engine``; each window's aircraft table goes to
    ``on_aircraft(frame)`` in time order (a file writer) and is not kept. Memory: a few windows, not
    the day. The points, graphs and tables are the whole-period ones exactly (tested); the sector
    table spans the first to the last instant with traffic, as :func:`resample`'s grid does."""
    from skysep.parallel import executor, imap_ordered

    _check_window_steps("stream_complexity", window_steps)
    check_period(samples, step_s)
    k_first, k_end = instant_span(samples, step_s)
    spans = [(k, min(k + int(window_steps), k_end)) for k in range(k_first, k_end, int(window_steps))]

    def items():
        for k0, k1 in spans:
            local = [k - k0 for k in range(k0, k1) if community_every and (k - k_first) % community_every == 0]
            sp = (k0, k1)
            yield (window_samples(samples, step_s, sp), step_s, filters, max_gap_s, sp, thresholds, local, seed, minima)

    sectors, comms, n_nodes, n_edges, prev_keys = [], [], 0, 0, None
    local_threads = min(WINDOW_THREADS, os.cpu_count() or 1) if len(spans) > 1 else 1
    if engine == "local" and local_threads > 1:
        from concurrent.futures import ThreadPoolExecutor

        ex, in_flight = ThreadPoolExecutor(local_threads), local_threads
    else:
        ex = executor(engine, workers)
        in_flight = 1 if engine == "local" else None  # the local engine computes at submit
    with ex:
        for sector, aircraft, comm, nn, ne, sc in imap_ordered(ex, _stream_window, items(), in_flight, progress):
            if sc is not None:  # the window's first step against the previous window's last
                if prev_keys is not None and len(sector):
                    for col, values in sc.after(prev_keys).items():
                        sector[col] = values
                prev_keys = sc.last_keys
            sectors.append(sector)
            if comm is not None and len(comm):
                comms.append(comm)
            if on_aircraft is not None and len(aircraft):
                on_aircraft(aircraft)
            n_nodes, n_edges = n_nodes + nn, n_edges + ne
    sector = pd.concat(sectors, ignore_index=True) if sectors else pd.DataFrame()
    if len(sector):
        busy = np.flatnonzero(sector["n_aircraft"].to_numpy() > 0)
        sector = sector.iloc[busy[0] : busy[-1] + 1].reset_index(drop=True) if busy.size else sector.iloc[:0]
    comm = pd.concat(comms, ignore_index=True) if comms else None
    return StreamTotals(sector, comm, n_nodes, n_edges)


def _tables(grid: TrajectoryGrid, g: InterdependencyGraph, nodes: NodeIndicators, per_step: dict) -> ComplexityResult:
    sector = pd.DataFrame({"time": grid.time_values(grid.times), **per_step})
    aircraft = pd.DataFrame(
        {
            "time": grid.time_values(grid.times[grid.step]),
            "flight_id": grid.flight_ids[grid.flight],
            "degree": nodes.degree.astype("int64"),
            "strength": nodes.strength,
            "clustering": nodes.clustering,
            "nnd": nodes.nnd,
        }
    )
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
        rows.append(
            {
                "indicator": col,
                "min": v.min(),
                "mean": v.mean(),
                "max": v.max(),
                "time_of_max": peak,
                "corr_with_occupancy": corr,
            }
        )
    return pd.DataFrame(rows).set_index("indicator")


CORRELATED = ("n_aircraft", "edge_density", "strength", "clustering", "nnd")
"""Occupancy and the four indicators, as :func:`conflict_correlation` correlates them."""


def _corr(x: pd.Series, y: pd.Series, method: str) -> float:
    ok = x.notna() & y.notna()
    if ok.sum() < 3 or x[ok].nunique() < 2 or y[ok].nunique() < 2:
        return float("nan")  # undefined: too few points, or a constant series
    return float(x[ok].corr(y[ok], method=method))


def conflict_correlation(sector: pd.DataFrame, step_s: float, window_s: float = 600.0) -> pd.DataFrame:
    """The report's open question (§8): how each indicator, and occupancy, goes with conflicts.
    Per step: Pearson and Spearman correlation of the indicator with ``conflicts`` (pairs in
    conflict at the step). Per window of ``window_s`` (from the first step): of the indicator's
    window mean with the conflicts that began in the window (the sum of ``new_conflicts``).
    NaN where undefined (a constant series, fewer than 3 points). One row per indicator."""
    if "conflicts" not in sector:
        raise ValueError("conflict_correlation: the sector table has no conflict columns (run with minima)")
    if not window_s >= step_s > 0:
        raise ValueError(f"conflict_correlation: need window_s >= step_s > 0, got {window_s:g} and {step_s:g}")
    conf = sector["conflicts"].astype(float)
    window = np.arange(len(sector)) // max(1, int(round(window_s / step_s)))
    per_window = sector[list(CORRELATED)].astype(float).groupby(window).mean()
    began = sector["new_conflicts"].astype(float).groupby(window).sum()
    rows = []
    for col in CORRELATED:
        v = sector[col].astype(float)
        rows.append(
            {
                "indicator": col,
                "per_step_pearson": _corr(v, conf, "pearson"),
                "per_step_spearman": _corr(v, conf, "spearman"),
                "per_window_pearson": _corr(per_window[col], began, "pearson"),
                "per_window_spearman": _corr(per_window[col], began, "spearman"),
            }
        )
    out = pd.DataFrame(rows).set_index("indicator")
    out.attrs.update(n_steps=len(sector), n_windows=int(window.max()) + 1 if len(sector) else 0, window_s=window_s)
    return out


def step_snapshot(
    samples: Samples,
    step_s: float,
    k: int,
    filters: Filters | None = None,
    max_gap_s: float | None = 600.0,
    thresholds: GraphThresholds | None = None,
    seed: int = 0,
) -> dict:
    """The traffic and its interdependency graph at one instant ``k * step_s`` (what the page's
    graph view draws): ``lat``, ``lon`` [deg], ``alt_ft``, ``flight_id`` per aircraft; the edges
    ``i``, ``j`` (aircraft indices), ``w`` (weight); ``community`` per aircraft (Louvain on that
    step, -1 for an aircraft with no edge); ``time`` as the tables give it. The same resampling
    and graph as the analysis (one instant of :func:`stream_complexity`'s grid)."""
    from skysep.complexity.communities import partition
    from skysep.units import FT

    grid = resample(window_samples(samples, step_s, (k, k + 1)), step_s, filters, max_gap_s, span=(k, k + 1))
    g = build_graph(grid, thresholds)
    n = int(grid.lat.size)
    community = np.full(n, -1, np.int64)
    if g.w.size:
        nodes, membership = partition(g.i, g.j, g.w, seed=seed)
        community[nodes] = membership
    t = grid.time_values(grid.times)
    return {
        "time": t[0] if len(t) else None,
        "flight_id": [str(x) for x in grid.flight_ids[grid.flight]],
        "lat": np.degrees(grid.lat),
        "lon": np.degrees(grid.lon),
        "alt_ft": grid.alt / FT,
        "i": g.i,
        "j": g.j,
        "w": g.w,
        "community": community,
    }
