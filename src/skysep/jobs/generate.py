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

from skysep.errors import InputError
from skysep.files import atomic_dir, write_table, write_text
from skysep.scenarios.enroute import EnrouteConfig, augment, bases_from_traffic, split, split_by_time, synthetic_bases
from skysep.scenarios.io import write_scenarios
from skysep.scenarios.scenario import Scenario
from skysep.scenarios.scn import write_scn
from skysep.scenarios.uav import UavConfig, generate_uav, only_intended_fraction
from skysep.traffic import performance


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
    return write_set(out, kind, scenarios, params, stats, seed, test_fraction, train, test, scn, force)


def write_set(
    out: Path,
    kind: str,
    scenarios: list[Scenario],
    params: dict,
    stats: dict,
    seed: int,
    test_fraction: float,
    train: list[str],
    test: list[str],
    scn: bool = False,
    force: bool = False,
    extra: dict | None = None,
) -> dict:
    """Write a scenario set's folder as one unit (scenarios.jsonl, geometry.csv, manifest.json and
    optionally scn/); returns the manifest. ``extra``: more manifest fields (a source's own)."""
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
        **(extra or {}),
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


def generate_from_traffic(
    out: Path,
    samples,
    source: str,
    count: int,
    seed: int,
    test_fraction: float = 0.2,
    scn: bool = False,
    force: bool = False,
    snapshot_s: float = 60.0,
    radius_nm: float = 100.0,
    filters=None,
    block_s: float = 3600.0,
    cpa_side: str = "fixed",
    progress=None,
) -> dict:
    """Algorithm 1 on recorded traffic: the base scenarios of ``samples``
    (:func:`~skysep.scenarios.enroute.bases_from_traffic`), augmented to about ``count`` scenarios
    (one random stream, ``seed``), split by base and by time of day
    (:func:`~skysep.scenarios.enroute.split_by_time`, ``block_s`` blocks); written as
    :func:`generate_set` writes. One InputError when the table has no usable conflict, or all of
    them in one block."""
    from skysep.traffic.trajectories import Filters

    filters = filters or Filters()
    cfg = EnrouteConfig(count=count, test_fraction=test_fraction, cpa_side=cpa_side)
    bases = bases_from_traffic(samples, cfg, snapshot_s=snapshot_s, radius_nm=radius_nm, filters=filters)
    levels = f"FL{filters.fl_min:g}" + (f"-FL{filters.fl_max:g}" if filters.fl_max is not None else " and up")
    if not bases:
        raise InputError(
            f"{source}: no conflict pair in the traffic ({levels}, a snapshot every {snapshot_s:g} s; "
            f"R {cfg.rpz_nm:g} NM, H {cfg.hpz_ft:g} ft, look-ahead {cfg.lookahead_s:g} s) whose two aircraft "
            "are in no other conflict: Algorithm 1 needs one; a longer or busier table, or a lower --fl-min"
        )
    # in a seeded random order: when --count needs fewer bases than found, they come from the whole period
    order = np.random.default_rng([seed, SPLIT_STREAM + 1]).permutation(len(bases))
    made = augment([bases[k] for k in order], cfg, seed=np.random.default_rng([seed, 0]), progress=progress)
    if not made:
        raise InputError(f"{source}: Algorithm 1 placed no intruder clear of the surrounding traffic")
    scenarios = [Scenario(**{**vars(s), "seed": seed}) for s in made]
    times = {b.id: float(b.params["time_s"]) for b in bases}
    try:
        train, test, blocks = split_by_time(
            scenarios, times, test_fraction, block_s, samples.time_kind, np.random.default_rng([seed, SPLIT_STREAM])
        )
    except ValueError as exc:
        raise InputError(
            f"{source}: {exc} of the day; a time-of-day split needs two: a longer table, a shorter "
            "--split-block-s, or --test-fraction 0"
        ) from None
    used = {s.base for s in scenarios}
    unknown = [t for t in np.unique(samples.types) if not performance.known_type(str(t))]
    params = {
        **scenarios[0].params,
        "count": count,
        "n_base": len(used),
        "test_fraction": test_fraction,
        "source": source,
        "snapshot_s": snapshot_s,
        "radius_nm": radius_nm,
        "fl_min": filters.fl_min,
        "fl_max": filters.fl_max,
        "split_block_s": block_s,
    }
    scenarios = [Scenario(**{**vars(s), "params": params}) for s in scenarios]
    base_rows = [
        {"base": b.id, "time": b.params["time"], "time_s": b.params["time_s"], "pair": b.params["pair"],
         "surrounding": b.state.n - 2}
        for b in bases
        if b.id in used
    ]  # fmt: skip
    extra = {
        "traffic": {
            "source": source,
            "flights": int(samples.flight_ids.size),
            "rows_dropped_for_missing_values": int(samples.dropped),
            "flights_typed_by_level": int(np.isin(samples.types, unknown).sum()),
            "bases_found": len(bases),
            "bases": base_rows,
            "split_by": f"whole blocks of {block_s:g} s of the "
            + ("UTC time of day" if samples.time_kind == "iso" else "table's time"),
            "test_blocks": blocks,
        }
    }
    return write_set(out, "enroute", scenarios, params, {}, seed, test_fraction, train, test, scn, force, extra)
