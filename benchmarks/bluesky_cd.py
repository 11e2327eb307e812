"""BlueSky stepping N aircraft with skysep's detection (CDMETHOD SKYSEP) against its own StateBased
(numpy) and CStateBased (C++), in one run; run in BlueSky's Python (bluesky-simulator 1.1.1 with
skysep installed)::

    .venv-bluesky/bin/python benchmarks/bluesky_cd.py --n 2000,5000

Traffic as in shared/reference/bluesky-facts.md: random A320s in a 230 x 230 NM box at 52 N,
FL250-FL400, 250-300 kt CAS, random headings; 5 NM / 1000 ft / 300 s. For each method: the
detection call alone (``cd.update``, best and median of ``--repeat``) and one simulated second
(``--asas-dt`` 1 s: 20 steps of 0.05 s with one ASAS update, resolution off), after a warm-up
(skysep compiles its kernels on first use: the first call is reported apart). Prints a table and
the ratios to StateBased.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
import tempfile
import time

import numpy as np


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--n", default="2000,5000")
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--methods", default="STATEBASED,CSTATEBASED,SKYSEP")
    a = p.parse_args()
    work = tempfile.mkdtemp(prefix="bluesky-cd-")
    os.chdir(work)
    import bluesky as bs

    bs.init(mode="sim", detached=True, workdir=work)
    import skysep.interop.bluesky.plugin  # noqa: F401 -- registers CDMETHOD SKYSEP

    print(
        f"{'N':>6} {'method':>12} {'first call s':>12} {'detect ms (best/median)':>24} {'1 sim-s ms':>11} {'conflicts':>9}"
    )
    for n in map(int, a.n.split(",")):
        bs.sim.reset()
        rng = np.random.default_rng(0)
        lat = 52 + rng.uniform(-1.9, 1.9, n)
        lon = 4 + rng.uniform(-3.1, 3.1, n)
        fl = rng.integers(250, 401, n)
        hdg, spd = rng.uniform(0, 360, n), rng.uniform(250, 300, n)
        for k in range(n):
            bs.stack.stack(f"CRE AC{k},A320,{lat[k]:.6f},{lon[k]:.6f},{hdg[k]:.2f},FL{fl[k]},{spd[k]:.1f}")
        bs.stack.stack("ASAS ON")
        bs.stack.stack("RESO OFF")
        for _ in range(3):
            bs.sim.step()
        base = None
        for m in a.methods.split(","):
            bs.stack.stack(f"CDMETHOD {m}")
            bs.stack.process()
            from bluesky.traffic.asas import ConflictDetection

            if ConflictDetection.selected().__name__.upper() != m:
                print(f"{n:>6} {m:>12} not available in this BlueSky", flush=True)
                continue
            cd, traf = bs.traf.cd, bs.traf
            t0 = time.perf_counter()
            cd.update(traf, traf)
            first = time.perf_counter() - t0
            times = []
            for _ in range(a.repeat):
                t0 = time.perf_counter()
                cd.update(traf, traf)
                times.append(time.perf_counter() - t0)
            nconf = len(cd.confpairs) // 2
            t0 = time.perf_counter()
            for _ in range(20):  # one simulated second: one ASAS update
                bs.sim.step()
            sim_s = time.perf_counter() - t0
            best, med = min(times), statistics.median(times)
            base = base or med
            print(
                f"{n:>6} {m:>12} {first:>12.2f} {1e3 * best:>11.1f} / {1e3 * med:>9.1f} {1e3 * sim_s:>11.1f} "
                f"{nconf:>9}   x{base / med:.1f} vs {a.methods.split(',')[0]}",
                flush=True,
            )
    print(f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20:.2f} GiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
