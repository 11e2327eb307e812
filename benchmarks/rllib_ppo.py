"""RLlib PPO on skysep's RLlib face, under Ray on loopback, then the benchmark card (issue #28).

    .venv/bin/python benchmarks/rllib_ppo.py --out /tmp/rllib [--seeds 0 1 2] [--iterations 40]

Re-runs itself in a loopback-only network namespace (``unshare -n``, ``ip link set lo up``): Ray
binds the machine's address by itself, and nothing here may listen elsewhere. One PPO policy
(``"shared"``) acts for every UAV of :class:`skysep.envs.rllib.SkysepMultiAgentEnv` (RLlib's new
API stack, its default ``RLModule``), trained on the env of ``benchmarks/sb3_ppo.py`` (4 UAVs,
either side, ``rich`` observation with the CPA-side feature); each seed's module is put on the
card's UAV families and the table prints mean ± sd over seeds beside the shipped card.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).parent))
from card_eval import ExternalPolicy, evaluate_on_card, print_comparison, seed_spread  # noqa: E402

ENV = {"env": "uav_compound", "agents": 4, "obs": "rich", "cpa_side": "random", "cpa_side_feature": True}
PLAY = dict(obs="rich", cpa_side_feature=True)


def in_loopback() -> None:
    """Re-execute this script in a loopback-only network namespace, unless already there."""
    if os.environ.get("SKYSEP_LOOPBACK") == "1":
        return
    short = tempfile.mkdtemp(prefix="skr", dir="/tmp")  # Ray's unix sockets need a short path
    env = {**os.environ, "SKYSEP_LOOPBACK": "1", "TMPDIR": short, "RAY_USAGE_STATS_ENABLED": "0"}
    cmd = ["unshare", "-n", "sh", "-c", 'ip link set lo up && exec "$0" "$@"', sys.executable, *sys.argv]
    sys.exit(subprocess.run(cmd, env=env).returncode)


def train(seed: int, iterations: int, runners: int):
    from ray.rllib.algorithms.ppo import PPOConfig

    from skysep.envs.rllib import SkysepMultiAgentEnv

    config = (
        PPOConfig()
        .environment(SkysepMultiAgentEnv, env_config={**ENV, "pool_seed": seed})
        .multi_agent(policies={"shared"}, policy_mapping_fn=lambda agent_id, episode, **kw: "shared")
        .env_runners(num_env_runners=runners, rollout_fragment_length=500)
        .training(train_batch_size_per_learner=2000, minibatch_size=500, num_epochs=5, gamma=0.95, lr=3e-4)
        .debugging(seed=seed)
    )
    algo = config.build_algo()
    t0 = time.perf_counter()
    steps = 0
    for it in range(iterations):
        r = algo.train()
        er = r["env_runners"]
        steps = int(er["num_env_steps_sampled_lifetime"])
        if (it + 1) % 10 == 0:
            print(
                f"  seed {seed} iteration {it + 1}: return/episode {er.get('episode_return_mean', float('nan')):.2f}",
                flush=True,
            )
    wall = time.perf_counter() - t0
    module = algo.get_module("shared")
    return algo, module, wall, steps


def as_policy(module) -> ExternalPolicy:
    import torch

    def act(obs: np.ndarray) -> np.ndarray:
        b, n, d = obs.shape
        with torch.no_grad():
            out = module.forward_inference({"obs": torch.as_tensor(obs.reshape(b * n, d))})
        return out["action_dist_inputs"].argmax(-1).numpy().reshape(b, n)

    return ExternalPolicy("rllib-ppo", act)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--iterations", type=int, default=40, help="PPO iterations of 2,000 env-steps (x 4 UAVs)")
    ap.add_argument("--runners", type=int, default=1, help="RLlib env runners (0: sample in the driver)")
    ap.add_argument("--size", default="default")
    args = ap.parse_args()
    in_loopback()
    import ray
    import torch

    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    runs = []
    for seed in args.seeds:
        algo, module, wall, steps = train(seed, args.iterations, args.runners)
        print(
            f"seed {seed}: {steps:,} env-steps ({4 * steps:,} agent-steps) in {wall:.0f} s "
            f"({4 * steps / wall:,.0f} agent-steps/s, training included)",
            flush=True,
        )
        s = evaluate_on_card(as_policy(module), PLAY, size=args.size)
        s["seed"], s["train_wall_s"] = seed, wall
        runs.append(s)
        pd.concat(runs).to_csv(args.out / "card-rows.csv", index=False)
        algo.stop()
    ray.shutdown()
    print_comparison(seed_spread(runs, "rllib-ppo (shared)"))


if __name__ == "__main__":
    main()
