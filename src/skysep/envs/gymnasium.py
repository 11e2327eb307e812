"""Gymnasium faces of the batched skysep envs, for libraries that speak Gymnasium (SB3, CleanRL, ...).

Importing this module registers two ids (``gymnasium.make("skysep.envs.gymnasium:skysep/UavCompound-v0")``
imports it for you):

* ``skysep/UavCompound-v0`` and ``skysep/EnroutePair-v0``: the **joint** single-agent view
  (:class:`JointEnv`): one scenario, every agent's observation stacked ``(N, D)``, the joint action
  (``MultiDiscrete`` of the UAVs' turns, or ``Box (N, 3)`` for the en-route pair), the team reward
  (the sum of the agents' rewards; each agent's in ``info["agent_rewards"]``). ``make_vec`` with these
  ids builds :class:`BatchedVectorEnv` over the batched core, one sub-env a scenario.
* ``skysep/UavCompoundAgents-v0`` and ``skysep/EnroutePairAgents-v0`` (vector only): every agent of
  every scenario a sub-env of its own (``num_envs`` = B scenarios x N agents), the shared-parameter
  view that independent learners and SB3 train on (:func:`agent_vector_env`).

Both vector faces auto-reset in the same step (``metadata["autoreset_mode"] = SAME_STEP``): a row
whose episode ended returns its next episode's first observation, the last one in
``info["final_obs"]`` (masked by ``info["_final_obs"]``, as Gymnasium's own vector envs do); the
step's other ``info`` entries describe the episode that ended (its ``episode_*`` totals included).
Episodes end as the env says (fly-out success, time limit), not by a ``TimeLimit`` wrapper.
"""

from __future__ import annotations

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from skysep.envs.registry import env_kind
from skysep.envs.render import RenderedFace
from skysep.envs.spaces import action_space, n_agents, observation_space
from skysep.errors import InputError

IDS = {"UavCompound": "uav_compound", "EnroutePair": "enroute_pair"}
"""Registered name (``skysep/<name>-v0``) -> env kind."""


def resolve_config(env: str, config, overrides: dict):
    kind = env_kind(env)
    if config is not None and overrides:
        raise InputError("pass either config or config fields as keyword arguments, not both")
    return kind, config if config is not None else kind.config(**overrides)


def _episode_seed(rng: np.random.Generator) -> int:
    """The batched env's seed of an unseeded reset: the next draw of the face's generator, so
    ``reset(seed=s)`` then ``reset()`` repeats (Gymnasium's rule) and unseeded runs still vary."""
    return int(rng.integers(1 << 31))


def _joint_action_space(config) -> spaces.Space:
    n, single = n_agents(config), action_space(config)
    if isinstance(single, spaces.Discrete):
        return spaces.MultiDiscrete(np.full(n, single.n, np.int64))
    return spaces.Box(-1.0, 1.0, (n, *single.shape), dtype=np.float32)


def _joint_observation_space(config) -> spaces.Box:
    single = observation_space(config)
    n = n_agents(config)
    return spaces.Box(np.tile(single.low, (n, 1)), np.tile(single.high, (n, 1)), dtype=np.float32)


class JointEnv(RenderedFace, gymnasium.Env):
    """One scenario as a single-agent ``gymnasium.Env``: the joint observation ``(N, D)``, the joint
    action and the team reward (sum over agents). ``env``: ``"uav_compound"`` or ``"enroute_pair"``;
    ``scenarios``: a list, file or folder (default: the env's generated pool); other keyword
    arguments are the env's config fields (``agents=4``, ``obs="rich"``, ...)."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 4}

    def __init__(
        self, env: str = "uav_compound", config=None, scenarios=None, render_mode: str | None = None, **overrides
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise InputError(f"render_mode must be 'human', 'rgb_array' or None, got {render_mode!r}")
        self.render_mode = render_mode
        self.kind, self.config = resolve_config(env, config, overrides)
        self.vec = self.kind.vec(1, self.config, scenarios=scenarios, auto_reset=False)
        self.observation_space = _joint_observation_space(self.config)
        self.action_space = _joint_action_space(self.config)
        self._done = True

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        obs, info = self.vec.reset(int(seed) if seed is not None else _episode_seed(self.np_random))
        self._done = False
        return obs[0], _row_info(info, 0)

    def step(self, action):
        if self._done:
            raise RuntimeError("step() after the episode ended: call reset()")
        a = np.asarray(action)[None]
        obs, rew, term, trunc, info = self.vec.step(a)
        self._done = bool(term[0] or trunc[0])
        out = _row_info(info, 0)
        out["agent_rewards"] = rew[0].copy()
        if self.render_mode == "human":
            self.render()
        return obs[0], float(rew[0].sum()), bool(term[0]), bool(trunc[0]), out


def _row_info(info: dict, row: int) -> dict:
    """Row ``row`` of the batched env's info (nested dicts kept)."""
    out = {}
    for k, v in info.items():
        out[k] = _row_info(v, row) if isinstance(v, dict) else (v[row] if isinstance(v, np.ndarray) else v)
    return out


