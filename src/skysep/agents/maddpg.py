r"""MADDPG: multi-agent deep deterministic policy gradient (Lowe et al. 2017; report §7).

Read top to bottom: the configuration, the networks, acting, the update.

Each agent i has a deterministic actor :math:`\mu_i(o_i)` (tanh outputs in [-1, 1]) that sees
only its own observation, and a centralised critic :math:`Q_i(o_1..o_N, a_1..a_N)` that sees
everyone's observations and actions -- the only way an agent learns about the others' policies
(no communication; report §7). For a minibatch of transitions (the same indices for all agents):

.. math::
    y_i = r_i + \gamma (1 - d)\, Q'_i(o', \mu'_1(o'_1), .., \mu'_N(o'_N)),\qquad
    L(Q_i) = \tfrac{1}{S}\sum (Q_i(o, a) - y_i)^2

    L(\mu_i) = -\tfrac{1}{S}\sum Q_i(o, a_1, .., \mu_i(o_i), .., a_N) + c\,\overline{u_i^2}

with :math:`u_i` the actor's pre-tanh output (openai/maddpg's regulariser, c = 1e-3), d = 1
only for a true termination (time-limit truncation bootstraps), gradients clipped by norm and
soft target updates :math:`\theta' \leftarrow \tau\theta + (1-\tau)\theta'` after every update.
Exploration: Gaussian noise :math:`\mathcal N(0, \sigma^2)` added to the actions and clipped to
the box, with :math:`\sigma` annealed linearly (report: "Gaussian noise").

Defaults and their source: openai/maddpg (lr 1e-2, gamma 0.95, tau 0.01, batch 1024, 2 x 64
ReLU, updates every 100 steps, clip 0.5); skysep's defaults differ where noted in :class:`MaddpgConfig` (Adam 1e-3,
hidden 2 x 128, one update per batched env step: many scenarios per step).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from skysep.agents import checkpoint
from skysep.agents.networks import mlp, soft_update
from skysep.config import check_fields, check_layers


@dataclass(frozen=True)
class MaddpgConfig:
    """MADDPG hyperparameters (documented defaults)."""

    hidden: tuple[int, ...] = (128, 128)
    """Hidden layers of actors and critics (openai: 64, 64)."""
    lr_actor: float = 1e-3
    """Adam step of the actors (openai: 1e-2)."""
    lr_critic: float = 1e-3
    """Adam step of the critics (openai: 1e-2)."""
    gamma: float = 0.95
    """Discount per decision (openai: 0.95)."""
    tau: float = 0.01
    """Soft target update rate (openai: 0.01)."""
    batch_size: int = 1024
    """Minibatch of transitions (openai: 1024)."""
    buffer_size: int = 200_000
    """Replay capacity in transitions (openai: 1e6; 2e5 keeps checkpoints small)."""
    grad_clip: float = 0.5
    """Gradient norm clip per network (openai: 0.5)."""
    action_reg: float = 1e-3
    """Weight of the mean squared pre-tanh actor output in the actor loss (openai: 1e-3)."""
    noise_start: float = 0.3
    """Exploration noise sigma at the start."""
    noise_end: float = 0.05
    """Exploration noise sigma after ``noise_decay_steps``."""
    noise_decay_steps: int = 400_000
    """Agent-steps over which sigma is annealed linearly (the shipped run: 200k env-steps x 2 agents)."""
    learning_starts: int = 5_000
    """Transitions collected before the first update."""
    updates_per_step: int = 1
    """Gradient updates (of every agent) per batched env step."""

    def __post_init__(self) -> None:
        check_fields(
            self,
            positive=("lr_actor", "lr_critic", "tau", "grad_clip"),
            nonnegative=("action_reg", "noise_start", "noise_end", "learning_starts"),
            counts=("batch_size", "buffer_size", "noise_decay_steps", "updates_per_step"),
        )
        if not 0 <= self.gamma < 1:
            raise ValueError(f"MaddpgConfig.gamma must be in [0, 1), got {self.gamma!r}")
        check_layers("MaddpgConfig", "hidden", self.hidden)


# -- networks --------------------------------------------------------------------------------------
class Actor(nn.Module):
    """o_i -> tanh(u) in [-1, 1]^act_dim; ``forward`` also returns the pre-tanh u."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...]):
        super().__init__()
        self.net = mlp([obs_dim, *hidden, act_dim])

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        u = self.net(obs)
        return torch.tanh(u), u


class Critic(nn.Module):
    """(all observations, all actions) -> Q_i."""

    def __init__(self, n_agents: int, obs_dim: int, act_dim: int, hidden: tuple[int, ...]):
        super().__init__()
        self.net = mlp([n_agents * (obs_dim + act_dim), *hidden, 1])

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """obs (S, N, D), act (S, N, A) -> (S,)."""
        return self.net(torch.cat([obs.flatten(1), act.flatten(1)], dim=1)).squeeze(1)


