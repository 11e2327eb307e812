"""``skysep whatif``: a recorded period flown again with a resolution policy; the traffic, its
conflicts and its complexity before and after (:mod:`skysep.evaluation.whatif`).

Output folder (one unit): ``comparison.csv`` (conflicts began, LoS, NMAC, occupancy and the four
indicators, as recorded and resolved), ``resolutions.csv`` (a row per resolved aircraft: where and
when it was handed over, decisions, extra track miles, delay, extra fuel), ``sector_before.csv``
and ``sector_after.csv`` (the complexity sector tables with the conflict columns, one row per
decision step), ``flown.parquet`` (the traffic as flown, a trajectory table that ``complexity`` or
another ``whatif`` reads), ``series.png``, ``map.png``, ``index.html`` and ``config.json``.
"""

from __future__ import annotations

import json
import numbers
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pandas as pd

from skysep.complexity.graph import GraphThresholds
from skysep.complexity.timeseries import complexity_timeseries
from skysep.evaluation.whatif import WhatIfConfig, run_whatif
from skysep.files import atomic_dir, write_table, write_text
from skysep.jobs.sources import load_samples
from skysep.report.labels import INDICATORS
from skysep.report.whatif import plot_map, plot_series, write_page
from skysep.traffic.state import TrafficState


def comparison(before: pd.DataFrame, after: pd.DataFrame) -> pd.DataFrame:
    """Before / after / change of the period's totals and the indicators' means and maxima."""

    def col(s: pd.DataFrame) -> dict:
        out = {
            "conflicts_began": int(s["new_conflicts"].sum()),
            "los": int(s["new_los"].sum()),
            "nmac": int(s["new_nmac"].sum()),
            "occupancy_mean": float(s["n_aircraft"].mean()),
        }
        for k in INDICATORS:
            out[f"{k}_mean"] = float(s[k].mean())
        for k in INDICATORS:
            out[f"{k}_max"] = float(s[k].max())
        return out

    df = pd.DataFrame({"before": col(before), "after": col(after)})
    df["change"] = df["after"] - df["before"]
    return df


def aircraft_summary(res: pd.DataFrame) -> pd.DataFrame:
    """The resolved aircraft's costs: count, the episodes' verdict, extra track, delay, fuel."""
    n = len(res)
    rows = {
        "resolved aircraft": n,
        "pairs handed to the policy": n // 2,
        "episodes solved (%)": 100.0 * float(res["solved"].mean()) if n else float("nan"),
        "decisions per episode, mean": float(res["decisions"].mean()) if n else float("nan"),
        "extra track per aircraft, mean (NM)": float(res["extra_nm"].mean()) if n else float("nan"),
        "extra track, total (NM)": float(res["extra_nm"].sum()),
        "delay per aircraft, mean (s)": float(res["delay_s"].mean()) if n else float("nan"),
        "extra fuel per aircraft, mean (kg)": float(res["extra_fuel_kg"].mean()) if n else float("nan"),
        "extra fuel, total (kg)": float(res["extra_fuel_kg"].sum()),
    }
    return pd.DataFrame({"value": rows})


def _flown_table(grid) -> pd.DataFrame:
    """The flown traffic as a trajectory table (aviation units, :meth:`TrafficState.to_aviation`)."""
    f = grid.flight
    rows = TrafficState(
        id=grid.flight_ids[f], type=grid.types[f], active=np.ones(f.size, bool),
        **{c: getattr(grid, c) for c in ("lat", "lon", "alt", "gs", "trk", "vs")},
    ).to_aviation()  # fmt: skip
    return pd.DataFrame({"time": grid.time_values(grid.times[grid.step]), **rows})


def run_whatif_job(source: str, out: Path, cfg: WhatIfConfig, period=None, force: bool = False, progress=None) -> dict:
    """Run the what-if of ``source`` (a trajectory file or ``sample:NAME``) and write ``out``;
    returns the comparison, the aircraft summary and the wall time."""
    t0 = time.perf_counter()
    samples = load_samples(source, cfg.seed)
    res = run_whatif(samples, cfg, period, progress)
    t1 = time.perf_counter()
    th, minima = GraphThresholds(), cfg.minima
    before = complexity_timeseries(res.before, th, minima).sector
    after = complexity_timeseries(res.after, th, minima).sector
    comp = comparison(before, after)
    planes = aircraft_summary(res.resolutions)
    t_first = before["time"].iloc[0]
    start = float(t_first) if isinstance(t_first, numbers.Real) else None
    config = {
        "source": source,
        **asdict(cfg),
        "decision_s": res.decision_s,
        "start": before["time"].iloc[0],
        "end": before["time"].iloc[-1],
        "n_flights": int(samples.flight_ids.size),
        "rows_dropped_for_missing_values": int(samples.dropped),
        "whatif_s": round(t1 - t0, 2),
    }
    title = f"skysep what-if: {source} with {cfg.policy}"
    with atomic_dir(Path(out), "whatif", force) as tmp:
        write_table(comp.reset_index(names="measure"), tmp / "comparison.csv")
        write_table(res.resolutions, tmp / "resolutions.csv")
        write_table(before, tmp / "sector_before.csv")
        write_table(after, tmp / "sector_after.csv")
        write_table(_flown_table(res.after), tmp / "flown.parquet")
        k = max(1, res.before.lat.size // 200_000)
        tracks = {
            "flight": res.before.flight[np.lexsort((res.before.step, res.before.flight))][::k],
            "lat": np.degrees(res.before.lat[np.lexsort((res.before.step, res.before.flight))])[::k],
            "lon": np.degrees(res.before.lon[np.lexsort((res.before.step, res.before.flight))])[::k],
        }
        images = [plot_series(before, after, tmp, title), plot_map(tmp, tracks, res.resolutions, title)]
        config["total_s"] = round(time.perf_counter() - t0, 2)
        write_text(json.dumps(config, indent=1, default=str) + "\n", tmp / "config.json")
        write_page(tmp, title, comp, planes, config, images, t0=start)
    return {"comparison": comp, "aircraft": planes, "total_s": time.perf_counter() - t0, "start": start}
