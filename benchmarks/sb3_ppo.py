"""Stable-Baselines3 PPO on the batched multi-UAV env, then the benchmark card's fresh sets (issue #28).

    .venv/bin/python benchmarks/sb3_ppo.py --out /tmp/sb3 [--seeds 0 1 2] [--steps 1500000]

One policy shared by every UAV (SB3's ``MlpPolicy`` over :class:`skysep.envs.sb3.SkysepVecEnv`:
every UAV of every scenario one of SB3's envs), trained on 4-UAV compound conflicts with intruders
on either side (Algorithm 2, ``cpa_side="random"``) and the ``rich`` observation with the CPA-side
feature (own state and the 3 nearest UAVs: what a UAV could sense, not the scenario's intended
conflicts). Each training seed's model is saved (``seed-K.zip``) and put on the card's UAV families;
the table prints the mean ± sd over seeds beside the shipped card's rows for the same sets.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecMonitor

sys.path.insert(0, str(Path(__file__).parent))
from card_eval import ExternalPolicy, evaluate_on_card, print_comparison, seed_spread  # noqa: E402

from skysep.envs.sb3 import SkysepVecEnv  # noqa: E402

ENV = dict(agents=4, obs="rich", cpa_side="random", cpa_side_feature=True)
"""The training env (UavCompoundConfig fields)."""
PLAY = dict(obs="rich", cpa_side_feature=True)
"""What the policy needs of the env it plays on the card (the card's sets give N and the sides)."""


def train(seed: int, steps: int, rows: int, out: Path) -> tuple[PPO, float]:
    torch.manual_seed(seed)
    venv = VecMonitor(SkysepVecEnv("uav_compound", rows=rows, pool_seed=seed, **ENV))
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=32,
        batch_size=2048,
        n_epochs=10,
        learning_rate=3e-4,
        gamma=0.95,
        gae_lambda=0.95,
        ent_coef=0.01,
        policy_kwargs=dict(net_arch=[128, 128]),
        seed=seed,
        device="cpu",
        verbose=0,
    )
    t0 = time.perf_counter()
    model.learn(steps)
    wall = time.perf_counter() - t0
    model.save(out / f"seed-{seed}.zip")
    return model, wall


def as_policy(model: PPO, name: str) -> ExternalPolicy:
    def act(obs: np.ndarray) -> np.ndarray:
        b, n, d = obs.shape
        a, _ = model.predict(obs.reshape(b * n, d), deterministic=True)
        return np.asarray(a).reshape(b, n)

    return ExternalPolicy(name, act)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--steps", type=int, default=3_000_000, help="agent-steps per training run")
    ap.add_argument("--rows", type=int, default=64, help="scenarios stepped at once (x 4 UAVs = SB3 envs)")
    ap.add_argument("--size", default="default", help="card size: small (50), default (150)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    runs = []
    for seed in args.seeds:
        model, wall = train(seed, args.steps, args.rows, args.out)
        ep = list(model.ep_info_buffer)
        print(
            f"seed {seed}: {args.steps:,} agent-steps in {wall:.0f} s ({args.steps / wall:,.0f} agent-steps/s, "
            f"training included); last 100 episodes' mean return {np.mean([e['r'] for e in ep]):.2f}",
            flush=True,
        )
        t0 = time.perf_counter()
        s = evaluate_on_card(as_policy(model, "sb3-ppo"), PLAY, size=args.size)
        s["seed"], s["train_wall_s"] = seed, wall
        print(f"  card evaluation {time.perf_counter() - t0:.0f} s", flush=True)
        runs.append(s)
        pd.concat(runs).to_csv(args.out / "card-rows.csv", index=False)
    print_comparison(seed_spread(runs, "sb3-ppo (shared MLP)"))


if __name__ == "__main__":
    main()
