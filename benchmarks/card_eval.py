"""Put a policy trained by another RL library on the benchmark card's fresh sets (issue #28).

The card's own procedure (:func:`skysep.jobs.benchmark.run_benchmark`): each family's published
seed generates its scenarios, every scenario is played once by the batched env, judged after the
fly-out, and summarised by :func:`skysep.evaluation.episodes.summary` (95 % intervals). The shipped
card (``skysep/policies/card.csv``, the same sets: deterministic) gives the rows to compare with.
"""

from __future__ import annotations

import dataclasses
import time
from importlib.resources import files

import numpy as np
import pandas as pd

from skysep.envs.registry import env_kind
from skysep.evaluation.episodes import episode_table, summary
from skysep.jobs.benchmark import SIZES, SUITES

UAV_FAMILIES = ("uav-3-one-side", "uav-4-one-side", "uav-3-either-side", "uav-4-either-side", "uav-mixed-2-12")
COMPARE = ("mvp", "turn-right", "vo", "search", "dgn-uav", "dgn-uav-sides")
COLUMNS = (
    "family",
    "policy",
    "episodes",
    "solved_pct",
    "los_per_episode",
    "los_per_episode_ci95_lo",
    "los_per_episode_ci95_hi",
    "nmac_per_episode",
    "ms_per_decision",
)


class ExternalPolicy:
    """A policy of another library as skysep's evaluation sees one: ``act(obs (B, N, D)) -> (B, N)``."""

    kind = "learned"
    attention = None

    def __init__(self, name: str, act):
        self.name, self._act = name, act

    def act(self, obs: np.ndarray, adjacency=None, env=None) -> np.ndarray:
        return self._act(obs)


def evaluate_on_card(policy, env_overrides: dict, families=UAV_FAMILIES, size: str = "default") -> pd.DataFrame:
    """One summary row per family: ``policy`` on the card's fresh set of each family, played in
    the env configured by the set's default config with ``env_overrides`` (the policy's obs)."""
    rows = []
    for fam in SUITES["default"]:
        if fam.name not in families:
            continue
        scen = fam.scenarios(SIZES[size])
        kind = env_kind(fam.kind)
        vec = kind.make(scen, dataclasses.replace(kind.scenario_config(scen), **env_overrides))
        t0 = time.perf_counter()
        table = episode_table(vec, policy, seed=0)
        wall = time.perf_counter() - t0
        s = summary(table)
        s.insert(0, "family", fam.name)
        s["ms_per_decision"] = 1e3 * wall / max(1, int(table.loc[table["agent"] == 0, "decisions"].sum()))
        rows.append(s)
    return pd.concat(rows, ignore_index=True)


def shipped_card(families=UAV_FAMILIES, policies=COMPARE) -> pd.DataFrame:
    """The shipped card's rows of ``policies`` on ``families``."""
    card = pd.read_csv(files("skysep.policies") / "card.csv")
    return card[card["family"].isin(families) & card["policy"].isin(policies)]


def seed_spread(runs: list[pd.DataFrame], name: str) -> pd.DataFrame:
    """Mean and sd over training seeds of each family's solved % and LoS/episode."""
    allr = pd.concat(runs, ignore_index=True)
    g = allr.groupby("family", sort=False)
    out = pd.DataFrame(
        {
            "policy": name,
            "seeds": g.size(),
            "solved_pct": g["solved_pct"].mean(),
            "solved_pct_sd": g["solved_pct"].std(ddof=1),
            "los_per_episode": g["los_per_episode"].mean(),
            "los_per_episode_sd": g["los_per_episode"].std(ddof=1),
            "nmac_per_episode": g["nmac_per_episode"].mean(),
        }
    )
    return out.reset_index()


def print_comparison(spread: pd.DataFrame, families=UAV_FAMILIES) -> None:
    """The new policy's seed means beside the shipped card's rows, family by family."""
    card = shipped_card(families)
    for fam in families:
        print(f"\n{fam}")
        print(f"  {'policy':24s} {'solved %':>14s} {'LoS/episode':>16s} {'NMAC/ep':>8s}")
        for r in spread[spread["family"] == fam].itertuples():
            print(
                f"  {r.policy:24s} {r.solved_pct:6.1f} ± {r.solved_pct_sd:4.1f}  {r.los_per_episode:7.3f} ± "
                f"{r.los_per_episode_sd:5.3f} {r.nmac_per_episode:8.3f}   (mean ± sd, {r.seeds} seeds)"
            )
        for r in card[card["family"] == fam].itertuples():
            print(
                f"  {r.policy:24s} {r.solved_pct:6.1f}         {r.los_per_episode:7.3f} "
                f"[{r.los_per_episode_ci95_lo:.2f}, {r.los_per_episode_ci95_hi:.2f}] {r.nmac_per_episode:5.3f}"
            )
