"""Learned policies against the classical baselines on freshly generated held-out scenarios
(issue #8's yardstick): never the training pool (seed 12345, not the training runs' seed 0).

    .venv/bin/python benchmarks/policies.py [MADDPG_POLICY] [DGN_POLICY] [DGN_SIDES_POLICY] [enroute|uav|all]
                                            [flyout|report]

Defaults: the shipped ``maddpg-enroute``, ``dgn-uav`` and ``dgn-uav-sides`` (``enroute`` or
``uav`` runs one part only); ``report`` judges UAV episodes by the report's rule (no fly-out)
instead of after the env's 120 s fly-out. Rates carry 95 % intervals (Wilson for shares,
bootstrap for per-episode means). Prints, per scenario set, one row per
policy: % solved, LoS and NMAC per episode, decisions-to-solve shares, new conflicts, distance
from track at resolution (en-route); the DGN network is also run zero-shot on 2, 5, 6, 8 and 10
agents, on the report's sets (every intruder on CRECONF's side) and on sets whose intruders
pass on either side (``cpa_side="random"``), where no one-sided rule works.
"""

import sys
from dataclasses import replace

import numpy as np
import pandas as pd

from skysep.envs.registry import ENVS
from skysep.evaluation.baselines import resolve_policy
from skysep.evaluation.episodes import episode_table, policy_env, summary
from skysep.jobs.benchmark import CARD_COLUMNS

pd.set_option("display.width", 250)
pd.set_option("display.max_columns", 40)


def _table(kind, scen, specs, flyout_s=None):
    """Summary of ``specs`` on ``scen``; ``flyout_s`` overrides the UAV env's fly-out (0: the report's rule)."""
    rows = []
    for spec in specs:
        pol, meta = resolve_policy(spec, seed=1)
        vec = ENVS[kind].make(scen) if meta is None else policy_env(meta, scen)
        if flyout_s is not None and kind == "uav_compound":
            vec = ENVS[kind].make(scen, replace(vec.config, flyout_s=flyout_s))
        rows.append(episode_table(vec, pol, seed=0))
    return summary(pd.concat(rows, ignore_index=True))


COLUMNS = [c for c in CARD_COLUMNS if c not in ("family", "ms_per_decision")]


def main(maddpg="maddpg-enroute", dgn="dgn-uav", dgn_sides="dgn-uav-sides", only="", rule="flyout"):
    flyout_s = 0.0 if rule == "report" else None
    from skysep.scenarios.enroute import EnrouteConfig, augment, synthetic_bases
    from skysep.scenarios.uav import UavConfig, generate_uav

    if only != "uav":
        ecfg = EnrouteConfig(count=1000)
        rng = np.random.default_rng(12345)
        er = augment(synthetic_bases(ecfg, seed=rng), ecfg, seed=rng)
        t = _table(
            "enroute_pair",
            er,
            ["none", "random", "mvp", "mvp+shield", "turn-right", "turn-left", "vo", maddpg, maddpg + "+shield"],
        )
        print(f"en-route pairs (Algorithm 1, {len(er)} fresh scenarios, seed 12345)")
        print(t.round(3).to_string(index=False))
    if only == "enroute":
        return
    for side in ("fixed", "random"):
        for n in (3, 4, 2, 5, 6, 8, 10):
            scen = generate_uav(1000 if n <= 4 else 500, UavConfig(agents=n, cpa_side=side), seed=12345 + n)
            base = ["none", "random", "mvp", "vo", "search"] if n in (3, 4) else ["none", "mvp", "vo"]
            t = _table("uav_compound", scen, base + ["turn-right", "turn-left", dgn, dgn_sides], flyout_s)
            print(
                f"\nUAV compound conflicts, {n} agents, CPA side {side} ({len(scen)} fresh scenarios"
                f"{', zero-shot' if n not in (3, 4) else ''})"
            )
            print(t[COLUMNS].round(3).to_string(index=False))


if __name__ == "__main__":
    main(*sys.argv[1:])
