r"""DGN: graph convolutional reinforcement learning (Jiang et al. 2018/ICLR 2020; report §7).

Read top to bottom: the configuration, the networks, acting, the update.

The agents are the nodes of the conflict graph; each agent i's neighbourhood :math:`B_{+i}` is
itself plus the agents it is in conflict with (the adjacency C, with self-loops). One network,
shared by all agents, so it serves any N:

* **encoder**: an MLP, :math:`h_i = \mathrm{MLP}(o_i)`;
* **relation kernel** (two stacked convolution layers of multi-head dot-product attention):

  .. math::
      \alpha^m_{ij} = \frac{\exp(\tau\, W^m_Q h_i \cdot W^m_K h_j)}{\sum_{a \in B_{+i}} \exp(\tau\, W^m_Q h_i \cdot W^m_K h_a)},
      \qquad h'_i = \sigma\Big(\big\Vert_m \sum_{j \in B_{+i}} \alpha^m_{ij} W^m_V h_j\Big)

  with :math:`\tau = 1/\sqrt{d_k}` and :math:`\sigma` a one-layer ReLU MLP (the official code: 8
  heads x 16 dims, ReLU on Q, K and V); the softmax is masked with -inf outside :math:`B_{+i}`
  (self-loops keep every row non-empty);
* **Q network**: an affine layer on the concatenation of the encoder's and both layers' outputs.

Replay holds (O, A, O', R, C, done) and **C is held fixed over the two successive steps**: the
C of time t builds both :math:`Q(O_{C})` and the target :math:`Q'(O'_{C})` (the paper and the
official code; both PyTorch ports deviate). Loss, averaged over the minibatch and the agents:

.. math::
    L = \overline{(y_i - Q(O_{i,C}, a_i; \theta))^2},\quad y_i = r_i + \gamma (1 - d) \max_{a'} Q(O'_{i,C}, a'; \theta')
        \;+\; \lambda\, \overline{D_{KL}\big(G(O_{i,C}; \theta) \,\Vert\, G(O'_{i,C}; \theta)\big)}

where the optional temporal relation regularisation (TRR, ``trr_lambda`` = 0.03 in the paper,
off by default) compares the top layer's attention of every head at t with the current network's
attention at t+1 (the target side detached; the paper's KL(G_t || G_{t+1}) order). Soft target
:math:`\theta' \leftarrow \beta\theta + (1-\beta)\theta'`, ε-greedy exploration annealed linearly.

Defaults and their source (PKU-RL/DGN official Keras code unless noted): encoder 2 x 128, 8 heads
x 16, 2 layers, beta 0.01, buffer 2e5, Adam 1e-4, gamma 0.96 (Battle), batch 128 (Battle);
ε 0.6 -> 0.01 (official: x 0.996 per episode; skysep anneals linearly over agent-steps, since B
episodes run at once), gradient-norm clip 1.0 (jw3il/graph-marl).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from skysep.agents import checkpoint
from skysep.agents.networks import mlp, soft_update
from skysep.config import MAX_LAYER_UNITS, check_fields, check_layers


@dataclass(frozen=True)
class DgnConfig:
    """DGN hyperparameters (documented defaults, see the module docstring for sources)."""

    encoder: tuple[int, ...] = (128, 128)
    """Encoder MLP layer sizes; the last is the feature size d of the convolution layers."""
    heads: int = 8
    """Attention heads per convolution layer."""
    head_dim: int = 16
    """Query/key/value size per head (tau = 1/sqrt(head_dim))."""
    layers: int = 2
    """Convolution (relation kernel) layers."""
    lr: float = 1e-4
    """Adam step."""
    gamma: float = 0.96
    """Discount per decision."""
    beta: float = 0.01
    """Soft target update rate."""
    batch_size: int = 128
    """Minibatch of transitions (each holds all N agents)."""
    buffer_size: int = 200_000
    """Replay capacity in transitions."""
    grad_clip: float = 1.0
    """Gradient norm clip."""
    eps_start: float = 0.6
    """ε at the start."""
    eps_end: float = 0.01
    """ε after ``eps_decay_steps``."""
    eps_decay_steps: int = 200_000
    """Agent-steps over which ε is annealed linearly."""
    trr_lambda: float = 0.0
    """Weight of the temporal relation regularisation (paper: 0.03); 0 = off."""
    learning_starts: int = 2_000
    """Transitions collected before the first update."""
    updates_per_step: int = 1
    """Gradient updates per batched env step."""

    def __post_init__(self) -> None:
        check_fields(
            self,
            positive=("lr", "beta", "grad_clip"),
            nonnegative=("trr_lambda", "learning_starts"),
            counts=("heads", "head_dim", "layers", "batch_size", "buffer_size", "eps_decay_steps", "updates_per_step"),
        )
        if not 0 <= self.gamma < 1:
            raise ValueError(f"DgnConfig.gamma must be in [0, 1), got {self.gamma!r}")
        if not (0 <= self.eps_end <= self.eps_start <= 1):
            raise ValueError(
                f"DgnConfig: need 0 <= eps_end <= eps_start <= 1, got {self.eps_start!r}, {self.eps_end!r}"
            )
        check_layers("DgnConfig", "encoder", self.encoder)
        if self.heads * self.head_dim > MAX_LAYER_UNITS:
            raise ValueError(
                f"DgnConfig: heads x head_dim must be at most {MAX_LAYER_UNITS:,}, got {self.heads} x {self.head_dim}"
            )


# -- networks --------------------------------------------------------------------------------------
class RelationKernel(nn.Module):
    """One convolution layer: multi-head dot-product attention over each agent's neighbourhood."""

    def __init__(self, d: int, heads: int, head_dim: int):
        super().__init__()
        self.heads, self.head_dim = heads, head_dim
        self.q = nn.Linear(d, heads * head_dim)
        self.k = nn.Linear(d, heads * head_dim)
        self.v = nn.Linear(d, heads * head_dim)
        self.out = nn.Linear(heads * head_dim, d)
        self.tau = 1.0 / math.sqrt(head_dim)

    def forward(self, h: torch.Tensor, adj: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """h (S, N, d), adj (S, N, N) with self-loops -> (h' (S, N, d), attention (S, heads, N, N))."""
        S, n, _ = h.shape
        split = lambda x: torch.relu(x).view(S, n, self.heads, self.head_dim).transpose(1, 2)  # noqa: E731
        q, k, v = split(self.q(h)), split(self.k(h)), split(self.v(h))  # (S, heads, N, hd)
        logits = self.tau * (q @ k.transpose(-1, -2))  # (S, heads, N, N)
        logits = logits.masked_fill(adj.unsqueeze(1) <= 0, float("-inf"))
        att = torch.softmax(logits, dim=-1)
        out = (att @ v).transpose(1, 2).reshape(S, n, self.heads * self.head_dim)
        return torch.relu(self.out(out)), att


class DGNNet(nn.Module):
    """Encoder, ``layers`` relation kernels, affine Q head on the concatenation of all outputs."""

    def __init__(self, obs_dim: int, n_actions: int, cfg: DgnConfig):
        super().__init__()
        enc = [int(x) for x in cfg.encoder]
        self.encoder = mlp([obs_dim, *enc], out_activation=nn.ReLU)
        d = enc[-1]
        self.convs = nn.ModuleList(RelationKernel(d, cfg.heads, cfg.head_dim) for _ in range(cfg.layers))
        self.q = nn.Linear(d * (1 + cfg.layers), n_actions)

    def forward(self, obs: torch.Tensor, adj: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """obs (S, N, D), adj (S, N, N) -> (Q (S, N, A), attention of each layer (S, heads, N, N))."""
        h = self.encoder(obs)
        outs, atts = [h], []
        for conv in self.convs:
            h, a = conv(h, adj)
            outs.append(h)
            atts.append(a)
        return self.q(torch.cat(outs, dim=-1)), atts


def _with_self_loops(adj: torch.Tensor) -> torch.Tensor:
    n = adj.shape[-1]
    return torch.clamp(adj + torch.eye(n, dtype=adj.dtype), max=1.0)


# -- the learner -----------------------------------------------------------------------------------
class DGN:
    """The shared Q network, its target and optimiser."""

    kind = "dgn"

    def __init__(self, obs_dim: int, n_actions: int, config: DgnConfig | None = None, seed: int = 0):
        self.config = cfg = config or DgnConfig()
        self.obs_dim, self.n_actions = int(obs_dim), int(n_actions)
        self.n_agents = 0  # any: the network is shared; from_spaces sets the training env's count
        torch.manual_seed(seed)
        self.net = DGNNet(obs_dim, n_actions, cfg)
        self.target = DGNNet(obs_dim, n_actions, cfg)
        self.target.load_state_dict(self.net.state_dict())
        self.opt = torch.optim.Adam(self.net.parameters(), lr=cfg.lr)
        self.rng = np.random.default_rng(seed)
        self.updates = 0

    @classmethod
    def from_spaces(cls, spaces, config: DgnConfig | None = None, seed: int = 0) -> DGN:
        """The learner for an env's :class:`~skysep.agents.learner.AgentSpaces` (discrete actions;
        the network serves any number of agents)."""
        if spaces.n_actions < 1:
            raise ValueError(f"DGN needs discrete actions (n_actions >= 1), got {spaces}")
        learner = cls(spaces.obs_dim, spaces.n_actions, config, seed)
        learner.n_agents = int(spaces.n_agents)
        return learner

    def transition_spec(self) -> dict[str, tuple[tuple[int, ...], str]]:
        """One stored transition, with the adjacency C of time t (held over the two steps)."""
        n, d = self.n_agents, self.obs_dim
        return {
            "obs": ((n, d), "float32"),
            "act": ((n,), "int64"),
            "rew": ((n,), "float32"),
            "next_obs": ((n, d), "float32"),
            "adj": ((n, n), "float32"),
            "done": ((), "float32"),
        }

    # -- acting ------------------------------------------------------------------------------------
    def exploration(self, agent_steps: int) -> float:
        """The Learner protocol's exploration: epsilon."""
        return self.epsilon(agent_steps)

    def explore(self, obs: np.ndarray, adjacency: np.ndarray | None, exploration: float) -> np.ndarray:
        """:meth:`act` epsilon-greedy with epsilon = ``exploration``."""
        return self.act(obs, adjacency, epsilon=exploration)

    def greedy(self, name: str = "dgn") -> DgnPolicy:
        return DgnPolicy(self.net, name)

    def epsilon(self, agent_steps: int) -> float:
        cfg = self.config
        f = min(1.0, agent_steps / cfg.eps_decay_steps)
        return cfg.eps_start + f * (cfg.eps_end - cfg.eps_start)

    @torch.no_grad()
    def act(self, obs: np.ndarray, adjacency: np.ndarray, epsilon: float = 0.0) -> np.ndarray:
        """(B, N, D) observations and (B, N, N) adjacency -> (B, N) actions, ε-greedy."""
        q, _ = self.net(
            torch.as_tensor(np.asarray(obs, np.float32)),
            _with_self_loops(torch.as_tensor(np.asarray(adjacency, np.float32))),
        )
        a = q.argmax(dim=-1).numpy()
        if epsilon > 0:
            explore = self.rng.random(a.shape) < epsilon
            a = np.where(explore, self.rng.integers(0, self.n_actions, a.shape), a)
        return a.astype(np.int64)

    # -- the update --------------------------------------------------------------------------------
    def update(self, batch: dict[str, np.ndarray]) -> dict[str, float]:
        """One gradient step on a minibatch with fields ``obs`` (S, N, D), ``act`` (S, N), ``rew``
        (S, N), ``next_obs``, ``adj`` (S, N, N, of time t), ``done`` (S,)."""
        cfg = self.config
        o = torch.as_tensor(batch["obs"], dtype=torch.float32)
        a = torch.as_tensor(batch["act"], dtype=torch.int64)
        r = torch.as_tensor(batch["rew"], dtype=torch.float32)
        o2 = torch.as_tensor(batch["next_obs"], dtype=torch.float32)
        c = _with_self_loops(torch.as_tensor(batch["adj"], dtype=torch.float32))
        d = torch.as_tensor(batch["done"], dtype=torch.float32)
        q, atts = self.net(o, c)
        q_taken = q.gather(-1, a.unsqueeze(-1)).squeeze(-1)  # (S, N)
        y = self.td_targets(o2, c, r, d)
        td_loss = torch.mean((q_taken - y) ** 2)
        loss = td_loss
        out = {"td_loss": td_loss.item(), "q": q_taken.mean().item()}
        if cfg.trr_lambda > 0:
            with torch.no_grad():
                _, atts_next = self.net(o2, c)
            p, p_next = atts[-1], atts_next[-1]  # (S, heads, N, N); zero outside the neighbourhood
            kl = torch.where(
                p > 0, p * (torch.log(p.clamp_min(1e-12)) - torch.log(p_next.clamp_min(1e-12))), torch.zeros_like(p)
            ).sum(-1)  # (S, heads, N)
            trr = kl.mean()
            loss = loss + cfg.trr_lambda * trr
            out["trr"] = trr.item()
        self.opt.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(self.net.parameters(), cfg.grad_clip)
        self.opt.step()
        soft_update(self.target, self.net, cfg.beta)
        self.updates += 1
        return out

    def clone_update(self, batch: dict[str, np.ndarray]) -> dict[str, float]:
        """One behaviour-cloning step (DAgger, :mod:`skysep.imitation`): the Q network's outputs as
        logits, cross-entropy with a teacher's actions ``act`` (S, N) on the agents where ``mask``
        (S, N) is set (a mixed-N batch's padding is not an agent), with ``obs`` and the graph ``adj``
        of the same step (a TD fine-tune from here, ``--init-from``, copies its target afresh)."""
        o = torch.as_tensor(batch["obs"], dtype=torch.float32)
        c = _with_self_loops(torch.as_tensor(batch["adj"], dtype=torch.float32))
        a = torch.as_tensor(batch["act"], dtype=torch.int64)
        m = torch.as_tensor(batch["mask"], dtype=torch.float32)
        logits, _ = self.net(o, c)
        ce = nn.functional.cross_entropy(logits.reshape(-1, self.n_actions), a.reshape(-1), reduction="none")
        loss = (ce * m.reshape(-1)).sum() / m.sum().clamp_min(1.0)
        self.opt.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(self.net.parameters(), self.config.grad_clip)
        self.opt.step()
        self.updates += 1
        agree = ((logits.argmax(-1) == a).float() * m).sum() / m.sum().clamp_min(1.0)
        return {"ce": loss.item(), "agreement": agree.item()}

    @torch.no_grad()
    def td_targets(
        self, next_obs: torch.Tensor, adj: torch.Tensor, rew: torch.Tensor, done: torch.Tensor
    ) -> torch.Tensor:
        """y = r + gamma (1 - d) max_a' Q'(O'_C, a'): the target network on the next observations
        with the adjacency of time t (with self-loops) -- C held fixed over the two steps."""
        q2, _ = self.target(next_obs, adj)
        return rew + self.config.gamma * (1.0 - done).unsqueeze(1) * q2.max(dim=-1).values

    # -- files ---------------------------------------------------------------------------------------
    def policy_tensors(self) -> dict[str, torch.Tensor]:
        return checkpoint.module_tensors(self.net, "net.")

    def train_tensors(self) -> dict[str, torch.Tensor]:
        return {
            **self.policy_tensors(),
            **checkpoint.module_tensors(self.target, "target."),
            **checkpoint.optimizer_tensors(self.opt, "opt."),
        }

    def load_policy_tensors(self, t: dict[str, torch.Tensor], where: str) -> None:
        """The Q network's weights (what :meth:`policy_tensors` gives)."""
        checkpoint.load_module_state(self.net, t, "net.", where)

    def init_from(self, t: dict[str, torch.Tensor], where: str) -> None:
        """Curriculum: another run's Q network, with a fresh target copy and optimiser."""
        self.load_train_tensors(t, where, optimizer=False)

    def load_train_tensors(self, t: dict[str, torch.Tensor], where: str, optimizer: bool = True) -> None:
        checkpoint.load_module_state(self.net, t, "net.", where)
        if optimizer:
            checkpoint.load_module_state(self.target, t, "target.", where)
            checkpoint.load_optimizer(self.opt, t, "opt.", where)
        else:  # initialised from another run (curriculum): fresh target copy and optimiser
            self.target.load_state_dict(self.net.state_dict())

    def meta(self) -> dict:
        return {"kind": self.kind, "obs_dim": self.obs_dim, "n_actions": self.n_actions, "config": asdict(self.config)}


class DgnPolicy:
    """A trained DGN as a greedy policy for any number of agents; ``attention`` holds the last
    call's attention weights per layer, (B, heads, N, N) arrays: which neighbour drove the action."""

    kind = "dgn"

    def __init__(self, net: DGNNet, name: str = "dgn"):
        self.net, self.name = net, name
        self.attention: list[np.ndarray] | None = None

    @torch.no_grad()
    def act(self, obs: np.ndarray, adjacency: np.ndarray | None = None, env=None) -> np.ndarray:
        if adjacency is None:
            raise ValueError(f"policy {self.name!r} (DGN) needs the conflict graph's adjacency")
        q, atts = self.net(
            torch.as_tensor(np.asarray(obs, np.float32)),
            _with_self_loops(torch.as_tensor(np.asarray(adjacency, np.float32))),
        )
        self.attention = [a.numpy() for a in atts]
        return q.argmax(dim=-1).numpy().astype(np.int64)

    @classmethod
    def from_tensors(cls, tensors: dict, meta: dict, where: str, name: str = "dgn") -> DgnPolicy:
        c = meta["config"]
        cfg = DgnConfig(**{**c, "encoder": tuple(c["encoder"])})
        net = DGNNet(meta["obs_dim"], meta["n_actions"], cfg)
        checkpoint.load_module_state(net, tensors, "net.", where)
        net.eval()
        return cls(net, name)
