"""Episode tables and the report's metrics (§8), for any policy on any scenario set.

:func:`episode_table` plays every scenario once (the batched env, sequential) and returns one row
per episode and agent. :func:`summary` reduces a table to the report's numbers, one row per
policy, so policies -- learned and baselines -- sit side by side on the same scenarios.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from skysep.envs.registry import env_kind
from skysep.errors import InputError
from skysep.evaluation.intervals import bootstrap_mean, wilson
from skysep.evaluation.rollout import rollout_policy
from skysep.scenarios.io import load_scenario_set
from skysep.units import NM

DECISION_BINS = ((0, 0), (1, 1), (2, 5), (6, 10), (11, 10**9))
"""Decisions-to-resolve histogram (the report's fig. 7 bins, 1, 2-5, 6-10, > 10 decisions, and 0:
solved without a conflict ever predicted), over ``decisions_to_resolve``."""


def policy_env(meta: dict, scenarios, num_envs: int | None = None):
    """The batched env a learned policy acts in (its training env's configuration: observation,
    actions, graph) playing ``scenarios`` once each, judged by the default rules (timing, minima,
    episode end and fly-out: :meth:`~skysep.envs.registry.EnvKind.judged_config`), as the
    baselines are; a UAV policy takes the scenarios' UAV count (DGN serves any N)."""
    kind = env_kind(meta["env"]["kind"])
    scen, _ = load_scenario_set(scenarios)
    agents = max(s.state.n for s in scen) if ("agents" in kind.options and scen) else None
    try:
        cfg = kind.judged_config(kind.config_from_dict(meta["env"]["config"], agents))
    except (TypeError, ValueError, KeyError) as exc:
        raise InputError(f"the policy's env config ({meta['env']['kind']}) cannot be played: {exc}") from None
    return kind.make(scen, cfg, num_envs=num_envs)


def episode_table(vec, policy, seed: int = 0) -> pd.DataFrame:
    """One row per (episode, agent): scenario, solved, decisions, LoS/NMAC (pair events of the
    episode, each pair once), return, the env's per-agent end-of-episode numbers and ``agents``
    (the episode's agent count: in a mixed-N set, the padding slots have no row)."""
    ep = rollout_policy(vec, policy, seed)
    B, n = vec.num_envs, vec.n_agents
    f = ep["final"]
    rows = {
        "policy": policy.name,
        "scenario": np.repeat(np.asarray(vec.core.pool.ids)[f["scenario"]], n),
        "agent": np.tile(np.arange(n), B),
        "solved": np.repeat(ep["solved"], n),
        "terminated": np.repeat(ep["terminated"], n),
        "decisions": np.repeat(ep["decisions"].astype(int), n),
        "decisions_to_clear": np.repeat(ep["decisions_to_clear"], n),
        "decisions_to_resolve": np.repeat(ep["decisions_to_resolve"], n),
        "los": np.repeat(ep["los"], n),
        "nmac": np.repeat(ep["nmac"], n),
        "los_s": np.repeat(ep["los_s"], n),
        "return": np.repeat(ep["return"], n),
    }
    for key, col in (
        ("cross_track_m", "cross_track_nm"),
        ("episode_max_heading_dev_deg", "max_heading_change_deg"),
        ("speed_change", "speed_change"),
        ("episode_extra_fuel_kg", "extra_fuel_kg"),
        ("episode_new_conflicts", "new_conflicts"),
        ("episode_min_dist_m", "min_dist_nm"),
        ("strength", "strength_end"),
        ("strength_nominal", "strength_nominal_end"),
        ("episode_los", "agent_los"),
        ("episode_nmac", "agent_nmac"),
        ("extra_track_m", "extra_track_nm"),
    ):
        if key in f and f[key].ndim == 2:
            v = f[key].reshape(-1).astype(float)
            rows[col] = v / NM if col.endswith("_nm") else v
    if "action_counts" in ep:
        c = ep["action_counts"].reshape(B * n, -1)
        for k in range(c.shape[1]):
            rows[f"action_{ACTION_NAMES.get(k, k)}"] = c[:, k]
    if "manoeuvres" in ep:
        rows["manoeuvres"] = ep["manoeuvres"].reshape(-1)
        rows["turn_deg_sum"] = ep["turn_deg_sum"].reshape(-1)
    if "episode_min_dist_m" in f:  # severity: the episode's closest approach as a fraction of R
        rows["min_sep_frac"] = np.repeat(f["episode_min_dist_m"].min(axis=1) / vec.config.minima.horizontal_m, n)
    active = vec.core.pool.state.active[f["scenario"], :n]  # (B, n): a mixed-N set's padding is not an agent
    rows["agents"] = np.repeat(active.sum(axis=1), n)
    return pd.DataFrame(rows)[active.reshape(-1)].reset_index(drop=True)


