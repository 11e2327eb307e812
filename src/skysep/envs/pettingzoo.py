"""The PettingZoo faces of the batched skysep envs: each a ``ParallelEnv`` that is a B = 1 view of it.

Both environments share this class, so the PettingZoo env and the batched env run the same code
(tested: same actions and seed give the same observations and rewards). A subclass says how the
agents' dict of actions becomes the (1, N, ...) array, what each agent's ``infos`` holds and what
the global ``state()`` is.
"""

from __future__ import annotations

import numpy as np
from pettingzoo import ParallelEnv

from skysep.envs.enroute_pair import N_AGENTS, EnroutePairConfig, EnroutePairVec
from skysep.envs.render import RenderedFace
from skysep.envs.spaces import action_space, observation_space, state_space
from skysep.envs.uav_compound import UavCompoundConfig, UavCompoundVec

RENDER_MODES = ["human", "rgb_array"]


class VecParallelEnv(RenderedFace, ParallelEnv):
    """``ParallelEnv`` over ``vec`` (a batched env built with ``num_envs=1, auto_reset=False``).

    ``reset(seed=None)`` draws a fresh seed (as gymnasium does) so unseeded resets vary; the same
    seed gives the same episode. All agents act every step and leave together when the episode ends.
    In a mixed-N set an episode's agents are its scenario's (``agents`` is a subset of
    ``possible_agents``; a missing agent's slot is padding and takes a no-op action).
    """

    metadata = {"name": "skysep", "render_modes": RENDER_MODES, "is_parallelizable": True, "render_fps": 4}

    def __init__(
        self, vec, agent_names: list[str], observation_space, action_space, state_space, render_mode: str | None = None
    ):
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {RENDER_MODES} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self.vec = vec
        self.config = vec.config
        self.possible_agents = list(agent_names)
        self.agents: list[str] = []
        self._obs_space, self._act_space = observation_space, action_space
        self.state_space = state_space
        self._obs = None
        self._info = None

    def observation_space(self, agent):
        return self._obs_space

    def action_space(self, agent):
        return self._act_space

    # -- what a subclass says --------------------------------------------------------------------
    def _actions_array(self, actions: dict) -> np.ndarray:
        """The (1, N, ...) action array of the agents' dict (default: stacked in agent order; a
        padding slot gets the first live agent's action, which it cannot act on)."""
        fill = actions[self.agents[0]]
        return np.stack([np.asarray(actions.get(a, fill)) for a in self.possible_agents])[None]

    def _agent_info(self, info: dict, k: int) -> dict:
        """Agent ``k``'s ``infos`` entry from the batched env's info (row 0)."""
        return {}

    def state(self) -> np.ndarray:
        """Global state: every agent's observation, concatenated."""
        return np.asarray(self._obs[0], np.float32).ravel()

    # -- the API -----------------------------------------------------------------------------------
    def reset(self, seed=None, options=None):
        if seed is None:
            seed = int(np.random.SeedSequence().entropy % (1 << 31))
        obs, info = self.vec.reset(seed)
        live = self.vec.core.state.active[0, : len(self.possible_agents)]
        self._slots = {a: k for k, a in enumerate(self.possible_agents) if live[k]}
        self.agents = list(self._slots)
        self._obs, self._info = obs, info
        if self.render_mode == "human":
            self.render()
        return (
            {a: obs[0, k] for a, k in self._slots.items()},
            {a: self._agent_info(info, k) for a, k in self._slots.items()},
        )

    def step(self, actions):
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"step: no action for agent(s) {missing}; every live agent acts every step")
        obs, rew, term, trunc, info = self.vec.step(self._actions_array(actions))
        self._obs, self._info = obs, info
        slots = {a: self._slots[a] for a in self.agents}
        o = {a: obs[0, k] for a, k in slots.items()}
        r = {a: float(rew[0, k]) for a, k in slots.items()}
        te = {a: bool(term[0]) for a in slots}
        tr = {a: bool(trunc[0]) for a in slots}
        i = {a: self._agent_info(info, k) for a, k in slots.items()}
        if term[0] or trunc[0]:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return o, r, te, tr, i


