"""The environments by kind: one table that training, evaluation and the jobs read instead of
switching on env names.

Each :class:`EnvKind` says what its env's configuration and batched class are, which scenarios it
plays (by the scenarios' generator), what the learner sees of it (:meth:`EnvKind.spaces`), how its
training scenarios are made and how a policy file's saved configuration is read back. A new env is
one module with a config and a batched class plus one row of :data:`ENVS`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from skysep.envs import enroute_pair, uav_compound
from skysep.errors import InputError
from skysep.scenarios.io import load_scenario_set


@dataclass(frozen=True)
class EnvKind:
    """One env: its name, classes and the functions that differ between envs."""

    name: str
    """The kind (``enroute_pair``), stored in policy files; the PettingZoo name adds ``_v0``."""
    config: type
    """The frozen config dataclass."""
    vec: type
    """The batched class: ``vec(num_envs, config, scenarios=, auto_reset=, sequential=)``."""
    generator: str
    """Prefix of the generator of the scenarios it plays (``enroute``: Algorithm 1)."""
    options: tuple[str, ...]
    """The training options it takes besides ``obs`` (``agents``, ``cpa_side``)."""
    training_config: Callable[..., Any]
    """``(obs, agents, cpa_side, overrides) -> config`` of a training run."""
    training_scenarios: Callable[..., list]
    """``(config, size, seed) -> scenarios`` generated for a training run."""
    config_from_dict: Callable[..., Any]
    """``(saved, agents=None) -> config`` from a policy file's ``env.config``."""
    scenario_config: Callable[..., Any]
    """``(scenarios) -> config``: the default config that plays a scenario set."""
    judged: tuple[str, ...] = ()
    """The config fields that decide how an episode is judged (timing, minima, when it ends, the
    fly-out): every policy is evaluated with their defaults, whatever it was trained with."""

    def judged_config(self, config):
        """``config`` with the :attr:`judged` fields at their defaults: a policy trained with a
        shorter fly-out, a later end or smaller minima is still judged by the card's rules."""
        default = self.config()
        return replace(config, **{f: getattr(default, f) for f in self.judged})

    def spaces(self, config) -> dict[str, int]:
        """What a learner sees: ``n_agents``, ``obs_dim`` and ``act_dim`` or ``n_actions``
        (the fields of :class:`skysep.agents.learner.AgentSpaces`)."""
        return dict(config.spaces)

    def make(
        self, scenarios, config=None, num_envs: int | None = None, sequential: bool = True, auto_reset: bool = False
    ):
        """The batched env playing ``scenarios`` (a list, file or folder); by default each once, in
        order (evaluation): ``num_envs`` = their number, ``sequential``, no auto-reset."""
        scen, _ = load_scenario_set(scenarios, getattr(config, "split", "all"))
        cfg = config or self.scenario_config(scen)
        return self.vec(
            len(scen) if num_envs is None else num_envs,
            cfg,
            scenarios=scen,
            auto_reset=auto_reset,
            sequential=sequential,
        )


ENVS: dict[str, EnvKind] = {
    "enroute_pair": EnvKind(
        "enroute_pair",
        enroute_pair.EnroutePairConfig,
        enroute_pair.EnroutePairVec,
        generator="enroute",
        options=(),
        training_config=enroute_pair.training_config,
        training_scenarios=enroute_pair.training_scenarios,
        config_from_dict=enroute_pair.config_from_dict,
        scenario_config=enroute_pair.scenario_config,
        judged=(
            "decision_s",
            "substep_s",
            "max_decisions",
            "rpz_nm",
            "hpz_ft",
            "lookahead_s",
            "new_conflict_horizon_s",
            "flyout_max_s",
        ),
    ),
    "uav_compound": EnvKind(
        "uav_compound",
        uav_compound.UavCompoundConfig,
        uav_compound.UavCompoundVec,
        generator="uav",
        options=("agents", "cpa_side"),
        training_config=uav_compound.training_config,
        training_scenarios=uav_compound.training_scenarios,
        config_from_dict=uav_compound.config_from_dict,
        scenario_config=uav_compound.scenario_config,
        judged=("decision_s", "max_decisions", "clear_decisions", "flyout_s", "minima"),
    ),
}
"""Environments by kind."""


def env_kind(name: str) -> EnvKind:
    """The row of ``name``, or one clear error."""
    try:
        return ENVS[name]
    except KeyError:
        raise InputError(f"unknown env kind {name!r}; expected one of {', '.join(ENVS)}") from None


def scenario_kind(scenarios: list, where: str) -> str:
    """The env kind that plays ``scenarios`` (by their generator; one kind per set)."""
    kinds = {next((k for k, e in ENVS.items() if s.generator.startswith(e.generator)), s.generator) for s in scenarios}
    if len(kinds) != 1 or not kinds <= set(ENVS):
        raise InputError(
            f"{where}: expected en-route (Algorithm 1) or UAV (Algorithm 2) scenarios of one kind, "
            f"got generators {sorted({s.generator for s in scenarios})}"
        )
    return kinds.pop()
