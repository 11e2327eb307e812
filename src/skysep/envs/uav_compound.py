r"""Multi-UAV compound conflicts: N UAVs turn left, keep or turn right (DGN's environment, report §7).

Scenarios: Algorithm 2 (:func:`skysep.scenarios.uav.generate_uav`), any N >= 2 (default 3), UAV
minima (R = 240 m, H = 100 ft, look-ahead 8 s; NMAC: 500 ft / 100 ft, inside R), 5-15 kt at 150 ft.

* **Decision** every ``decision_s`` = 3 s (1 s kinematics/LoS sub-steps; Algorithm 2 puts every
  LoS at 15 s, i.e. five decisions ahead).
* **Action** ``Discrete(3)``: 0 = turn left 15 deg, 1 = keep the track, 2 = turn right 15 deg (a
  new target track relative to the current one; the UAV turns at g tan 25 deg / V).
  ``actions="offset"``: ``Discrete(len(offsets_deg))``, action k = fly the reference
  (episode-start) track plus ``offsets_deg[k]`` (a heading *relative to the route*, so "back on
  track" is one action; the same turn rate). ``speed_actions=True`` multiplies either set by three:
  the turn ``a % T`` (T turns) and a speed change ``a // T`` of -2, 0, +2 kt, kept within 5-15 kt
  (the report's future work).
* **Observation** (``obs="report"``): [north, east, track, speed] of the agent, each in [0, 1]:
  north/east offset from the episode's origin (the first UAV's start) over
  ±``obs_range_m`` (1500 m), track / 360 deg, speed / 20 kt; clipped. ``obs="rich"`` appends, for
  the ``k_nearest`` (3) nearest other UAVs (padded with zeros, mask 0): relative east, north in
  the agent's own frame (right, ahead) / ``obs_range_m``, relative velocity in that frame / 40 kt,
  in-conflict flag, t_cpa / look-ahead and d_cpa / R of the pair when in conflict, and a mask;
  each in [-1, 1]. ``obs="graph"`` is what a UAV could know from its own navigation and its
  neighbours' broadcasts (no scenario geometry, no absolute position): own [sin, cos of the track
  off the reference track, that angle / 180 deg, speed / 20 kt], then for the ``k_nearest`` UAVs
  within ``sensing_m`` (nearest first; padded with zeros): position and velocity relative to the
  agent in its own frame (/ ``sensing_m``, / 40 kt), the pair's closest approach under the present
  velocities over ``cpa_horizon_s`` (time / horizon, distance / ``sensing_m``), the 8 s
  look-ahead's conflict flag, the side the neighbour passes on, the neighbour's own track off its
  reference (sin, cos) and a mask.
* **Conflict graph**: adjacency C (N, N) with self-loops, edge iff the pair is in conflict
  (``infos["adjacency"]`` per step; ``(B, N, N)`` from the batched env). ``graph="sensing"``: the
  graph the policy gets is instead every pair of active UAVs within ``sensing_m`` of each other
  (with self-loops; the reward and the episode's end still count the conflicts).
* **Reward** per agent: :mod:`skysep.envs.rewards` with w1 = 1 (per conflict), w2 = 0.5 (track
  deviation), w3 = 1 (severity), heavy penalty 1 at and beyond 90 deg off track; ``w_los`` per
  LoS the agent enters (0: the report's reward), the fly-out's LoS of an episode that ends
  included. Each term is returned in ``infos["reward_terms"]``.
* **Episode**: ``terminated`` after ``clear_decisions`` (5) consecutive decisions with no conflict
  of any agent; ``truncated`` at ``max_decisions`` (20 decisions, 60 s). LoS and NMAC events and
  LoS duration per agent are counted in ``infos`` (``los_events``, ``los_s``, ``nmac_events``:
  this decision; ``episode_los``, ``episode_nmac``: the episode so far; ``episode_min_dist_m``: the
  closest any UAV within the vertical minimum came, fly-out included).

:class:`UavCompoundVec` is the batched face (B scenarios at once, auto-reset);
``skysep.envs.uav_compound_v0.parallel_env()`` the PettingZoo ``ParallelEnv``, a B = 1 view of the
same code (:mod:`skysep.envs.pettingzoo`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from skysep.config import check_fields
from skysep.conflicts.minima import SeparationMinima
from skysep.conflicts.resolution import mvp_velocity, vertical_overlap, vo_track
from skysep.envs import rewards
from skysep.envs.core import BatchedCore, CoreConfig, ScenarioPool, relative
from skysep.envs.observations import neighbour_features, sensed_neighbour_features
from skysep.scenarios.io import load_scenario_set
from skysep.scenarios.uav import CPA_SIDES, UavConfig, generate_uav
from skysep.traffic.kinematics import Commands
from skysep.units import DEG, KT


@dataclass(frozen=True)
class UavCompoundConfig:
    """Configuration of the multi-UAV environment (every field has a documented default)."""

    agents: int = 3
    """UAVs per scenario, N >= 2."""
    obs: str = "report"
    """``report`` (4 values), ``rich`` (with the k nearest UAVs' relative state) or ``graph``
    (what a UAV could know: own state off its route, the k nearest UAVs within ``sensing_m``)."""
    k_nearest: int = 3
    """Neighbours in the ``rich`` observation."""
    cpa_side_feature: bool = False
    """``rich``: also each neighbour's CPA side when in conflict (+1/-1, see
    :func:`skysep.envs.observations.neighbour_features`'s ``cpa_side``), a feature a policy needs
    where intruders pass on either side (``cpa_side="random"``)."""
    actions: str = "turn"
    """``turn`` (left / keep / right by ``turn_deg``) or ``offset`` (the reference track plus one
    of ``offsets_deg``)."""
    offsets_deg: tuple[float, ...] = (-90.0, -60.0, -30.0, -15.0, 0.0, 15.0, 30.0, 60.0, 90.0)
    """``actions="offset"``: the headings relative to the reference track an agent may fly [deg]."""
    speed_actions: bool = False
    """Turn x speed actions (x 3) instead of turns alone."""
    turn_deg: float = 15.0
    """Turn per decision [deg]."""
    speed_step_kt: float = 2.0
    """Speed change of a speed action [kt]."""
    decision_s: float = 3.0
    """Decision interval [s]."""
    max_decisions: int = 20
    """Truncation [decisions] (60 s)."""
    clear_decisions: int = 5
    """Terminated after this many conflict-free decisions, if the fly-out then loses no separation."""
    flyout_s: float = 120.0
    """Fly-out after an episode's last decision [s]: every UAV steers back to its reference
    (episode-start) track at its turn rate and flies on. An episode terminates only when the
    traffic, so flown on, loses no separation; the LoS, NMAC and LoS seconds of the fly-out of an
    episode that ends (terminated or truncated) count in that episode's last step (0: none, the
    report's rule)."""
    w_conflicts: float = 1.0
    """w1: per conflict of the agent."""
    w_heading: float = 0.5
    """w2: track-deviation term."""
    w_severity: float = 1.0
    """w3: severity of the agent's most severe conflict."""
    w_los: float = 0.0
    """Per loss of separation the agent enters (its fly-out's included when its episode ends);
    0 = the report's reward."""
    heavy_penalty: float = 1.0
    """rho at and beyond 90 deg off the original track."""
    obs_range_m: float = 1500.0
    """Half width of the normalised position range [m]."""
    sensing_m: float = 1000.0
    """``obs="graph"`` and ``graph="sensing"``: how far a UAV senses its neighbours [m]."""
    cpa_horizon_s: float = 60.0
    """``obs="graph"``: horizon of the neighbours' closest-approach features [s]."""
    graph: str = "conflict"
    """The graph the policy gets: ``conflict`` (the 8 s look-ahead's conflicts, the report's) or
    ``sensing`` (every pair within ``sensing_m``)."""
    pool_size: int = 2000
    """Scenarios generated (Algorithm 2) when no scenario list is given."""
    pool_seed: int = 0
    """Seed of the generated pool (the seed of ``reset`` picks episodes from it)."""
    cpa_side: str = "fixed"
    """CPA side of the generated pool's intruders (:attr:`skysep.scenarios.uav.UavConfig.cpa_side`)."""
    minima: SeparationMinima = field(default_factory=SeparationMinima.uav)
    """UAV minima (R = 240 m, H = 100 ft, look-ahead 8 s)."""

    def __post_init__(self) -> None:
        if not (isinstance(self.agents, int) and self.agents >= 2):
            raise ValueError(f"UavCompoundConfig.agents must be an integer >= 2, got {self.agents!r}")
        if self.obs not in ("report", "rich", "graph"):
            raise ValueError(f"UavCompoundConfig.obs must be 'report', 'rich' or 'graph', got {self.obs!r}")
        if self.actions not in ("turn", "offset"):
            raise ValueError(f"UavCompoundConfig.actions must be 'turn' or 'offset', got {self.actions!r}")
        if self.graph not in ("conflict", "sensing"):
            raise ValueError(f"UavCompoundConfig.graph must be 'conflict' or 'sensing', got {self.graph!r}")
        offsets = tuple(self.offsets_deg)
        if not offsets or not all(isinstance(o, (int, float)) and -180 <= o <= 180 for o in offsets):
            raise ValueError(
                f"UavCompoundConfig.offsets_deg must be a non-empty list of headings in [-180, 180] deg, "
                f"got {self.offsets_deg!r}"
            )
        object.__setattr__(self, "offsets_deg", tuple(float(o) for o in offsets))
        if self.cpa_side not in CPA_SIDES:
            raise ValueError(f"UavCompoundConfig.cpa_side must be 'fixed' or 'random', got {self.cpa_side!r}")
        check_fields(
            self,
            nonnegative=("w_conflicts", "w_heading", "w_severity", "w_los", "heavy_penalty", "flyout_s"),
            positive=("turn_deg", "speed_step_kt", "obs_range_m", "decision_s", "sensing_m", "cpa_horizon_s"),
            counts=("k_nearest", "max_decisions", "clear_decisions", "pool_size"),
        )

    @property
    def n_turns(self) -> int:
        """Heading choices: 3 turns, or one per offset."""
        return len(self.offsets_deg) if self.actions == "offset" else 3

    @property
    def n_actions(self) -> int:
        return self.n_turns * (3 if self.speed_actions else 1)

    @property
    def obs_dim(self) -> int:
        if self.obs == "graph":
            return 4 + self.k_nearest * len(GRAPH_NEIGHBOUR_FEATURES)
        return 4 + (self.k_nearest * (8 + self.cpa_side_feature) if self.obs == "rich" else 0)

    @property
    def spaces(self) -> dict[str, int]:
        """What a learner sees: ``agents`` agents, ``obs_dim`` values, ``Discrete(n_actions)``."""
        return {"n_agents": self.agents, "obs_dim": self.obs_dim, "n_actions": self.n_actions}


def training_config(
    obs: str = "", agents: int = 3, cpa_side: str = "fixed", overrides: dict | None = None
) -> UavCompoundConfig:
    """The env config of a training run (``obs`` empty: ``rich``); intruders on either side
    (``cpa_side="random"``) turn the CPA-side feature on unless ``overrides`` say otherwise."""
    return UavCompoundConfig(
        **{
            "agents": agents,
            "obs": obs or "rich",
            "cpa_side": cpa_side,
            "cpa_side_feature": cpa_side == "random",
            **(overrides or {}),
        }
    )


def training_scenarios(config: UavCompoundConfig, size: int, seed: int) -> list:
    """A training run's scenarios: ``size`` Algorithm 2 compound conflicts of the config's UAVs and minima."""
    return generate_uav(
        size,
        UavConfig(
            agents=config.agents,
            rpz_m=config.minima.horizontal_m,
            lookahead_s=config.minima.lookahead_s,
            cpa_side=config.cpa_side,
        ),
        seed=seed,
    )


def config_from_dict(saved: dict, agents: int | None = None) -> UavCompoundConfig:
    """The config a policy was trained with (its file's ``env.config``); ``agents`` replaces the UAV
    count (DGN serves any N)."""
    saved = {**saved, "minima": SeparationMinima(**saved["minima"])}
    if agents is not None:
        saved["agents"] = agents
    return UavCompoundConfig(**saved)


def scenario_config(scenarios: list) -> UavCompoundConfig:
    """The default config that plays a scenario set: as many agents as its largest scenario's UAVs
    (a mixed-N set's smaller scenarios are padded with inactive agents)."""
    return UavCompoundConfig(agents=max(s.state.n for s in scenarios) if scenarios else 3)


SPEED_MIN_KT, SPEED_MAX_KT, SPEED_NORM_KT = 5.0, 15.0, 20.0
GRAPH_NEIGHBOUR_FEATURES = (
    "right",
    "ahead",
    "v_right",
    "v_ahead",
    "tcpa",
    "dcpa",
    "in_conflict",
    "side",
    "sin_offset",
    "cos_offset",
    "mask",
)
"""Per-neighbour features of ``obs="graph"`` (see the module docstring)."""
SEARCH_HORIZON = 5
"""Decisions a macro-action of the ``search`` baseline is held (15 s: a sustained turn of 75 deg)."""
SEARCH_MAX_JOINT = 243
"""Most joint macro-actions the ``search`` baseline enumerates (3^5: up to 5 UAVs in full)."""
VO_HORIZON_S = 120.0
"""Horizon of the ``vo`` baseline's velocity obstacles [s]: the fly-out's, far beyond the 8 s
look-ahead (a UAV at 5-15 kt turns 15 deg per 3 s decision, so a resolution must start early and
hold; 3 UAVs one side, 150 scenarios of seed 7: 1.4-1.6 LoS per episode at 8 s, 0.30 at 120 s)."""
VO_FACTOR = 1.3
"""The ``vo`` baseline's zone: 30 % beyond R, a margin for the 15 deg quantisation of its turns."""


@functools.lru_cache(maxsize=16)
def _generated_pool(
    agents: int, size: int, seed: int, rpz_m: float, lookahead_s: float, cpa_side: str = "fixed"
) -> ScenarioPool:
    scen = generate_uav(
        size, UavConfig(agents=agents, rpz_m=rpz_m, lookahead_s=lookahead_s, cpa_side=cpa_side), seed=seed
    )
    return ScenarioPool.from_scenarios(scen, agents, "generated UAV scenarios")


def uav_pool(config: UavCompoundConfig, scenarios=None) -> ScenarioPool:
    """The scenario pool: ``scenarios`` (a list, a ``scenarios.jsonl`` path or its folder, or a
    ready :class:`ScenarioPool` of at most ``agents`` UAVs per row), else generated."""
    if isinstance(scenarios, ScenarioPool):
        if scenarios.n_agents != config.agents or scenarios.state.shape[1] != config.agents:
            raise ValueError(f"a UAV scenario pool must have {config.agents} agent slots, got {scenarios.state.shape}")
        return scenarios
    if scenarios is None:
        return _generated_pool(
            config.agents,
            config.pool_size,
            config.pool_seed,
            config.minima.horizontal_m,
            config.minima.lookahead_s,
            config.cpa_side,
        )
    scenarios, where = load_scenario_set(scenarios)
    wrong = [s.id for s in scenarios if not s.generator.startswith("uav")]
    if wrong:
        raise ValueError(
            f"{where}: scenario {wrong[0]!r} is not a UAV scenario (generator "
            f"{next(s.generator for s in scenarios if s.id == wrong[0])!r}); expected uav-algorithm2"
        )
    bad = [s.id for s in scenarios if s.state.n > config.agents]
    if bad:
        raise ValueError(
            f"{where}: scenario {bad[0]!r} has more UAVs ({next(s.state.n for s in scenarios if s.id == bad[0])}) "
            f"than agents={config.agents}"
        )
    return ScenarioPool.from_scenarios(list(scenarios), config.agents, where, padded=True)


class UavCompoundVec:
    """Batched multi-UAV environment: ``num_envs`` scenarios stepped at once, auto-reset.

    ``reset(seed) -> (obs (B, N, D), info)``; ``step(actions (B, N) int) -> (obs, rewards (B, N),
    terminated (B,), truncated (B,), info)``. ``info`` holds (B, ...) arrays: ``adjacency``
    (B, N, N, with self-loops) of the returned observation, the reward terms, LoS/NMAC counts, and
    for rows whose episode ended this step ``final_obs``/``final_adjacency`` and the episode's
    ``episode_*`` totals before the row was reset. ``sequential=True`` plays the scenarios in
    order (one per row with ``num_envs`` = their number) instead of hashed draws: for evaluation.
    """

    def __init__(
        self,
        num_envs: int = 1,
        config: UavCompoundConfig | None = None,
        scenarios=None,
        auto_reset: bool = True,
        sequential: bool = False,
    ):
        self.config = cfg = config or UavCompoundConfig()
        self.core = BatchedCore(
            uav_pool(cfg, scenarios),
            CoreConfig(
                minima=cfg.minima,
                decision_s=cfg.decision_s,
                substep_s=1.0,
                max_decisions=cfg.max_decisions,
                clear_decisions=cfg.clear_decisions,
            ),
            num_envs,
            sequential,
        )
        self.num_envs, self.n_agents = int(num_envs), cfg.agents
        self.auto_reset = auto_reset
        self._adj = None
        self._conf = None
        self._rel_of = self._rel = None

    # -- observation --------------------------------------------------------------------------
    def _relative(self):
        """:func:`~skysep.envs.core.relative` of the traffic now, computed once per state (the
        observation and the sensing graph of a step share it; states are replaced, never changed)."""
        s = self.core.state
        if self._rel_of is not s:
            self._rel_of, self._rel = s, relative(s, self.n_agents)
        return self._rel

    def _observe(self) -> np.ndarray:
        cfg, core = self.config, self.core
        if cfg.obs == "graph":
            return self._observe_graph()
        s = core.state
        x, y = core.local_xy()
        r = cfg.obs_range_m
        own = np.stack(
            [0.5 + 0.5 * y / r, 0.5 + 0.5 * x / r, s.trk / (2 * math.pi), s.gs / (SPEED_NORM_KT * KT)], axis=-1
        )
        own = np.clip(own, 0.0, 1.0) * s.active[..., None]  # padding (mixed-N sets): zeros
        if cfg.obs == "report":
            return own.astype(np.float32)
        nb = neighbour_features(
            self._relative(),
            self._conf,
            cfg.k_nearest,
            r,
            2 * SPEED_NORM_KT * KT,
            cfg.minima.lookahead_s,
            cfg.minima.horizontal_m,
            cpa_side=cfg.cpa_side_feature,
        )
        return np.concatenate([own, nb], axis=-1).astype(np.float32)

    def _observe_graph(self) -> np.ndarray:
        """``obs="graph"``: own state off the route, then the k nearest sensed UAVs."""
        cfg, core = self.config, self.core
        s = core.state
        off = np.mod(s.trk - core.trk0 + np.pi, 2 * np.pi) - np.pi
        own = np.stack([np.sin(off), np.cos(off), off / np.pi, s.gs / (SPEED_NORM_KT * KT)], axis=-1)
        own = np.clip(own, -1.0, 1.0) * s.active[..., None]
        nb = sensed_neighbour_features(
            self._relative(),
            self._conf,
            off,
            cfg.k_nearest,
            cfg.sensing_m,
            2 * SPEED_NORM_KT * KT,
            cfg.cpa_horizon_s,
        )
        return np.concatenate([own, nb], axis=-1).astype(np.float32)

    def adjacency(self) -> np.ndarray:
        """(B, N, N) graph the policy gets, with self-loops, float32: the conflict graph, or with
        ``graph="sensing"`` every pair of active UAVs within ``sensing_m``."""
        self.core.require_reset()
        eye = np.eye(self.n_agents, dtype=bool)[None]
        if self.config.graph == "sensing":
            rel = self._relative()
            return ((rel.valid & (np.hypot(rel.dx, rel.dy) <= self.config.sensing_m)) | eye).astype(np.float32)
        return (self._adj | eye).astype(np.float32)

    # -- API ------------------------------------------------------------------------------------
    def reset(self, seed: int | None = None):
        self.core.reset(seed)
        self._refresh_conflicts()
        self.ep_los = np.zeros((self.num_envs, self.n_agents))
        self.ep_los_s = np.zeros((self.num_envs, self.n_agents))
        self.ep_nmac = np.zeros((self.num_envs, self.n_agents))
        self.ep_return = np.zeros((self.num_envs, self.n_agents))
        self.ep_min_dist = np.full((self.num_envs, self.n_agents), np.inf)
        info = {
            "adjacency": self.adjacency(),
            "scenario": self.core.scenario.copy(),
            "clear": ~self._adj.any(axis=(1, 2)),
        }
        return self._observe(), info

    def reset_rows(self, rows: np.ndarray) -> np.ndarray:
        """Start the next episode on the rows where ``rows`` (bool (B,)) is True, their episode
        totals zeroed (what auto-reset does; a face that resets rows itself, as TorchRL's partial
        resets do, calls it). Returns every row's observation; :meth:`adjacency` is updated."""
        rows = np.asarray(rows, bool)
        if rows.any():
            self.core.reset_rows(rows)
            self._refresh_conflicts()
            for a in (self.ep_los, self.ep_los_s, self.ep_nmac, self.ep_return):
                a[rows] = 0.0
            self.ep_min_dist[rows] = np.inf
        return self._observe()

    def observe_traffic(self, state, decisions=0):
        """(obs, info) of traffic flown elsewhere (:meth:`BatchedCore.load_traffic`): ``state``
        (B, N) in the slots of the env's rows, ``decisions`` (B,) into each episode; ``info`` holds
        ``adjacency`` and ``clear`` as :meth:`reset` and :meth:`step` return them. Equal to what
        :meth:`step` returns when ``state`` is the env's own state after that step (tested)."""
        self.core.load_traffic(state, decisions)
        self._rel_of = None  # a caller's state object may come back with new values
        self._refresh_conflicts()
        return self._observe(), {"adjacency": self.adjacency(), "clear": ~self._adj.any(axis=(1, 2))}

    def _refresh_conflicts(self):
        self._conf = self.core.detect()
        self._adj = self._conf.adjacency(self.n_agents, self.num_envs)

    def _flyout(self, candidates: np.ndarray):
        """(rows, :class:`~skysep.envs.core.Advance` of their fly-out) for the rows where
        ``candidates`` (bool (B,)) -- every UAV back to its reference track, ``flyout_s`` on -- or
        None when there are none or the fly-out is off."""
        rows = np.flatnonzero(candidates)
        if rows.size == 0 or self.config.flyout_s <= 0:
            return None
        core = self.core
        return rows, core.fly_on(rows, Commands(trk=core.trk0[rows]), self.config.flyout_s, tail=True)

    def search_actions(self, horizon: int = SEARCH_HORIZON, max_joint: int = SEARCH_MAX_JOINT) -> np.ndarray:
        """(B, N) turns of a receding-horizon search on the env's own simulation (the reference
        for what the simulator allows). Each agent holds one macro-action -- left, straight or
        right, a turn of ``turn_deg`` every decision -- for ``horizon`` decisions, then every UAV
        flies the env's fly-out (back to its reference track, ``flyout_s`` on). Every joint
        macro-action (3^N of them while at most ``max_joint``; beyond, straight, each agent's two
        turns alone, and everyone left or right) is flown on copies of the rows with the core's own
        code; the one with the fewest LoS pair events, then the fewest LoS seconds, then the fewest
        turning agents, is chosen (ties: the earlier, all straight first), and its first decision
        returned. Compute per decision: ``rows x candidates`` simulations of ``horizon`` decisions
        and the fly-out."""
        B = self.num_envs
        grid = self._macro_grid(max_joint)
        K = grid.shape[0]
        los, los_s = self._fly(np.repeat(np.arange(B), K), horizon, self._turning(np.tile(grid, (B, 1))))
        turning = (grid != 1).sum(axis=1)
        # lexicographic per row: LoS pair events, then LoS seconds, then turning agents; a stable
        # sort, so ties go to the candidate listed first
        keys = (np.broadcast_to(turning, (B, K)), los_s.reshape(B, K), los.reshape(B, K))
        return grid[np.lexsort(keys, axis=-1)[:, 0]].astype(np.int64)

    def _macro_grid(self, max_joint: int = SEARCH_MAX_JOINT) -> np.ndarray:
        """(K, N) joint turn macro-actions of :meth:`search_actions` (0 left, 1 straight, 2 right)."""
        n = self.n_agents
        if 3**n <= max_joint:
            return np.stack(np.meshgrid(*[np.array([1, 0, 2])] * n, indexing="ij"), axis=-1).reshape(-1, n)
        one = [np.where(np.arange(n) == k, m, 1) for k in range(n) for m in (0, 2)]
        return np.array([np.ones(n, np.int64), *one, np.zeros(n, np.int64), np.full(n, 2)])

    def _turning(self, macro: np.ndarray):
        """The commands of turn macro-actions (M, N): a turn of ``turn_deg`` every decision."""
        step = (macro - 1) * self.config.turn_deg * DEG
        return lambda k, s: Commands(trk=s.trk + step)

    def _fly(self, rep: np.ndarray, horizon: int, command) -> tuple[np.ndarray, np.ndarray]:
        """(LoS pair events, LoS seconds) of copies of rows ``rep`` (M,) flown ``horizon``
        decisions under ``command(k, state) -> Commands`` (decision k) and then the fly-out, with
        the core's own code (LoS under way carried in, not counted again)."""
        cfg, core = self.config, self.core
        s = core.state.select(rep)
        prev = (core.los_prev[rep].copy(), core.nmac_prev[rep].copy())
        los, los_s = np.zeros(rep.size), np.zeros(rep.size)
        sub = cfg.decision_s / core.config.substep_s
        for k in range(horizon):
            adv, s = core.simulate(s, command(k, s), sub, prev)
            los += adv.los_pairs
            los_s += adv.los_s.sum(axis=1)
        if cfg.flyout_s > 0:
            adv, _ = core.simulate(
                s, Commands(trk=core.trk0[rep]), cfg.flyout_s / core.config.substep_s, prev, tail=True
            )
            los += adv.los_pairs
            los_s += adv.los_s.sum(axis=1)
        return los, los_s

    def shield(self, actions, horizon: int = SEARCH_HORIZON, max_joint: int = SEARCH_MAX_JOINT) -> np.ndarray:
        """A safety shield over the fly-out for any policy's (B, N) ``actions`` (``POLICY+shield``).
        Each row's proposal is flown for one decision and continued -- the same turn every decision
        (``actions="turn"``) or the same offset held (``"offset"``) -- for ``horizon`` decisions,
        then the fly-out, with the env's own simulation. Where that loses separation, the row gets
        the first decision of the best of :meth:`search_actions`' joint macro-actions -- fewest LoS
        pair events, then LoS seconds, then agents whose action differs from the proposal -- if it
        is better by the first two (fewer LoS, or as many and fewer LoS seconds); else the
        proposal stays. Rows that stay separated cost one
        simulation, the others a search."""
        cfg, core = self.config, self.core
        a = np.asarray(actions, np.int64).reshape(self.num_envs, self.n_agents)
        first = self.decode(a)
        if cfg.actions == "offset":  # the offset held: the same target track every decision
            then = lambda k, s: first  # noqa: E731
        else:
            cont = self._turning(a % cfg.n_turns)
            then = lambda k, s: first if k == 0 else cont(k, s)  # noqa: E731
        los, los_s = self._fly(np.arange(self.num_envs), horizon, then)
        bad = np.flatnonzero(los > 0)
        if bad.size == 0:
            return a
        grid = self._macro_grid(max_joint)
        K, m = grid.shape[0], bad.size
        rep, macros = np.repeat(bad, K), np.tile(grid, (m, 1))
        c_los, c_los_s = self._fly(rep, horizon, self._turning(macros))
        trk = core.state.trk[rep] + (macros - 1) * cfg.turn_deg * DEG
        cand = self.actions_from_track(trk, deadband_deg=0.5 * cfg.turn_deg, rows=rep).reshape(m, K, -1)
        changed = (cand != a[bad][:, None, :]).sum(axis=2)
        c_los, c_los_s = c_los.reshape(m, K), c_los_s.reshape(m, K)
        best = np.lexsort((changed, c_los_s, c_los), axis=-1)[:, 0]
        b_los, b_los_s = c_los[np.arange(m), best], c_los_s[np.arange(m), best]
        better = (b_los < los[bad]) | ((b_los == los[bad]) & (b_los_s < los_s[bad]))
        out = a.copy()
        out[bad[better]] = cand[np.arange(m), best][better]
        return out

    def decode(self, actions) -> Commands:
        """Discrete actions (B, N) -> target track (and speed) commands."""
        cfg = self.config
        try:
            raw = np.asarray(actions)
        except ValueError:  # ragged lists
            raw = np.asarray(None)
        if raw.dtype.kind not in "iubf":  # text, None, objects: not actions
            raise ValueError(f"actions must be integers in [0, {cfg.n_actions}), got an array of {raw.dtype}")
        if raw.dtype.kind == "f" and not np.array_equal(raw, np.round(raw)):  # 1.5 is no action (nor nan)
            raise ValueError(f"actions must be integers in [0, {cfg.n_actions}), got {raw.reshape(-1)[:4].tolist()}...")
        if raw.size != self.num_envs * self.n_agents:
            raise ValueError(f"actions must have shape ({self.num_envs}, {self.n_agents}), got {raw.shape}")
        a = raw.astype(np.int64).reshape(self.num_envs, self.n_agents)
        if ((a < 0) | (a >= cfg.n_actions)).any():
            raise ValueError(f"actions must be integers in [0, {cfg.n_actions}), got {a.min()}..{a.max()}")
        s, T = self.core.state, cfg.n_turns
        if cfg.actions == "offset":
            trk = self.core.trk0 + np.asarray(cfg.offsets_deg)[a % T] * DEG
        else:
            trk = s.trk + (a % T - 1) * cfg.turn_deg * DEG
        gs = None
        if cfg.speed_actions:
            gs = np.clip(s.gs + (a // T - 1) * cfg.speed_step_kt * KT, SPEED_MIN_KT * KT, SPEED_MAX_KT * KT)
        return Commands(trk=trk, gs=gs)

    def actions_from_track(self, trk_target: np.ndarray, deadband_deg: float = 2.0, rows=None) -> np.ndarray:
        """The discrete action closest to a wanted track, speed kept: left/right when more than
        ``deadband_deg`` off the current track, else keep; with ``actions="offset"``, the offset
        nearest to the wanted track's angle off the reference track. ``rows`` (M,): the targets
        are for copies of those rows (a planner's candidates), else for every row."""
        cfg, core = self.config, self.core
        pick = (lambda x: x) if rows is None else (lambda x: x[rows])  # noqa: E731
        keep_speed = cfg.n_turns if cfg.speed_actions else 0  # a // T == 1: no speed change
        if cfg.actions == "offset":
            off = np.degrees(np.mod(trk_target - pick(core.trk0) + np.pi, 2 * np.pi) - np.pi)
            gap = np.abs(np.mod(off[..., None] - np.asarray(cfg.offsets_deg) + 180.0, 360.0) - 180.0)
            return np.argmin(gap, axis=-1).astype(np.int64) + keep_speed
        d = np.degrees(np.mod(trk_target - pick(core.state.trk) + np.pi, 2 * np.pi) - np.pi)
        return np.where(d > deadband_deg, 2, np.where(d < -deadband_deg, 0, 1)).astype(np.int64) + keep_speed

    def turn_actions(self, turns: np.ndarray) -> np.ndarray:
        """(B, N) turns of the ``turn`` set (0 left, 1 keep, 2 right by ``turn_deg``) as this env's
        actions, speed kept (``offset``: the offset nearest to the turned track)."""
        cfg = self.config
        if cfg.actions == "offset":
            return self.actions_from_track(self.core.state.trk + (np.asarray(turns) - 1) * cfg.turn_deg * DEG)
        return np.asarray(turns, np.int64) + (3 if cfg.speed_actions else 0)

    def baseline_actions(self, name: str, rng: np.random.Generator | None = None) -> np.ndarray:
        """(B, N) actions of a classical baseline: ``none`` (unmitigated), ``random``, ``mvp``
        (:func:`skysep.conflicts.resolution.mvp_velocity` on the conflicts now, mapped to a turn),
        ``turn-right`` / ``turn-left`` (every UAV turns by ``turn_deg`` every decision, speed kept),
        ``vo`` (:meth:`vo_tracks`, mapped to a turn) or ``search`` (:meth:`search_actions`); in an
        env of ``actions="offset"``, each mapped to the nearest offset (:meth:`turn_actions`)."""
        B, n = self.num_envs, self.n_agents
        if name in ("none", "turn-right", "turn-left"):
            turn = {"none": 1, "turn-right": 2, "turn-left": 0}[name]
            return self.turn_actions(np.full((B, n), turn, np.int64))
        if name == "random":
            return (rng or np.random.default_rng()).integers(0, self.config.n_actions, (B, n))
        if name == "search":
            return self.turn_actions(self.search_actions())
        if name == "mvp":
            s = self.core.state
            x, y = self.core.local_xy()
            vx, vy = mvp_velocity(
                x, y, s.gs * np.sin(s.trk), s.gs * np.cos(s.trk), self._conf, self.config.minima.horizontal_m
            )
            return self.actions_from_track(np.arctan2(vx, vy))
        if name == "vo":
            return self.actions_from_track(self.vo_tracks(), deadband_deg=0.5 * self.config.turn_deg)
        raise ValueError(f"unknown baseline {name!r}; expected none, random, mvp, turn-right, turn-left, vo or search")

    def vo_tracks(self, horizon_s: float = VO_HORIZON_S) -> np.ndarray:
        """(B, N) tracks of the ``vo`` baseline: :func:`skysep.conflicts.resolution.vo_track` with
        every other UAV within the vertical minimum as a reciprocal intruder (all UAVs run it) and
        the reference (episode-start) track preferred, so a UAV steers back once clear."""
        cfg, core = self.config, self.core
        s, n = core.state, self.n_agents
        rel = relative(s, n)
        vx, vy = s.gs * np.sin(s.trk), s.gs * np.cos(s.trk)
        dvs = s.vs[:, None, :] - s.vs[:, :, None]
        near = rel.valid & vertical_overlap(rel.dalt, dvs, cfg.minima.vertical_m, horizon_s)
        return vo_track(
            rel.dx,
            rel.dy,
            rel.dvx + vx[:, :, None],
            rel.dvy + vy[:, :, None],
            vx,
            vy,
            s.gs,
            s.trk,
            core.trk0,
            near,
            near,
            cfg.minima.horizontal_m,
            horizon_s,
            (-cfg.turn_deg, 0.0, cfg.turn_deg),
            factor=VO_FACTOR,
            preferred=False,
        )

    def step(self, actions):
        cfg, core = self.config, self.core
        adv = core.advance(self.decode(actions))
        self._conf, self._adj = adv.conflicts, adv.adjacency
        s = core.state
        n_conf = rewards.conflict_count(adv.adjacency)
        dev = np.where(s.active, rewards.heading_deviation_deg(s.trk, core.trk0), 0.0)
        any_conf = adv.adjacency.any(axis=(1, 2))
        core.clear_streak = np.where(any_conf, 0, core.clear_streak + 1)
        terminated = core.clear_streak >= cfg.clear_decisions
        flyout = self._flyout(terminated | (core.t_decisions >= cfg.max_decisions))
        if flyout is not None:  # the episode ends only if the traffic, flown on, stays separated
            rows, fly = flyout
            terminated[rows] &= fly.los_s.sum(axis=1) == 0
            ends = rows[terminated[rows] | (core.t_decisions[rows] >= cfg.max_decisions)]
            keep = np.isin(rows, ends)
            for name in ("los_events", "los_s", "nmac_events"):  # the fly-out's events count in the last step
                getattr(adv, name)[rows[keep]] += getattr(fly, name)[keep]
            adv.los_pairs[rows[keep]] += fly.los_pairs[keep]
            adv.nmac_pairs[rows[keep]] += fly.nmac_pairs[keep]
            adv.min_dist_m[rows[keep]] = np.minimum(adv.min_dist_m[rows[keep]], fly.min_dist_m[keep])
        truncated = (core.t_decisions >= cfg.max_decisions) & ~terminated
        terms = rewards.uav_terms(cfg, n_conf, dev, rewards.most_severe_dcpa(adv.conflicts, s.shape))
        if cfg.w_los > 0:  # the LoS the agent entered, its ended episode's fly-out included
            terms["los"] = -cfg.w_los * adv.los_events
        terms = {k: np.where(s.active, v, 0.0) for k, v in terms.items()}  # padding agents: nothing
        rew = rewards.total(terms)
        self.ep_los += adv.los_events
        self.ep_los_s += adv.los_s
        self.ep_nmac += adv.nmac_events
        self.ep_return += rew
        self.ep_min_dist = np.minimum(self.ep_min_dist, adv.min_dist_m)
        info = {
            "reward_terms": terms,
            "heading_dev_deg": dev,
            "n_conflicts": n_conf,
            "los_events": adv.los_events,
            "los_s": adv.los_s,
            "nmac_events": adv.nmac_events,
            "min_dist_m": adv.min_dist_m,
            "los_pair_events": adv.los_pairs,
            "nmac_pair_events": adv.nmac_pairs,
            "episode_los": self.ep_los.copy(),
            "episode_los_s": self.ep_los_s.copy(),
            "episode_nmac": self.ep_nmac.copy(),
            "episode_return": self.ep_return.copy(),
            "episode_min_dist_m": self.ep_min_dist.copy(),
            "decisions": core.t_decisions.copy(),
            "scenario": core.scenario.copy(),
            "clear": ~any_conf,
        }
        obs = self._observe()
        done = terminated | truncated
        if self.auto_reset and done.any():
            info["final_obs"] = obs
            info["final_adjacency"] = self.adjacency()
            obs = self.reset_rows(done)
        info["adjacency"] = self.adjacency()
        return obs, rew.astype(np.float32), terminated, truncated, info
