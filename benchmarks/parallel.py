"""Engines of skysep.parallel (issue #10): evaluating 10,000 UAV scenarios with no action and the
shipped DGN (40 work items of 256 scenarios per policy) with local / process / ray on this
machine, the ratio to local, and each engine's per-task overhead (1,000 empty tasks).

Ray binds the machine's own address unless it has none, so run this in a loopback-only namespace:

    unshare -n sh -c 'ip link set lo up; RAY_USAGE_STATS_ENABLED=0 exec .venv/bin/python benchmarks/parallel.py'
"""

import tempfile
import time

import pandas as pd

from skysep.evaluation.run import evaluate
from skysep.parallel import executor, map_ordered
from skysep.scenarios.generate import generate_set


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
            overhead_ms = (time.perf_counter() - t0)  # 1,000 tasks -> ms per task
            ex.shutdown()
            t0 = time.perf_counter()
            evaluate(["none", "dgn-uav"], f"{d}/set", f"{d}/{engine}", replays=0, engine=engine, workers=2)
            wall = time.perf_counter() - t0
            table = pd.read_csv(f"{d}/{engine}/episodes.csv")
            base = base if base is not None else (wall, table)
            same = table.equals(base[1])
            print(f"{engine:8s} evaluate {n:,} scenarios x 2 policies: {wall:6.1f} s ({2 * n / wall:7,.0f} episodes/s, "
                  f"{base[0] / wall:4.2f}x local); identical to local: {same}; per-task overhead {overhead_ms:.3f} ms")


if __name__ == "__main__":
    main()
