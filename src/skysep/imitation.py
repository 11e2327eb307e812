"""DAgger (Ross, Gordon & Bagnell 2011): a DGN network that imitates a planner -- the ``search``
baseline on the env's own simulation, judged after the fly-out -- on the states its own policy
visits, for any number of UAVs. The job and its run folder are :mod:`skysep.jobs.distil`'s
(``skysep distil``).

Why: the report's reward does not reward what the benchmark measures (a resolution that holds
through the fly-out), and DGN trained on it from scratch stays far behind the search (issue #25);
the search is exactly what the simulator allows but costs 7-50 ms per scenario-decision, a learned
policy well under one. The student sees only what a UAV could know (``obs="graph"``: its own
state off its route and the UAVs it senses; the graph: the UAVs within the sensing range), never
the teacher's simulation.

One iteration: every group of :attr:`DistilConfig.groups` (an agent count, a CPA side, a cluster
count) gets fresh Algorithm 2 scenarios; the rollout policy (the teacher in iteration 0, the
student after: DAgger's beta = 1, then 0) plays them to the end in the batched env; the teacher
labels every state visited (:meth:`~skysep.envs.uav_compound.UavCompoundVec.search_actions`:
each agent's action in the best joint macro-action); the states join the data set (padded to the
largest group's slots, the padding masked) and the student is fitted on all of it by cross-entropy
(:meth:`~skysep.agents.dgn.DGN.clone_update`). The student's agreement with the teacher on the new
states (before fitting) and the LoS per episode of the rollout policy on them are the learning
curve: fresh scenarios every iteration, so both are held-out figures.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np
import torch

from skysep.agents.dgn import DGN, DgnConfig
from skysep.agents.learner import AgentSpaces
from skysep.envs.uav_compound import UavCompoundConfig, UavCompoundVec
from skysep.errors import InputError
from skysep.scenarios.uav import CPA_SIDES, UavConfig, generate_uav

DISTIL_GROUPS: tuple[tuple[int, str, int], ...] = (
    (2, "random", 1),
    (3, "random", 1),
    (4, "random", 1),
    (5, "random", 1),
    (6, "random", 1),
    (8, "random", 1),
    (10, "random", 1),
    (12, "random", 1),
    (3, "fixed", 1),
    (4, "fixed", 1),
    (3, "random", 4),
)
"""(UAVs per compound conflict, CPA side, compound conflicts per scenario) of the training mix:
2-12 UAVs on either side, the report's one-sided 3 and 4, and dense airspace (four 3-UAV
conflicts at 4 UAVs per km^2)."""

DISTIL_ENV = {"obs": "graph", "graph": "sensing", "k_nearest": 4}
"""The student's env options: what a UAV senses (:class:`~skysep.envs.uav_compound.UavCompoundConfig`)."""


