"""``skysep evaluate``: policies side by side on one scenario set -> tables, figures, report, replays.

Output folder (written as one unit, :func:`skysep.files.atomic_dir`): ``episodes.csv`` (one row
per episode and agent), ``summary.csv`` (one row per policy: the report's metrics), the figures of
:mod:`skysep.report.evaluation`, ``index.html`` (self-contained), ``replay-<policy>-<scenario>.html``
for the chosen episodes, ``scenarios.jsonl`` (the set played) and ``config.json`` (what was run),
so ``skysep replay`` re-simulates any episode exactly from the folder alone.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from skysep.errors import InputError
from skysep.evaluation.episodes import episode_table, make_env, policy_env, summary
from skysep.evaluation.policies import resolve_policy
from skysep.evaluation.replay import record_episode
from skysep.files import atomic_dir, write_table, write_text
from skysep.scenarios.io import load_scenario_set, write_scenarios


def scenario_kind(scen: list, where: str) -> str:
    """``enroute_pair`` or ``uav_compound`` from the scenarios' generator (one kind per set)."""
    kinds = {"enroute_pair" if s.generator.startswith("enroute") else "uav_compound" if s.generator.startswith("uav")
             else s.generator for s in scen}
    if len(kinds) != 1 or not kinds <= {"enroute_pair", "uav_compound"}:
        raise InputError(f"{where}: expected en-route (Algorithm 1) or UAV (Algorithm 2) scenarios of one kind, "
                         f"got generators {sorted({s.generator for s in scen})}")
    return kinds.pop()


def _env(kind: str, scen: list, meta: dict | None, spec: str):
    if meta is None:
        return make_env(kind, scen)
    if meta["env"]["kind"] != kind:
        raise InputError(f"policy {spec!r} was trained on {meta['env']['kind']} scenarios, these are {kind}")
    return policy_env(meta, scen)


def _single(vec_kind: str, scen_one: list, meta: dict | None, spec: str):
    """A B = 1 env for one scenario (replays)."""
    from skysep.evaluation.episodes import env_config_from_dict

    if vec_kind == "enroute_pair":
        from skysep.envs.enroute_pair import EnroutePairVec

        cfg = None if meta is None else env_config_from_dict(vec_kind, meta["env"]["config"])
        return EnroutePairVec(1, cfg, scenarios=scen_one, auto_reset=False, sequential=True)
    from skysep.envs.uav_compound import UavCompoundConfig, UavCompoundVec

    n = scen_one[0].state.n
    cfg = UavCompoundConfig(agents=n) if meta is None else env_config_from_dict(vec_kind, meta["env"]["config"], n)
    return UavCompoundVec(1, cfg, scenarios=scen_one, auto_reset=False, sequential=True)


def interesting(episodes: pd.DataFrame, policy: str) -> str:
    """The scenario to replay for ``policy``: the one with the most LoS without action that the
    policy solved (else its worst episode)."""
    e = episodes[episodes["agent"] == 0]
    mine = e[e["policy"] == policy].set_index("scenario")
    none = e[e["policy"] == "none"].set_index("scenario")["los"] if "none" in set(e["policy"]) else None
    cand = mine[mine["solved"]]
    if len(cand) and none is not None:
        return str(none.reindex(cand.index).fillna(0).sort_values(ascending=False, kind="stable").index[0])
    if len(cand):
        return str(cand.index[0])
    return str(mine.sort_values("los", ascending=False, kind="stable").index[0])


