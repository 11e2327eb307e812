"""BlueSky stepping N aircraft with skysep's detection (CDMETHOD SKYSEP) against its own StateBased
(numpy) and CStateBased (C++), in one run; run in BlueSky's Python (bluesky-simulator 1.1.1 with
skysep installed)::

    .venv-bluesky/bin/python benchmarks/bluesky_cd.py --n 2000,5000

Traffic as in shared/reference/bluesky-facts.md: random A320s in a 230 x 230 NM box at 52 N,
FL250-FL400, 250-300 kt CAS, random headings; 5 NM / 1000 ft / 300 s. For each method: the
detection call alone (``cd.update``, best and median of ``--repeat``) and one simulated second
(``--asas-dt`` 1 s: 20 steps of 0.05 s with one ASAS update, resolution off), after a warm-up
(skysep compiles its kernels on first use: the first call is reported apart). Prints a table and
the ratios to StateBased. Every method's ``cd.update`` is timed on the same traffic (the simulated
seconds come after), and so is ``skysep.detect`` alone (row ``detect()``, BlueSky's zones): the
detection without BlueSky's conflict database around it, with the ratio of each method's median
to its median.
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
        from bluesky.traffic.asas import ConflictDetection

        rows, medians = {}, {}
        for m in a.methods.split(","):  # cd.update of each method on the same traffic (no stepping)
            bs.stack.stack(f"CDMETHOD {m}")
            bs.stack.process()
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
            medians[m] = statistics.median(times)
            rows[m] = (first, min(times), medians[m], len(cd.confpairs) // 2)
        alone_row = alone(bs.traf, a.repeat)
        base = medians[next(iter(medians))] if medians else None
        for m, (first, best, med, nconf) in rows.items():  # then one simulated second each
            bs.stack.stack(f"CDMETHOD {m}")
            bs.stack.process()
            t0 = time.perf_counter()
            for _ in range(20):  # one ASAS update
                bs.sim.step()
            sim_s = time.perf_counter() - t0
            print(
                f"{n:>6} {m:>12} {first:>12.2f} {1e3 * best:>11.1f} / {1e3 * med:>9.1f} {1e3 * sim_s:>11.1f} "
                f"{nconf:>9}   x{base / med:.1f} vs {next(iter(rows))}",
                flush=True,
            )
        best, med, nconf = alone_row
        ratios = ", ".join(f"{k} / detect() {v / med:.0f}x" for k, v in medians.items())
        print(
            f"{n:>6} {'detect()':>12} {'':>12} {1e3 * best:>11.1f} / {1e3 * med:>9.1f} {'':>11} {nconf:>9}   {ratios}"
        )
    print(f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20:.2f} GiB")
    return 0


def alone(traf, repeat) -> tuple[float, float, int]:
    """``skysep.detect`` alone on BlueSky's traffic arrays, with BlueSky's global zones: (best,
    median) seconds of ``max(repeat, 5)`` calls and the conflicts."""
    from skysep import SeparationMinima, detect
    from skysep.interop.bluesky.database import bluesky_state

    s = bluesky_state(traf.id, traf.lat, traf.lon, traf.alt, traf.gs, traf.trk, traf.vs)
    cd = traf.cd
    m = SeparationMinima(
        horizontal_m=float(cd.rpz_def), vertical_m=float(cd.hpz_def), lookahead_s=float(cd.dtlookahead_def)
    )
    detect(s, m)
    times = []
    for _ in range(max(repeat, 5)):
        t0 = time.perf_counter()
        c = detect(s, m)
        times.append(time.perf_counter() - t0)
    return min(times), statistics.median(times), len(c)


if __name__ == "__main__":
    sys.exit(main())
