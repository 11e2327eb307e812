"""Complexity benchmark: resampling, graph build and indicators over an hour of traffic.

    .venv/bin/python benchmarks/complexity.py

1. Continental: one hour at 10 s steps, ~3,000 simultaneous aircraft on 200 crossing routes in
   a 2,000 NM circle (synthetic, skysep.scenarios.synthetic.crossing_routes).
2. Busy sector: one hour at 1 s steps, <= 60 aircraft in a 100 NM circle.
3. Sparse (compiled sweep) vs brute-force graph build on the sector hour at 10 s steps (identical graphs).
Prints seconds per stage; communities are not included (they are sampled, see skysep complexity).

    .venv/bin/python benchmarks/complexity.py --day [--hours 24]

A synthetic continental day (issue 27): ~30,000 flights over 24 h on 200 crossing routes in a
circle of 1,000 km radius (a 2,000 x 2,000 km area), FL250-FL400, sampled every 60 s, written to a
Parquet trajectory file; then the whole ``skysep complexity`` job on it at 10 s steps, communities
every 60 s, the conflicts at every step and the page included (``run_complexity``, as ``skysep
complexity`` runs it; ``--no-conflicts`` as with that option), with its wall time per stage and
peak RSS.
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
from pathlib import Path

from skysep.complexity.graph import build_graph
from skysep.complexity.timeseries import complexity_timeseries
from skysep.scenarios.synthetic import crossing_routes
from skysep.traffic.trajectories import Filters, resample, samples_from_frame


def run(name, df, step_s):
    t0 = time.perf_counter()
    s = samples_from_frame(df, name)
    t1 = time.perf_counter()
    g = resample(s, step_s, Filters())
    t2 = time.perf_counter()
    res = complexity_timeseries(g)
    t3 = time.perf_counter()
    print(
        f"{name:<34} steps {g.n_steps:>5}  mean aircraft {res.sector.n_aircraft.mean():>7.1f}  max "
        f"{res.sector.n_aircraft.max():>5}  edges {res.graph.w.size:>9}  validate {t1 - t0:5.2f} s  "
        f"resample {t2 - t1:5.2f} s  graph+indicators {t3 - t2:5.2f} s  total {t3 - t0:5.2f} s",
        flush=True,
    )
    return g


def continental_day(hours: float = 24.0, seed: int = 2):
    """~1,250 flights an hour for ``hours`` (30,000 a day) across a 1,000 km-radius circle."""
    return crossing_routes(
        duration_s=hours * 3600.0,
        sample_s=60.0,
        radius_nm=1000e3 / 1852.0,
        n_routes=200,
        flights_per_hour=1250.0,
        fl_range=(250.0, 400.0),
        seed=seed,
    )


def day(hours: float, conflicts: bool = True) -> None:
    from skysep.jobs.complexity import ComplexityConfig, run_complexity

    t0 = time.perf_counter()
    df = continental_day(hours)
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "day.parquet"
        df.to_parquet(src, index=False)
        n_flights, n_rows = df.flight_id.nunique(), len(df)
        del df
        print(f"# generated {n_flights:,} flights ({n_rows:,} samples) in {time.perf_counter() - t0:.1f} s", flush=True)
        t0 = time.perf_counter()
        marks = []
        cfg = ComplexityConfig(source=str(src), out=str(Path(tmp) / "out"), fl_min=None, conflicts=conflicts)
        r = run_complexity(cfg, progress=lambda stage: marks.append((time.perf_counter() - t0, stage)))
        total = time.perf_counter() - t0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    for (t, stage), nxt in zip(marks, [m[0] for m in marks[1:]] + [total]):
        print(f"  {stage:<62} {nxt - t:7.1f} s")
    print(
        f"continental day ({hours:g} h): {r['n_steps']:,} steps, max {r['max_aircraft']:,} aircraft, "
        f"{r['n_edges']:,} edges; total {total:.1f} s wall, peak RSS {rss:.2f} GiB"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--day", action="store_true", help="the continental day through the whole job")
    ap.add_argument("--hours", type=float, default=24.0, help="with --day: hours of the day")
    ap.add_argument("--no-conflicts", action="store_true", help="with --day: as skysep complexity --no-conflicts")
    args = ap.parse_args()
    if args.day:
        day(args.hours, conflicts=not args.no_conflicts)
        return
    gs_mean_ms = 450 * 1852 / 3600
    rate = 3000 * 3600 / (2 * 1000 * 1852 / gs_mean_ms)  # flights per hour for ~3,000 airborne
    run("continental, 1 h at 10 s", crossing_routes(radius_nm=1000, n_routes=200, flights_per_hour=rate, seed=2), 10.0)
    sector = crossing_routes(sample_s=1.0, radius_nm=100, flights_per_hour=110, seed=3)
    run("busy sector, 1 h at 1 s", sector, 1.0)
    g = resample(samples_from_frame(sector), 10.0, Filters())
    t0 = time.perf_counter()
    a = build_graph(g)
    t1 = time.perf_counter()
    b = build_graph(g, method="brute")
    t2 = time.perf_counter()
    print(
        f"sector graph at 10 s: sparse {1e3 * (t1 - t0):.1f} ms, brute {1e3 * (t2 - t1):.1f} ms, "
        f"sparse/brute {(t1 - t0) / (t2 - t1):.2f}, identical {'yes' if a == b else 'NO'}"
    )


if __name__ == "__main__":
    main()
