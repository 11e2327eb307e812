"""TorchRL face: the batched core as a TorchRL ``EnvBase`` (``pip install "skysep[torchrl]"``).

Shaped as VMAS shapes its multi-agent envs, so TorchRL's multi-agent tutorials and modules
(``MultiAgentMLP``, ``ClipPPOLoss``, ``GAE``) apply unchanged:

* ``batch_size = [B]``: B scenarios stepped at once by one call of the batched core.
* Group ``"agents"`` of shape ``[B, N]``: ``("agents", "observation")`` ``(B, N, D)`` (bounded as
  the env guarantees), ``("agents", "action")`` (UAV: ``Categorical(n_actions)`` ``(B, N)``;
  en-route: ``Bounded(-1, 1)`` ``(B, N, 3)``), ``("agents", "reward")`` ``(B, N, 1)``; the UAV env
  adds ``("agents", "adjacency")`` ``(B, N, N)``, each agent's row of the conflict graph C.
* ``done`` / ``terminated`` / ``truncated`` ``(B, 1)`` per scenario (every agent of a scenario ends
  together; expand them to the group as the MAPPO tutorial does). ``terminated`` is the env's
  fly-out-checked success, ``truncated`` its time limit.
* Partial resets: a finished row is reset by ``_reset`` with TorchRL's ``"_reset"`` mask (as
  ``rollout`` and the collectors do), through the batched env's own ``reset_rows``.

Mixed-N scenario sets are refused (a group has one shape); give one set per N.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from skysep.envs.gymnasium import resolve_config
from skysep.envs.spaces import n_agents, observation_bounds
from skysep.errors import InputError


class SkysepTorchEnv(EnvBase):
    """``rows`` scenarios of ``env`` (``"uav_compound"`` / ``"enroute_pair"``) as one TorchRL env of
    ``batch_size=[rows]``; keyword arguments are the env's config fields or ``config=`` /
    ``scenarios=`` (a list, file or folder). ``seed``: the first reset's seed (``set_seed`` changes it)."""

    def __init__(self, env: str = "uav_compound", rows: int = 64, seed: int = 0, config=None, scenarios=None, **kw):
        if int(rows) < 1:
            raise InputError(f"rows must be at least 1, got {rows}")
        kind, cfg = resolve_config(env, config, kw)
        super().__init__(batch_size=torch.Size([int(rows)]), device="cpu")
        self.config, self.rows, self.n_agents = cfg, int(rows), n_agents(cfg)
        self.vec = kind.vec(self.rows, cfg, scenarios=scenarios, auto_reset=False)
        if not self.vec.core.pool.state.active[:, : self.n_agents].all():
            raise InputError("a TorchRL group has one shape: this scenario set mixes agent counts (use one set per N)")
        self.discrete = kind.name == "uav_compound"
        self._seed = int(seed)
        self._make_specs()

    def _make_specs(self) -> None:
        b, n = self.rows, self.n_agents
        lo, hi = observation_bounds(self.config)
        agents = {
            "observation": Bounded(
                torch.as_tensor(np.broadcast_to(lo, (b, n, lo.size)).copy()),
                torch.as_tensor(np.broadcast_to(hi, (b, n, hi.size)).copy()),
                shape=(b, n, lo.size),
                dtype=torch.float32,
            )
        }
        if self.discrete:
            agents["adjacency"] = Bounded(0.0, 1.0, shape=(b, n, n), dtype=torch.float32)
        self.observation_spec = Composite(agents=Composite(agents, shape=(b, n)), shape=(b,))
        if self.discrete:
            act = Categorical(self.config.n_actions, shape=(b, n), dtype=torch.int64)
        else:
            act = Bounded(-1.0, 1.0, shape=(b, n, 3), dtype=torch.float32)
        self.action_spec = Composite(agents=Composite(action=act, shape=(b, n)), shape=(b,))
        self.reward_spec = Composite(
            agents=Composite(reward=Unbounded(shape=(b, n, 1), dtype=torch.float32), shape=(b, n)), shape=(b,)
        )
        self.done_spec = Composite(
            done=Categorical(2, shape=(b, 1), dtype=torch.bool),
            terminated=Categorical(2, shape=(b, 1), dtype=torch.bool),
            truncated=Categorical(2, shape=(b, 1), dtype=torch.bool),
            shape=(b,),
        )

    def _set_seed(self, seed: int | None):
        self._seed = 0 if seed is None else int(seed)
        return self._seed

    def _agents_td(self, obs: np.ndarray, **extra) -> TensorDict:
        b, n = self.rows, self.n_agents
        fields = {"observation": torch.from_numpy(np.ascontiguousarray(obs, np.float32)), **extra}
        if self.discrete:
            fields["adjacency"] = torch.from_numpy(self.vec.adjacency())
        return TensorDict(fields, batch_size=(b, n))

    def _done_td(self, term: np.ndarray, trunc: np.ndarray) -> dict:
        t = torch.from_numpy(np.asarray(term, bool)).reshape(self.rows, 1)
        u = torch.from_numpy(np.asarray(trunc, bool)).reshape(self.rows, 1)
        return {"done": t | u, "terminated": t, "truncated": u}

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDict:
        mask = None if tensordict is None else tensordict.get("_reset", None)
        if mask is None:  # a reset of the env: every row's first episode of the seed
            obs, _ = self.vec.reset(self._seed)
        else:  # TorchRL's partial reset (all rows included): the rows it names start their next episode
            obs = self.vec.reset_rows(mask.reshape(self.rows).numpy())
        z = np.zeros(self.rows, bool)
        return TensorDict({"agents": self._agents_td(obs), **self._done_td(z, z)}, batch_size=self.batch_size)

    def _step(self, tensordict: TensorDictBase) -> TensorDict:
        a = tensordict.get(("agents", "action")).detach().cpu().numpy()
        obs, rew, term, trunc, _ = self.vec.step(a)
        reward = torch.from_numpy(np.ascontiguousarray(rew, np.float32)).unsqueeze(-1)
        return TensorDict(
            {"agents": self._agents_td(obs, reward=reward), **self._done_td(term, trunc)},
            batch_size=self.batch_size,
        )
