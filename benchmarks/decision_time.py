"""Issue #25: the time of one decision of a learned UAV policy for N UAVs on one core -- the
network's forward pass alone, and with the observation and graph the env builds for it -- beside
the ``search`` baseline's, for one scenario at a time (B = 1, what a UAV or a ground station runs).

    .venv/bin/python benchmarks/decision_time.py [--policy dgn-uav] [--agents 3,4,6,10,20] [--reps 200]

One core: torch on one thread and numba's kernels on one (``NUMBA_NUM_THREADS=1`` unless set; a
single scenario gains nothing from a parallel region, and beside a busy process its barrier waits
for the busy core).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")  # before numba loads: one core, as the issue asks

import numpy as np
import torch

from skysep.agents.policy import load_policy
from skysep.evaluation.episodes import policy_env
from skysep.scenarios.uav import UavConfig, generate_uav


def best_of(fn, reps: int) -> float:
    """Median seconds of ``fn()`` over ``reps`` calls (after one warm-up call)."""
    fn()
    t = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        t.append(time.perf_counter() - t0)
    return float(np.median(t))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", default="dgn-uav")
    ap.add_argument("--agents", default="3,4,6,10,20")
    ap.add_argument("--reps", type=int, default=200)
    args = ap.parse_args()
    torch.set_num_threads(1)
    policy, meta = load_policy(args.policy)
    print(
        f"{args.policy}, torch threads 1, numba threads {os.environ['NUMBA_NUM_THREADS']}, B = 1 scenario, "
        f"median of {args.reps} calls"
    )
    print("N | forward [ms] | per UAV [ms] | observe + graph + forward [ms] | search [ms]")
    for n in (int(x) for x in args.agents.split(",")):
        scen = generate_uav(1, UavConfig(agents=n, cpa_side="random"), seed=n)
        vec = policy_env(meta, scen)
        obs, info = vec.reset(0)
        fwd = best_of(lambda: policy.act(obs, info["adjacency"]), args.reps)
        state, dec = vec.core.state, vec.core.t_decisions

        def whole():
            o, i = vec.observe_traffic(state, dec)
            return policy.act(o, i["adjacency"])

        full = best_of(whole, args.reps)
        from skysep.envs.registry import ENVS

        base = ENVS["uav_compound"].make(scen)
        base.reset(0)
        search = best_of(base.search_actions, max(3, args.reps // 20))
        print(f"{n} | {1e3 * fwd:.3f} | {1e3 * fwd / n:.4f} | {1e3 * full:.3f} | {1e3 * search:.1f}")


if __name__ == "__main__":
    main()
