"""``skysep generate``: write a scenario set, its manifest and its train/test split.

Output folder: ``scenarios.jsonl`` (one scenario per line, see scenarios/io.py),
``manifest.json`` (generator, parameters, seed, counts, the split, summary statistics),
``geometry.csv`` (one row per intended conflict: scenario, split, target, intruder, angle, CPA,
t_los) and, with ``scn=True``, ``scn/<id>.scn`` BlueSky files. The same seed gives the same
files byte for byte, on every engine.

A set is made in chunks of :data:`CHUNK` scenarios, each drawn from its own stream
``default_rng([seed, chunk])`` -- so chunks can run anywhere (``engine="process"`` or ``"ray"``)
and the files do not depend on where or in which order. En-route chunks make their own base
scenarios, one per :data:`SCENARIOS_PER_BASE` scenarios (100 for 1,000: the report's set).
Manifest version 2; version 1 (skysep < 0.2) drew the whole set from one stream, so a seed
gave other scenarios.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from skysep.files import atomic_dir, write_table, write_text
from skysep.scenarios.enroute import EnrouteConfig, augment, split, synthetic_bases
from skysep.scenarios.io import write_scenarios
from skysep.scenarios.scenario import Scenario
from skysep.scenarios.scn import write_scn
from skysep.scenarios.uav import UavConfig, generate_uav, only_intended_fraction


def geometry_frame(scenarios: list[Scenario], test_ids: set[str]) -> pd.DataFrame:
    rows = [
        {
            "scenario": s.id,
            "split": "test" if s.id in test_ids else "train",
            "base": s.base,
            "n_aircraft": s.state.n,
            "target": c.target,
            "intruder": c.intruder,
            "angle_deg": c.angle_deg,
            "dcpa_nm": c.dcpa_nm,
            "tlos_s": c.tlos_s,
        }
        for s in scenarios
        for c in s.conflicts
    ]
    return pd.DataFrame(rows)


CHUNK = 1000
"""Scenarios per work item (and per random stream)."""

SCENARIOS_PER_BASE = 10
"""En-route: augmented scenarios per synthetic base scenario (Algorithm 1 makes up to 75 per
side of a base; 10 keeps the report's 100 bases per 1,000 scenarios)."""


SPLIT_STREAM = 1 << 40
"""Stream index of the train/test split (no chunk index reaches it)."""


def chunk_plan(count: int) -> list[tuple[int, int]]:
    """(chunk index, scenarios) of a set of ``count``: fixed by the count alone, never the engine."""
    return [(k, min(CHUNK, count - k * CHUNK)) for k in range((count + CHUNK - 1) // CHUNK)]


def generate_chunk(
    kind: str, chunk: int, n: int, agents: int, seed: int, cpa_side: str = "fixed", family: dict | None = None
) -> list[Scenario]:
    """The ``n`` scenarios of chunk ``chunk`` of a set (ids numbered inside the chunk); ``family``:
    the UAV config's mixed-N / dense fields."""
    rng = np.random.default_rng([seed, chunk])
    if kind == "enroute":
        cfg = EnrouteConfig(count=n, n_base=-(-n // SCENARIOS_PER_BASE), cpa_side=cpa_side)
        bases = synthetic_bases(cfg, seed=rng, first=chunk * (CHUNK // SCENARIOS_PER_BASE))
        return augment(bases, cfg, seed=rng)
    return generate_uav(n, UavConfig(agents=agents, cpa_side=cpa_side, **(family or {})), seed=rng)


def generate_set(
    kind: str,
    out: Path,
    count: int,
    agents: int,
    seed: int,
    test_fraction: float = 0.2,
    scn: bool = False,
    progress=None,
    force: bool = False,
    engine: str = "local",
    workers: int | None = None,
    cpa_side: str = "fixed",
    agents_max: int = 0,
    clusters: int = 1,
    density_per_km2: float = 4.0,
) -> dict:
    """Generate and write a scenario set (the folder replaced as one unit); returns the manifest.
    ``progress(n)`` gets the number of scenarios made so far; ``engine``: see :mod:`skysep.parallel`;
    ``cpa_side``: :attr:`skysep.scenarios.uav.UavConfig.cpa_side`, :attr:`skysep.scenarios.enroute.EnrouteConfig.cpa_side`;
    UAV ``agents_max`` (mixed N), ``clusters`` and ``density_per_km2`` (dense shared airspace):
    :class:`~skysep.scenarios.uav.UavConfig`'s."""
    from skysep.parallel import executor, map_ordered

    if kind not in ("enroute", "uav"):
        raise ValueError(f"generate: kind must be 'enroute' or 'uav', got {kind!r}")
    family = {"agents_max": agents_max, "clusters": clusters, "density_per_km2": density_per_km2}
    UavConfig(agents=agents, cpa_side=cpa_side, **family)  # the value check, before any work
    out = Path(out)
    plan = chunk_plan(count)
    with executor(engine, workers) as ex:
        parts = map_ordered(
            ex,
            generate_chunk,
            [(kind, k, n, agents, seed, cpa_side, family) for k, n in plan],
            progress=None if progress is None else (lambda done: progress(sum(n for _, n in plan[:done]))),
        )
    prefix = "enr" if kind == "enroute" else "uav"
    width = max(5 if kind == "enroute" else 1, len(str(count)))  # enr-00001, uav-01 (as the generators number)
    scenarios = [
        Scenario(**{**vars(s), "id": f"{prefix}-{k + 1:0{width}d}", "seed": seed})
        for k, s in enumerate(s for part in parts for s in part)
    ]
    if kind == "enroute":
        cfg = EnrouteConfig(count=count, test_fraction=test_fraction, cpa_side=cpa_side)
        n_base = len({s.base for s in scenarios})
        params = {
            **scenarios[0].params,
            "count": count,
            "n_base": n_base,
            "n_surrounding": cfg.n_surrounding,
            "test_fraction": test_fraction,
            "scenarios_per_base": SCENARIOS_PER_BASE,
        }
        stats = {}
        scenarios = [Scenario(**{**vars(s), "params": params}) for s in scenarios]  # the set's, not a chunk's
    else:
        ucfg = UavConfig(agents=agents, cpa_side=cpa_side, **family)
        params = scenarios[0].params
        stats = {
            f"only_intended_conflicts_fraction_lookahead_{la}s": only_intended_fraction(scenarios, la, ucfg.rpz_m)
            for la in (16, 20, 60)
        }
    train, test = split(scenarios, test_fraction, seed=np.random.default_rng([seed, SPLIT_STREAM]))
    geo = geometry_frame(scenarios, set(test))
    manifest = {
        "schema": "skysep.scenario-set",
        "version": 2,
        "chunk": CHUNK,
        "generator": scenarios[0].generator,
        "kind": kind,
        "seed": seed,
        "count": len(scenarios),
        "params": params,
        "test_fraction": test_fraction,
        "split": {"train": train, "test": test},
        "distribution": {
            "angle_deg": geo["angle_deg"].round(0).value_counts().sort_index().to_dict()
            if kind == "enroute"
            else geo["angle_deg"].describe().to_dict(),
            "dcpa_nm": geo["dcpa_nm"].value_counts().sort_index().to_dict()
            if kind == "enroute"
            else geo["dcpa_nm"].describe().to_dict(),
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
