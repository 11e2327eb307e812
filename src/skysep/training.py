"""Training: couples a batched env and a learner -- the loop, metrics, evaluation, checkpoints,
curriculum (``skysep train maddpg|dgn``).

A run is a folder:

* ``config.json``: the resolved configuration (algorithm, env, learner, schedule, seed);
* ``metrics.csv``: one row per ``log_every`` env-steps (training episodes' return, LoS and NMAC
  per episode, share solved, env-steps/s, updates/s, losses, ε or σ) and, every ``eval_every``,
  the greedy policy on the held-out test split (``eval_*`` columns); TensorBoard scalars too
  when ``tensorboard`` is installed;
* ``checkpoint.pt``: written atomically every ``checkpoint_every`` env-steps -- networks,
  targets, optimiser moments, the replay buffer, every generator state and the metrics so far --
  read back with ``torch.load(weights_only=True)``;
* ``policy.pt``: the final greedy policy with its env configuration (what ``skysep evaluate`` and
  ``--init-from`` read), and ``summary.json``.

Time is cut into segments of ``log_every`` env-steps; every segment starts with a reset of the
batched env seeded from (seed, segment), so a run killed at any moment and resumed with
``resume=True`` replays from its last checkpoint exactly what the uninterrupted run did: the same
seed gives the same run on CPU (same thread count). An env-step is one decision of one scenario
(B per batched step); agent-steps are env-steps x N.

Scenarios: ``pool_size`` scenarios generated with ``scenario_seed`` (Algorithm 1 pairs or
Algorithm 2 compound conflicts), split 80/20 (whole base scenarios for Algorithm 1); training
plays the train split, evaluation the test split in order.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from skysep.agents import checkpoint
from skysep.agents.buffers import ReplayBuffer
from skysep.agents.dgn import DGN, DgnConfig, DgnPolicy
from skysep.agents.maddpg import MADDPG, MaddpgConfig, MaddpgPolicy
from skysep.errors import InputError
from skysep.files import write_table, write_text


DEFAULT_STEPS = {"maddpg": 400_000, "dgn": 100_000}


@dataclass(frozen=True)
class TrainConfig:
    """What to train and how long (documented defaults)."""

    algo: str = "dgn"
    """``maddpg`` (en-route pair env) or ``dgn`` (multi-UAV env)."""
    steps: int = 0
    """Env-steps (scenario decisions) to train for; 0 = the algorithm's default (the shipped
    policies' runs: maddpg 400,000, dgn 100,000 per curriculum stage)."""
    seed: int = 0
    """Seeds the networks, exploration, replay sampling and episode draws."""
    agents: int = 3
    """UAVs per scenario (``dgn``; the en-route env has 2)."""
    obs: str = ""
    """Observation variant of the env; empty = the algorithm's default (``rich`` for both)."""
    num_envs: int = 32
    """Scenarios stepped at once."""
    pool_size: int = 2000
    """Scenarios generated for training and held-out evaluation."""
    scenario_seed: int = 0
    """Seed of the generated scenarios."""
    cpa_side: str = "fixed"
    """``dgn``: Algorithm 2's intruders on CRECONF's side (``fixed``, the report's) or either side
    at random (``random``; :attr:`skysep.scenarios.uav.UavConfig.cpa_side`; the observation then
    holds each neighbour's CPA side, ``UavCompoundConfig.cpa_side_feature``, unless overridden)."""
    test_fraction: float = 0.2
    """Held-out share of the scenarios (evaluation)."""
    eval_scenarios: int = 400
    """Held-out scenarios played at each evaluation (at most the test split)."""
    log_every: int = 4_000
    """Env-steps per metrics row (and per segment)."""
    eval_every: int = 20_000
    """Env-steps between evaluations on the test split."""
    checkpoint_every: int = 20_000
    """Env-steps between checkpoints (a multiple of ``log_every``)."""
    threads: int = 1
    """torch threads (1: two cores are better used by the env and the learner apart)."""
    rollout_workers: int = 0
    """0: the env steps inside the learner's loop. R >= 1: R rollout workers (actors) each step
    ``num_envs / R`` scenarios with the latest weights, ``rollout_steps`` batched steps at a time,
    the learner on the driver (``skysep train --engine local|process|ray``: the same run on each)."""
    rollout_steps: int = 25
    """Batched steps a rollout worker makes per round; its weights are one round old (it collects
    round r + 1 while the learner trains on round r)."""
    env_overrides: dict = field(default_factory=dict)
    """Env config fields to override (e.g. reward weights)."""
    agent_overrides: dict = field(default_factory=dict)
    """Learner config fields to override (e.g. lr)."""

    def __post_init__(self) -> None:
        if self.algo not in ("maddpg", "dgn"):
            raise InputError(f"train: algorithm must be 'maddpg' or 'dgn', got {self.algo!r}")
        if self.steps == 0:
            object.__setattr__(self, "steps", DEFAULT_STEPS[self.algo])
        for name in ("steps", "num_envs", "pool_size", "eval_scenarios", "log_every", "eval_every", "checkpoint_every",
                     "threads", "rollout_steps"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise InputError(f"train: {name} must be an integer >= 1, got {v!r}")
        if self.checkpoint_every % self.log_every or self.eval_every % self.log_every:
            raise InputError(f"train: checkpoint_every ({self.checkpoint_every}) and eval_every ({self.eval_every}) "
                             f"must be multiples of log_every ({self.log_every})")
        if not (isinstance(self.agents, int) and 2 <= self.agents <= 64):
            raise InputError(f"train: agents must be an integer in [2, 64], got {self.agents!r}")
        if not (isinstance(self.rollout_workers, int) and self.rollout_workers >= 0):
            raise InputError(f"train: rollout_workers must be an integer >= 0, got {self.rollout_workers!r}")
        if self.rollout_workers and self.num_envs % self.rollout_workers:
            raise InputError(f"train: num_envs ({self.num_envs}) must be a multiple of rollout_workers "
                             f"({self.rollout_workers}): each worker steps the same share")
        from skysep.scenarios.uav import CPA_SIDES

        if self.cpa_side not in CPA_SIDES or (self.cpa_side != "fixed" and self.algo != "dgn"):
            raise InputError(f"train: cpa_side must be 'fixed' or 'random' (random: dgn only), got {self.cpa_side!r} "
                             f"for {self.algo}")
        if not 0 < self.test_fraction < 1:
            raise InputError(f"train: test_fraction must be in (0, 1), got {self.test_fraction!r}")
        known = {f.name for f in fields(MaddpgConfig if self.algo == "maddpg" else DgnConfig)}
        unknown = sorted(set(self.agent_overrides) - known)
        if unknown:
            raise InputError(f"train: {unknown[0]!r} is not an option of {self.algo} (options: {', '.join(sorted(known))})")
        try:  # the values, checked by the learner's own config
            (MaddpgConfig if self.algo == "maddpg" else DgnConfig)(**_tuples(self.agent_overrides))
        except (TypeError, ValueError) as exc:
            raise InputError(f"train: {self.algo} options {self.agent_overrides}: {exc}") from None


# -- the two algorithms behind one small interface --------------------------------------------------
def _split_scenarios(scen: list, test_fraction: float, seed: int) -> tuple[list, list]:
    from skysep.scenarios.enroute import split

    train_ids, test_ids = split(scen, test_fraction, seed=seed)
    tr, te = set(train_ids), set(test_ids)
    return [s for s in scen if s.id in tr], [s for s in scen if s.id in te]


class _Setup:
    """Env factory, learner, replay and the acting/storing rules of one algorithm."""

    def __init__(self, cfg: TrainConfig, num_envs: int | None = None, buffer: bool = True):
        self.cfg = cfg
        rng_seed = cfg.scenario_seed
        if cfg.algo == "maddpg":
            from skysep.envs.enroute_pair import EnroutePairConfig, EnroutePairVec, generated_scenarios

            self.env_config = EnroutePairConfig(**{"obs": cfg.obs or "rich", **cfg.env_overrides})
            scen = list(generated_scenarios(cfg.pool_size, rng_seed, self.env_config.rpz_nm, self.env_config.hpz_ft))
            self.env_cls = EnroutePairVec
            self.agent_config = MaddpgConfig(**_tuples(cfg.agent_overrides))
            n_agents = 2
        else:
            from skysep.envs.uav_compound import UavCompoundConfig, UavCompoundVec
            from skysep.scenarios.uav import UavConfig, generate_uav

            self.env_config = UavCompoundConfig(**{"agents": cfg.agents, "obs": cfg.obs or "rich",
                                                   "cpa_side": cfg.cpa_side,
                                                   "cpa_side_feature": cfg.cpa_side == "random", **cfg.env_overrides})
            scen = generate_uav(cfg.pool_size, UavConfig(agents=cfg.agents, rpz_m=self.env_config.minima.horizontal_m,
                                                          lookahead_s=self.env_config.minima.lookahead_s,
                                                          cpa_side=self.env_config.cpa_side), seed=rng_seed)
            self.env_cls = UavCompoundVec
            self.agent_config = DgnConfig(**_tuples(cfg.agent_overrides))
            n_agents = cfg.agents
        self.train_scen, self.test_scen = _split_scenarios(scen, cfg.test_fraction, rng_seed)
        self.test_scen = self.test_scen[: cfg.eval_scenarios]
        self.vec = self.env_cls(num_envs or cfg.num_envs, self.env_config, scenarios=self.train_scen)
        self.n_agents = n_agents
        obs_dim = self.env_config.obs_dim
        if cfg.algo == "maddpg":
            self.agent = MADDPG(n_agents, obs_dim, 3, self.agent_config, seed=cfg.seed)
            spec = {"obs": ((n_agents, obs_dim), "float32"), "act": ((n_agents, 3), "float32"),
                    "rew": ((n_agents,), "float32"), "next_obs": ((n_agents, obs_dim), "float32"), "done": ((), "float32")}
        else:
            self.agent = DGN(obs_dim, self.env_config.n_actions, self.agent_config, seed=cfg.seed)
            spec = {"obs": ((n_agents, obs_dim), "float32"), "act": ((n_agents,), "int64"),
                    "rew": ((n_agents,), "float32"), "next_obs": ((n_agents, obs_dim), "float32"),
                    "adj": ((n_agents, n_agents), "float32"), "done": ((), "float32")}
        self.buffer = ReplayBuffer(self.agent_config.buffer_size, spec, seed=cfg.seed + 1) if buffer else None

    def exploration(self, agent_steps: int) -> float:
        if self.cfg.algo == "maddpg":
            return self.agent.noise_sigma(agent_steps)
        return self.agent.epsilon(agent_steps)

    def act(self, obs, info, agent_steps: int):
        x = self.exploration(agent_steps)
        if self.cfg.algo == "maddpg":
            return self.agent.act(obs, sigma=x)
        return self.agent.act(obs, info["adjacency"], epsilon=x)

    def step(self, obs, info, agent_steps: int):
        """One batched step with exploration: (the replay transition, next obs, next info, the
        finished episodes' stats or None). The classic loop and the rollout workers share it."""
        act = self.act(obs, info, agent_steps)
        obs2, rew, term, trunc, info2 = self.vec.step(act)
        done = term | trunc
        next_obs = np.where(done[:, None, None], info2["final_obs"], obs2) if done.any() else obs2
        tr = {"obs": obs, "act": act, "rew": rew, "next_obs": next_obs, "done": term.astype(np.float32)}
        if self.cfg.algo == "dgn":
            tr["adj"] = info["adjacency"]
        return tr, obs2, info2, (_episode_stats(info2, term, done) if done.any() else None)

    def load_acting_weights(self, tensors: dict, where: str) -> None:
        """The acting network's weights (what :meth:`policy_tensors` of the learner gives)."""
        if self.cfg.algo == "maddpg":
            checkpoint.load_module_state(self.agent.actors, tensors, "actors.", where)
        else:
            checkpoint.load_module_state(self.agent.net, tensors, "net.", where)

    def greedy(self):
        if self.cfg.algo == "maddpg":
            return MaddpgPolicy(self.agent.actors, "maddpg")
        return DgnPolicy(self.agent.net, "dgn")

    def policy_meta(self) -> dict:
        return {**self.agent.meta(), "env": {"kind": "enroute_pair" if self.cfg.algo == "maddpg" else "uav_compound",
                                             "config": _jsonable(asdict(self.env_config))}}


def _tuples(d: dict) -> dict:
    return {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}


def _jsonable(x):
    return json.loads(json.dumps(x, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)))


