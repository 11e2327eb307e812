"""The classical baselines as :class:`~skysep.agents.policy.Policy` objects, and one resolver from
a name or path to a policy, so evaluation treats learned agents and baselines alike."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from skysep.agents.policy import SHIPPED, load_policy
from skysep.errors import InputError

BASELINES = ("none", "random", "mvp", "turn-right", "turn-left", "vo", "search")


class BaselinePolicy:
    """No action, random actions (seeded), MVP, a constant turn, a velocity obstacle or a search on
    the env's simulation, through the env's ``baseline_actions`` (every baseline acts in both envs)."""

    kind = "baseline"

    def __init__(self, name: str, seed: int = 0):
        if name not in BASELINES:
            raise ValueError(f"unknown baseline {name!r}; expected one of {BASELINES}")
        self.name = name
        self.rng = np.random.default_rng(seed)
        self.attention = None

    def act(self, obs: np.ndarray, adjacency: np.ndarray | None = None, env=None) -> np.ndarray:
        if env is None:
            raise ValueError(f"baseline {self.name!r} acts through the env: pass env=")
        return env.baseline_actions(self.name, self.rng)


SHIELD_SUFFIX = "+shield"


class ShieldedPolicy:
    """Any policy behind its env's safety shield, spec ``POLICY+shield`` (e.g.
    ``maddpg-enroute+shield``, ``dgn-uav+shield``, ``mvp+shield``): en-route
    (:meth:`EnroutePairVec.shield`), its actions except where they would induce a conflict with
    surrounding traffic at the next decision; UAVs (:meth:`UavCompoundVec.shield`), its actions
    except where, flown on and then out, they would lose separation and a search finds better."""

    def __init__(self, policy, name: str):
        self.policy, self.name = policy, name
        self.kind = getattr(policy, "kind", "learned")
        self.attention = None

    def act(self, obs: np.ndarray, adjacency: np.ndarray | None = None, env=None) -> np.ndarray:
        if env is None or not hasattr(env, "shield"):
            raise ValueError(
                f"policy {self.name!r}: the shield acts through the env (it predicts with the env's own "
                "simulation); pass env= an EnroutePairVec or UavCompoundVec"
            )
        return env.shield(self.policy.act(obs, adjacency, env=env))


def resolve_policy(spec: str, seed: int = 0):
    """(policy, meta or None): a baseline name, a shipped policy name, or a policy file / run folder;
    any of them with ``+shield`` appended runs behind the en-route env's safety shield."""
    if spec.endswith(SHIELD_SUFFIX) and len(spec) > len(SHIELD_SUFFIX):
        policy, meta = resolve_policy(spec[: -len(SHIELD_SUFFIX)], seed)
        return ShieldedPolicy(policy, spec), meta
    if spec in BASELINES:
        return BaselinePolicy(spec, seed), None
    if spec not in SHIPPED and not Path(spec).exists():
        raise InputError(
            f"policy {spec!r}: not a baseline ({', '.join(BASELINES)}), a shipped policy "
            f"({', '.join(SHIPPED)}) or an existing policy file / run folder"
        )
    return load_policy(spec)
