"""Learned policies against the classical baselines on freshly generated held-out scenarios
(issue #8's yardstick): never the training pool (seed 12345, not the training runs' seed 0).

    .venv/bin/python benchmarks/policies.py [MADDPG_POLICY] [DGN_POLICY] [DGN_SIDES_POLICY] [enroute|uav]

Defaults: the shipped ``maddpg-enroute``, ``dgn-uav`` and ``dgn-uav-sides`` (the last argument
runs one part only). Prints, per scenario set, one row per
policy: % solved, LoS and NMAC per episode, decisions-to-solve shares, new conflicts, distance
from track at resolution (en-route); the DGN network is also run zero-shot on 2, 5, 6, 8 and 10
agents, on the report's sets (every intruder on CRECONF's side) and on sets whose intruders
pass on either side (``cpa_side="random"``), where no one-sided rule works.
"""

import sys

import numpy as np
import pandas as pd

from skysep.envs.registry import ENVS
from skysep.evaluation.baselines import resolve_policy
from skysep.evaluation.episodes import episode_table, policy_env, summary

pd.set_option("display.width", 250)
pd.set_option("display.max_columns", 40)


class ConstantRightTurn:
    """Every agent turns right every decision (UAV: +15 deg; en-route: +10 deg, nominal speed):
    a trivial yardstick that exposes CRECONF's fixed CPA side (see the issue #8 note)."""

    name, kind = "const-right", "baseline"

    def act(self, obs, adjacency=None, env=None):
        B, n = obs.shape[:2]
        if obs.ndim == 3 and hasattr(env, "config") and hasattr(env.config, "a2_nominal"):
            a = np.array([np.sin(np.radians(10.0)), np.cos(np.radians(10.0)), env.config.a2_nominal])
            return np.broadcast_to(a, (B, n, 3)).copy()
        return np.full((B, n), 2, np.int64)


def _table(kind, scen, specs, env_config=None):
    rows = []
    for spec in specs:
        pol, meta = (ConstantRightTurn(), None) if spec == "const-right" else resolve_policy(spec, seed=1)
        vec = ENVS[kind].make(scen, env_config) if meta is None else policy_env(meta, scen)
        rows.append(episode_table(vec, pol, seed=0))
    return summary(pd.concat(rows, ignore_index=True))


def main(maddpg="maddpg-enroute", dgn="dgn-uav", dgn_sides="dgn-uav-sides", only=""):
    from skysep.scenarios.enroute import EnrouteConfig, augment, synthetic_bases
    from skysep.scenarios.uav import UavConfig, generate_uav

    if only != "uav":
        ecfg = EnrouteConfig(count=1000)
        rng = np.random.default_rng(12345)
        er = augment(synthetic_bases(ecfg, seed=rng), ecfg, seed=rng)
        t = _table(
            "enroute_pair", er, ["none", "random", "mvp", "mvp+shield", "const-right", maddpg, maddpg + "+shield"]
        )
        print(f"en-route pairs (Algorithm 1, {len(er)} fresh scenarios, seed 12345)")
        print(t.round(3).to_string(index=False))
    if only == "enroute":
        return
    for side in ("fixed", "random"):
        for n in (3, 4, 2, 5, 6, 8, 10):
            scen = generate_uav(1000 if n <= 4 else 500, UavConfig(agents=n, cpa_side=side), seed=12345 + n)
            specs = ["none", "random", "mvp", "const-right"] if n in (3, 4) else ["none", "mvp", "const-right"]
            t = _table("uav_compound", scen, specs + [dgn, dgn_sides])
            print(
                f"\nUAV compound conflicts, {n} agents, CPA side {side} ({len(scen)} fresh scenarios"
                f"{', zero-shot' if n not in (3, 4) else ''})"
            )
            print(
                t[
                    [
                        "policy",
                        "episodes",
                        "solved_pct",
                        "los_per_episode",
                        "nmac_per_episode",
                        "los_s_per_episode",
                        "return",
                    ]
                ]
                .round(3)
                .to_string(index=False)
            )


if __name__ == "__main__":
    main(*sys.argv[1:])