class BatchedVectorEnv(VectorEnv):
    """The batched core as a ``gymnasium.vector.VectorEnv``: ``rows`` scenarios stepped at once.

    ``per_agent=False``: one sub-env a scenario (joint observations and actions, team reward);
    ``per_agent=True``: one sub-env an agent (``num_envs`` = rows x N, each sub-env one agent's
    observation ``(D,)``, action and reward: the shared-parameter view). A per-agent face needs a
    fixed number of agents (a mixed-N scenario set pads some; it is refused)."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(
        self, env: str = "uav_compound", rows: int = 64, per_agent: bool = False, config=None, scenarios=None, **kw
    ):
        if int(rows) < 1:
            raise InputError(f"rows must be at least 1, got {rows}")
        self.kind, self.config = resolve_config(env, config, kw)
        self.vec = self.kind.vec(int(rows), self.config, scenarios=scenarios, auto_reset=True)
        self.rows, self.n_agents, self.per_agent = int(rows), n_agents(self.config), bool(per_agent)
        if self.per_agent and not self.vec.core.pool.state.active[:, : self.n_agents].all():
            raise InputError(
                "a per-agent vector env needs every scenario to have the same number of agents; "
                "this set mixes agent counts (use the joint view, or one set per N)"
            )
        if self.per_agent:
            self.single_observation_space = observation_space(self.config)
            self.single_action_space = action_space(self.config)
            self.num_envs = self.rows * self.n_agents
        else:
            self.single_observation_space = _joint_observation_space(self.config)
            self.single_action_space = _joint_action_space(self.config)
            self.num_envs = self.rows
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._act_shape = (self.rows, self.n_agents, *action_space(self.config).shape)

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self._np_random, self._np_random_seed = gymnasium.utils.seeding.np_random(seed)
        obs, info = self.vec.reset(int(seed) if seed is not None else _episode_seed(self.np_random))
        return self._obs(obs), self._info(info)

    def step(self, actions):
        a = np.asarray(actions)
        if a.size != int(np.prod(self._act_shape)):
            want = (self.num_envs, *self.single_action_space.shape)
            raise ValueError(f"actions must have shape {want} (one per sub-env), got {a.shape}")
        a = a.reshape(self._act_shape)
        obs, rew, term, trunc, info = self.vec.step(a)
        out = self._info({k: v for k, v in info.items() if k != "final_obs"})
        if self.per_agent:
            rew = rew.reshape(-1)
            term, trunc = np.repeat(term, self.n_agents), np.repeat(trunc, self.n_agents)
        else:
            out["agent_rewards"] = rew
            rew = rew.sum(axis=1)
        if "final_obs" in info:
            done = term | trunc
            final = np.empty(self.num_envs, dtype=object)
            last = self._obs(info["final_obs"])
            for i in np.flatnonzero(done):  # the sub-envs whose episode ended this step
                final[i] = last[i]
            out["final_obs"], out["_final_obs"] = final, done
        return self._obs(obs), rew.astype(np.float32), term, trunc, out

    def _obs(self, obs: np.ndarray) -> np.ndarray:
        return obs.reshape(self.num_envs, -1) if self.per_agent else obs

    def _info(self, info: dict) -> dict:
        """The batched env's info per sub-env: per-agent arrays (B, N, ...) flattened to
        (B*N, ...), per-row arrays (B, ...) repeated for each agent (per-agent face only)."""
        if not self.per_agent:
            return info
        b, n = self.rows, self.n_agents
        out = {}
        for k, v in info.items():
            if isinstance(v, dict):
                out[k] = self._info(v)
            elif isinstance(v, np.ndarray) and v.ndim >= 2 and v.shape[:2] == (b, n):
                out[k] = v.reshape(b * n, *v.shape[2:])
            elif isinstance(v, np.ndarray) and v.ndim >= 1 and v.shape[0] == b:
                out[k] = np.repeat(v, n, axis=0)
            else:
                out[k] = v
        return out


def joint_vector_env(num_envs: int = 64, env: str = "uav_compound", **kw) -> BatchedVectorEnv:
    """``num_envs`` scenarios as joint sub-envs (the ``vector_entry_point`` of ``skysep/<Name>-v0``)."""
    return BatchedVectorEnv(env, rows=num_envs, per_agent=False, **kw)


def agent_vector_env(
    num_envs: int | None = None,
    env: str = "uav_compound",
    rows: int | None = None,
    config=None,
    scenarios=None,
    **overrides,
) -> BatchedVectorEnv:
    """Every agent a sub-env: give ``rows`` (scenarios) or ``num_envs`` (sub-envs, a multiple of the
    agents per scenario). The ``vector_entry_point`` of ``skysep/<Name>Agents-v0``."""
    _, cfg = resolve_config(env, config, overrides)
    n = n_agents(cfg)
    if rows is None:
        if num_envs is None or int(num_envs) % n or int(num_envs) < n:
            raise InputError(f"num_envs must be a positive multiple of the {n} agents per scenario, got {num_envs}")
        rows = int(num_envs) // n
    return BatchedVectorEnv(env, rows=rows, per_agent=True, config=cfg, scenarios=scenarios)


def register_envs() -> None:
    """Register the ``skysep/*`` ids (done on import; a second call changes nothing)."""
    registry = gymnasium.envs.registry
    for name, kind in IDS.items():
        if f"skysep/{name}-v0" not in registry:
            gymnasium.register(
                f"skysep/{name}-v0",
                entry_point=f"{__name__}:JointEnv",
                vector_entry_point=f"{__name__}:joint_vector_env",
                kwargs={"env": kind},
                disable_env_checker=False,
            )
        if f"skysep/{name}Agents-v0" not in registry:
            gymnasium.register(
                f"skysep/{name}Agents-v0", vector_entry_point=f"{__name__}:agent_vector_env", kwargs={"env": kind}
            )


register_envs()
