"""CRECONF accuracy and scenario generation speed.

    .venv/bin/python benchmarks/creconf.py [--n 2000] [--seed 0]

1. ``--n`` random targets (|lat| <= 60, all conflict angles, CPA 0-4.9 NM, t_los in
   {60, 120, 300, 600, 1200} s, intruder speed +-20 %): detect right after creation, and after
   flying the pair straight (great circles) to 30 s before the loss of separation; prints the
   worst d_cpa and t_los errors.
2. Times Algorithm 2 for 10,000 scenarios of 4 UAVs.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import fields

import numpy as np

from skysep import SeparationMinima, TrafficState, detect
from skysep.scenarios.creconf import random_conflict_pairs
from skysep.scenarios.uav import UavConfig, generate_uav
from skysep.traffic.kinematics import step
from skysep.units import NM


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    pairs, _, dcpa, tlos = random_conflict_pairs(args.n, seed=args.seed)
    print(
        f"{'t_los s':>8} {'pairs':>6} {'found t=0':>9} {'dcpa err t=0 NM':>16} {'t_los err t=0 s':>16} "
        f"{'found flown':>11} {'dcpa err flown NM':>18} {'t_los err flown s':>18}"
    )
    m = SeparationMinima.enroute(lookahead_s=1500)
    for t in np.unique(tlos):
        sel = tlos == t
        sub = TrafficState(**{f.name: getattr(pairs, f.name)[sel] for f in fields(TrafficState)})
        c0 = detect(sub, m)
        c1 = detect(step(sub, None, t - 30.0), m)
        print(
            f"{t:>8.0f} {sel.sum():>6} {len(c0):>9} {np.abs(c0.dcpa - dcpa[sel][c0.batch]).max() / NM:>16.4f} "
            f"{np.abs(c0.t_in - t).max():>16.3f} {len(c1):>11} {np.abs(c1.dcpa - dcpa[sel][c1.batch]).max() / NM:>18.4f} "
            f"{np.abs(c1.t_in + t - 30.0 - t).max():>18.3f}"
        )
    generate_uav(10, UavConfig(agents=4), seed=0)
    t0 = time.perf_counter()
    generate_uav(10_000, UavConfig(agents=4), seed=args.seed)
    print(f"Algorithm 2: 10,000 scenarios of 4 UAVs in {time.perf_counter() - t0:.2f} s")


if __name__ == "__main__":
    main()
