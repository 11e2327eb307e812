"""MAPPO from TorchRL's pure-Python parts on skysep's TorchRL face, then the benchmark card (issue #28).

    .venv/bin/python benchmarks/torchrl_mappo.py --out /tmp/mappo [--seeds 0 1 2] [--iterations 300]

TorchRL's multi-agent PPO recipe (its MAPPO tutorial's shape) over
:class:`skysep.envs.torchrl.SkysepTorchEnv` (``batch_size=[rows]``, group ``"agents"``):
``MultiAgentMLP`` actor (parameters shared by every UAV, each UAV its own observation) and a
centralised ``MultiAgentMLP`` critic (every UAV's observation: MAPPO), ``ProbabilisticActor`` with
a categorical distribution over the turns, ``ClipPPOLoss`` with ``GAE``; data from
``env.rollout`` (TorchRL's partial resets reset finished rows). Trained on 4-UAV compound conflicts
with intruders on either side and the ``rich`` observation with the CPA-side feature, as
``benchmarks/sb3_ppo.py``. The actor acts on any N (shared parameters), so each seed's actor is put
on every UAV family of the card; the table prints mean ± sd over seeds beside the shipped card.
BenchMARL is not used: it pins an older torchrl than the one that installs beside torch 2.13.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import MultiAgentMLP, ProbabilisticActor
from torchrl.objectives import ClipPPOLoss, ValueEstimators

sys.path.insert(0, str(Path(__file__).parent))
from card_eval import ExternalPolicy, evaluate_on_card, print_comparison, seed_spread  # noqa: E402

from skysep.envs.torchrl import SkysepTorchEnv  # noqa: E402

ENV = dict(agents=4, obs="rich", cpa_side="random", cpa_side_feature=True)
PLAY = dict(obs="rich", cpa_side_feature=True)
LOGP = ("agents", "action_log_prob")


def actor_net(d: int, n_actions: int, n: int) -> MultiAgentMLP:
    return MultiAgentMLP(
        d, n_actions, n, centralised=False, share_params=True, depth=2, num_cells=128, activation_class=nn.Tanh
    )


def build(env: SkysepTorchEnv):
    d, k, n = env.config.obs_dim, env.config.n_actions, env.n_agents
    actor_module = TensorDictModule(
        actor_net(d, k, n), in_keys=[("agents", "observation")], out_keys=[("agents", "logits")]
    )
    policy = ProbabilisticActor(
        actor_module,
        in_keys={"logits": ("agents", "logits")},
        out_keys=[("agents", "action")],
        distribution_class=torch.distributions.Categorical,
        return_log_prob=True,
        log_prob_key=LOGP,
    )
    critic = TensorDictModule(
        MultiAgentMLP(d, 1, n, centralised=True, share_params=True, depth=2, num_cells=128, activation_class=nn.Tanh),
        in_keys=[("agents", "observation")],
        out_keys=[("agents", "state_value")],
    )
    return policy, critic, actor_module


def train(seed: int, iterations: int, rows: int, steps: int, out: Path):
    torch.manual_seed(seed)
    env = SkysepTorchEnv("uav_compound", rows=rows, seed=seed, pool_seed=seed, **ENV)
    policy, critic, actor_module = build(env)
    loss = ClipPPOLoss(policy, critic, clip_epsilon=0.2, entropy_coeff=0.01, normalize_advantage=False)
    loss.set_keys(
        reward=("agents", "reward"),
        action=("agents", "action"),
        sample_log_prob=LOGP,
        value=("agents", "state_value"),
        done=("agents", "done"),
        terminated=("agents", "terminated"),
    )
    loss.make_value_estimator(ValueEstimators.GAE, gamma=0.95, lmbda=0.95)
    optim = torch.optim.Adam(loss.parameters(), lr=3e-4)
    td = env.reset()
    t0, curve = time.perf_counter(), []
    for it in range(iterations):
        with torch.no_grad():
            data = env.rollout(steps, policy, auto_reset=False, tensordict=td, break_when_any_done=False)
            td = env.step_mdp(data[..., -1])  # the next rollout goes on from here
            if bool(td["done"].any()):
                td = env.reset(td.set("_reset", td["done"].clone()))
            shape = data.get_item_shape(("next", "agents", "reward"))
            for key in ("done", "terminated"):
                data.set(("next", "agents", key), data.get(("next", key)).unsqueeze(-1).expand(shape))
            loss.value_estimator(
                data, params=loss.critic_network_params, target_params=loss.target_critic_network_params
            )
        flat = data.reshape(-1)
        for _ in range(4):  # epochs
            for idx in torch.randperm(flat.shape[0]).split(1024):
                parts = loss(flat[idx])
                total = parts["loss_objective"] + parts["loss_critic"] + parts["loss_entropy"]
                optim.zero_grad()
                total.backward()
                nn.utils.clip_grad_norm_(loss.parameters(), 1.0)
                optim.step()
        curve.append(float(data["next", "agents", "reward"].mean()))
        if (it + 1) % 25 == 0:
            print(
                f"  seed {seed} iteration {it + 1}: mean reward per agent-step {np.mean(curve[-25:]):.3f}", flush=True
            )
    wall = time.perf_counter() - t0
    torch.save(actor_module.module.state_dict(), out / f"seed-{seed}.actor.pt")
    pd.DataFrame({"iteration": np.arange(1, len(curve) + 1), "mean_reward": curve}).to_csv(
        out / f"seed-{seed}.curve.csv", index=False
    )
    return actor_module.module.state_dict(), wall, iterations * rows * steps * env.n_agents, env.config


def as_policy(state: dict, cfg) -> ExternalPolicy:
    nets = {}

    def act(obs: np.ndarray) -> np.ndarray:
        b, n, d = obs.shape
        if n not in nets:  # shared parameters: the same weights serve any N
            nets[n] = actor_net(d, cfg.n_actions, n)
            nets[n].load_state_dict(state)
        with torch.no_grad():
            return nets[n](torch.as_tensor(obs)).argmax(-1).numpy()

    return ExternalPolicy("torchrl-mappo", act)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--iterations", type=int, default=300)
    ap.add_argument("--rows", type=int, default=64)
    ap.add_argument("--steps", type=int, default=32, help="decisions per row per iteration")
    ap.add_argument("--size", default="default")
    args = ap.parse_args()
    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    runs = []
    for seed in args.seeds:
        state, wall, agent_steps, cfg = train(seed, args.iterations, args.rows, args.steps, args.out)
        print(
            f"seed {seed}: {agent_steps:,} agent-steps in {wall:.0f} s ({agent_steps / wall:,.0f}/s, training included)",
            flush=True,
        )
        s = evaluate_on_card(as_policy(state, cfg), PLAY, size=args.size)
        s["seed"], s["train_wall_s"] = seed, wall
        runs.append(s)
        pd.concat(runs).to_csv(args.out / "card-rows.csv", index=False)
    print_comparison(seed_spread(runs, "torchrl-mappo"))


if __name__ == "__main__":
    main()
