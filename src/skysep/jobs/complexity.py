"""``skysep complexity``: trajectories in, indicator tables, figures and a page out.

Reads a trajectory table (or a traffic-library sample, or makes synthetic sector traffic),
and, window by window of ``window_s`` (:func:`skysep.complexity.timeseries.stream_complexity`: a
continental day never sits in memory whole), resamples it (:mod:`skysep.traffic.trajectories`),
builds the interdependency graph of every step and its indicators (:mod:`skysep.complexity`) and
finds communities of complexity every ``communities_every_s`` (counted from the period's first
instant); it writes into the output folder: sector.csv, aircraft.parquet (a row group per window),
communities.csv, summary.csv, one PNG per indicator, index.html and config.json.
"""

from __future__ import annotations

import json
import numbers
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from skysep import units
from skysep.complexity.communities import communities_table, track_communities
from skysep.complexity.graph import GraphThresholds
from skysep.complexity.timeseries import conflict_correlation, step_snapshot, stream_complexity, summarize
from skysep.conflicts.minima import SeparationMinima
from skysep.errors import InputError
from skysep.extras import available
from skysep.files import atomic_dir, write_table, write_text
from skysep.jobs.sources import load_samples
from skysep.report.complexity import plot_indicators, plot_map, when, write_page
from skysep.traffic.trajectories import Filters, Sector


@dataclass(frozen=True)
class ComplexityConfig:
    """Resolved configuration of one ``skysep complexity`` run (written to config.json)."""

    source: str = "synthetic"
    """Trajectory file, ``sample:<name>`` or ``synthetic``."""
    out: str = "skysep-complexity"
    """Output folder."""
    step_s: float = 10.0
    """Time step of the analysis [s]."""
    h_nm: float = 5.0
    """H: horizontal separation minimum [NM]."""
    v_ft: float = 1000.0
    """V: vertical separation minimum [ft]."""
    thresh_h_nm: float = 30.0
    """Horizontal threshold of interdependency [NM]."""
    thresh_v_ft: float = 3000.0
    """Vertical threshold of interdependency [ft]."""
    fl_min: float | None = 250.0
    """Lowest flight level kept (None: no floor)."""
    fl_max: float | None = None
    """Highest flight level kept (None: no ceiling)."""
    sector: str | None = None
    """GeoJSON sector polygon, if any."""
    floor_ft: float | None = None
    """Sector floor [ft]."""
    ceiling_ft: float | None = None
    """Sector ceiling [ft]."""
    max_gap_s: float = 600.0
    """No interpolation across sample gaps longer than this [s]."""
    communities_every_s: float = 60.0
    """Community detection every this many seconds (0: none)."""
    seed: int = 0
    """Seed of the synthetic traffic and of Louvain."""
    window_s: float = 3600.0
    """Work item of the graph, indicators and communities: this much of the period, in whole steps
    (any engine; the results do not depend on it)."""
    conflicts: bool = True
    """Detect conflicts at every step and correlate them with the indicators."""
    rpz_nm: float = 5.0
    """Conflict detection: protected radius [NM]."""
    hpz_ft: float = 1000.0
    """Conflict detection: protected half height [ft]."""
    lookahead_s: float = 300.0
    """Conflict detection: look-ahead [s]."""
    correlation_window_s: float = 600.0
    """Window of the per-window correlation of indicators with conflicts [s]."""


class _ParquetStream:
    """A Parquet file written one table at a time (a row group each), opened at the first: the
    aircraft table of a day (tens of millions of rows) never sits in memory whole. Inside the run's
    atomic folder, so a killed run leaves no half file where the user looks."""

    def __init__(self, path: Path):
        self.path, self.writer = path, None

    def write(self, df) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pandas(df, preserve_index=False)
        if self.writer is None:
            self.writer = pq.ParquetWriter(self.path, table.schema)
        self.writer.write_table(table.cast(self.writer.schema))

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        if self.writer is not None:
            self.writer.close()


def run_complexity(
    cfg: ComplexityConfig, progress=None, force: bool = False, engine: str = "local", workers: int | None = None
) -> dict:
    """Run the analysis (module docstring); ``progress(stage)`` is told each stage. Returns a summary.
    The output folder is replaced as one unit (:func:`skysep.files.atomic_dir`). ``engine``: where
    the windows of :attr:`ComplexityConfig.window_s` run (:mod:`skysep.parallel`)."""
    final = Path(cfg.out)
    with atomic_dir(final, "complexity", force) as out:
        res = _run_complexity(cfg, out, progress, engine, workers)
    return {**res, "out": final}


MAP_POINTS = 200_000
"""Most track points drawn on the map (every k-th sample beyond it)."""


