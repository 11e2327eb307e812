"""``skysep generate``: write a scenario set, its manifest and its train/test split.

Output folder: ``scenarios.jsonl`` (one scenario per line, see scenarios/io.py),
``manifest.json`` (generator, parameters, seed, counts, the split, summary statistics),
``geometry.csv`` (one row per intended conflict: scenario, split, target, intruder, angle, CPA,
t_los) and, with ``scn=True``, ``scn/<id>.scn`` BlueSky files. The same seed gives the same
files byte for byte.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from skysep.files import atomic_dir, write_table, write_text
from skysep.scenarios.enroute import EnrouteConfig, augment, split, synthetic_bases
from skysep.scenarios.io import write_scenarios, write_scn
from skysep.scenarios.scenario import Scenario
from skysep.scenarios.uav import UavConfig, generate_uav, only_intended_fraction


def geometry_frame(scenarios: list[Scenario], test_ids: set[str]) -> pd.DataFrame:
    rows = [{"scenario": s.id, "split": "test" if s.id in test_ids else "train", "base": s.base, "n_aircraft": s.state.n,
             "target": c.target, "intruder": c.intruder, "angle_deg": c.angle_deg, "dcpa_nm": c.dcpa_nm,
             "tlos_s": c.tlos_s} for s in scenarios for c in s.conflicts]
    return pd.DataFrame(rows)


def generate_set(kind: str, out: Path, count: int, agents: int, seed: int, test_fraction: float = 0.2,
                 scn: bool = False, progress=None, force: bool = False) -> dict:
    """Generate and write a scenario set (the folder replaced as one unit); returns the manifest."""
    out = Path(out)
    rng = np.random.default_rng(seed)
    if kind == "enroute":
        cfg = EnrouteConfig(count=count, test_fraction=test_fraction)
        bases = synthetic_bases(cfg, seed=rng)
        scenarios = augment(bases, cfg, seed=rng, progress=progress)
        params = {"n_base": cfg.n_base, "n_surrounding": cfg.n_surrounding, **scenarios[0].params}
        stats = {}
    elif kind == "uav":
        ucfg = UavConfig(agents=agents)
        scenarios = generate_uav(count, ucfg, seed=rng, progress=progress)
        params = scenarios[0].params
        stats = {f"only_intended_conflicts_fraction_lookahead_{la}s": only_intended_fraction(scenarios, la, ucfg.rpz_m)
                 for la in (16, 20, 60)}
    else:
        raise ValueError(f"generate: kind must be 'enroute' or 'uav', got {kind!r}")
    scenarios = [Scenario(**{**vars(s), "seed": seed}) for s in scenarios]
    train, test = split(scenarios, test_fraction, seed=rng)
    geo = geometry_frame(scenarios, set(test))
    manifest = {
        "schema": "skysep.scenario-set", "version": 1, "generator": scenarios[0].generator, "kind": kind,
        "seed": seed, "count": len(scenarios), "params": params, "test_fraction": test_fraction,
        "split": {"train": train, "test": test},
        "distribution": {
            "angle_deg": geo["angle_deg"].round(0).value_counts().sort_index().to_dict() if kind == "enroute" else
            geo["angle_deg"].describe().to_dict(),
            "dcpa_nm": geo["dcpa_nm"].value_counts().sort_index().to_dict() if kind == "enroute" else
            geo["dcpa_nm"].describe().to_dict(),
            "tlos_s": geo["tlos_s"].value_counts().sort_index().to_dict(),
        },
        "stats": stats,
    }
    manifest = json.loads(json.dumps(manifest, default=float))  # numpy scalars -> JSON numbers, str keys
    with atomic_dir(out, "generate", force) as tmp:
        write_scenarios(scenarios, tmp / "scenarios.jsonl")
        write_table(geo, tmp / "geometry.csv")
        write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n", tmp / "manifest.json")
        if scn:
            for s in scenarios:
                write_scn(s, tmp / "scn" / f"{s.id}.scn")
    return manifest
