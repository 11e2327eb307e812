"""The classical baselines as :class:`~skysep.agents.policy.Policy` objects, and one resolver from
a name or path to a policy, so evaluation treats learned agents and baselines alike."""

from __future__ import annotations

import numpy as np

BASELINES = ("none", "random", "mvp")


class BaselinePolicy:
    """No action, random actions (seeded) or MVP, through the env's ``baseline_actions``."""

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


def resolve_policy(spec: str, seed: int = 0):
    """(policy, meta or None): a baseline name, a shipped policy name, or a policy file / run folder."""
    if spec in BASELINES:
        return BaselinePolicy(spec, seed), None
    from pathlib import Path

    from skysep.agents.policy import SHIPPED, load_policy
    from skysep.errors import InputError

    if spec not in SHIPPED and not Path(spec).exists():
        raise InputError(f"policy {spec!r}: not a baseline ({', '.join(BASELINES)}), a shipped policy "
                         f"({', '.join(SHIPPED)}) or an existing policy file / run folder")
    return load_policy(spec)
