"""Complexity benchmark: resampling, graph build and indicators over an hour of traffic.

    .venv/bin/python benchmarks/complexity.py

1. Continental: one hour at 10 s steps, ~3,000 simultaneous aircraft on 200 crossing routes in
   a 2,000 NM circle (synthetic, skysep.scenarios.synthetic.crossing_routes).
2. Busy sector: one hour at 1 s steps, <= 60 aircraft in a 100 NM circle.
3. Sparse (KD-tree) vs brute-force graph build on the sector hour at 10 s steps (identical graphs).
Prints seconds per stage; communities are not included (they are sampled, see skysep complexity).
"""

from __future__ import annotations

import time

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


def main() -> None:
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
