"""``skysep train``: one run folder -- started, resumed exactly after a kill, or started from
another run's policy (curriculum).

The folder (:mod:`skysep.training` has the loop): ``config.json`` (the resolved configuration),
``metrics.csv`` (a row per segment), ``checkpoint.pt`` (written atomically every
``checkpoint_every`` env-steps: the learner's tensors, the replay, every generator state and the
metrics so far; read back weights-only), ``policy.pt`` (the greedy policy with its env) and
``summary.json``; TensorBoard scalars in ``tensorboard/`` when ``tensorboard`` is installed.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from skysep.agents import checkpoint
from skysep.errors import InputError
from skysep.files import write_table, write_text
from skysep.jobs.runfile import write_run_toml
from skysep.jobs.tracking import LoggingConfig, RunLogger, check_backends
from skysep.parallel import ActorGroup
from skysep.training import (
    RolloutWorker,
    TrainConfig,
    Trainer,
    evaluate_policy,
    jsonable,
    run_segment,
    run_segment_rollouts,
)


class Interrupted(Exception):
    """Training stopped by Ctrl-C; ``checkpoint_steps`` is the env-step (``unit``) of the last
    checkpoint on disk (None: none yet). ``algo`` ``distil``: a DAgger run (``skysep distil``)."""

    def __init__(self, out: Path, algo: str, env_steps: int, checkpoint_steps: int | None, unit: str = "env-step"):
        self.out, self.algo, self.env_steps, self.checkpoint_steps = out, algo, env_steps, checkpoint_steps
        self.unit = unit
        super().__init__(self.message())

    def message(self) -> str:
        command = "skysep distil" if self.algo == "distil" else f"skysep train {self.algo}"
        if self.checkpoint_steps is None:
            return (
                f"interrupted after {self.unit} {self.env_steps:,}, before the first checkpoint; nothing to resume "
                f"in {self.out} (start again with --force)"
            )
        return (
            f"interrupted after {self.unit} {self.env_steps:,}; the last checkpoint ({self.out / 'checkpoint.pt'}) "
            f"holds {self.unit} {self.checkpoint_steps:,}. Resume with: {command} --out {self.out} --resume"
        )


CHECKPOINT_EVERY_S = 120.0
"""Default wall-time interval of checkpoints besides ``checkpoint_every`` env-steps [s]."""


def train(
    cfg: TrainConfig,
    out: str | Path,
    resume: bool = False,
    init_from: str | Path | None = None,
    progress: bool = True,
    stop_after_segments: int | None = None,
    engine: str = "local",
    workers: int | None = None,
    force: bool = False,
    checkpoint_every_s: float | None = CHECKPOINT_EVERY_S,
    logging: LoggingConfig | None = None,
) -> dict:
    """Train (or continue) a run in ``out``; returns the summary. ``stop_after_segments`` stops
    early (tests of resumption). A checkpoint is written every ``cfg.checkpoint_every`` env-steps
    and also at the first metrics row after ``checkpoint_every_s`` seconds of wall time without
    one (None: by env-steps only), so an interrupt loses minutes, not the run; the checkpoints'
    timing changes no number of the run. ``engine``: where the rollout workers live (with
    ``rollout_workers`` >= 1; the run is the same on every engine). A new run refuses a non-empty
    ``out`` (someone's files would be overwritten) unless ``force``, which empties it first; a
    folder holding a run is continued with ``resume`` only. ``logging``: the backends (TensorBoard,
    W&B, MLflow) that also get every metrics row (:mod:`skysep.jobs.tracking`)."""
    logging = logging or LoggingConfig()
    check_backends(logging)
    check_new_run_folder(Path(out), resume, force)
    run = {  # the [run] table of the folder's run.toml
        "engine": engine,
        "workers": workers,
        "checkpoint_every_s": checkpoint_every_s or 0.0,  # 0: by env-steps only
        "init_from": None if init_from is None else str(Path(init_from).resolve()),
    }
    if engine != "local" and not cfg.rollout_workers:
        raise InputError(
            f"train: --engine {engine} needs rollout workers (--rollout-workers R): without them the "
            "env steps inside the learner's loop"
        )
    if cfg.rollout_workers:
        with ActorGroup(engine, RolloutWorker, [(cfg, k) for k in range(cfg.rollout_workers)], workers) as group:
            return _train(
                cfg, out, resume, init_from, progress, stop_after_segments, group, checkpoint_every_s, logging, run
            )
    return _train(cfg, out, resume, init_from, progress, stop_after_segments, None, checkpoint_every_s, logging, run)


def check_new_run_folder(out: Path, resume: bool, force: bool) -> None:
    """A new run starts only in an empty or new folder (``force``: emptied first); one holding a
    run (``checkpoint.pt``) only with ``resume``."""
    if resume or not out.is_dir() or not any(out.iterdir()):
        return
    if (out / "checkpoint.pt").exists():
        raise InputError(
            f"{out}: already holds a run (checkpoint.pt); continue it with --resume or choose another --out"
        )
    present = sorted(out.iterdir())
    if not force:
        names = ", ".join(p.name for p in present[:3]) + (", ..." if len(present) > 3 else "")
        raise InputError(
            f"{out}: a non-empty folder ({names}) that holds no run; choose another --out or pass --force "
            "(its content would be replaced)"
        )
    import shutil

    for p in present:
        shutil.rmtree(p) if p.is_dir() and not p.is_symlink() else p.unlink()


def _train(
    cfg: TrainConfig,
    out: str | Path,
    resume: bool,
    init_from,
    progress: bool,
    stop_after_segments,
    group,
    checkpoint_every_s: float | None = CHECKPOINT_EVERY_S,
    logging: LoggingConfig | None = None,
    run: dict | None = None,
) -> dict:
    with _progress(progress, cfg) as bar:
        return _train_run(
            cfg, Path(out), resume, init_from, bar, stop_after_segments, group, checkpoint_every_s, logging, run
        )


def _train_run(
    cfg: TrainConfig,
    out: Path,
    resume: bool,
    init_from,
    bar,
    stop_after_segments,
    group,
    checkpoint_every_s: float | None,
    logging: LoggingConfig | None = None,
    run: dict | None = None,
) -> dict:
    torch.set_num_threads(cfg.threads)
    ck_path = out / "checkpoint.pt"
    if resume and not ck_path.exists():
        raise InputError(f"{out}: nothing to resume (no checkpoint.pt)")
    if resume:
        saved = json.loads((out / "config.json").read_text(encoding="utf-8"))
        if saved["train"] != jsonable(asdict(cfg)):
            raise InputError(
                f"{out}/config.json: the run was started with another configuration; resume it with the same options"
            )
    if bar is not None:
        bar.update(
            description=f"train {cfg.algo}: generating {cfg.pool_size:,} scenarios, building the env and networks"
        )
    trainer = Trainer(cfg, num_envs=1 if group is not None else None)  # with workers, the scenarios are theirs
    rows: list[dict] = []
    segment, env_steps, episodes, updates = 0, 0, 0, 0
    if resume:
        tensors, meta = checkpoint.load(ck_path)
        trainer.agent.load_train_tensors(tensors, str(ck_path))
        trainer.buffer.load_state_dict(
            {k[len("buffer.") :]: v.numpy() for k, v in tensors.items() if k.startswith("buffer.")}, meta["buffer"]
        )
        trainer.agent.rng.bit_generator.state = meta["agent_rng"]
        torch.set_rng_state(tensors["torch_rng"])
        segment, env_steps, episodes, updates = meta["segment"], meta["env_steps"], meta["episodes"], meta["updates"]
        trainer.agent.updates = updates
        rows = meta["metrics"]
    else:
        out.mkdir(parents=True, exist_ok=True)
        if init_from is not None:
            _init_from(trainer, Path(init_from))
        write_text(
            json.dumps(
                {
                    "train": jsonable(asdict(cfg)),
                    "env": jsonable(asdict(trainer.env_config)),
                    "agent": jsonable(asdict(trainer.agent_config)),
                    "init_from": None if init_from is None else str(init_from),
                },
                indent=1,
            )
            + "\n",
            out / "config.json",
        )
        write_run_toml(out / "run.toml", cfg, run or {}, logging or LoggingConfig())  # what --config takes
    init_meta = _init_stages(out, init_from)
    logging = logging or LoggingConfig()
    logger = RunLogger(out, logging, json.loads((out / "config.json").read_text(encoding="utf-8")))
    n_segments = math.ceil(cfg.steps / cfg.log_every)
    if bar is not None:
        bar.update(completed=env_steps, total=cfg.steps, description=f"train {cfg.algo}")
    t_start = last_ck = time.perf_counter()
    steps_start = env_steps
    done_segments = 0
    ck_steps = env_steps if resume else None
    try:
        while segment < n_segments:
            seg = (
                run_segment(trainer, segment, env_steps, bar)
                if group is None
                else run_segment_rollouts(trainer, group, segment, env_steps, bar)
            )
            env_steps += seg.pop("env_steps")
            episodes += seg["episodes"]
            updates = trainer.agent.updates
            row = {
                "segment": segment,
                "env_steps": env_steps,
                "agent_steps": env_steps * trainer.n_agents,
                "episodes": episodes,
                "updates": updates,
                **seg,
            }
            segment += 1
            if segment % (cfg.eval_every // cfg.log_every) == 0 or segment == n_segments:
                row.update(evaluate_policy(trainer, trainer.agent.greedy(cfg.algo)))
            rows.append(jsonable(row))
            write_table(pd.DataFrame(rows), out / "metrics.csv")
            logger.log(row)
            due = checkpoint_every_s is not None and time.perf_counter() - last_ck >= checkpoint_every_s
            if due or segment % (cfg.checkpoint_every // cfg.log_every) == 0 or segment == n_segments:
                _save_checkpoint(trainer, ck_path, segment, env_steps, episodes, rows)
                last_ck, ck_steps = time.perf_counter(), env_steps
            if bar is not None:
                bar.update(completed=env_steps, note=_note(row))
            done_segments += 1
            if stop_after_segments is not None and done_segments >= stop_after_segments and segment < n_segments:
                return {"stopped_at_segment": segment}
    except KeyboardInterrupt:
        raise Interrupted(out, cfg.algo, env_steps, ck_steps) from None
    finally:
        logger.close()
    wall = time.perf_counter() - t_start
    policy_meta = trainer.policy_meta()
    last_eval = next((r for r in reversed(rows) if "eval_los" in r), {})
    summary = {
        "algo": cfg.algo,
        "env_steps": env_steps,
        "agent_steps": env_steps * trainer.n_agents,
        "episodes": episodes,
        "updates": trainer.agent.updates,
        "env_steps_this_session": env_steps - steps_start,
        "wall_s_this_session": round(wall, 1),
        "final_eval": {k: v for k, v in last_eval.items() if k.startswith("eval_")},
        "train_scenarios": len(trainer.train_scen),
        "test_scenarios": len(trainer.test_scen),
    }
    checkpoint.save(
        out / "policy.pt",
        trainer.agent.policy_tensors(),
        {
            **policy_meta,
            "summary": summary,
            "train_config": jsonable(asdict(cfg)),
            "metrics": rows,
            "curriculum": init_meta or [],
        },
    )
    write_text(json.dumps(summary, indent=1) + "\n", out / "summary.json")
    return summary


def _save_checkpoint(trainer: Trainer, path: Path, segment: int, env_steps: int, episodes: int, rows: list) -> None:
    arrays, bmeta = trainer.buffer.state_dict()
    tensors = {
        **trainer.agent.train_tensors(),
        **{f"buffer.{k}": torch.from_numpy(np.ascontiguousarray(v)) for k, v in arrays.items()},
        "torch_rng": torch.get_rng_state(),
    }
    meta = {
        "segment": segment,
        "env_steps": env_steps,
        "episodes": episodes,
        "updates": trainer.agent.updates,
        "buffer": bmeta,
        "agent_rng": trainer.agent.rng.bit_generator.state,
        "metrics": rows,
        **trainer.policy_meta(),
    }
    checkpoint.save(path, tensors, jsonable(meta))


def _init_stages(out: Path, init_from) -> list:
    """The earlier curriculum stages of a run (their training metrics), for its policy file."""
    src = init_from
    if src is None:  # resumed: the run's own config names its init
        src = json.loads((out / "config.json").read_text(encoding="utf-8")).get("init_from")
    if src is None:
        return []
    path = Path(src) / "policy.pt" if Path(src).is_dir() else Path(src)
    _, meta = checkpoint.load(path)
    return list(meta.get("curriculum", [])) + [
        {"policy": str(src), "env": meta.get("env"), "metrics": meta.get("metrics", [])}
    ]


def _init_from(trainer: Trainer, run: Path) -> None:
    """Curriculum: start from another run's policy weights (same observation size)."""
    path = run / "policy.pt" if run.is_dir() else run
    tensors, meta = checkpoint.load(path)
    if meta.get("kind") != trainer.agent.kind:
        raise InputError(f"{path}: a {meta.get('kind')!r} policy cannot initialise a {trainer.agent.kind!r} run")
    trainer.agent.init_from(tensors, str(path))


def _note(row: dict) -> str:
    """The progress line's figures: the last segment's return, LoS per episode and env-steps/s."""
    ev = f" | eval LoS/ep {row['eval_los']:.2f} solved {100 * row['eval_solved']:.0f}%" if "eval_los" in row else ""
    return f"return {row['return']:.2f} LoS/ep {row['los']:.2f} {row['env_steps_per_s']:,.0f} env-steps/s{ev}"


def _progress(enabled: bool, cfg: TrainConfig):
    """The run's progress (a bar on a terminal, plain lines elsewhere), or a context of None."""
    import contextlib

    from skysep.progress import Progress

    return Progress(f"train {cfg.algo}", total=cfg.steps) if enabled else contextlib.nullcontext()
