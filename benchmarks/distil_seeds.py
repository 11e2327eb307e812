"""Issue #25's training figures: ``skysep distil`` (DAgger from the search planner) run with several
seeds, each run's policy put on the benchmark card's fresh UAV sets by the card's own procedure,
printed as mean ± sd over the seeds beside the card's rows for the same sets.

    .venv/bin/python benchmarks/distil_seeds.py --seeds 0,1,2 --out /tmp/distil [--parallel 2] [--size default]

A seed whose run folder already holds a finished run (``policy.pt``) is evaluated, not trained
again; a killed run is resumed. Each run's wall time is its own ``summary.json``'s (``wall_s``: the
iterations' collect and fit seconds; with ``--parallel 2`` two runs share the 2 cores).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from importlib.resources import files
from pathlib import Path

import pandas as pd

from skysep.agents.policy import load_policy
from skysep.evaluation.episodes import episode_table, policy_env, summary
from skysep.jobs.benchmark import SIZES, SUITES

COMPARE = ("vo", "search", "dgn-uav-v1", "dgn-uav-sides")


def train(seeds: list[int], out: Path, parallel: int) -> None:
    todo = [s for s in seeds if not (out / f"seed{s}" / "policy.pt").exists()]
    running: list[subprocess.Popen] = []
    for s in todo:
        run = out / f"seed{s}"
        args = [sys.executable, "-m", "skysep.cli", "distil", "--out", str(run), "--seed", str(s)]
        if (run / "checkpoint.pt").exists():
            args.append("--resume")
        while len(running) >= parallel:
            running = [p for p in running if p.poll() is None]
            time.sleep(2)
        print("start", " ".join(args[2:]), flush=True)
        running.append(subprocess.Popen(args))
    for p in running:
        if p.wait():
            raise SystemExit(f"a distil run failed (exit {p.returncode})")


def card_rows(policy_path: Path, size: str) -> pd.DataFrame:
    pol, meta = load_policy(policy_path)
    rows = []
    for fam in SUITES["default"]:
        if fam.kind != "uav_compound":
            continue
        t0 = time.perf_counter()
        table = episode_table(policy_env(meta, fam.scenarios(SIZES[size])), pol)
        s = summary(table).iloc[0]
        decisions = int(table.loc[table["agent"] == 0, "decisions"].sum())
        rows.append(
            {
                "family": fam.name,
                "los": s["los_per_episode"],
                "solved_pct": s["solved_pct"],
                "nmac": s["nmac_per_episode"],
                "ms_per_decision": 1e3 * (time.perf_counter() - t0) / max(decisions, 1),
            }
        )
    return pd.DataFrame(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--parallel", type=int, default=1)
    ap.add_argument("--size", default="default", choices=list(SIZES))
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    train(seeds, args.out, args.parallel)
    per_seed = []
    for s in seeds:
        run = args.out / f"seed{s}"
        rows = card_rows(run, args.size)
        rows["seed"] = s
        per_seed.append(rows)
        wall = json.loads((run / "summary.json").read_text())["wall_s"]
        print(f"seed {s}: {wall:.0f} s of collect and fit", flush=True)
    allr = pd.concat(per_seed)
    agg = allr.groupby("family", sort=False).agg(
        los_mean=("los", "mean"),
        los_sd=("los", "std"),
        solved_mean=("solved_pct", "mean"),
        solved_sd=("solved_pct", "std"),
        nmac_mean=("nmac", "mean"),
        ms=("ms_per_decision", "mean"),
    )
    card = pd.read_csv(str(files("skysep.policies").joinpath("card.csv")))
    for name in COMPARE:
        agg[name] = agg.index.map(card[card["policy"] == name].set_index("family")["los_per_episode"])
    allr.to_csv(args.out / "per-seed.csv", index=False)
    agg.to_csv(args.out / "seeds.csv")
    pd.set_option("display.width", 200)
    print(agg.round(3).to_string())


if __name__ == "__main__":
    main()