def replay_page(kind: str, scen: list, spec: str, scenario_id: str, path: Path, seed: int = 0) -> Path:
    """Re-simulate one episode of ``spec`` on ``scenario_id`` and write its replay page."""
    from skysep.report.replay import write_replay

    one = [s for s in scen if s.id == scenario_id]
    if not one:
        raise InputError(f"no scenario {scenario_id!r} in the set")
    index = [s.id for s in scen].index(scenario_id)
    pol, meta = resolve_policy(spec, seed=_item_seed(seed, index // CHUNK))
    vec = _single(kind, one, meta, spec)
    return write_replay(record_episode(vec, pol, seed), path)


CHUNK = 256
"""Scenarios per work item of an evaluation (each item: one policy on one chunk, its own seed)."""


def _item_seed(seed: int, index: int) -> int:
    import numpy as np

    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


def table_chunk(kind: str, scen: list, spec: str, seed: int, index: int) -> pd.DataFrame:
    """Work item: the episode table of policy ``spec`` on one chunk of scenarios (the random
    baseline seeded from (seed, chunk index), so every engine gives the same table)."""
    pol, meta = resolve_policy(spec, seed=_item_seed(seed, index))
    t = episode_table(_env(kind, scen, meta, spec), pol, seed)
    t["policy"] = spec
    return t


def evaluate(policies: list[str], scenarios, out: str | Path, seed: int = 0, replays: int = 1,
             progress=None, force: bool = False, engine: str = "local", workers: int | None = None) -> dict:
    """Evaluate ``policies`` (baseline names, shipped names, policy files or run folders) on a
    scenario set; write the output folder; returns ``{"summary": DataFrame, "out": Path, ...}``.
    The work is cut into (policy, chunk of :data:`CHUNK` scenarios) items run on ``engine``
    (:mod:`skysep.parallel`: local, process or ray) with identical results."""
    from skysep.parallel import executor, map_ordered

    scen, where = load_scenario_set(scenarios)
    if not scen:
        raise InputError(f"{where}: no scenarios")
    kind = scenario_kind(scen, where)
    if not policies:
        raise InputError("evaluate: give at least one policy (none, random, mvp, maddpg-enroute, dgn-uav or a policy file)")
    training = {}
    for spec in policies:  # validate every policy (and its env kind) before any work is sent out
        _, meta = resolve_policy(spec, seed=seed)
        if meta is not None:
            if meta["env"]["kind"] != kind:
                raise InputError(f"policy {spec!r} was trained on {meta['env']['kind']} scenarios, these are {kind}")
            training[spec] = [st.get("metrics", []) for st in meta.get("curriculum", [])] + [meta.get("metrics", [])]
    chunks = [scen[k:k + CHUNK] for k in range(0, len(scen), CHUNK)]
    items = [(kind, chunk, spec, seed, ci) for spec in policies for ci, chunk in enumerate(chunks)]
    ex = executor(engine, workers)
    try:
        tables = map_ordered(ex, table_chunk, items,
                             None if progress is None else (lambda k: progress(k, len(items))))
    finally:
        ex.shutdown()
    episodes = pd.concat(tables, ignore_index=True)
    summ = summary(episodes)
    out = Path(out)
    learned = [p for p in policies if p not in ("none", "random", "mvp")]
    with atomic_dir(out, "evaluate", force) as tmp:
        write_table(episodes, tmp / "episodes.csv")
        write_table(summ, tmp / "summary.csv")
        from skysep.report.evaluation import figures, write_page

        imgs = figures(episodes, summ, training, tmp)
        reps = []
        for spec in (learned or policies)[:max(0, replays)]:
            sid = interesting(episodes, spec)
            for who in ([spec, "none"] if "none" in policies and spec != "none" else [spec]):
                name = f"replay-{_slug(who)}-{_slug(sid)}.html"
                replay_page(kind, scen, who, sid, tmp / name, seed)
                reps.append((f"{who} on {sid}", name))
        write_scenarios(scen, tmp / "scenarios.jsonl")  # the run folder replays without its source
        config = {"policies": policies, "scenarios": "scenarios.jsonl", "source": str(where), "kind": kind, "seed": seed,
                  "n_scenarios": len(scen), "engine": engine, "chunk": CHUNK}
        write_text(json.dumps(config, indent=1) + "\n", tmp / "config.json")
        write_page(tmp, f"skysep evaluation — {kind.replace('_', ' ')}, {len(scen)} scenarios",
                   [("Summary", _display(summ))], imgs, reps, config)
    return {"summary": summ, "out": out, "episodes": episodes, "replays": [r[1] for r in reps], "kind": kind}


def _display(summ: pd.DataFrame) -> pd.DataFrame:
    return summ.dropna(axis=1, how="all")


def _slug(s: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in Path(str(s)).name)[:60]


def replay_from_run(run: str | Path, episode: int, policy: str | None = None, out: str | Path | None = None) -> Path:
    """``skysep replay RUN --episode K``: re-simulate episode K (0-based, in the set's order) of an
    evaluation folder for one of its policies (default: the first) and write its replay page."""
    run = Path(run)
    try:
        cfg = json.loads((run / "config.json").read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(f"{run}/config.json: not a `skysep evaluate` folder ({type(exc).__name__}: {exc})") from None
    scen, where = load_scenario_set(run / cfg["scenarios"])
    if not 0 <= episode < len(scen):
        raise InputError(f"--episode must be in [0, {len(scen) - 1}] for {where}, got {episode}")
    spec = policy or cfg["policies"][0]
    if spec not in cfg["policies"]:
        raise InputError(f"--policy {spec!r} is not one of the run's policies {cfg['policies']}")
    sid = scen[episode].id
    path = Path(out) if out is not None else run / f"replay-{_slug(spec)}-{_slug(sid)}.html"
    return replay_page(cfg["kind"], scen, spec, sid, path, int(cfg.get("seed", 0)))
