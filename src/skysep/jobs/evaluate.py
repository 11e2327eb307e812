"""``skysep evaluate`` (and ``skysep replay`` of its folders): policies side by side on one
scenario set -> tables, figures, report, replays.

Output folder (written as one unit, :func:`skysep.files.atomic_dir`): ``episodes.csv`` (one row
per episode and agent), ``summary.csv`` (one row per policy: the report's metrics), the figures of
:mod:`skysep.report.evaluation`, ``index.html`` (self-contained), ``replay-<policy>-<scenario>.html``
for the chosen episodes, ``scenarios.jsonl`` (the set played) and ``config.json`` (what was run),
so ``skysep replay`` re-simulates any episode exactly from the folder alone.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from skysep.envs.registry import ENVS, scenario_kind
from skysep.errors import InputError
from skysep.evaluation.baselines import BASELINES, resolve_policy
from skysep.evaluation.episodes import episode_table, policy_env, summary
from skysep.evaluation.replay import record_episode
from skysep.files import atomic_dir, write_table, write_text
from skysep.parallel import executor, map_ordered
from skysep.report.evaluation import figures, fold_intervals, write_page
from skysep.report.labels import ENV_NAMES
from skysep.report.replay import write_replay, write_replay_gif
from skysep.scenarios.io import load_scenario_set, write_scenarios


def _env(kind: str, scen: list, meta: dict | None, spec: str, num_envs: int | None = None):
    """The batched env that plays ``scen`` once each for ``spec`` (its training env's config for a
    learned policy; ``num_envs=1`` with one scenario: a replay)."""
    if meta is None:
        return ENVS[kind].make(scen, num_envs=num_envs)
    if meta["env"]["kind"] != kind:
        raise InputError(f"policy {spec!r} was trained on {meta['env']['kind']} scenarios, these are {kind}")
    return policy_env(meta, scen, num_envs=num_envs)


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


def replay_page(
    kind: str, scen: list, spec: str, scenario_id: str, path: Path, seed: int = 0, gif: Path | None = None
) -> Path:
    """Re-simulate one episode of ``spec`` on ``scenario_id`` and write its replay page (and, with
    ``gif``, the same episode as an animated GIF)."""
    one = [s for s in scen if s.id == scenario_id]
    if not one:
        raise InputError(f"no scenario {scenario_id!r} in the set")
    index = [s.id for s in scen].index(scenario_id)
    pol, meta = resolve_policy(spec, seed=_item_seed(seed, index // CHUNK))
    vec = _env(kind, one, meta, spec, num_envs=1)
    episode = {**record_episode(vec, pol, seed), "env": kind}
    if gif is not None:
        write_replay_gif(episode, gif)
    return write_replay(episode, path)


CHUNK = 256
"""Scenarios per work item of an evaluation (each item: one policy on one chunk, its own seed)."""


def _item_seed(seed: int, index: int) -> int:
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


def table_chunk(kind: str, scen: list, spec: str, seed: int, index: int) -> pd.DataFrame:
    """Work item: the episode table of policy ``spec`` on one chunk of scenarios (the random
    baseline seeded from (seed, chunk index), so every engine gives the same table)."""
    pol, meta = resolve_policy(spec, seed=_item_seed(seed, index))
    t = episode_table(_env(kind, scen, meta, spec), pol, seed)
    t["policy"] = spec
    return t


def evaluate(
    policies: list[str],
    scenarios,
    out: str | Path,
    seed: int = 0,
    replays: int = 1,
    progress=None,
    force: bool = False,
    engine: str = "local",
    workers: int | None = None,
    source: str | None = None,
    split: str = "all",
) -> dict:
    """Evaluate ``policies`` (baseline names, shipped names, policy files or run folders) on a
    scenario set; write the output folder; returns ``{"summary": DataFrame, "out": Path, ...}``.
    ``source``: how config.json and the page name the set (default: where it was read; the demo
    names the set's final place, not the temporary folder it is built in). ``split``: the
    ``train`` or ``test`` scenarios of a generate folder (its manifest's split), or ``all``.
    The work is cut into (policy, chunk of :data:`CHUNK` scenarios) items run on ``engine``
    (:mod:`skysep.parallel`: local, process or ray) with identical results."""
    if isinstance(scenarios, (str, Path)):  # the output folder replaces --out as one unit: never the set
        src = Path(scenarios)
        folder = (src if src.is_dir() else src.parent).resolve()
        target = Path(out).resolve()
        if folder == target or target in folder.parents:
            raise InputError(
                f"--out {out}: is (or holds) the scenario set {scenarios}; the evaluation would replace it "
                "-- choose another --out"
            )
    try:
        scen, where = load_scenario_set(scenarios, split)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    if not scen:
        raise InputError(f"{where}: no scenarios")
    kind = scenario_kind(scen, where)
    if not policies:
        raise InputError(
            "evaluate: give at least one policy (none, random, mvp, maddpg-enroute, dgn-uav or a policy file)"
        )
    training = {}
    for spec in policies:  # validate every policy (and its env kind) before any work is sent out
        _, meta = resolve_policy(spec, seed=seed)
        if meta is not None:
            if meta["env"]["kind"] != kind:
                raise InputError(f"policy {spec!r} was trained on {meta['env']['kind']} scenarios, these are {kind}")
            stages = [*meta.get("curriculum", []), {"env": meta.get("env"), "metrics": meta.get("metrics", [])}]
            training[spec] = [(_stage_label(st, k, len(stages)), st.get("metrics", [])) for k, st in enumerate(stages)]
    chunks = [scen[k : k + CHUNK] for k in range(0, len(scen), CHUNK)]
    items = [(kind, chunk, spec, seed, ci) for spec in policies for ci, chunk in enumerate(chunks)]
    ex = executor(engine, workers)
    try:
        tables = map_ordered(ex, table_chunk, items, None if progress is None else (lambda k: progress(k, len(items))))
    finally:
        ex.shutdown()
    episodes = pd.concat(tables, ignore_index=True)
    summ = summary(episodes)
    out = Path(out)
    learned = [p for p in policies if p not in BASELINES]
    with atomic_dir(out, "evaluate", force) as tmp:
        write_table(episodes, tmp / "episodes.csv")
        write_table(summ, tmp / "summary.csv")
        imgs = figures(episodes, summ, training, tmp)
        reps = []
        for spec in (learned or policies)[: max(0, replays)]:
            sid = interesting(episodes, spec)
            for who in [spec, "none"] if "none" in policies and spec != "none" else [spec]:
                name = f"replay-{_slug(who)}-{_slug(sid)}.html"
                replay_page(kind, scen, who, sid, tmp / name, seed)
                reps.append((f"{who} on {sid}", name))
        write_scenarios(scen, tmp / "scenarios.jsonl")  # the run folder replays without its source
        config = {
            "policies": policies,
            "scenarios": "scenarios.jsonl",
            "source": source or str(where),
            "kind": kind,
            "seed": seed,
            "split": split,
            "n_scenarios": len(scen),
            "engine": engine,
            "chunk": CHUNK,
        }
        write_text(json.dumps(config, indent=1) + "\n", tmp / "config.json")
        write_page(
            tmp,
            f"skysep evaluation — {ENV_NAMES.get(kind, kind)}, {len(scen):,} scenarios"
            + (f" (the {split} split)" if split != "all" else ""),
            [("Summary", _display(summ))],
            imgs,
            reps,
            config,
        )
    return {"summary": summ, "out": out, "episodes": episodes, "replays": [r[1] for r in reps], "kind": kind}


def _stage_label(stage: dict, k: int, n: int) -> str:
    """A training stage as the figures name it: "stage 2 of 2, 4 agents" (the agents where known)."""
    env = stage.get("env") if isinstance(stage.get("env"), dict) else {}
    cfg = env.get("config") if isinstance(env.get("config"), dict) else {}
    agents = cfg.get("agents")
    who = f", {agents} agents" if isinstance(agents, int) and not isinstance(agents, bool) else ""
    return f"stage {k + 1} of {n}{who}" if n > 1 else (who[2:] or "")


def _display(summ: pd.DataFrame) -> pd.DataFrame:
    return fold_intervals(summ.dropna(axis=1, how="all"))


def _slug(s: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in Path(str(s)).name)[:60]


def _check_evaluate_config(cfg, run: Path) -> None:
    """One line when ``run/config.json`` is JSON but not an evaluate run's (a train run, a tampered file)."""
    where = f"{run}/config.json"
    if not isinstance(cfg, dict):
        raise InputError(f"{where}: not a `skysep evaluate` folder (a JSON {type(cfg).__name__}, expected an object)")
    want = {"scenarios": str, "policies": list, "kind": str}
    missing = [k for k, t in want.items() if not isinstance(cfg.get(k), t)]
    if missing:
        raise InputError(
            f"{where}: not a `skysep evaluate` folder (no valid {', '.join(missing)}"
            f"{'; it looks like a train run' if 'train' in cfg else ''})"
        )
    if not cfg["policies"] or not all(isinstance(p, str) for p in cfg["policies"]):
        raise InputError(f"{where}: 'policies' must be a non-empty list of policy names")
    if cfg["kind"] not in ("enroute_pair", "uav_compound"):
        raise InputError(f"{where}: unknown env kind {cfg['kind']!r}")
    seed = cfg.get("seed", 0)
    if not (isinstance(seed, int) and not isinstance(seed, bool) and 0 <= seed < 2**32):
        raise InputError(f"{where}: 'seed' must be an integer in [0, 2^32), got {seed!r}")
    sub = Path(cfg["scenarios"])
    if sub.is_absolute() or ".." in sub.parts:
        raise InputError(f"{where}: 'scenarios' must name a file inside the run folder, got {cfg['scenarios']!r}")


def replay_from_run(
    run: str | Path,
    episode: int | str,
    policy: str | None = None,
    out: str | Path | None = None,
    gif: str | Path | None = None,
) -> Path:
    """``skysep replay RUN --episode K``: re-simulate one episode of an evaluation folder for one
    of its policies (default: the first) and write its replay page. ``episode`` is a scenario id as
    in episodes.csv (``uav-008``) or a number K: the K-th scenario of the set, counted from 1 as
    the generated ids are (``uav-008`` is 8), so a page's name and its episode agree."""
    run = Path(run)
    try:
        cfg = json.loads((run / "config.json").read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(f"{run}/config.json: not a `skysep evaluate` folder ({type(exc).__name__}: {exc})") from None
    _check_evaluate_config(cfg, run)
    scen, where = load_scenario_set(run / cfg["scenarios"])
    ids = [s.id for s in scen]
    text = str(episode).strip()
    if text in ids:
        sid = text
    elif text.isdigit() and 1 <= int(text) <= len(scen):
        sid = ids[int(text) - 1]
    else:
        raise InputError(
            f"--episode {text!r}: expected a scenario id of {where} ({ids[0]} .. {ids[-1]}) or a number in "
            f"[1, {len(scen)}] (the K-th scenario, as in the ids)"
        )
    spec = policy or cfg["policies"][0]
    if spec not in cfg["policies"]:
        raise InputError(f"--policy {spec!r} is not one of the run's policies {cfg['policies']}")
    path = Path(out) if out is not None else run / f"replay-{_slug(spec)}-{_slug(sid)}.html"
    return replay_page(cfg["kind"], scen, spec, sid, path, int(cfg.get("seed", 0)), None if gif is None else Path(gif))
