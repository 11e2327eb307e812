"""skysep's resolvers flown in BlueSky and in skysep, side by side, on the benchmark card's families.

    python benchmarks/bluesky_sim2sim.py --bluesky-python .venv-bluesky/bin/python --count 20 --out /tmp/sbs

For each family (the card's generator and seed, its first ``--count`` scenarios) it runs
``skysep bluesky evaluate`` with the family's methods -- no action, the shipped policies, skysep's
MVP and ``vo``, and BlueSky's own MVP -- and prints one table: share solved and LoS per episode in
BlueSky and in skysep, with 95 % intervals. En-route flights use ``--dt-enroute`` (BlueSky's step,
default 0.5 s: 1,440 s of flight per scenario at 0.05 s take about a minute each here).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import pandas as pd

from skysep.jobs.benchmark import SUITES
from skysep.jobs.bluesky import run_bluesky_evaluate
from skysep.scenarios.io import write_scenarios

FAMILIES = {
    "uav-3-one-side": ["none", "dgn-uav", "dgn-uav-sides", "mvp", "vo", "bluesky-mvp"],
    "uav-3-either-side": ["none", "dgn-uav", "dgn-uav-sides", "mvp", "vo", "bluesky-mvp"],
    "uav-4-one-side": ["none", "dgn-uav", "dgn-uav-sides", "mvp", "vo", "bluesky-mvp"],
    "uav-4-either-side": ["none", "dgn-uav", "dgn-uav-sides", "mvp", "vo", "bluesky-mvp"],
    "uav-mixed-2-12": ["none", "dgn-uav", "dgn-uav-sides", "mvp", "vo", "bluesky-mvp"],
    "uav-dense-4x3": ["none", "dgn-uav", "dgn-uav-sides", "mvp", "vo", "bluesky-mvp"],
    "enroute-pairs": ["none", "maddpg-enroute", "mvp", "vo", "bluesky-mvp"],
    "enroute-pairs-either-side": ["none", "maddpg-enroute", "mvp", "vo", "bluesky-mvp"],
}
"""The card's families flown here (``--families``; the default: the first, second and fourth)."""
DEFAULT = "uav-3-one-side,uav-3-either-side,enroute-pairs"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--bluesky-python", required=True)
    p.add_argument("--count", type=int, default=20)
    p.add_argument("--count-enroute", type=int, default=10)
    p.add_argument("--dt-enroute", type=float, default=0.5)
    p.add_argument("--families", default=DEFAULT)
    p.add_argument("--out", type=Path, required=True)
    a = p.parse_args()
    fams = {f.name: f for f in SUITES["default"]}
    rows = []
    for name in a.families.split(","):
        fam = fams[name]
        count = a.count_enroute if fam.kind == "enroute_pair" else a.count
        scen = list(fam.scenarios(max(count, 10)))[:count]
        sdir = a.out / f"{name}-scenarios"
        write_scenarios(scen, sdir / "scenarios.jsonl")
        t0 = time.perf_counter()
        summ = run_bluesky_evaluate(
            sdir,
            FAMILIES[name],
            a.out / name,
            a.bluesky_python,
            dt=a.dt_enroute if fam.kind == "enroute_pair" else None,
            force=True,
        )
        print(f"{name}: {time.perf_counter() - t0:.0f} s", flush=True)
        summ.insert(0, "family", name)
        rows.append(summ)
    table = pd.concat(rows, ignore_index=True)
    table.to_csv(a.out / "side-by-side.csv", index=False)

    def interval(t: pd.DataFrame, col: str, fmt: str) -> pd.Series:
        f = fmt.format
        return t[col].map(f) + " [" + t[col + "_ci95_lo"].map(f) + "-" + t[col + "_ci95_hi"].map(f) + "]"

    show = table.assign(
        solved=interval(table, "solved_pct", "{:.0f}"), los=interval(table, "los_per_episode", "{:.2f}")
    )
    wide = show.pivot_table(
        index=["family", "method"], columns="sim", values=["solved", "los"], aggfunc="first", sort=False
    )
    print(wide.to_string())


if __name__ == "__main__":
    main()
