"""The PettingZoo face of a batched skysep env: a ``ParallelEnv`` that is a B = 1 view of it.

Both environments share this class, so the PettingZoo env and the batched env run the same code
(tested: same actions and seed give the same observations and rewards). A subclass says how the
agents' dict of actions becomes the (1, N, ...) array, what each agent's ``infos`` holds and what
the global ``state()`` is.
"""

from __future__ import annotations

import numpy as np
from pettingzoo import ParallelEnv


class VecParallelEnv(ParallelEnv):
    """``ParallelEnv`` over ``vec`` (a batched env built with ``num_envs=1, auto_reset=False``).

    ``reset(seed=None)`` draws a fresh seed (as gymnasium does) so unseeded resets vary; the same
    seed gives the same episode. All agents act every step and leave together when the episode ends.
    """

    metadata = {"name": "skysep", "render_modes": [], "is_parallelizable": True}

    def __init__(self, vec, agent_names: list[str], observation_space, action_space, state_space):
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
        """The (1, N, ...) action array of the agents' dict (default: stacked in agent order)."""
        return np.stack([np.asarray(actions[a]) for a in self.possible_agents])[None]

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
        self.agents = list(self.possible_agents)
        self._obs, self._info = obs, info
        return ({a: obs[0, k] for k, a in enumerate(self.agents)},
                {a: self._agent_info(info, k) for k, a in enumerate(self.agents)})

    def step(self, actions):
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"step: no action for agent(s) {missing}; every live agent acts every step")
        obs, rew, term, trunc, info = self.vec.step(self._actions_array(actions))
        self._obs, self._info = obs, info
        agents = self.agents
        o = {a: obs[0, k] for k, a in enumerate(agents)}
        r = {a: float(rew[0, k]) for k, a in enumerate(agents)}
        te = {a: bool(term[0]) for a in agents}
        tr = {a: bool(trunc[0]) for a in agents}
        i = {a: self._agent_info(info, k) for k, a in enumerate(agents)}
        if term[0] or trunc[0]:
            self.agents = []
        return o, r, te, tr, i