# -- the learner -----------------------------------------------------------------------------------
class MADDPG:
    """N actors and N centralised critics with their targets and optimisers."""

    kind = "maddpg"

    def __init__(self, n_agents: int, obs_dim: int, act_dim: int, config: MaddpgConfig | None = None, seed: int = 0):
        self.config = cfg = config or MaddpgConfig()
        self.n_agents, self.obs_dim, self.act_dim = int(n_agents), int(obs_dim), int(act_dim)
        torch.manual_seed(seed)
        h = tuple(int(x) for x in cfg.hidden)
        self.actors = nn.ModuleList(Actor(obs_dim, act_dim, h) for _ in range(n_agents))
        self.critics = nn.ModuleList(Critic(n_agents, obs_dim, act_dim, h) for _ in range(n_agents))
        self.target_actors = nn.ModuleList(Actor(obs_dim, act_dim, h) for _ in range(n_agents))
        self.target_critics = nn.ModuleList(Critic(n_agents, obs_dim, act_dim, h) for _ in range(n_agents))
        self.target_actors.load_state_dict(self.actors.state_dict())
        self.target_critics.load_state_dict(self.critics.state_dict())
        self.opt_actor = [torch.optim.Adam(a.parameters(), lr=cfg.lr_actor) for a in self.actors]
        self.opt_critic = [torch.optim.Adam(c.parameters(), lr=cfg.lr_critic) for c in self.critics]
        self.rng = np.random.default_rng(seed)
        self.updates = 0

    @classmethod
    def from_spaces(cls, spaces, config: MaddpgConfig | None = None, seed: int = 0) -> MADDPG:
        """The learner for an env's :class:`~skysep.agents.learner.AgentSpaces` (continuous actions)."""
        if spaces.act_dim < 1:
            raise ValueError(f"MADDPG needs continuous actions (act_dim >= 1), got {spaces}")
        return cls(spaces.n_agents, spaces.obs_dim, spaces.act_dim, config, seed)

    def transition_spec(self) -> dict[str, tuple[tuple[int, ...], str]]:
        """One stored transition: every agent's observation, action, reward and next observation."""
        n, d = self.n_agents, self.obs_dim
        return {
            "obs": ((n, d), "float32"),
            "act": ((n, self.act_dim), "float32"),
            "rew": ((n,), "float32"),
            "next_obs": ((n, d), "float32"),
            "done": ((), "float32"),
        }

    # -- acting ------------------------------------------------------------------------------------
    def exploration(self, agent_steps: int) -> float:
        """The Learner protocol's exploration: the noise sigma."""
        return self.noise_sigma(agent_steps)

    def explore(self, obs: np.ndarray, adjacency: np.ndarray | None, exploration: float) -> np.ndarray:
        """:meth:`act` with noise sigma ``exploration`` (MADDPG does not read the conflict graph)."""
        return self.act(obs, sigma=exploration)

    def greedy(self, name: str = "maddpg") -> MaddpgPolicy:
        return MaddpgPolicy(self.actors, name)

    def noise_sigma(self, agent_steps: int) -> float:
        cfg = self.config
        f = min(1.0, agent_steps / cfg.noise_decay_steps)
        return cfg.noise_start + f * (cfg.noise_end - cfg.noise_start)

    @torch.no_grad()
    def act(self, obs: np.ndarray, sigma: float = 0.0) -> np.ndarray:
        """(B, N, D) observations -> (B, N, A) actions in [-1, 1]; Gaussian noise of ``sigma``."""
        o = torch.as_tensor(np.asarray(obs, np.float32))
        a = torch.stack([self.actors[i](o[:, i])[0] for i in range(self.n_agents)], dim=1).numpy()
        if sigma > 0:
            a = np.clip(a + self.rng.normal(0.0, sigma, a.shape), -1.0, 1.0)
        return a.astype(np.float32)

    # -- the update --------------------------------------------------------------------------------
    def update(self, batch: dict[str, np.ndarray]) -> dict[str, float]:
        """One gradient step of every agent's critic and actor on a replay minibatch with fields
        ``obs`` (S, N, D), ``act`` (S, N, A), ``rew`` (S, N), ``next_obs``, ``done`` (S,)."""
        cfg = self.config
        o = torch.as_tensor(batch["obs"], dtype=torch.float32)
        a = torch.as_tensor(batch["act"], dtype=torch.float32)
        r = torch.as_tensor(batch["rew"], dtype=torch.float32)
        o2 = torch.as_tensor(batch["next_obs"], dtype=torch.float32)
        d = torch.as_tensor(batch["done"], dtype=torch.float32)
        with torch.no_grad():
            a2 = torch.stack([self.target_actors[j](o2[:, j])[0] for j in range(self.n_agents)], dim=1)
        out = {}
        for i in range(self.n_agents):
            # critic: TD(0) to the target networks' value of the next joint action
            with torch.no_grad():
                y = r[:, i] + cfg.gamma * (1.0 - d) * self.target_critics[i](o2, a2)
            q = self.critics[i](o, a)
            critic_loss = torch.mean((q - y) ** 2)
            self.opt_critic[i].zero_grad()
            critic_loss.backward()
            nn.utils.clip_grad_norm_(self.critics[i].parameters(), cfg.grad_clip)
            self.opt_critic[i].step()
            # actor: ascend Q_i with agent i's action from its policy, the others' from the replay
            ai, ui = self.actors[i](o[:, i])
            joint = torch.cat([a[:, :i], ai.unsqueeze(1), a[:, i + 1 :]], dim=1)
            actor_loss = -self.critics[i](o, joint).mean() + cfg.action_reg * (ui**2).mean()
            self.opt_actor[i].zero_grad()
            actor_loss.backward()
            nn.utils.clip_grad_norm_(self.actors[i].parameters(), cfg.grad_clip)
            self.opt_actor[i].step()
            out[f"critic_loss_{i}"] = critic_loss.item()
            out[f"actor_loss_{i}"] = actor_loss.item()
            out[f"q_{i}"] = q.mean().item()
        soft_update(self.target_actors, self.actors, cfg.tau)
        soft_update(self.target_critics, self.critics, cfg.tau)
        self.updates += 1
        return out

    # -- files ---------------------------------------------------------------------------------------
    def policy_tensors(self) -> dict[str, torch.Tensor]:
        return checkpoint.module_tensors(self.actors, "actors.")

    def train_tensors(self) -> dict[str, torch.Tensor]:
        """Everything a resumed run needs: networks, targets and optimiser moments."""
        t = {
            **self.policy_tensors(),
            **checkpoint.module_tensors(self.critics, "critics."),
            **checkpoint.module_tensors(self.target_actors, "target_actors."),
            **checkpoint.module_tensors(self.target_critics, "target_critics."),
        }
        for name, opts in (("opt_actor", self.opt_actor), ("opt_critic", self.opt_critic)):
            for i, opt in enumerate(opts):
                t.update(checkpoint.optimizer_tensors(opt, f"{name}.{i}."))
        return t

    def load_policy_tensors(self, t: dict[str, torch.Tensor], where: str) -> None:
        """The actors' weights (what :meth:`policy_tensors` gives)."""
        checkpoint.load_module_state(self.actors, t, "actors.", where)

    def init_from(self, t: dict[str, torch.Tensor], where: str) -> None:
        """Curriculum: the actors of another run's policy, copied to the target actors too."""
        self.load_policy_tensors(t, where)
        self.target_actors.load_state_dict(self.actors.state_dict())

    def load_train_tensors(self, t: dict[str, torch.Tensor], where: str) -> None:
        for prefix, mod in (
            ("actors.", self.actors),
            ("critics.", self.critics),
            ("target_actors.", self.target_actors),
            ("target_critics.", self.target_critics),
        ):
            checkpoint.load_module_state(mod, t, prefix, where)
        for name, opts in (("opt_actor", self.opt_actor), ("opt_critic", self.opt_critic)):
            for i, opt in enumerate(opts):
                checkpoint.load_optimizer(opt, t, f"{name}.{i}.", where)

    def meta(self) -> dict:
        return {
            "kind": self.kind,
            "n_agents": self.n_agents,
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "config": asdict(self.config),
        }