ACTION_NAMES = {0: "left", 1: "keep", 2: "right"}
"""Names of the multi-UAV env's turn actions (``Discrete(3)``; with speed actions, 3..8 keep their index)."""


def _pct_ci(row: dict, name: str, hits, n: int) -> None:
    """``row[name]`` (a share in %) and its Wilson 95 % interval, ``name_ci95_lo`` / ``_hi``."""
    lo, hi = wilson(float(np.sum(hits)), n)
    row[name], row[name + "_ci95_lo"], row[name + "_ci95_hi"] = (
        100 * float(np.sum(hits)) / n if n else float("nan"),
        100 * lo,
        100 * hi,
    )


def _mean_ci(row: dict, name: str, x, seed: int) -> None:
    """``row[name]`` (a per-episode mean) and its bootstrap 95 % interval."""
    row[name] = float(np.mean(x)) if len(x) else float("nan")
    row[name + "_ci95_lo"], row[name + "_ci95_hi"] = bootstrap_mean(x, seed)


def summary(table: pd.DataFrame, seed: int = 0) -> pd.DataFrame:
    """The report's numbers per policy: % solved, decisions-to-resolve histogram (decisions from the
    first predicted conflict until the last was cleared for good, of the solved episodes, as shares
    of all episodes; ``decisions_to_resolve``), LoS and NMAC per
    episode, new conflicts induced, distance from track at resolution (share within 0.5 / 1 NM),
    heading and speed changes, the Pearson correlation of steps to solve vs distance from track;
    severity (``los_severity_mean``: per episode 1 - closest approach / R, clipped to [0, 1]: 0 while
    separated, 1 at a collision) and, en-route, the pair's extra track miles and fuel of the
    solved episodes.
    Shares carry Wilson 95 % intervals and per-episode means bootstrap ones (seeded with ``seed``;
    :mod:`skysep.evaluation.intervals`), as ``<column>_ci95_lo`` / ``_ci95_hi``."""
    out = []
    for name, t in table.groupby("policy", sort=False):
        ep = t[t["agent"] == 0]
        row = {"policy": name, "episodes": len(ep)}
        _pct_ci(row, "solved_pct", ep["solved"], len(ep))
        for col, key in (("los", "los_per_episode"), ("nmac", "nmac_per_episode"), ("los_s", "los_s_per_episode")):
            _mean_ci(row, key, ep[col].to_numpy(float), seed)
        if "min_sep_frac" in ep:  # 0 while separated, 1 at a collision: how deep the worst LoS went
            _mean_ci(row, "los_severity_mean", np.clip(1.0 - ep["min_sep_frac"].to_numpy(float), 0.0, 1.0), seed)
        row["return"] = ep["return"].mean()
        solved = ep[ep["solved"]]
        for lo, hi in DECISION_BINS:
            label = f"{lo}" if lo == hi else (f">{lo - 1}" if hi > 10**8 else f"{lo}-{hi}")
            _pct_ci(row, f"solved_in_{label}_pct", ep["solved"] & ep["decisions_to_resolve"].between(lo, hi), len(ep))
        if "new_conflicts" in t:
            induced = t.groupby("scenario")["new_conflicts"].sum() > 0
            _pct_ci(row, "episodes_with_new_conflicts_pct", induced, len(induced))
        if "cross_track_nm" in t:
            st = t[t["solved"]]
            d = st["cross_track_nm"].abs()
            row["track_dist_at_resolution_nm_mean"] = d.mean()
            _pct_ci(row, "track_dist_within_0.5nm_pct", d <= 0.5, len(d))
            _pct_ci(row, "track_dist_within_1nm_pct", d <= 1.0, len(d))
            row["max_heading_change_deg_mean"] = st["max_heading_change_deg"].mean()
            row["speed_change_pct_mean"] = 100 * st["speed_change"].mean()
            per_solved = st.groupby("scenario")[["extra_track_nm", "extra_fuel_kg"]].sum()  # the pair's
            _mean_ci(row, "extra_track_nm_per_episode", per_solved["extra_track_nm"].to_numpy(float), seed)
            _mean_ci(row, "extra_fuel_kg_per_episode", per_solved["extra_fuel_kg"].to_numpy(float), seed)
            if len(solved) > 2:
                per_ep = st.groupby("scenario").agg(
                    dec=("decisions_to_resolve", "first"), d=("cross_track_nm", lambda x: x.abs().mean())
                )
                row["corr_steps_vs_track_dist"] = (
                    float(per_ep["dec"].corr(per_ep["d"])) if per_ep["dec"].std() > 0 else float("nan")
                )
        out.append(row)
    return pd.DataFrame(out)
