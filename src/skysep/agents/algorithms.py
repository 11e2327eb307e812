"""The algorithms by name: the one table that says which learner, config and policy class a name
(``skysep train NAME``, a policy file's ``kind``) stands for. A new algorithm is one file that
implements :class:`~skysep.agents.learner.Learner` and one row here."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from skysep.agents.dgn import DGN, DgnConfig, DgnPolicy
from skysep.agents.maddpg import MADDPG, MaddpgConfig, MaddpgPolicy


@dataclass(frozen=True)
class Algorithm:
    """One row of :data:`ALGORITHMS`: the learner, its config and its greedy policy class (whose
    ``from_tensors(tensors, meta, where, name)`` rebuilds a policy file), and the env it trains on
    by default with that env's default length of a run."""

    learner: Any
    """Class with ``from_spaces(spaces: AgentSpaces, config, seed) -> Learner``."""
    config: type
    policy: Any
    env: str
    """Env kind of :data:`skysep.envs.registry.ENVS` (a name: agents never import envs)."""
    default_steps: int
    """Env-steps of a run when none is given (the shipped policies' runs)."""


ALGORITHMS: dict[str, Algorithm] = {
    "maddpg": Algorithm(MADDPG, MaddpgConfig, MaddpgPolicy, env="enroute_pair", default_steps=400_000),
    "dgn": Algorithm(DGN, DgnConfig, DgnPolicy, env="uav_compound", default_steps=100_000),
}
"""Algorithms by name (``skysep train NAME``; a policy file's ``kind``)."""