@dataclass(frozen=True)
class DistilConfig:
    """A DAgger run (documented defaults: the shipped ``dgn-uav``'s)."""

    seed: int = 0
    """Seeds the network, the scenarios of every iteration and the minibatches."""
    iterations: int = 5
    """DAgger iterations (the first rolled out by the teacher)."""
    states: int = 8000
    """Scenario-decisions to label per iteration, over all groups (about: whole episodes are played)."""
    groups: tuple = DISTIL_GROUPS
    """The training mix: (agents, cpa_side, clusters) per group, each an equal share of the states."""
    epochs: int = 6
    """Passes over the data set after each iteration but the last."""
    final_epochs: int = 12
    """Passes after the last iteration."""
    batch_size: int = 256
    """Minibatch of states (each holds all of its UAVs)."""
    threads: int = 1
    """torch threads."""
    env_overrides: dict = field(default_factory=dict)
    """Student env options beyond :data:`DISTIL_ENV` (observation, graph, sensing range)."""
    agent_overrides: dict = field(default_factory=lambda: {"lr": 1e-3})
    """:class:`~skysep.agents.dgn.DgnConfig` fields (network sizes, ``lr``)."""

    def __post_init__(self) -> None:
        for name in ("iterations", "states", "epochs", "final_epochs", "batch_size", "threads"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise InputError(f"distil: {name} must be an integer >= 1, got {v!r}")
        groups = tuple(tuple(g) for g in self.groups)
        for g in groups:
            ok = (
                len(g) == 3
                and isinstance(g[0], int)
                and 2 <= g[0] <= 64
                and g[1] in CPA_SIDES
                and isinstance(g[2], int)
                and 1 <= g[2] <= 16
            )
            if not ok:
                raise InputError(
                    f"distil: each group must be (agents 2-64, cpa_side fixed|random, clusters 1-16), got {list(g)!r}"
                )
        if not groups:
            raise InputError("distil: groups must hold at least one (agents, cpa_side, clusters)")
        object.__setattr__(self, "groups", groups)
        try:
            self.env_config(3)
            self.agent_config()
        except (TypeError, ValueError) as exc:
            raise InputError(f"distil: {exc}") from None

    @property
    def slots(self) -> int:
        """UAV slots of a stored state: the largest group's."""
        return max(n * c for n, _, c in self.groups)

    def env_config(self, agents: int) -> UavCompoundConfig:
        return UavCompoundConfig(agents=agents, **{**DISTIL_ENV, **self.env_overrides})

    def agent_config(self) -> DgnConfig:
        o = dict(self.agent_overrides)
        if "encoder" in o:
            o["encoder"] = tuple(o["encoder"])
        return DgnConfig(**o)


class Distiller:
    """The student, its data set and the iteration loop (no files: :mod:`skysep.jobs.distil`)."""

    def __init__(self, cfg: DistilConfig):
        self.cfg = cfg
        torch.set_num_threads(cfg.threads)
        env = cfg.env_config(cfg.slots)
        if env.n_actions != 3 or env.speed_actions:
            raise InputError("distil: the search teacher turns left, straight or right (actions='turn', no speed)")
        self.student = DGN.from_spaces(
            AgentSpaces(cfg.slots, env.obs_dim, n_actions=env.n_actions), cfg.agent_config(), seed=cfg.seed
        )
        self.data: dict[str, list[np.ndarray]] = {"obs": [], "adj": [], "act": [], "mask": []}
        self.iteration = 0

    # -- one iteration ------------------------------------------------------------------------
    def collect(self) -> dict[str, float]:
        """Roll out this iteration's scenarios (teacher first, then the student), label every
        visited state with the teacher; returns the iteration's held-out figures."""
        cfg, it = self.cfg, self.iteration
        per_group = max(4, math.ceil(cfg.states / (len(cfg.groups) * 12)))  # ~12 decisions an episode
        los = agree = states = uav_states = episodes = 0.0
        t0 = time.perf_counter()
        for g, (n, side, clusters) in enumerate(cfg.groups):
            seed = int(np.random.SeedSequence([cfg.seed, it, g]).generate_state(1)[0])
            scen = generate_uav(per_group, UavConfig(agents=n, cpa_side=side, clusters=clusters), seed=seed)
            vec = UavCompoundVec(
                len(scen), cfg.env_config(n * clusters), scenarios=scen, auto_reset=False, sequential=True
            )
            obs, info = vec.reset(0)
            done = np.zeros(len(scen), bool)
            while not done.all():  # decisions, each vectorised over the group's scenarios
                label = vec.search_actions()
                live = ~done
                mask = vec.core.state.active
                own = None if it == 0 else self.student.act(obs, info["adjacency"])  # iteration 0: the teacher flies
                if own is not None:
                    agree += float(((own == label) & mask)[live].sum())  # per UAV decision
                self._store(obs[live], info["adjacency"][live], label[live], mask[live])
                states += float(live.sum())
                uav_states += float(mask[live].sum())
                obs, _, term, trunc, info = vec.step(label if it == 0 else own)
                los += float(np.where(live, info["los_pair_events"], 0.0).sum())
                done |= term | trunc
            episodes += len(scen)
        return {
            "states": states,
            "uav_states": uav_states,
            "agreement": agree / max(uav_states, 1.0) if it else float("nan"),
            "rollout_los": los / max(episodes, 1.0),
            "rollout": "teacher" if it == 0 else "student",
            "collect_s": time.perf_counter() - t0,
        }

    def _store(self, obs, adj, act, mask) -> None:
        n, N = obs.shape[1], self.cfg.slots
        pad = lambda x, axes: np.pad(x, [(0, N - n) if k in axes else (0, 0) for k in range(x.ndim)])  # noqa: E731
        self.data["obs"].append(pad(obs.astype(np.float32), (1,)))
        self.data["adj"].append(pad(adj.astype(np.float32), (1, 2)))
        self.data["act"].append(pad(act.astype(np.int64), (1,)))
        self.data["mask"].append(pad(mask.astype(np.float32), (1,)))

    def arrays(self) -> dict[str, np.ndarray]:
        """The data set so far, one array per field (S, ...)."""
        return {k: np.concatenate(v) for k, v in self.data.items()}

    def fit(self, epochs: int) -> dict[str, float]:
        """``epochs`` shuffled passes over the whole data set; the last pass's mean loss and agreement."""
        cfg = self.cfg
        data = self.arrays()
        self.data = {k: [v] for k, v in data.items()}
        S = len(data["obs"])
        gen = np.random.default_rng([cfg.seed, self.iteration, 7])
        t0 = time.perf_counter()
        for _ in range(epochs):
            order = gen.permutation(S)
            ce = agree = weight = 0.0
            for k in range(0, S, cfg.batch_size):  # minibatches, each vectorised over its states and UAVs
                idx = order[k : k + cfg.batch_size]
                out = self.student.clone_update({f: v[idx] for f, v in data.items()})
                w = float(data["mask"][idx].sum())
                ce, agree, weight = ce + out["ce"] * w, agree + out["agreement"] * w, weight + w
        return {"ce": ce / weight, "fit_agreement": agree / weight, "data_states": S, "fit_s": time.perf_counter() - t0}

    def step(self) -> dict[str, float]:
        """One DAgger iteration: collect, label, fit."""
        row = {"iteration": self.iteration, **self.collect()}
        last = self.iteration == self.cfg.iterations - 1
        row.update(self.fit(self.cfg.final_epochs if last else self.cfg.epochs))
        self.iteration += 1
        return row

    def policy_meta(self) -> dict:
        from skysep.training import jsonable

        env = self.cfg.env_config(3)
        return {
            **self.student.meta(),
            "env": {"kind": "uav_compound", "config": jsonable(asdict(env))},
            "teacher": "search",
        }
