"""Training throughput (issue #8): env-steps/s and updates/s during a short training run of each
algorithm with the default learners, on this machine.

    .venv/bin/python benchmarks/train.py [env_steps]

Each run collects from the batched env (32 scenarios per step) and does one gradient update per
batched step after the warm-up; the numbers are the means over the run's metrics rows (the
warm-up row excluded), timed separately for the env and the learner.
"""

import sys
import tempfile
import time

import pandas as pd

from skysep.jobs.train import train
from skysep.training import TrainConfig


def main(steps: int = 24_000):
    for algo, extra in (("maddpg", {}), ("dgn", {"agents": 3}), ("dgn", {"agents": 4})):
        cfg = TrainConfig(
            algo=algo,
            steps=steps,
            log_every=4000,
            eval_every=steps,
            checkpoint_every=steps,
            pool_size=1000,
            eval_scenarios=200,
            **extra,
        )
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            s = train(cfg, d, progress=False)
            wall = time.perf_counter() - t0
            m = pd.read_csv(f"{d}/metrics.csv").iloc[1:]
        label = f"{algo} ({extra.get('agents', 2)} agents)"
        print(
            f"{label:18s} {steps:,} env-steps in {wall:6.1f} s: env {m['env_steps_per_s'].mean():8,.0f} env-steps/s, "
            f"learner {m['updates_per_s'].mean():6.1f} updates/s (minibatch {1024 if algo == 'maddpg' else 128}), "
            f"overall {steps / wall:7,.0f} env-steps/s; "
            f"held-out LoS/ep {s['final_eval']['eval_los']:.3f}"
        )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 24_000)
