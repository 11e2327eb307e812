"""Stable-Baselines3 face: the batched core as an SB3 ``VecEnv`` (``pip install "skysep[sb3]"``).

Every agent of every scenario is one of SB3's envs (the shared-parameter view SuperSuit builds from
a PettingZoo env, here without copying B envs: one batched step serves all B x N), so
``PPO("MlpPolicy", SkysepVecEnv("uav_compound", rows=64))`` trains one policy that every UAV runs.
``dones`` are the env's own episode ends (fly-out success or the time limit); an agent whose episode
ended carries its last observation in ``infos[i]["terminal_observation"]`` and, at the time limit,
``infos[i]["TimeLimit.truncated"] = True`` (SB3 bootstraps those).
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from skysep.envs.gymnasium import agent_vector_env


class SkysepVecEnv(VecEnv):
    """``rows`` scenarios of ``env`` (``"uav_compound"`` / ``"enroute_pair"``) with N agents each
    as an SB3 ``VecEnv`` of ``rows * N`` envs; keyword arguments are the env's config fields or
    ``config=`` / ``scenarios=`` (a list, file or folder)."""

    render_mode = None

    def __init__(self, env: str = "uav_compound", rows: int = 64, **kw):
        self.venv = agent_vector_env(env=env, rows=rows, **kw)
        super().__init__(self.venv.num_envs, self.venv.single_observation_space, self.venv.single_action_space)
        self._actions = None

    def reset(self):
        seed = self._seeds[0]  # one batched env: the first sub-env's seed seeds all (SB3 sets seed + i)
        obs, info = self.venv.reset(seed=seed)
        self._reset_seeds()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        obs, rew, term, trunc, info = self.venv.step(self._actions)
        dones = term | trunc
        infos = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(dones):  # only the agents whose episode ended get entries
            infos[i]["terminal_observation"] = info["final_obs"][i]
            infos[i]["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
            infos[i]["episode_los"] = float(info["episode_los"][i])
            infos[i]["episode_nmac"] = float(info["episode_nmac"][i])
        return obs, rew, dones, infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name, indices=None):
        return [getattr(self, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name, value, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        raise AttributeError(f"SkysepVecEnv has no per-env method {method_name!r}: its envs are rows of one batch")

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._indices(indices))

    def _indices(self, indices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [indices] if isinstance(indices, int) else list(indices)
