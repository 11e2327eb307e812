"""Rollouts of any policy (learned or baseline) on a scenario set -> per-episode numbers."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def rollout_episodes(vec, act: Callable[[np.ndarray, dict], np.ndarray], seed: int = 0) -> dict[str, np.ndarray]:
    """Play one episode on every row of a batched env built with ``auto_reset=False``.

    ``act(obs, info) -> actions``; returns per-episode arrays: ``los`` and ``nmac`` (pair events),
    ``los_s`` (seconds any agent spent in LoS, summed over agents), ``return`` (team reward),
    ``decisions`` and ``solved`` (terminated conflict-free before the time limit, without LoS),
    ``decisions_to_clear`` (the first decision after which no agent had a conflict: the report's
    "steps to solve", fig. 7; NaN if never -- for UAVs an artefact: Algorithm 2's LoS lie beyond the
    look-ahead at the start, so the graph is empty after decision 1 with no action at all),
    ``decisions_to_resolve`` (of a solved episode, the decisions from the first predicted conflict
    until the last one was cleared, for good: solved episodes stay separated through the fly-out;
    0 when no conflict was ever predicted; NaN when not solved),
    ``terminated``, ``action_counts`` (B, N, A: discrete actions taken) or ``turn_deg_sum`` and
    ``manoeuvres`` (B, N: commanded |heading change| summed, decisions turning by more than 0.5
    deg), and ``final``: every per-row array of the env's ``info`` (numbers, counts,
    episode totals, e.g. ``cross_track_m`` at resolution) as it was at each row's last decision.
    """
    if vec.auto_reset or not vec.core.sequential:
        raise ValueError(
            "rollout_episodes needs an env with auto_reset=False and sequential=True (row b plays scenario b, once)"
        )
    obs, info = vec.reset(seed)
    B = vec.num_envs
    done = np.zeros(B, bool)
    out = {k: np.zeros(B) for k in ("los", "nmac", "los_s", "return", "decisions")}
    out["decisions_to_clear"] = np.full(B, np.nan)
    conflict_now = ~np.asarray(info["clear"], bool)
    first_conflict = np.where(conflict_now, 0.0, np.nan)  # decision after which a conflict was predicted (0: reset)
    last_conflict = first_conflict.copy()
    terminated = np.zeros(B, bool)
    final: dict[str, np.ndarray] = {}
    n = vec.n_agents
    counts = None
    turns = np.zeros((B, n))
    manoeuvres = np.zeros((B, n))
    while not done.all():  # decisions; each is vectorised over the batch
        a = np.asarray(act(obs, info))
        obs, rew, term, trunc, info = vec.step(a)
        live = ~done
        if np.issubdtype(a.dtype, np.integer):  # discrete actions: how often each was taken
            n_act = vec.config.n_actions
            if counts is None:
                counts = np.zeros((B, n, n_act))
            counts += live[:, None, None] * (a.reshape(B, n)[..., None] == np.arange(n_act))
        else:  # continuous (en-route): the commanded heading change
            lim = vec.config.max_turn_deg
            turn = np.clip(np.degrees(np.arctan2(a[..., 0], a[..., 1])), -lim, lim)
            turns += live[:, None] * np.abs(turn)
            manoeuvres += live[:, None] * (np.abs(turn) > 0.5)
        ending = live & (term | trunc)
        for k, v in info.items():
            if isinstance(v, np.ndarray) and v.shape[:1] == (B,) and v.dtype != object:
                mask = ending.reshape((B,) + (1,) * (v.ndim - 1))
                final[k] = np.where(mask, v, final[k]) if k in final else np.where(mask, v, np.zeros_like(v))
        out["los"] += np.where(live, info["los_pair_events"], 0.0)
        out["nmac"] += np.where(live, info["nmac_pair_events"], 0.0)
        out["los_s"] += np.where(live, info["los_s"].sum(axis=1), 0.0)
        out["return"] += np.where(live, rew.sum(axis=1), 0.0)
        out["decisions"] += live
        first_clear = live & info["clear"] & np.isnan(out["decisions_to_clear"])
        out["decisions_to_clear"] = np.where(first_clear, out["decisions"], out["decisions_to_clear"])
        conflict_now = live & ~info["clear"]
        first_conflict = np.where(conflict_now & np.isnan(first_conflict), out["decisions"], first_conflict)
        last_conflict = np.where(conflict_now, out["decisions"], last_conflict)
        terminated |= live & term
        done |= term | trunc
    out["solved"] = terminated & (out["los"] == 0)
    resolve = np.where(np.isnan(first_conflict), 0.0, last_conflict - first_conflict + 1.0)
    out["decisions_to_resolve"] = np.where(out["solved"], resolve, np.nan)
    out["terminated"] = terminated
    out["final"] = final
    if counts is not None:
        out["action_counts"] = counts
    else:
        out["turn_deg_sum"], out["manoeuvres"] = turns, manoeuvres
    return out


def rollout_policy(vec, policy, seed: int = 0) -> dict[str, np.ndarray]:
    """:func:`rollout_episodes` of a :class:`~skysep.agents.policy.Policy` (learned or baseline)."""
    return rollout_episodes(vec, lambda obs, info: policy.act(obs, info.get("adjacency"), env=vec), seed)