def _tracks(samples) -> dict:
    """The samples the map draws: every k-th, at most :data:`MAP_POINTS` (degrees, as read)."""
    k = max(1, -(-samples.lat.size // MAP_POINTS))
    return {"flight": samples.flight[::k], "lat": samples.lat[::k], "lon": samples.lon[::k]}


def _rings(sector) -> list:
    """The sector polygon's outer rings as lon/lat arrays (none without a sector)."""
    if sector is None:
        return []
    import numpy as np

    return [np.asarray(p.exterior.coords) for p in getattr(sector.polygon, "geoms", [sector.polygon])]


def _busiest_step(samples, summary, cfg, filters, th):
    """The traffic and graph of the step of highest edge density (the summary's ``time_of_max``,
    :func:`~skysep.complexity.timeseries.step_snapshot`), or None when it has none."""
    import pandas as pd

    t = summary.loc["edge_density", "time_of_max"]
    if pd.isna(t):  # no step with two aircraft (the summary's None reads back as NaN in a float column)
        return None
    seconds = float(t) if isinstance(t, numbers.Real) else pd.Timestamp(t).timestamp()
    return step_snapshot(samples, cfg.step_s, int(round(seconds / cfg.step_s)), filters, cfg.max_gap_s, th, cfg.seed)


def _run_complexity(
    cfg: ComplexityConfig, out: Path, progress, engine: str = "local", workers: int | None = None
) -> dict:
    th = GraphThresholds(
        cfg.h_nm * units.NM, cfg.v_ft * units.FT, cfg.thresh_h_nm * units.NM, cfg.thresh_v_ft * units.FT
    )
    sector = Sector.from_geojson(cfg.sector, cfg.floor_ft, cfg.ceiling_ft) if cfg.sector else None
    step = progress or (lambda stage: None)
    t0 = time.perf_counter()
    step("reading")
    samples = load_samples(cfg.source, cfg.seed)
    step("resampling, graph, indicators and communities, window by window")
    t1 = time.perf_counter()
    every = max(1, int(round(cfg.communities_every_s / cfg.step_s))) if cfg.communities_every_s > 0 else 0
    window = max(1, int(cfg.window_s // cfg.step_s))
    filters = Filters(cfg.fl_min, cfg.fl_max, sector)
    minima = (
        SeparationMinima.enroute(
            horizontal_m=cfg.rpz_nm * units.NM, vertical_m=cfg.hpz_ft * units.FT, lookahead_s=cfg.lookahead_s
        )
        if cfg.conflicts
        else None
    )
    with _ParquetStream(out / "aircraft.parquet") as aircraft:
        res = stream_complexity(
            samples, cfg.step_s, filters, cfg.max_gap_s, th, window, every, cfg.seed, engine, workers, aircraft.write,
            minima=minima,
        )  # fmt: skip
    if not len(res.sector):
        raise InputError(
            f"{cfg.source}: no traffic left after the filters (FL{cfg.fl_min}-FL{cfg.fl_max}"
            f"{', sector ' + cfg.sector if cfg.sector else ''})"
        )
    comm = res.communities
    if every and comm is None:
        comm = communities_table()
    t2 = time.perf_counter()
    step("writing")
    summary = summarize(res.sector)
    write_table(res.sector, out / "sector.csv")
    write_table(summary.reset_index(), out / "summary.csv")
    correlation = None
    if cfg.conflicts:
        correlation = conflict_correlation(res.sector, cfg.step_s, max(cfg.correlation_window_s, cfg.step_s))
        write_table(correlation.reset_index(), out / "correlation.csv")
    if comm is not None:
        write_table(comm, out / "communities.csv")
    config = {
        **asdict(cfg),
        "rows_dropped_for_missing_values": samples.dropped,
        "n_flights": int(samples.flight_ids.size),
        "n_steps": len(res.sector),
        "n_nodes": res.n_nodes,
        "n_edges": res.n_edges,
        "n_conflicts": int(res.sector["new_conflicts"].sum()) if cfg.conflicts else None,
    }
    write_text(json.dumps(config, indent=1, default=str) + "\n", out / "config.json")
    title = f"skysep complexity: {cfg.source}"
    step("writing the figures and the page")
    t_first = res.sector["time"].iloc[0]
    start = float(t_first) if isinstance(t_first, numbers.Real) else None  # seconds input: times from the start
    snap = _busiest_step(samples, summary, cfg, filters, th)
    if snap is not None:
        snap["when"] = when(snap["time"], start)
    figures = available("matplotlib")  # the core install has no matplotlib: tables and page, no figures
    images = [plot_map(out, _tracks(samples), snap, _rings(sector), title)] if figures else []
    images += plot_indicators(res.sector, out, title) if figures else []
    hotspots = track_communities(comm) if comm is not None and len(comm) else None
    write_page(out, title, summary, config, images, comm, hotspots, t0=start, correlation=correlation)
    return {
        "n_steps": len(res.sector),
        "n_flights": int(samples.flight_ids.size),
        "max_aircraft": int(res.sector.n_aircraft.max()),
        "n_edges": res.n_edges,
        "compute_s": t2 - t1,
        "total_s": time.perf_counter() - t0,
        "summary": summary,
        "correlation": correlation,
        "figures": figures,
        "conflicts": int(res.sector["new_conflicts"].sum()) if cfg.conflicts else None,
        "start": start,
        "out": out,
    }
