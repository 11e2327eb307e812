"""RLlib face: a skysep env as an RLlib ``MultiAgentEnv`` (``pip install "skysep[ray]" "ray[rllib]"``).

RLlib steps one multi-agent env per env runner (its runners are the parallelism), so this face is,
as the PettingZoo one, a B = 1 view of the batched core: the same code, the same episodes for a
seed. It subclasses ``MultiAgentEnv`` directly rather than going through RLlib's PettingZoo
wrapper (which fails ``check_env`` on envs whose agents can vary): per-agent ``observation_spaces``
and ``action_spaces`` dicts, ``terminateds``/``truncateds`` with ``"__all__"``, and every agent
leaves together when the episode ends (fly-out success or the time limit).

    from ray.rllib.algorithms.ppo import PPOConfig
    from skysep.envs.rllib import SkysepMultiAgentEnv
    config = PPOConfig().environment(SkysepMultiAgentEnv, env_config={"env": "uav_compound", "agents": 4})
    config = config.multi_agent(policies={"shared"}, policy_mapping_fn=lambda agent, *a, **k: "shared")
"""

from __future__ import annotations

from ray.rllib.env.multi_agent_env import MultiAgentEnv

from skysep.envs.pettingzoo import enroute_pair_parallel_env, uav_compound_parallel_env
from skysep.errors import InputError

FACTORIES = {"uav_compound": uav_compound_parallel_env, "enroute_pair": enroute_pair_parallel_env}


class SkysepMultiAgentEnv(MultiAgentEnv):
    """``env_config``: ``{"env": "uav_compound" | "enroute_pair", "scenarios": list | path, ...}``
    and the env's config fields (``agents``, ``obs``, ``cpa_side``, ...)."""

    def __init__(self, env_config: dict | None = None):
        super().__init__()
        cfg = dict(env_config or {})
        name = cfg.pop("env", "uav_compound")
        if name not in FACTORIES:
            raise InputError(f"env_config['env'] must be one of {', '.join(FACTORIES)}, got {name!r}")
        self.par = FACTORIES[name](scenarios=cfg.pop("scenarios", None), **cfg)
        self.possible_agents = list(self.par.possible_agents)
        self.agents = []
        self.observation_spaces = {a: self.par.observation_space(a) for a in self.possible_agents}
        self.action_spaces = {a: self.par.action_space(a) for a in self.possible_agents}

    def reset(self, *, seed=None, options=None):
        obs, infos = self.par.reset(seed=seed, options=options)
        self.agents = list(self.par.agents)
        return obs, infos

    def step(self, action_dict):
        obs, rew, term, trunc, infos = self.par.step(action_dict)
        done = bool(self.agents) and not self.par.agents
        terminateds = {**term, "__all__": done and any(term.values())}
        truncateds = {**trunc, "__all__": done and not terminateds["__all__"]}
        self.agents = list(self.par.agents)
        return obs, rew, terminateds, truncateds, infos
