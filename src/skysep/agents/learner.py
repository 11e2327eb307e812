"""The ``Learner`` protocol: what the training loop asks of an algorithm.

:mod:`skysep.training` couples any env to any learner through this protocol alone -- it never asks
which algorithm it runs -- so a new algorithm arrives as one file that implements it plus one row
of :data:`skysep.agents.algorithms.ALGORITHMS`. A learner knows spaces, arrays and tensors
(:class:`AgentSpaces`), never an env: what it needs of the traffic reaches it as observations and, for graph learners, the conflict
graph's adjacency.

The protocol, in the order of a training step:

* ``transition_spec()``: the fields of one stored transition (name -> (shape, dtype)), what the
  replay buffer allocates; graph learners add ``adj`` (the adjacency of time t);
* ``exploration(agent_steps)``: the exploration parameter after so many agent-steps (MADDPG's
  Gaussian σ, DGN's ε), logged by the loop;
* ``explore(obs, adjacency, exploration)``: batched actions (B, N, ...) with that exploration;
* ``update(batch)``: one gradient step on a replay minibatch -> losses by name; ``updates`` counts them;
* ``greedy(name)``: the deterministic :class:`~skysep.agents.policy.Policy` of the acting network;
* ``policy_tensors()`` / ``load_policy_tensors(tensors, where)``: the acting network's weights
  (policy files, rollout workers); ``init_from(tensors, where)``: start a curriculum stage from
  another run's policy; ``train_tensors()`` / ``load_train_tensors(tensors, where)``: everything a
  resumed run needs; ``meta()``: kind, sizes and config, stored in every file; ``rng``: the
  learner's exploration stream (its state is checkpointed).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
import torch

from skysep.agents.policy import Policy


@dataclass(frozen=True)
class AgentSpaces:
    """What a learner is told of an env: agents per scenario, observation size and the actions --
    ``act_dim`` > 0 for continuous ``Box(-1, 1, (act_dim,))`` actions, ``n_actions`` > 0 for
    ``Discrete(n_actions)`` (exactly one of the two)."""

    n_agents: int
    obs_dim: int
    act_dim: int = 0
    n_actions: int = 0

    def __post_init__(self) -> None:
        if (self.act_dim > 0) == (self.n_actions > 0):
            raise ValueError(f"AgentSpaces: exactly one of act_dim and n_actions must be > 0, got {self}")


@runtime_checkable
class Learner(Protocol):
    """An algorithm as :mod:`skysep.training` sees it (the module docstring gives each method's job)."""

    kind: str
    config: Any
    updates: int
    rng: np.random.Generator

    def transition_spec(self) -> dict[str, tuple[tuple[int, ...], str]]: ...

    def exploration(self, agent_steps: int) -> float: ...

    def explore(self, obs: np.ndarray, adjacency: np.ndarray | None, exploration: float) -> np.ndarray: ...

    def update(self, batch: dict[str, np.ndarray]) -> dict[str, float]: ...

    def greedy(self, name: str) -> Policy: ...

    def policy_tensors(self) -> dict[str, torch.Tensor]: ...

    def load_policy_tensors(self, tensors: dict[str, torch.Tensor], where: str) -> None: ...

    def init_from(self, tensors: dict[str, torch.Tensor], where: str) -> None: ...

    def train_tensors(self) -> dict[str, torch.Tensor]: ...

    def load_train_tensors(self, tensors: dict[str, torch.Tensor], where: str) -> None: ...

    def meta(self) -> dict: ...
