"""Kernels that share a machine (issue 27): env steps and detection idle and beside busy processes.

    .venv/bin/python benchmarks/sharing.py [--busy 1] [--seconds 0.6]

For each OpenMP wait policy (skysep's default ``PASSIVE``, and ``ACTIVE``, libgomp's spinning one)
a fresh process times the multi-UAV env's batched step (N = 4, B = 1 and 1024, random actions) and
``detect`` on 5,000 aircraft in a 230 NM box, first on an idle machine, then beside ``--busy``
processes that spin on a core each. Printed: ms per call, the slow-down beside the busy processes,
and the slow-down a fair share of the CPU would allow (``cores / (cores - busy)`` when the busy
processes leave the kernel fewer cores than its threads, else 1). Times are medians of 5 windows.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import subprocess
import sys
import time

PROBE = r"""
import json, sys, time
import numpy as np
import numba
from skysep import detect
from skysep.envs.uav_compound import UavCompoundConfig, UavCompoundVec
from skysep.scenarios.synthetic import random_box

window_s = float(sys.argv[1])


def timed(fn, windows=5):
    fn()
    per = []
    for _ in range(windows):
        t0, k = time.perf_counter(), 0
        while time.perf_counter() - t0 < window_s:
            fn()
            k += 1
        per.append((time.perf_counter() - t0) / k)
    return float(np.median(per)) * 1e3


out = {}
for b in (1, 1024):
    vec = UavCompoundVec(b, UavCompoundConfig(agents=4, pool_size=64))
    vec.reset(1)
    acts = np.random.default_rng(0).integers(0, 3, (b, 4))
    out[f"uav step B={b}"] = timed(lambda: vec.step(acts))
s = random_box(5000, 230.0, seed=0)
out["detect N=5000"] = timed(lambda: detect(s))
out["layer"] = numba.threading_layer()
print(json.dumps(out))
"""


def _spin(stop_at: float) -> None:
    while time.time() < stop_at:
        pass


def probe(policy: str, window_s: float) -> dict:
    env = {**os.environ, "OMP_WAIT_POLICY": policy}
    res = subprocess.run(
        [sys.executable, "-c", PROBE, str(window_s)], env=env, capture_output=True, text=True, check=True
    )
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--busy", type=int, default=1, help="busy processes beside the kernels")
    ap.add_argument("--seconds", type=float, default=0.6, help="length of one timing window")
    args = ap.parse_args()
    cores = os.cpu_count() or 1
    import numba

    threads = numba.get_num_threads()
    fair = cores / (cores - args.busy) if 0 < cores - args.busy < threads else 1.0
    print(f"# {cores} cores, numba threads {threads}, {args.busy} busy process(es); fair slow-down {fair:.2f}x")
    print(f"{'policy':<8} {'kernel':<16} {'idle ms':>9} {'busy ms':>9} {'slow-down':>9}")
    for policy in ("PASSIVE", "ACTIVE"):
        idle = probe(policy, args.seconds)
        stop_at = time.time() + 3600
        ctx = mp.get_context("spawn")
        spinners = [ctx.Process(target=_spin, args=(stop_at,), daemon=True) for _ in range(args.busy)]
        for p in spinners:
            p.start()
        try:
            busy = probe(policy, args.seconds)
        finally:
            for p in spinners:
                p.terminate()
                p.join()
        for k in idle:
            if k == "layer":
                continue
            print(f"{policy:<8} {k:<16} {idle[k]:>9.2f} {busy[k]:>9.2f} {busy[k] / idle[k]:>8.2f}x", flush=True)
    print(f"# threading layer: {idle['layer']}")


if __name__ == "__main__":
    main()
