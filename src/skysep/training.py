"""Training: couples any batched env and any :class:`~skysep.agents.learner.Learner` -- the
collection loop (classic or with rollout workers), the replay, updates, metrics per segment and
evaluation on the held-out split. The run folder (config, checkpoints, resumption, curriculum,
policy file) is :mod:`skysep.jobs.train`'s (``skysep train maddpg|dgn``).

A run is a folder:

* ``config.json``: the resolved configuration (algorithm, env, learner, schedule, seed);
* ``run.toml``: the resolved options as a file ``skysep train ALGO --config run.toml`` takes
  (:mod:`skysep.jobs.runfile`);
* ``metrics.csv``: one row per ``log_every`` env-steps (training episodes' return, LoS and NMAC
  per episode, share solved, env-steps/s, updates/s, losses, ε or σ) and, every ``eval_every``,
  the greedy policy on the held-out test split (``eval_*`` columns); with ``--log tensorboard``
  (``wandb``, ``mlflow``) every row also goes there (:mod:`skysep.jobs.tracking`);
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
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np
import torch

from skysep.agents.algorithms import ALGORITHMS
from skysep.agents.buffers import ReplayBuffer
from skysep.agents.learner import AgentSpaces, Learner
from skysep.envs.registry import ENVS
from skysep.errors import InputError
from skysep.evaluation.rollout import rollout_policy
from skysep.scenarios.enroute import split
from skysep.scenarios.uav import CPA_SIDES


@dataclass(frozen=True)
class TrainConfig:
    """What to train and how long (documented defaults)."""

    algo: str = "dgn"
    """An algorithm of :data:`~skysep.agents.algorithms.ALGORITHMS`: ``maddpg`` (en-route pair env)
    or ``dgn`` (multi-UAV env)."""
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
    scenarios: tuple = ()
    """Scenario sets (``skysep generate`` folders) mixed into the pool: each one's train split
    trains beside the generated scenarios, its test split is held out beside theirs (recorded
    traffic's pairs, ``generate enroute --traffic``)."""
    env_overrides: dict = field(default_factory=dict)
    """Env config fields to override (e.g. reward weights)."""
    agent_overrides: dict = field(default_factory=dict)
    """Learner config fields to override (e.g. lr)."""

    def __post_init__(self) -> None:
        if self.algo not in ALGORITHMS:
            raise InputError(f"train: algorithm must be one of {', '.join(map(repr, ALGORITHMS))}, got {self.algo!r}")
        alg, env = ALGORITHMS[self.algo], ENVS[ALGORITHMS[self.algo].env]
        if self.steps == 0:
            object.__setattr__(self, "steps", alg.default_steps)
        for name in (
            "steps",
            "num_envs",
            "pool_size",
            "eval_scenarios",
            "log_every",
            "eval_every",
            "checkpoint_every",
            "threads",
            "rollout_steps",
        ):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise InputError(f"train: {name} must be an integer >= 1, got {v!r}")
        if self.checkpoint_every % self.log_every or self.eval_every % self.log_every:
            raise InputError(
                f"train: checkpoint_every ({self.checkpoint_every}) and eval_every ({self.eval_every}) "
                f"must be multiples of log_every ({self.log_every})"
            )
        if not (isinstance(self.agents, int) and 2 <= self.agents <= 64):
            raise InputError(f"train: agents must be an integer in [2, 64], got {self.agents!r}")
        if not (isinstance(self.rollout_workers, int) and self.rollout_workers >= 0):
            raise InputError(f"train: rollout_workers must be an integer >= 0, got {self.rollout_workers!r}")
        if self.rollout_workers and self.num_envs % self.rollout_workers:
            raise InputError(
                f"train: num_envs ({self.num_envs}) must be a multiple of rollout_workers "
                f"({self.rollout_workers}): each worker steps the same share"
            )
        if self.cpa_side not in CPA_SIDES or (self.cpa_side != "fixed" and "cpa_side" not in env.options):
            raise InputError(
                f"train: cpa_side must be 'fixed' or 'random' (random: dgn only), got {self.cpa_side!r} for {self.algo}"
            )
        if not 0 < self.test_fraction < 1:
            raise InputError(f"train: test_fraction must be in (0, 1), got {self.test_fraction!r}")
        if not (isinstance(self.scenarios, (tuple, list)) and all(isinstance(p, str) for p in self.scenarios)):
            raise InputError(f"train: scenarios must be a list of scenario-set folders, got {self.scenarios!r}")
        object.__setattr__(self, "scenarios", tuple(self.scenarios))
        _check_overrides(self.agent_overrides, alg.config, self.algo, lambda o: alg.config(**_tuples(o)))
        _check_overrides(
            self.env_overrides,
            env.config,
            f"the {env.name} env",
            lambda o: env.training_config(self.obs, self.agents, self.cpa_side, o),
        )


def _check_overrides(overrides, config_cls, owner: str, build) -> None:
    """One clear error for ``overrides`` of ``config_cls`` (a learner's or an env's config): not a
    table, a name it does not have, or a value its own checks refuse (``build(overrides)``)."""
    if not isinstance(overrides, dict):
        raise InputError(f"train: the options of {owner} must be a table, got {overrides!r}")
    known = {f.name for f in fields(config_cls)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise InputError(f"train: {unknown[0]!r} is not an option of {owner} (options: {', '.join(sorted(known))})")
    try:
        build(overrides)
    except (TypeError, ValueError) as exc:
        raise InputError(f"train: {owner} options {overrides}: {exc}") from None


# -- one run's env, learner and replay ----------------------------------------------------------
def _split_scenarios(scen: list, test_fraction: float, seed: int) -> tuple[list, list]:
    train_ids, test_ids = split(scen, test_fraction, seed=seed)
    tr, te = set(train_ids), set(test_ids)
    return [s for s in scen if s.id in tr], [s for s in scen if s.id in te]


def _scenario_split(path: str, part: str, generator: str) -> list:
    """The ``part`` split of the scenario set at ``path``, ids prefixed by the set's folder name."""
    from dataclasses import replace

    from skysep.scenarios.io import load_scenario_set

    try:
        scen, where = load_scenario_set(path, part)
    except ValueError as exc:
        raise InputError(f"--scenarios {path}: {exc}") from None
    wrong = [s for s in scen if not s.generator.startswith(generator)]
    if wrong:
        raise InputError(
            f"--scenarios {path}: scenario {wrong[0].id!r} was made by {wrong[0].generator!r}; this env plays "
            f"{generator} scenarios"
        )
    name = Path(path).name if Path(path).is_dir() else Path(path).parent.name
    return [replace(s, id=f"{name}/{s.id}") for s in scen]


class Trainer:
    """One run's env, learner and replay: the batched env of the algorithm's env kind
    (:data:`~skysep.envs.registry.ENVS`) on the train split, the learner built from the env's
    spaces (:class:`~skysep.agents.learner.Learner`), its replay buffer; nothing here asks which
    algorithm or env it holds."""

    def __init__(self, cfg: TrainConfig, num_envs: int | None = None, buffer: bool = True):
        self.cfg = cfg
        alg = ALGORITHMS[cfg.algo]
        self.env = env = ENVS[alg.env]
        self.env_config = env.training_config(cfg.obs, cfg.agents, cfg.cpa_side, cfg.env_overrides)
        # the learner and its replay first: their memory is checked (resources.check_memory) before
        # minutes go into generating the scenario pool
        spaces = AgentSpaces(**env.spaces(self.env_config))
        self.n_agents = spaces.n_agents
        self.agent_config = alg.config(**_tuples(cfg.agent_overrides))
        self.agent: Learner = alg.learner.from_spaces(spaces, self.agent_config, seed=cfg.seed)
        spec = self.agent.transition_spec()
        self.uses_graph = "adj" in spec
        self.buffer = ReplayBuffer(self.agent_config.buffer_size, spec, seed=cfg.seed + 1) if buffer else None
        scen = env.training_scenarios(self.env_config, cfg.pool_size, cfg.scenario_seed)
        self.train_scen, self.test_scen = _split_scenarios(scen, cfg.test_fraction, cfg.scenario_seed)
        if not self.train_scen or not self.test_scen:
            groups = len({s.base or s.id for s in scen})
            raise InputError(
                f"--pool-size {cfg.pool_size}: its {groups} base scenario(s) leave "
                f"{'no training' if not self.train_scen else 'no held-out'} scenarios at the test fraction "
                f"{cfg.test_fraction:g} (whole bases go to one side); use a larger --pool-size"
            )
        self.test_scen = self.test_scen[: cfg.eval_scenarios]
        for path in cfg.scenarios:  # a training mix: each set's own split, its ids prefixed by the set
            tr, te = (_scenario_split(path, part, env.generator) for part in ("train", "test"))
            self.train_scen += tr
            self.test_scen += te[: cfg.eval_scenarios]
        self.vec = env.vec(num_envs or cfg.num_envs, self.env_config, scenarios=self.train_scen)

    def step(self, obs, info, agent_steps: int):
        """One batched step with exploration: (the replay transition, next obs, next info, the
        finished episodes' stats or None). The classic loop and the rollout workers share it."""
        adj = info["adjacency"] if self.uses_graph else None
        act = self.agent.explore(obs, adj, self.agent.exploration(agent_steps))
        obs2, rew, term, trunc, info2 = self.vec.step(act)
        done = term | trunc
        next_obs = np.where(done[:, None, None], info2["final_obs"], obs2) if done.any() else obs2
        tr = {"obs": obs, "act": act, "rew": rew, "next_obs": next_obs, "done": term.astype(np.float32)}
        if self.uses_graph:
            tr["adj"] = adj
        return tr, obs2, info2, (_episode_stats(info2, term, done) if done.any() else None)

    def policy_meta(self) -> dict:
        return {**self.agent.meta(), "env": {"kind": self.env.name, "config": jsonable(asdict(self.env_config))}}


def _tuples(d: dict) -> dict:
    return {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}


def jsonable(x):
    return json.loads(json.dumps(x, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)))


def _segment_seed(seed: int, segment: int, *more: int) -> int:
    return int(np.random.SeedSequence([seed, segment, *more]).generate_state(1)[0])


def _episode_stats(info2: dict, term: np.ndarray, done: np.ndarray) -> dict[str, list]:
    """The finished episodes' return, LoS and NMAC pairs, solved flag and decisions."""
    solved = info2["solved"][done] if "solved" in info2 else (term[done] & (_episode_pairs(info2, "los", done) == 0))
    return {
        "return": info2["episode_return"][done].sum(axis=1).tolist(),
        "los": _episode_pairs(info2, "los", done).tolist(),
        "nmac": _episode_pairs(info2, "nmac", done).tolist(),
        "solved": np.asarray(solved, float).tolist(),
        "decisions": info2["decisions"][done].tolist(),
    }


class RolloutWorker:
    """One rollout worker of a run (:attr:`TrainConfig.rollout_workers`): ``num_envs / R``
    training scenarios, a copy of the acting network, its own episode draws and exploration
    stream per segment -- (seed, segment, worker), never where it runs."""

    def __init__(self, cfg: TrainConfig, index: int):
        torch.set_num_threads(1)
        self.cfg, self.index = cfg, index
        self.trainer = Trainer(cfg, num_envs=cfg.num_envs // cfg.rollout_workers, buffer=False)
        self.obs = self.info = None

    def start_segment(self, segment: int) -> None:
        self.obs, self.info = self.trainer.vec.reset(_segment_seed(self.cfg.seed, segment, self.index))
        self.trainer.agent.rng = np.random.default_rng([self.cfg.seed, segment, self.index])

    def collect(self, tensors: dict, env_steps0: int, n_steps: int) -> dict:
        """``n_steps`` batched steps with ``tensors`` (the acting network's weights); the run's
        env-steps before them, ``env_steps0``, set the exploration."""
        s = self.trainer
        s.agent.load_policy_tensors(tensors, "rollout weights")
        steps: list[dict] = []
        stats: dict[str, list] = {}
        for t in range(n_steps):  # batched steps, each vectorised over this worker's scenarios
            tr, self.obs, self.info, ep = s.step(self.obs, self.info, (env_steps0 + t * self.cfg.num_envs) * s.n_agents)
            steps.append(tr)
            for k, v in (ep or {}).items():
                stats.setdefault(k, []).extend(v)
        return {"steps": {k: np.stack([tr[k] for tr in steps]) for k in steps[0]}, "stats": stats}


# -- evaluation of the greedy policy ---------------------------------------------------------------
def evaluate_policy(trainer: Trainer, policy) -> dict[str, float]:
    """The greedy policy on the held-out scenarios (each once, in order): per-episode means."""
    vec = trainer.env.make(trainer.test_scen, trainer.env_config)
    ep = rollout_policy(vec, policy, seed=0)
    return {
        "eval_los": float(ep["los"].mean()),
        "eval_nmac": float(ep["nmac"].mean()),
        "eval_solved": float(ep["solved"].mean()),
        "eval_return": float(ep["return"].mean()),
        "eval_decisions": float(ep["decisions"].mean()),
    }


# -- segments: log_every env-steps each --------------------------------------------------------------
def run_segment(trainer: Trainer, segment: int, env_steps0: int, bar) -> dict:
    """``log_every`` env-steps from a fresh seeded reset; returns the segment's numbers."""
    cfg = trainer.cfg
    obs, info = trainer.vec.reset(_segment_seed(cfg.seed, segment))
    n_steps = math.ceil(cfg.log_every / cfg.num_envs)
    stats = {k: [] for k in _STATS}
    losses: dict[str, list[float]] = {}
    t0 = time.perf_counter()
    t_env = t_learn = 0.0
    env_steps = 0
    for _ in range(n_steps):  # batched env steps; each is vectorised over the scenarios
        a_steps = (env_steps0 + env_steps) * trainer.n_agents
        ta = time.perf_counter()
        tr, obs, info, ep = trainer.step(obs, info, a_steps)
        trainer.buffer.add(**tr)
        env_steps += cfg.num_envs
        for k, v in (ep or {}).items():
            stats[k].extend(v)
        tb = time.perf_counter()
        t_env += tb - ta
        learn(trainer, losses)
        t_learn += time.perf_counter() - tb
        if bar is not None:
            bar.update(advance=cfg.num_envs)
    return _segment_row(trainer, env_steps0, env_steps, stats, losses, t_env, t_learn, time.perf_counter() - t0)


def learn(trainer: Trainer, losses: dict) -> None:
    """The learner's updates after one batched step (once the buffer holds ``learning_starts``)."""
    if len(trainer.buffer) >= trainer.agent_config.learning_starts:
        for _ in range(trainer.agent_config.updates_per_step):
            for k, v in trainer.agent.update(trainer.buffer.sample(trainer.agent_config.batch_size)).items():
                losses.setdefault(k, []).append(v)


def _segment_row(trainer, env_steps0, env_steps, stats, losses, t_env, t_learn, wall) -> dict:
    mean = lambda x: float(np.mean(x)) if len(x) else float("nan")  # noqa: E731
    return {
        "env_steps": env_steps,
        "episodes": len(stats["return"]),
        **{k: mean(stats[k]) for k in _STATS},
        "exploration": trainer.agent.exploration((env_steps0 + env_steps) * trainer.n_agents),
        "env_steps_per_s": env_steps / max(t_env, 1e-9),
        "updates_per_s": (len(next(iter(losses.values()), [])) / max(t_learn, 1e-9)),
        "wall_s": wall,
        **{k: mean(v) for k, v in losses.items()},
    }


_STATS = ("return", "los", "nmac", "solved", "decisions")


def run_segment_rollouts(trainer: Trainer, group, segment: int, env_steps0: int, bar) -> dict:
    """A segment with rollout workers: round r + 1 is collected with the weights after round r - 1
    while the learner stores and trains on round r (on ``local`` the same order, one at a time)."""
    cfg = trainer.cfg
    n_steps = math.ceil(cfg.log_every / cfg.num_envs)
    rounds = [min(cfg.rollout_steps, n_steps - k) for k in range(0, n_steps, cfg.rollout_steps)]
    for f in group.call_all("start_segment", [(segment,)] * cfg.rollout_workers):
        f.result()
    stats = {k: [] for k in _STATS}
    losses: dict[str, list[float]] = {}
    t0 = time.perf_counter()
    t_env = t_learn = 0.0

    def submit(n, done_steps):
        tensors = {k: v.detach().clone() for k, v in trainer.agent.policy_tensors().items()}  # a snapshot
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
                trainer.buffer.add(**{k: v[t] for k, v in res["steps"].items()})
            learn(trainer, losses)
            if bar is not None:
                bar.update(advance=cfg.num_envs)
        for res in results:
            for k, v in res["stats"].items():
                stats[k].extend(v)
        t_learn += time.perf_counter() - tb
        done_steps += n * cfg.num_envs
    return _segment_row(trainer, env_steps0, done_steps, stats, losses, t_env, t_learn, time.perf_counter() - t0)


def _episode_pairs(info: dict, what: str, done: np.ndarray) -> np.ndarray:
    """Per finished episode, pair events (each pair once) of ``los`` or ``nmac``."""
    key = f"episode_{what}_pairs"
    if key in info:
        return info[key][done]
    return info[f"episode_{what}"][done].sum(axis=1) / 2  # all aircraft are agents: each pair twice
