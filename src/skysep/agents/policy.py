"""One ``Policy`` protocol for learned agents and classical baselines, and loading by name or path.

A policy maps batched observations (B, N, D) -- plus the conflict graph's adjacency (B, N, N)
where it uses one, and the env itself for baselines that read the traffic (MVP) -- to a batch of
actions. DGN also leaves its attention weights in ``policy.attention`` after each call.

Shipped policies (package data in ``skysep/policies/``): ``maddpg-enroute`` (MADDPG on en-route
pairs), ``dgn-uav`` (DGN, 3 then 4 agents, the report's scenarios) and ``dgn-uav-sides`` (DGN, 3
then 4 agents, intruders on either side, with the CPA-side feature). Files load weights-only.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from skysep.agents import checkpoint
from skysep.agents.algorithms import ALGORITHMS

SHIPPED = {
    "maddpg-enroute": "maddpg-enroute.pt",
    "dgn-uav": "dgn-uav.pt",
    "dgn-uav-v1": "dgn-uav-v1.pt",
    "dgn-uav-sides": "dgn-uav-sides.pt",
}
"""Shipped policies by name: ``dgn-uav`` is the best UAV policy (DAgger from the search, issue
#25); ``dgn-uav-v1`` the DGN the report's reward trained (the ``dgn-uav`` of before)."""


@runtime_checkable
class Policy(Protocol):
    """Acts on a batch: ``act(obs (B, N, D), adjacency (B, N, N) | None, env) -> actions``."""

    name: str
    kind: str

    def act(self, obs: np.ndarray, adjacency: np.ndarray | None = None, env=None) -> np.ndarray: ...


def shipped_path(name: str) -> Path:
    """Path of a shipped policy file."""
    return Path(str(resources.files("skysep.policies").joinpath(SHIPPED[name])))


def load_policy(spec: str | Path) -> tuple[Policy, dict]:
    """(policy, meta) from a shipped name, a ``policy.pt`` or a run folder holding one. ``meta``
    holds the env kind and configuration the policy was trained on."""
    if str(spec) in SHIPPED:
        path, name = shipped_path(str(spec)), str(spec)
    else:
        path = Path(spec)
        path = path / "policy.pt" if path.is_dir() else path
        name = str(spec)
    tensors, meta = checkpoint.load(path)
    kind = meta.get("kind")
    if kind not in ALGORITHMS:
        raise ValueError(f"{path}: unknown policy kind {kind!r}; expected one of {', '.join(map(repr, ALGORITHMS))}")
    _check_meta(meta, path)
    try:
        return ALGORITHMS[kind].policy.from_tensors(tensors, meta, str(path), name), meta
    except KeyError as exc:
        raise ValueError(f"{path}: the policy's metadata has no {exc} (a damaged or hand-edited file)") from None
    except (TypeError, AttributeError) as exc:  # e.g. an unknown network option in its config
        raise ValueError(f"{path}: the policy's metadata does not describe a {kind} network ({exc})") from None
    except ValueError as exc:  # a config value out of range (the weight checks name the file already)
        raise (exc if str(path) in str(exc) else ValueError(f"{path}: {exc}")) from None


MAX_SIZE = 100_000
"""Largest observation, action or agent count a policy file may declare (a network is built from
them before its weights are checked)."""


def _check_meta(meta: dict, path: Path) -> None:
    """The metadata a policy is built and played from: the env it was trained in, its network's
    sizes as bounded integers -- checked before anything is allocated."""
    env = meta.get("env")
    if not (isinstance(env, dict) and isinstance(env.get("kind"), str) and isinstance(env.get("config"), dict)):
        raise ValueError(f"{path}: the policy's metadata has no env kind and config it was trained in")
    if not isinstance(meta.get("config"), dict):
        raise ValueError(f"{path}: the policy's metadata has no network config")
    for key in ("obs_dim", "n_actions", "act_dim", "n_agents"):
        v = meta.get(key)
        if key in meta and not (isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= MAX_SIZE):
            raise ValueError(f"{path}: the policy's {key} must be an integer in [1, {MAX_SIZE:,}], got {v!r}")