class MaddpgPolicy:
    """The actors of a trained MADDPG as a deterministic policy (no noise)."""

    kind = "maddpg"

    def __init__(self, actors: nn.ModuleList, name: str = "maddpg"):
        self.actors, self.name = actors, name
        self.attention = None

    @torch.no_grad()
    def act(self, obs: np.ndarray, adjacency: np.ndarray | None = None, env=None) -> np.ndarray:
        o = torch.as_tensor(np.asarray(obs, np.float32))
        if o.shape[1] != len(self.actors):
            raise ValueError(f"policy {self.name!r} has {len(self.actors)} actors, the env {o.shape[1]} agents")
        return torch.stack([self.actors[i](o[:, i])[0] for i in range(len(self.actors))], dim=1).numpy()

    @classmethod
    def from_tensors(cls, tensors: dict, meta: dict, where: str, name: str = "maddpg") -> MaddpgPolicy:
        cfg = MaddpgConfig(**{**meta["config"], "hidden": tuple(meta["config"]["hidden"])})
        actors = nn.ModuleList(Actor(meta["obs_dim"], meta["act_dim"], cfg.hidden) for _ in range(meta["n_agents"]))
        checkpoint.load_module_state(actors, tensors, "actors.", where)
        actors.eval()
        return cls(actors, name)
