"""Engines of skysep.parallel (issue #10): evaluating 10,000 UAV scenarios with no action and the
shipped DGN (40 work items of 256 scenarios per policy) with local / process / ray on this
machine, the ratio to local, and each engine's per-task overhead (1,000 empty tasks); then the
complexity of 24 h of synthetic continental traffic (``--day``: 40 crossing routes over a
1,200 NM circle, 600 flights/h, 60 s steps, communities every 10 min) per engine, in windows of
one hour.

Ray binds the machine's own address unless it has none, so run this in a loopback-only namespace:

    unshare -n sh -c 'ip link set lo up; RAY_USAGE_STATS_ENABLED=0 exec .venv/bin/python benchmarks/parallel.py'
"""

import tempfile
import time

import pandas as pd

from skysep.jobs.evaluate import evaluate
from skysep.jobs.generate import generate_set
from skysep.parallel import executor, map_ordered


def _nothing(x):
    return x


def main(n: int = 10_000):
    with tempfile.TemporaryDirectory(prefix="skp", dir="/tmp") as d:
        generate_set("uav", f"{d}/set", count=n, agents=3, seed=1)
        base = None
        for engine in ("local", "process", "ray"):
            ex = executor(engine, workers=2)
            t0 = time.perf_counter()
            map_ordered(ex, _nothing, [(k,) for k in range(1000)])
            overhead_ms = time.perf_counter() - t0  # 1,000 tasks -> ms per task
            ex.shutdown()
            t0 = time.perf_counter()
            evaluate(["none", "dgn-uav"], f"{d}/set", f"{d}/{engine}", replays=0, engine=engine, workers=2)
            wall = time.perf_counter() - t0
            table = pd.read_csv(f"{d}/{engine}/episodes.csv")
            base = base if base is not None else (wall, table)
            same = table.equals(base[1])
            print(
                f"{engine:8s} evaluate {n:,} scenarios x 2 policies: {wall:6.1f} s ({2 * n / wall:7,.0f} episodes/s, "
                f"{base[0] / wall:4.2f}x local); identical to local: {same}; per-task overhead {overhead_ms:.3f} ms"
            )


def complexity_day():
    from skysep.complexity.timeseries import windowed_complexity
    from skysep.scenarios.synthetic import crossing_routes
    from skysep.traffic.trajectories import Filters, resample, samples_from_frame

    t0 = time.perf_counter()
    df = crossing_routes(
        duration_s=86_400.0,
        sample_s=60.0,
        center_lat_deg=50.0,
        center_lon_deg=10.0,
        radius_nm=600.0,
        n_routes=40,
        flights_per_hour=600.0,
        seed=1,
    )
    grid = resample(samples_from_frame(df, "continental day"), 60.0, Filters(fl_min=250.0))
    print(
        f"24 h continental: {df.flight_id.nunique():,} flights, {grid.n_steps:,} steps, {grid.lat.size:,} points, "
        f"up to {int(max(grid.offsets[1:] - grid.offsets[:-1])):,} aircraft at once; made in "
        f"{time.perf_counter() - t0:.1f} s"
    )
    base = None
    for engine in ("local", "process", "ray"):
        t0 = time.perf_counter()
        res, comm = windowed_complexity(grid, window_steps=60, community_every=10, seed=0, engine=engine, workers=2)
        wall = time.perf_counter() - t0
        if base is None:
            base = (wall, res, comm)
        same = res.graph == base[1].graph and res.sector.equals(base[1].sector) and comm.equals(base[2])
        print(
            f"{engine:8s} complexity 24 h ({res.graph.w.size:,} edges, {len(comm):,} community rows): {wall:6.1f} s "
            f"({base[0] / wall:4.2f}x local); identical to local: {same}"
        )


if __name__ == "__main__":
    import sys

    if "--day" in sys.argv:
        complexity_day()
    else:
        main()
        complexity_day()
