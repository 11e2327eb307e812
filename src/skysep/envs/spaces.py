"""The gymnasium spaces of one agent of a skysep env, shared by every face (PettingZoo, Gymnasium,
SB3, TorchRL): what an agent observes and how it acts, with the bounds the env guarantees."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from skysep.envs.enroute_pair import N_AGENTS, EnroutePairConfig


def n_agents(config) -> int:
    """Agents per scenario of the env configured by ``config``."""
    return N_AGENTS if isinstance(config, EnroutePairConfig) else int(config.agents)


def observation_bounds(config) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32 of one agent's observation vector: in both envs the first four entries
    (the agent's own state) lie in [0, 1], the rest (route state, neighbours) in [-1, 1]; the UAV
    env's ``obs="graph"`` lies in [-1, 1] throughout (its own state is an angle off the route)."""
    lo = np.full(config.obs_dim, -1.0, np.float32)
    if getattr(config, "obs", "") != "graph":
        lo[:4] = 0.0
    return lo, np.ones(config.obs_dim, np.float32)


def observation_space(config) -> spaces.Box:
    """One agent's observation space."""
    lo, hi = observation_bounds(config)
    return spaces.Box(lo, hi, dtype=np.float32)


def action_space(config) -> spaces.Space:
    """One agent's action space: en-route ``Box(-1, 1, (3,))`` (turn, speed, hold), UAV
    ``Discrete(n_actions)`` (left / keep / right, times the speed changes when enabled)."""
    if isinstance(config, EnroutePairConfig):
        return spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)
    return spaces.Discrete(config.n_actions)


def state_space(config) -> spaces.Box:
    """The global state: every agent's observation, concatenated; the UAV env adds its conflict
    graph C (N x N, self-loops) flattened (MADDPG's critic input, DGN's graph)."""
    lo, hi = observation_bounds(config)
    n = n_agents(config)
    if isinstance(config, EnroutePairConfig):
        return spaces.Box(np.tile(lo, n), np.tile(hi, n), dtype=np.float32)
    return spaces.Box(
        np.concatenate([np.tile(lo, n), np.zeros(n * n, np.float32)]),
        np.concatenate([np.tile(hi, n), np.ones(n * n, np.float32)]),
        dtype=np.float32,
    )