def _segment_seed(seed: int, segment: int, *more: int) -> int:
    return int(np.random.SeedSequence([seed, segment, *more]).generate_state(1)[0])


def _episode_stats(info2: dict, term: np.ndarray, done: np.ndarray) -> dict[str, list]:
    """The finished episodes' return, LoS and NMAC pairs, solved flag and decisions."""
    solved = info2["solved"][done] if "solved" in info2 else (term[done] & (_episode_pairs(info2, "los", done) == 0))
    return {"return": info2["episode_return"][done].sum(axis=1).tolist(),
            "los": _episode_pairs(info2, "los", done).tolist(), "nmac": _episode_pairs(info2, "nmac", done).tolist(),
            "solved": np.asarray(solved, float).tolist(), "decisions": info2["decisions"][done].tolist()}


class RolloutWorker:
    """One rollout worker of a run (:attr:`TrainConfig.rollout_workers`): ``num_envs / R``
    training scenarios, a copy of the acting network, its own episode draws and exploration
    stream per segment -- (seed, segment, worker), never where it runs."""

    def __init__(self, cfg: TrainConfig, index: int):
        torch.set_num_threads(1)
        self.cfg, self.index = cfg, index
        self.setup = _Setup(cfg, num_envs=cfg.num_envs // cfg.rollout_workers, buffer=False)
        self.obs = self.info = None

    def start_segment(self, segment: int) -> None:
        self.obs, self.info = self.setup.vec.reset(_segment_seed(self.cfg.seed, segment, self.index))
        self.setup.agent.rng = np.random.default_rng([self.cfg.seed, segment, self.index])

    def collect(self, tensors: dict, env_steps0: int, n_steps: int) -> dict:
        """``n_steps`` batched steps with ``tensors`` (the acting network's weights); the run's
        env-steps before them, ``env_steps0``, set the exploration."""
        s = self.setup
        s.load_acting_weights(tensors, "rollout weights")
        steps: list[dict] = []
        stats: dict[str, list] = {}
        for t in range(n_steps):  # batched steps, each vectorised over this worker's scenarios
            tr, self.obs, self.info, ep = s.step(self.obs, self.info, (env_steps0 + t * self.cfg.num_envs) * s.n_agents)
            steps.append(tr)
            for k, v in (ep or {}).items():
                stats.setdefault(k, []).extend(v)
        return {"steps": {k: np.stack([tr[k] for tr in steps]) for k in steps[0]}, "stats": stats}


# -- evaluation of the greedy policy ---------------------------------------------------------------
def evaluate_policy(setup: _Setup, policy) -> dict[str, float]:
    """The greedy policy on the held-out scenarios (each once, in order): per-episode means."""
    from skysep.evaluation import rollout_policy

    vec = setup.env_cls(len(setup.test_scen), setup.env_config, scenarios=setup.test_scen, auto_reset=False,
                        sequential=True)
    ep = rollout_policy(vec, policy, seed=0)
    return {"eval_los": float(ep["los"].mean()), "eval_nmac": float(ep["nmac"].mean()),
            "eval_solved": float(ep["solved"].mean()), "eval_return": float(ep["return"].mean()),
            "eval_decisions": float(ep["decisions"].mean())}


# -- the loop ---------------------------------------------------------------------------------------
def train(cfg: TrainConfig, out: str | Path, resume: bool = False, init_from: str | Path | None = None,
          progress: bool = True, stop_after_segments: int | None = None, engine: str = "local",
          workers: int | None = None) -> dict:
    """Train (or continue) a run in ``out``; returns the summary. ``stop_after_segments`` stops
    early (tests of resumption). ``engine``: where the rollout workers live (with
    ``rollout_workers`` >= 1; the run is the same on every engine)."""
    if engine != "local" and not cfg.rollout_workers:
        raise InputError(f"train: --engine {engine} needs rollout workers (--rollout-workers R): without them the "
                         "env steps inside the learner's loop")
    if cfg.rollout_workers:
        from skysep.parallel import ActorGroup

        with ActorGroup(engine, RolloutWorker, [(cfg, k) for k in range(cfg.rollout_workers)], workers) as group:
            return _train(cfg, out, resume, init_from, progress, stop_after_segments, group)
    return _train(cfg, out, resume, init_from, progress, stop_after_segments, None)


def _train(cfg: TrainConfig, out: str | Path, resume: bool, init_from, progress: bool, stop_after_segments, group) -> dict:
    out = Path(out)
    torch.set_num_threads(cfg.threads)
    ck_path = out / "checkpoint.pt"
    if ck_path.exists() and not resume:
        raise InputError(f"{out}: already holds a run (checkpoint.pt); continue it with --resume or choose another --out")
    if resume and not ck_path.exists():
        raise InputError(f"{out}: nothing to resume (no checkpoint.pt)")
    if resume:
        saved = json.loads((out / "config.json").read_text(encoding="utf-8"))
        if saved["train"] != _jsonable(asdict(cfg)):
            raise InputError(f"{out}/config.json: the run was started with another configuration; resume it with the same options")
    setup = _Setup(cfg, num_envs=1 if group is not None else None)  # with workers, the scenarios are theirs
    rows: list[dict] = []
    segment, env_steps, episodes, updates = 0, 0, 0, 0
    if resume:
        tensors, meta = checkpoint.load(ck_path)
        setup.agent.load_train_tensors(tensors, str(ck_path))
        setup.buffer.load_state_dict({k[len("buffer."):]: v.numpy() for k, v in tensors.items() if k.startswith("buffer.")},
                                     meta["buffer"])
        setup.agent.rng.bit_generator.state = meta["agent_rng"]
        torch.set_rng_state(tensors["torch_rng"])
        segment, env_steps, episodes, updates = meta["segment"], meta["env_steps"], meta["episodes"], meta["updates"]
        setup.agent.updates = updates
        rows = meta["metrics"]
    else:
        out.mkdir(parents=True, exist_ok=True)
        if init_from is not None:
            _init_from(setup, Path(init_from))
        write_text(json.dumps({"train": _jsonable(asdict(cfg)), "env": _jsonable(asdict(setup.env_config)),
                               "agent": _jsonable(asdict(setup.agent_config)),
                               "init_from": None if init_from is None else str(init_from)}, indent=1) + "\n",
                   out / "config.json")
    init_meta = _init_stages(out, init_from)
    writer = _tensorboard(out)
    n_segments = math.ceil(cfg.steps / cfg.log_every)
    bar = _progress(progress, cfg, env_steps)
    t_start = time.perf_counter()
    done_segments = 0
    while segment < n_segments:
        seg = (_run_segment(setup, segment, env_steps, bar) if group is None else
               _run_segment_rollouts(setup, group, segment, env_steps, bar))
        env_steps += seg.pop("env_steps")
        episodes += seg["episodes"]
        updates = setup.agent.updates
        row = {"segment": segment, "env_steps": env_steps, "agent_steps": env_steps * setup.n_agents,
               "episodes": episodes, "updates": updates, **seg}
        segment += 1
        if segment % (cfg.eval_every // cfg.log_every) == 0 or segment == n_segments:
            row.update(evaluate_policy(setup, setup.greedy()))
        rows.append(_jsonable(row))
        write_table(pd.DataFrame(rows), out / "metrics.csv")
        if writer is not None:
            for k, v in row.items():
                if isinstance(v, (int, float)) and k not in ("segment",):
                    writer.add_scalar(k, v, env_steps)
        if segment % (cfg.checkpoint_every // cfg.log_every) == 0 or segment == n_segments:
            _save_checkpoint(setup, ck_path, segment, env_steps, episodes, rows)
        if bar is not None:
            bar.note(row)
        done_segments += 1
        if stop_after_segments is not None and done_segments >= stop_after_segments and segment < n_segments:
            if bar is not None:
                bar.close()
            return {"stopped_at_segment": segment}
    if bar is not None:
        bar.close()
    wall = time.perf_counter() - t_start
    policy_meta = setup.policy_meta()
    last_eval = next((r for r in reversed(rows) if "eval_los" in r), {})
    summary = {"algo": cfg.algo, "env_steps": env_steps, "agent_steps": env_steps * setup.n_agents, "episodes": episodes,
               "updates": setup.agent.updates, "wall_s_this_session": round(wall, 1),
               "final_eval": {k: v for k, v in last_eval.items() if k.startswith("eval_")},
               "train_scenarios": len(setup.train_scen), "test_scenarios": len(setup.test_scen)}
    checkpoint.save(out / "policy.pt", setup.agent.policy_tensors(),
                    {**policy_meta, "summary": summary, "train_config": _jsonable(asdict(cfg)), "metrics": rows,
                     "curriculum": init_meta or []})
    write_text(json.dumps(summary, indent=1) + "\n", out / "summary.json")
    return summary


def _run_segment(setup: _Setup, segment: int, env_steps0: int, bar) -> dict:
    """``log_every`` env-steps from a fresh seeded reset; returns the segment's numbers."""
    cfg = setup.cfg
    obs, info = setup.vec.reset(_segment_seed(cfg.seed, segment))
    n_steps = math.ceil(cfg.log_every / cfg.num_envs)
    stats = {k: [] for k in _STATS}
    losses: dict[str, list[float]] = {}
    t0 = time.perf_counter()
    t_env = t_learn = 0.0
    env_steps = 0
    for _ in range(n_steps):  # batched env steps; each is vectorised over the scenarios
        a_steps = (env_steps0 + env_steps) * setup.n_agents
        ta = time.perf_counter()
        tr, obs, info, ep = setup.step(obs, info, a_steps)
        setup.buffer.add(**tr)
        env_steps += cfg.num_envs
        for k, v in (ep or {}).items():
            stats[k].extend(v)
        tb = time.perf_counter()
        t_env += tb - ta
        _learn(setup, losses)
        t_learn += time.perf_counter() - tb
        if bar is not None:
            bar.advance(cfg.num_envs)
    return _segment_row(setup, env_steps0, env_steps, stats, losses, t_env, t_learn, time.perf_counter() - t0)


def _learn(setup: _Setup, losses: dict) -> None:
    """The learner's updates after one batched step (once the buffer holds ``learning_starts``)."""
    if len(setup.buffer) >= setup.agent_config.learning_starts:
        for _ in range(setup.agent_config.updates_per_step):
            for k, v in setup.agent.update(setup.buffer.sample(setup.agent_config.batch_size)).items():
                losses.setdefault(k, []).append(v)


def _segment_row(setup, env_steps0, env_steps, stats, losses, t_env, t_learn, wall) -> dict:
    mean = lambda x: float(np.mean(x)) if len(x) else float("nan")  # noqa: E731
    return {"env_steps": env_steps, "episodes": len(stats["return"]), **{k: mean(stats[k]) for k in _STATS},
            "exploration": setup.exploration((env_steps0 + env_steps) * setup.n_agents),
            "env_steps_per_s": env_steps / max(t_env, 1e-9), "updates_per_s": (len(next(iter(losses.values()), [])) /
                                                                               max(t_learn, 1e-9)),
            "wall_s": wall, **{k: mean(v) for k, v in losses.items()}}


_STATS = ("return", "los", "nmac", "solved", "decisions")


def _run_segment_rollouts(setup: _Setup, group, segment: int, env_steps0: int, bar) -> dict:
    """A segment with rollout workers: round r + 1 is collected with the weights after round r - 1
    while the learner stores and trains on round r (on ``local`` the same order, one at a time)."""
    cfg = setup.cfg
    n_steps = math.ceil(cfg.log_every / cfg.num_envs)
    rounds = [min(cfg.rollout_steps, n_steps - k) for k in range(0, n_steps, cfg.rollout_steps)]
    for f in group.call_all("start_segment", [(segment,)] * cfg.rollout_workers):
        f.result()
    stats = {k: [] for k in _STATS}
    losses: dict[str, list[float]] = {}
    t0 = time.perf_counter()
    t_env = t_learn = 0.0

    def submit(n, done_steps):
        tensors = {k: v.detach().clone() for k, v in setup.agent.policy_tensors().items()}  # a snapshot
        return group.call_all("collect", [(tensors, env_steps0 + done_steps, n)] * cfg.rollout_workers)

    pending, done_steps = submit(rounds[0], 0), 0
    for r, n in enumerate(rounds):
        ta = time.perf_counter()
        results = [f.result() for f in pending]
        t_env += time.perf_counter() - ta
        if r + 1 < len(rounds):
            pending = submit(rounds[r + 1], done_steps + n * cfg.num_envs)
        tb = time.perf_counter()
        for t in range(n):  # batched steps in order, each worker's share in worker order
            for res in results:
                setup.buffer.add(**{k: v[t] for k, v in res["steps"].items()})
            _learn(setup, losses)
            if bar is not None:
                bar.advance(cfg.num_envs)
        for res in results:
            for k, v in res["stats"].items():
                stats[k].extend(v)
        t_learn += time.perf_counter() - tb
        done_steps += n * cfg.num_envs
    return _segment_row(setup, env_steps0, done_steps, stats, losses, t_env, t_learn, time.perf_counter() - t0)


def _episode_pairs(info: dict, what: str, done: np.ndarray) -> np.ndarray:
    """Per finished episode, pair events (each pair once) of ``los`` or ``nmac``."""
    key = f"episode_{what}_pairs"
    if key in info:
        return info[key][done]
    return info[f"episode_{what}"][done].sum(axis=1) / 2  # all aircraft are agents: each pair twice


def _save_checkpoint(setup: _Setup, path: Path, segment: int, env_steps: int, episodes: int, rows: list) -> None:
    arrays, bmeta = setup.buffer.state_dict()
    tensors = {**setup.agent.train_tensors(), **{f"buffer.{k}": torch.from_numpy(np.ascontiguousarray(v))
                                                  for k, v in arrays.items()},
               "torch_rng": torch.get_rng_state()}
    meta = {"segment": segment, "env_steps": env_steps, "episodes": episodes, "updates": setup.agent.updates,
            "buffer": bmeta, "agent_rng": setup.agent.rng.bit_generator.state, "metrics": rows,
            **setup.policy_meta()}
    checkpoint.save(path, tensors, _jsonable(meta))


def _init_stages(out: Path, init_from) -> list:
    """The earlier curriculum stages of a run (their training metrics), for its policy file."""
    src = init_from
    if src is None:  # resumed: the run's own config names its init
        src = json.loads((out / "config.json").read_text(encoding="utf-8")).get("init_from")
    if src is None:
        return []
    path = Path(src) / "policy.pt" if Path(src).is_dir() else Path(src)
    _, meta = checkpoint.load(path)
    return list(meta.get("curriculum", [])) + [{"policy": str(src), "env": meta.get("env"), "metrics": meta.get("metrics", [])}]


def _init_from(setup: _Setup, run: Path) -> None:
    """Curriculum: start from another run's policy weights (same observation size)."""
    path = run / "policy.pt" if run.is_dir() else run
    tensors, meta = checkpoint.load(path)
    if meta.get("kind") != setup.agent.kind:
        raise InputError(f"{path}: a {meta.get('kind')!r} policy cannot initialise a {setup.agent.kind!r} run")
    if setup.cfg.algo == "dgn":
        setup.agent.load_train_tensors(tensors, str(path), optimizer=False)
    else:
        setup.load_acting_weights(tensors, str(path))
        setup.agent.target_actors.load_state_dict(setup.agent.actors.state_dict())


def _tensorboard(out: Path):
    try:
        from torch.utils.tensorboard import SummaryWriter  # needs the optional tensorboard package
    except Exception:
        return None
    return SummaryWriter(str(out / "tensorboard"))


class _Bar:
    """A rich progress bar with the last segment's return, LoS per episode and env-steps/s."""

    def __init__(self, total: int, done: int):
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        self.p = Progress(TextColumn("train"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                          TextColumn("{task.fields[note]}"))
        self.p.start()
        self.task = self.p.add_task("train", total=total, completed=done, note="")

    def advance(self, n: int) -> None:
        self.p.advance(self.task, n)

    def note(self, row: dict) -> None:
        ev = f" | eval LoS/ep {row['eval_los']:.2f} solved {100 * row['eval_solved']:.0f}%" if "eval_los" in row else ""
        self.p.update(self.task, note=f"return {row['return']:.2f} LoS/ep {row['los']:.2f} "
                                      f"{row['env_steps_per_s']:,.0f} env-steps/s{ev}")

    def close(self) -> None:
        self.p.stop()


def _progress(enabled: bool, cfg: TrainConfig, done: int):
    return _Bar(cfg.steps, done) if enabled else None
