"""The cost of one decision of RESO SKYSEP's resolver (:class:`skysep.interop.bluesky.controller.Controller`)
on dense en-route traffic, without BlueSky (the arrays BlueSky would hand it)::

    python benchmarks/bluesky_resolver.py --n 2000,5000

Random A320s in a 230 x 230 NM box at 52 N, FL250-400, 430-505 kt, random tracks; the conflicts
of skysep's detection (5 NM / 1000 ft / 300 s) as BlueSky's conflict database; three decisions
15 s apart per resolver (the first includes the policy's loading and numba's compile).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from skysep.conflicts.detection import detect
from skysep.conflicts.minima import SeparationMinima
from skysep.interop.bluesky.controller import Controller
from skysep.traffic.state import TrafficState
from skysep.units import FT, KT


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--n", default="2000,5000")
    p.add_argument("--resolvers", default="maddpg-enroute,mvp")
    a = p.parse_args()
    rng = np.random.default_rng(0)
    m = SeparationMinima.enroute()
    for n in map(int, a.n.split(",")):
        lat, lon = 52 + rng.uniform(-1.9, 1.9, n), 4 + rng.uniform(-3.1, 3.1, n)
        alt = rng.integers(250, 401, n) * 100 * FT
        gs, trk = rng.uniform(220, 260, n), rng.uniform(0, 360, n)
        s = TrafficState.from_aviation([f"A{k}" for k in range(n)], lat, lon, alt / FT, gs / KT, trk, 0.0, "A320")
        c = detect(s, m)
        for spec in a.resolvers.split(","):
            ctl = Controller(spec, m)
            times = []
            for k in range(3):
                t0 = time.perf_counter()
                d = ctl.decide(15.0 * k, s.id, lat, lon, alt, gs, trk, np.zeros(n), c.i, c.j, c.t_in, types=s.type)
                times.append(time.perf_counter() - t0)
            print(
                f"N={n:>6} {spec:>15}: {c.i.size:,} conflicts, {d.rows:,} rows, {int(d.controlled.sum()):,} "
                f"controlled; decision s: first {times[0]:.2f}, then {min(times[1:]):.2f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