# -- en-route pair ------------------------------------------------------------------------------------
class EnroutePairEnv(VecParallelEnv):
    """``enroute_pair_v0``: agents ``aircraft_0`` (the target) and ``aircraft_1`` (the intruder)."""

    metadata = {"name": "enroute_pair_v0", "render_modes": RENDER_MODES, "is_parallelizable": True, "render_fps": 4}

    def _actions_array(self, actions):
        return np.stack([np.asarray(actions[a], dtype=np.float64).reshape(3) for a in self.possible_agents])[None]

    def _agent_info(self, info, k):
        if "reward_terms" not in info:
            return {"scenario": int(info["scenario"][0])}
        out = {
            "reward_terms": {t: float(v[0, k]) for t, v in info["reward_terms"].items()},
            "clear": bool(info["clear"][0]),
            "solved": bool(info["solved"][0]),
        }
        out.update(
            {
                key: float(info[key][0, k])
                for key in (
                    "n_conflicts",
                    "new_conflicts",
                    "cross_track_m",
                    "heading_dev_deg",
                    "speed_change",
                    "extra_fuel_kg",
                    "strength",
                    "strength_nominal",
                    "los_events",
                    "los_s",
                    "nmac_events",
                    "min_dist_m",
                    "episode_los",
                    "episode_nmac",
                )
            }
        )
        return out


def enroute_pair_parallel_env(
    config: EnroutePairConfig | None = None, scenarios=None, render_mode: str | None = None, **overrides
):
    """``enroute_pair_v0`` as a PettingZoo ``ParallelEnv`` (``overrides``: EnroutePairConfig fields).

    Agents ``aircraft_0`` (the target) and ``aircraft_1`` (the intruder); ``state()`` is both
    observations concatenated (the input of MADDPG's centralised critic)."""
    cfg = config or EnroutePairConfig(**overrides)
    return EnroutePairEnv(
        EnroutePairVec(1, cfg, scenarios, auto_reset=False),
        [f"aircraft_{k}" for k in range(N_AGENTS)],
        observation_space(cfg),
        action_space(cfg),
        state_space(cfg),
        render_mode,
    )


# -- multi-UAV --------------------------------------------------------------------------------------
class UavCompoundEnv(VecParallelEnv):
    """``uav_compound_v0``: agents ``uav_0`` .. ``uav_{N-1}``."""

    metadata = {"name": "uav_compound_v0", "render_modes": RENDER_MODES, "is_parallelizable": True, "render_fps": 4}

    def _agent_info(self, info, k):
        out = {"adjacency": info["adjacency"][0]}
        if "reward_terms" in info:
            out["reward_terms"] = {t: float(v[0, k]) for t, v in info["reward_terms"].items()}
            out.update(
                {
                    key: float(info[key][0, k])
                    for key in ("los_events", "los_s", "nmac_events", "episode_los", "episode_nmac", "min_dist_m")
                }
            )
        return out

    def state(self):
        return np.concatenate([self._obs[0].ravel(), self._info["adjacency"][0].ravel()]).astype(np.float32)


def uav_compound_parallel_env(
    config: UavCompoundConfig | None = None, scenarios=None, render_mode: str | None = None, **overrides
):
    """``uav_compound_v0`` as a PettingZoo ``ParallelEnv`` (``overrides``: UavCompoundConfig fields).

    Agents ``uav_0`` .. ``uav_{N-1}``; each agent's ``infos`` holds the adjacency C (N, N, with
    self-loops), its reward terms and LoS/NMAC counts; ``state()`` is every observation then C."""
    cfg = config or UavCompoundConfig(**overrides)
    n = cfg.agents
    return UavCompoundEnv(
        UavCompoundVec(1, cfg, scenarios, auto_reset=False),
        [f"uav_{k}" for k in range(n)],
        observation_space(cfg),
        action_space(cfg),
        state_space(cfg),
        render_mode,
    )


def enroute_pair_aec_env(**kwargs):
    """``enroute_pair_v0`` as a PettingZoo AEC env: the parallel env through PettingZoo's own
    ``parallel_to_aec`` (agents act in turn; the batched step runs when the last one has acted)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(enroute_pair_parallel_env(**kwargs))


def uav_compound_aec_env(**kwargs):
    """``uav_compound_v0`` as a PettingZoo AEC env (``parallel_to_aec`` of the parallel env)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(uav_compound_parallel_env(**kwargs))
