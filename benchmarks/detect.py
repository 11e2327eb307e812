"""Detection benchmark: ms per call of the pruned and brute-force paths on random traffic.

    .venv/bin/python benchmarks/detect.py [--sizes 1000,2000,...] [--brute-max 10000] [--repeats 5]

Traffic: skysep.scenarios.synthetic.random_box (FL250-FL400, 380-500 kt, 20 % climbing or
descending, the rest level on flight levels), square boxes sized for three densities:

- dense:        5,000 aircraft per 230 NM x 230 NM (the BlueSky measurement in bluesky-facts.md)
- continental: 10,000 aircraft per 1000 NM x 1000 NM
- en-route:     2.5 aircraft per 1000 NM^2

Times are the best of ``--repeats`` calls of skysep.detect on the geodetic state (after one
warm-up call), wall clock on this machine.

    .venv/bin/python benchmarks/detect.py --drones 1000000,10000000

Drones instead (issue 27): one per km² in a square of sqrt(N) km at 48 N, 0-400 ft, 20-60 kt,
half of them climbing or descending at 100-500 ft/min, UAV minima; the pruned path only, with the
process's peak RSS. The brute path is timed up to ``--brute-max``
aircraft (it is O(N^2)); the two paths' results are compared for equality where both run.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time

import numba

from skysep import detect
from skysep.conflicts.detection import warm_up
from skysep.scenarios.synthetic import random_box

DENSITIES = {"dense": 5000 / 230.0**2, "continental": 10000 / 1000.0**2, "en-route": 2.5 / 1000.0}


def best_ms(fn, repeats):
    best, out = math.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, (time.perf_counter() - t0) * 1e3)
    return best, out


def drones(sizes, repeats, seed) -> None:
    import resource

    from skysep import SeparationMinima

    warm_up()
    for n in sizes:
        side_nm = math.sqrt(n) * 1000.0 / 1852.0
        s = random_box(
            n, side_nm, center_lat_deg=48.0, fl_min=0.0, fl_max=4.0, gs_kt=(20.0, 60.0),
            climbing_fraction=0.5, vs_fpm=(100.0, 500.0), seed=seed,
        )  # fmt: skip
        m = SeparationMinima.uav()
        detect(s, m)
        ms, c = best_ms(lambda: detect(s, m), repeats)
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
        print(
            f"drones N={n:>10,}: {ms:9.1f} ms per call (best of {repeats}), {len(c):,} conflicts, peak RSS {rss:.2f} GiB"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="1000,2000,5000,10000,50000,100000")
    ap.add_argument("--densities", default=",".join(DENSITIES))
    ap.add_argument("--brute-max", type=int, default=10000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--drones", default="", help="comma-separated drone counts (1 per km^2), instead of the table")
    args = ap.parse_args()
    if args.drones:
        drones([int(n) for n in args.drones.split(",")], args.repeats, args.seed)
        return
    sizes = [int(s) for s in args.sizes.split(",")]
    print(
        f"# skysep detection benchmark: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"numba threads {numba.get_num_threads()}"
    )
    warm_up()
    print(
        f"{'density':<12} {'N':>7} {'box NM':>7} {'conflicts':>9} {'pruned ms':>10} {'brute ms':>10} "
        f"{'pruned/brute':>12} {'identical':>9}"
    )
    for name in args.densities.split(","):
        rho = DENSITIES[name]
        for n in sizes:
            side = math.sqrt(n / rho)
            s = random_box(n, side, center_lat_deg=0.0 if side > 2000 else 48.0, center_lon_deg=5.0, seed=args.seed)
            detect(s, method="pruned")
            p_ms, pc = best_ms(lambda: detect(s, method="pruned"), args.repeats)
            if n <= args.brute_max:
                b_ms, bc = best_ms(lambda: detect(s, method="brute"), 1 if n > 2000 else 3)
                same = "yes" if pc == bc else "NO"
                ratio = f"{p_ms / b_ms:.4f}"
                b_txt = f"{b_ms:10.1f}"
            else:
                b_txt, ratio, same = f"{'-':>10}", "-", "-"
            print(
                f"{name:<12} {n:>7} {side:>7.0f} {len(pc):>9} {p_ms:>10.2f} {b_txt} {ratio:>12} {same:>9}", flush=True
            )


if __name__ == "__main__":
    main()
