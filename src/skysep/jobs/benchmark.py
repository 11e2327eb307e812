"""``skysep benchmark``: every scenario family x every baseline and shipped policy, on fixed,
published seeds -> one table per family with 95 % intervals and compute per decision, a card
(``card.csv``: every family's rows), a figure and ``index.html``, written as one folder; a
mixed-N family also gets its table per agent-count group (``family-<name>-by-agents.csv``).

Families (each drawn fresh from its own seed, never a training pool): the report's Algorithm 2
compound conflicts with 3 and 4 UAVs (every intruder on CRECONF's side), the same with intruders
on either side (``cpa_side="random"``, where no one-sided rule works) and at 6, 10 and 20 UAVs
(one compound conflict of that many: where "one network for any N" is put to the test), mixed N (2 to 12 UAVs in one
set, either side), dense shared airspace (four overlapping 3-UAV compound conflicts per scenario
at 4 UAVs per km^2, staggered up to 30 s, either side), and Algorithm 1 en-route pairs among
surrounding traffic, one-sided (the report's) and on either side. UAV episodes are
judged after the env's 120 s fly-out, en-route ones after theirs (:mod:`skysep.envs.flyout`): an
episode is solved only when the traffic, flown on, stays separated. Compute per decision is the
wall time of a policy's whole rollout over its decisions (scenario-decisions), on this machine,
one policy at a time.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from skysep.envs.registry import ENVS
from skysep.errors import InputError
from skysep.evaluation.baselines import resolve_policy
from skysep.evaluation.episodes import episode_table, policy_env, summary
from skysep.files import atomic_dir, write_table, write_text
from skysep.report.benchmark import card_figure, write_card_page
from skysep.scenarios.enroute import EnrouteConfig, augment, synthetic_bases
from skysep.scenarios.uav import UavConfig, generate_uav


@dataclass(frozen=True)
class Family:
    """A scenario family of the card: its env kind, generator parameters and seed."""

    name: str
    kind: str
    agents: int = 2
    cpa_side: str = "fixed"
    seed: int = 0
    agents_max: int = 0
    """Mixed N: each scenario's UAV count drawn in [agents, agents_max]."""
    clusters: int = 1
    """Dense shared airspace: compound conflicts per scenario (4 UAVs per km^2)."""

    def scenarios(self, count: int) -> list:
        if self.kind == "uav_compound":
            cfg = UavConfig(
                agents=self.agents, cpa_side=self.cpa_side, agents_max=self.agents_max, clusters=self.clusters
            )
            return generate_uav(count, cfg, seed=self.seed)
        cfg = EnrouteConfig(count=count, n_base=max(1, min(100, count // 10)), cpa_side=self.cpa_side)
        rng = np.random.default_rng(self.seed)
        return augment(synthetic_bases(cfg, seed=rng), cfg, seed=rng)


SUITES = {
    "default": (
        Family("uav-3-one-side", "uav_compound", 3, "fixed", 24_003),
        Family("uav-4-one-side", "uav_compound", 4, "fixed", 24_004),
        Family("uav-3-either-side", "uav_compound", 3, "random", 24_103),
        Family("uav-4-either-side", "uav_compound", 4, "random", 24_104),
        Family("uav-mixed-2-12", "uav_compound", 2, "random", 24_105, agents_max=12),
        Family("uav-dense-4x3", "uav_compound", 3, "random", 24_106, clusters=4),
        Family("uav-6-either-side", "uav_compound", 6, "random", 24_116),
        Family("uav-10-either-side", "uav_compound", 10, "random", 24_120),
        Family("uav-20-either-side", "uav_compound", 20, "random", 24_130),
        Family("enroute-pairs", "enroute_pair", 2, "fixed", 24_200),
        Family("enroute-pairs-either-side", "enroute_pair", 2, "random", 24_201),
    ),
}
"""Named suites of families (the seeds are the card's: published, fixed)."""

SIZES = {"small": 50, "default": 150, "full": 1000}
"""Scenarios per family."""

POLICIES = {
    "uav_compound": (
        "none",
        "random",
        "mvp",
        "turn-right",
        "turn-left",
        "vo",
        "search",
        "dgn-uav",
        "dgn-uav+shield",
        "dgn-uav-v1",
        "dgn-uav-sides",
    ),
    "enroute_pair": (
        "none",
        "random",
        "mvp",
        "mvp+shield",
        "turn-right",
        "turn-left",
        "vo",
        "search",
        "maddpg-enroute",
        "maddpg-enroute+shield",
    ),
}
"""The policies of each env kind on the card: every baseline it has and every shipped policy."""

CARD_COLUMNS = (
    "family",
    "policy",
    "episodes",
    "solved_pct",
    "solved_pct_ci95_lo",
    "solved_pct_ci95_hi",
    "los_per_episode",
    "los_per_episode_ci95_lo",
    "los_per_episode_ci95_hi",
    "nmac_per_episode",
    "nmac_per_episode_ci95_lo",
    "nmac_per_episode_ci95_hi",
    "los_s_per_episode",
    "los_severity_mean",
    "ms_per_decision",
)
"""What ``card.csv`` and the page show (each family's own table has every summary column)."""


AGENT_BINS = ((2, 3), (4, 6), (7, 12))
"""Agent-count groups of a mixed-N family's ``-by-agents`` table."""


def by_agents(episodes: pd.DataFrame, family: str) -> pd.DataFrame:
    """A mixed-N family's summary per agent-count group (:data:`AGENT_BINS`; column ``agents``)."""
    parts = []
    for lo, hi in AGENT_BINS:
        part = episodes[episodes["agents"].between(lo, hi)]
        if len(part):
            s = summary(part)
            s.insert(0, "agents", f"{lo}-{hi}")
            s.insert(0, "family", family)
            parts.append(s)
    return pd.concat(parts, ignore_index=True)


def suite_config(suite: str, size: str) -> dict:
    """What a card was measured on (its ``config.json``): the suite, the size, every family with its
    seed and the methods of each env kind."""
    return {
        "suite": suite,
        "size": size,
        "scenarios_per_family": SIZES[size],
        "families": [f.__dict__ for f in SUITES[suite]],
        "policies": POLICIES,
    }


def run_benchmark(
    out: str | Path, suite: str = "default", size: str = "default", force: bool = False, progress=None
) -> dict:
    """Run the card; returns ``{"card": DataFrame, "out": Path}``. ``progress(done, total, what)``."""
    if suite not in SUITES:
        raise InputError(f"benchmark: --suite must be one of {', '.join(SUITES)}, got {suite!r}")
    if size not in SIZES:
        raise InputError(f"benchmark: --size must be one of {', '.join(SIZES)}, got {size!r}")
    families = SUITES[suite]
    work = [(f, p) for f in families for p in POLICIES[f.kind]]
    out = Path(out)
    tables, done = {}, 0
    with atomic_dir(out, "benchmark", force) as tmp:
        for fam in families:
            scen = fam.scenarios(SIZES[size])
            rows, timing = [], {}
            for f, spec in work:
                if f is not fam:
                    continue
                if progress is not None:
                    progress(done, len(work), f"{fam.name}: {spec}")
                pol, meta = resolve_policy(spec, seed=fam.seed)
                vec = ENVS[fam.kind].make(scen) if meta is None else policy_env(meta, scen)
                t0 = time.perf_counter()
                t = episode_table(vec, pol, seed=0)
                wall = time.perf_counter() - t0
                t["policy"] = spec
                rows.append(t)
                timing[spec] = 1e3 * wall / max(1, int(t.loc[t["agent"] == 0, "decisions"].sum()))
                done += 1
            episodes = pd.concat(rows, ignore_index=True)
            s = summary(episodes)
            s.insert(0, "family", fam.name)
            s["ms_per_decision"] = s["policy"].map(timing)
            tables[fam.name] = s
            write_table(s, tmp / f"family-{fam.name}.csv")
            if fam.agents_max:  # mixed N: the same episodes by agent count
                write_table(by_agents(episodes, fam.name), tmp / f"family-{fam.name}-by-agents.csv")
        card = pd.concat([t[list(CARD_COLUMNS)] for t in tables.values()], ignore_index=True)
        write_table(card, tmp / "card.csv")
        config = suite_config(suite, size)
        write_text(json.dumps(config, indent=1) + "\n", tmp / "config.json")
        image = card_figure(card, tmp / "card.png")
        write_card_page(
            tmp, f"skysep benchmark card — suite {suite}, {SIZES[size]} scenarios per family", card, image, config
        )
    if progress is not None:
        progress(done, len(work), "done")
    return {"card": card, "out": out}
