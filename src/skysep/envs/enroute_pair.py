r"""En-route conflict pair: two aircraft resolve their conflict among surrounding traffic with
continuous heading and speed changes (MADDPG's environment, report §7).

**Scenarios**: Algorithm 1 (:mod:`skysep.scenarios.enroute`), one per episode: slots 0 and 1 are
the conflict pair (the target and the CRECONF intruder), the agents ``aircraft_0`` and
``aircraft_1``; the surrounding traffic flies straight and level at constant speed. Generated on
the fly (``pool_size`` scenarios with ``pool_seed``) or read from a ``scenarios.jsonl`` of
``skysep generate enroute`` (``split="train"|"test"|"all"`` from its ``manifest.json``).
Types, levels and nominal (optimal, the report's assumption) speeds come from the scenario.

**Time**: a decision every ``decision_s`` = 15 s, kinematics and LoS/NMAC sampled every
``substep_s`` = 5 s (a LoS that penetrates the 5 NM zone by less than about 85 m at a 500 m/s
closure can fall between samples), at most ``max_decisions`` = 80 decisions (20 min).

**Action** per agent, ``Box(-1, 1, (3,))`` (values outside are clipped): the heading change
:math:`\alpha = \operatorname{atan2}(a_0, a_1)` clipped to ±``max_turn_deg`` = 45 deg, applied to the
current track (no change: the aircraft keeps its great circle); the speed :math:`v_0 (1 + f)` with
:math:`f` linear in :math:`a_2` from -6 % (at -1)
to +3 % (at +1) of the nominal speed :math:`v_0` (so :math:`a_2 = 1/3` keeps it). The aircraft turns
at g tan 25 deg / V and accelerates at 0.5 m/s² towards the commanded track and speed.

**Observation** (``obs="report"``, 4 values in [0, 1]): the report's [lat, lon, hdg, spd] as
north and east offset from the episode origin (aircraft_0's start) over ±``obs_range_nm``
(200 NM), track / 360 deg and ground speed / ``speed_norm_kt`` (600 kt), clipped.
``obs="rich"`` (default) appends, in [-1, 1]: the route state -- cross-track distance from the
nominal great circle / ``xtrack_norm_nm`` (10 NM), track minus nominal track / 180 deg, speed
change (v/v0 - 1) / 6 %, bearing to the exit point relative to the track / 180 deg, distance to
the exit point / ``obs_range_nm`` -- then the other agent and the ``k_nearest`` (4) nearest
surrounding aircraft (nearest first, padded with zeros and mask 0), each as
:data:`~skysep.envs.observations.NEIGHBOUR_FEATURES_3D`: position right of / ahead of the agent
/ ``neighbour_range_nm`` (60 NM), relative velocity in that frame / (2 x 600 kt), altitude
difference / ``alt_range_ft`` (3000 ft), in-conflict flag, t_cpa / look-ahead, d_cpa / R,
t_in / look-ahead (1 when not in conflict) and a mask. ``obs_dim`` = 4 + 5 + 10 (1 + k).

**Conflicts**: state-based CPA detection (:func:`~skysep.conflicts.detection.detect`) of the
pairs that involve an agent, R = 5 NM, H = 1000 ft, look-ahead ``lookahead_s`` = 1320 s (every
Algorithm 1 t_los, up to 1200 s, is in view from the first decision).

**Reward** per agent, each term in ``infos["reward_terms"]`` (all <= 0):

* ``conflicts``: -``w_conflicts`` (1) per current conflict of the agent;
* ``severity``: -``w_severity`` (1) sigma(d_cpa / R) of its most severe conflict, as the UAV env;
* ``urgency``: -``w_urgency`` (1) (1 - t_in / look-ahead) of its earliest conflict (1 in LoS);
* ``los``: -``w_los`` (5) x fraction of the interval spent in LoS;
* ``track``: -``w_track`` (0.5) min(1, |cross-track| / 10 NM);
* ``heading``: ``w_heading`` (0.25) rho(|track - nominal track|), the UAV env's -dev/90 (heavy
  penalty 1 from 90 deg); the nominal track is the no-action great circle's course now;
* ``speed``: -``w_speed`` (0.25) |v / v0 - 1| / 6 %;
* ``fuel``: -``w_fuel`` (1) extra fuel / nominal fuel of the interval: OpenAP's
  ``FuelFlow.enroute`` of the type (mass ``mass_fraction`` = 0.8 MTOW, level, TAS = ground
  speed) at the flown speed over the interval, minus the nominal fuel for the progress made towards
  the exit point, ff(v0) x progress / v0 (0 when flying the nominal route; tabulated per agent);
* ``new_conflicts``: -``w_new_conflicts`` (5) per induced conflict: one with a surrounding
  aircraft whose LoS would start within ``new_conflict_horizon_s`` (300 s, BlueSky's look-ahead: a
  conflict a controller must act on) and that the no-action case (everyone straight from the
  episode start) does not have now;
* ``complexity``: -``w_complexity`` (0.5) x the increase of the agent's strength (sum of its
  interdependency weights, :func:`skysep.complexity.graph.pair_weights` with the default 5/30 NM,
  1000/3000 ft ramps) over its strength in the no-action case.

**Episode**: after each decision where no agent has any predicted conflict within the
look-ahead (``infos["clear"]``), the env checks that the resolution holds: it flies a copy of
the traffic with both agents direct to their exit point (the nominal route's position at
20 min) at nominal speed until they have turned back (at most ``flyout_max_s``, in 15 s steps;
a step counts as a LoS when detection at its start predicts one before its end
each step), then looks for any conflict of the settled traffic within the look-ahead.
``terminated`` when that fly-out is clean: the agents hand back to their route. Otherwise the
agents keep control (the deviation must be held longer). ``truncated`` after 80 decisions; the
fly-out of a truncated episode is flown too (towards the route's point one more time limit on,
the exit having been reached) and each agent pair that loses separation in it (or has a conflict
left once settled) counts as a LoS of the episode's last step, so no policy gains by holding a
conflict off until the time limit.
``infos["solved"]`` = terminated with no LoS in the episode. ``infos`` also holds per agent
the cross-track distance, heading and speed change, extra fuel, extra track (``extra_track_m``:
the path flown plus the direct route on to the exit point, minus the nominal route), strength and its no-action
value, LoS/NMAC counts and durations, the minimum separation, and the episode's totals; per row
``los_pair_events``/``nmac_pair_events`` (each pair once).

:class:`EnroutePairVec` is the batched face (B scenarios at once, auto-reset);
``skysep.envs.enroute_pair_v0.parallel_env()`` the PettingZoo ``ParallelEnv``, a B = 1 view of it
(:mod:`skysep.envs.pettingzoo`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from skysep import geo
from skysep.complexity.graph import GraphThresholds, pair_weights
from skysep.config import check_fields
from skysep.conflicts.minima import SeparationMinima
from skysep.conflicts.resolution import mvp_velocity, vertical_overlap, vo_track
from skysep.envs import rewards, shield
from skysep.envs.core import BatchedCore, CoreConfig, ScenarioPool, relative
from skysep.envs.flyout import N_AGENTS, fly_straight, flyout_conflicts
from skysep.envs.observations import NEIGHBOUR_FEATURES_3D, neighbour_features, pair_matrix
from skysep.scenarios.enroute import EnrouteConfig, augment, synthetic_bases
from skysep.scenarios.io import load_scenario_set
from skysep.traffic.kinematics import Commands
from skysep.traffic.performance import FUEL_GRID, fuel_table, interp_table, known_type
from skysep.traffic.state import TrafficState
from skysep.units import DEG, FT, KT, NM

EPISODE_TOTALS = {
    "episode_return": "sum",
    "episode_los": "sum",
    "episode_los_s": "sum",
    "episode_nmac": "sum",
    "episode_extra_fuel_kg": "sum",
    "episode_new_conflicts": "sum",
    "episode_min_dist_m": "min",
    "episode_max_heading_dev_deg": "max",
    "episode_los_pairs": "sum",
    "episode_nmac_pairs": "sum",
    "episode_flown_m": "sum",
}
"""The episode's totals in ``infos`` (per agent, ``_pairs`` per row) and how a decision adds to each."""
CONSTANT_TURN_DEG = 10.0
"""Heading change per decision of the ``turn-right`` / ``turn-left`` baselines [deg] (a third of
the pair's 45 deg limit: a sustained turn, ~0.67 deg/s)."""
VO_HORIZON_S = 1500.0
"""Horizon of the ``vo`` baseline's velocity obstacles [s]: beyond the env's 1320 s look-ahead,
whose window an episode must clear to end (horizons of 300-1320 s leave conflicts the env still
sees: 64-75 % solved on a 150-pair tuning set, seed 7, against 70-81 % at 1500-1800 s)."""
VO_STEP_DEG = 5.0
"""Spacing of the ``vo`` baseline's candidate tracks [deg]."""
VO_FACTOR = 1.2
"""The ``vo`` baseline's zone: 20 % beyond R (a margin for the turn the aircraft still has to
fly: 81 % solved against 70 % at BlueSky's 5 % on the tuning set)."""
SEARCH_HOLDS = (8, 24)
"""Decisions a macro-action of the ``search`` baseline is held (2 and 6 min: a vector off the route
until past the intruder, as a controller gives one)."""
SEARCH_OFFSETS_DEG = (-30.0, 0.0, 30.0)
"""Track offsets from the direct route of the ``search`` baseline's macro-actions [deg] (on a
150-pair tuning set, seed 7: 99.3 % solved, 0.007 LoS per episode; five offsets, ±15 deg added,
cost 2.8x the compute per decision)."""
ROUTE_FEATURES = ("cross_track", "track_change", "speed_change", "exit_bearing", "exit_distance")
REWARD_TERMS = (
    "conflicts",
    "severity",
    "urgency",
    "los",
    "track",
    "heading",
    "speed",
    "fuel",
    "new_conflicts",
    "complexity",
)


@dataclass(frozen=True)
class EnroutePairConfig:
    """Configuration of the en-route pair environment (every field has a documented default)."""

    obs: str = "rich"
    """``report`` (4 values) or ``rich`` (route state, the other agent, the k nearest aircraft)."""
    k_nearest: int = 4
    """Surrounding aircraft in the ``rich`` observation."""
    decision_s: float = 15.0
    """Decision interval [s] (report: 15 s)."""
    substep_s: float = 5.0
    """Kinematics and LoS sampling step [s]; ``decision_s`` must be a multiple."""
    max_decisions: int = 80
    """Truncation [decisions] (report: 20 min)."""
    max_turn_deg: float = 45.0
    """Largest heading change per decision [deg] (report: 45)."""
    speed_min_frac: float = -0.06
    """Slowest commanded speed, fraction of nominal change (report: -6 %)."""
    speed_max_frac: float = 0.03
    """Fastest commanded speed, fraction of nominal change (report: +3 %)."""
    rpz_nm: float = 5.0
    """Protected radius [NM]."""
    hpz_ft: float = 1000.0
    """Protected half height [ft]."""
    lookahead_s: float = 1320.0
    """Conflict look-ahead [s]: covers every Algorithm 1 t_los (<= 1200 s) plus 2 min."""
    w_conflicts: float = 1.0
    w_severity: float = 1.0
    w_urgency: float = 1.0
    w_los: float = 5.0
    w_track: float = 0.5
    w_heading: float = 0.25
    w_speed: float = 0.25
    w_fuel: float = 1.0
    w_new_conflicts: float = 5.0
    new_conflict_horizon_s: float = 300.0
    """A conflict with surrounding traffic is an induced (new) one when its LoS starts within this [s]."""
    w_complexity: float = 0.5
    heavy_penalty: float = 1.0
    """rho at and beyond 90 deg off the nominal track (the ``heading`` term)."""
    xtrack_norm_nm: float = 10.0
    """Cross-track distance of a full ``track`` penalty and of observation value 1 [NM]."""
    obs_range_nm: float = 200.0
    """Half width of the normalised own-position range and exit-distance scale [NM]."""
    neighbour_range_nm: float = 60.0
    """Relative-position scale of the neighbour features [NM]."""
    alt_range_ft: float = 3000.0
    """Altitude-difference scale of the neighbour features [ft]."""
    speed_norm_kt: float = 600.0
    """Ground-speed scale [kt] (relative velocities: twice this)."""
    mass_fraction: float = 0.8
    """Aircraft mass for the fuel flow, fraction of OpenAP's MTOW."""
    flyout_max_s: float = 240.0
    """Longest fly-out after termination before the settled check [s]."""
    pool_size: int = 1000
    """Scenarios generated (Algorithm 1 on synthetic bases) when no scenario file is given."""
    pool_seed: int = 0
    """Seed of the generated pool (the seed of ``reset`` picks episodes from it)."""
    split: str = "all"
    """Which scenarios of a ``skysep generate`` folder/file to use: ``train``, ``test`` or ``all``."""
    thresholds: GraphThresholds = field(default_factory=GraphThresholds)
    """Complexity ramps of the ``complexity`` term."""

    def __post_init__(self) -> None:
        if self.obs not in ("report", "rich"):
            raise ValueError(f"EnroutePairConfig.obs must be 'report' or 'rich', got {self.obs!r}")
        if self.split not in ("train", "test", "all"):
            raise ValueError(f"EnroutePairConfig.split must be 'train', 'test' or 'all', got {self.split!r}")
        check_fields(
            self,
            nonnegative=[f for f in self.__dataclass_fields__ if f.startswith("w_")] + ["heavy_penalty"],
            positive=(
                "decision_s",
                "substep_s",
                "rpz_nm",
                "hpz_ft",
                "lookahead_s",
                "xtrack_norm_nm",
                "obs_range_nm",
                "neighbour_range_nm",
                "alt_range_ft",
                "speed_norm_kt",
                "mass_fraction",
                "flyout_max_s",
                "new_conflict_horizon_s",
            ),
            counts=("k_nearest", "max_decisions", "pool_size"),
        )
        if not 0 < self.max_turn_deg <= 180:
            raise ValueError(f"EnroutePairConfig.max_turn_deg must be in (0, 180], got {self.max_turn_deg!r}")
        if not -1 < self.speed_min_frac <= 0 <= self.speed_max_frac < 1 or self.speed_min_frac == self.speed_max_frac:
            raise ValueError(
                "EnroutePairConfig: need -1 < speed_min_frac <= 0 <= speed_max_frac < 1, not both 0; got "
                f"{self.speed_min_frac!r}, {self.speed_max_frac!r}"
            )
        CoreConfig(decision_s=self.decision_s, substep_s=self.substep_s)  # the multiple check

    @property
    def minima(self) -> SeparationMinima:
        return SeparationMinima.enroute(
            horizontal_m=self.rpz_nm * NM, vertical_m=self.hpz_ft * FT, lookahead_s=self.lookahead_s
        )

    @property
    def obs_dim(self) -> int:
        if self.obs == "report":
            return 4
        return 4 + len(ROUTE_FEATURES) + len(NEIGHBOUR_FEATURES_3D) * (1 + self.k_nearest)

    @property
    def spaces(self) -> dict[str, int]:
        """What a learner sees: 2 agents, ``obs_dim`` values, ``Box(-1, 1, (3,))`` actions."""
        return {"n_agents": N_AGENTS, "obs_dim": self.obs_dim, "act_dim": 3}

    @property
    def horizon_s(self) -> float:
        return self.max_decisions * self.decision_s

    @property
    def a2_nominal(self) -> float:
        """The speed output that keeps the nominal speed."""
        return 2.0 * (0.0 - self.speed_min_frac) / (self.speed_max_frac - self.speed_min_frac) - 1.0


# -- scenarios and fuel ---------------------------------------------------------------------------
@functools.lru_cache(maxsize=8)
def generated_scenarios(size: int, seed: int, rpz_nm: float = 5.0, hpz_ft: float = 1000.0) -> tuple:
    """``size`` Algorithm 1 scenarios on synthetic bases (one base per 10 scenarios, at most 100), cached."""
    cfg = EnrouteConfig(count=size, n_base=max(1, min(100, math.ceil(size / 10))), rpz_nm=rpz_nm, hpz_ft=hpz_ft)
    rng = np.random.default_rng(seed)
    return tuple(augment(synthetic_bases(cfg, seed=rng), cfg, seed=rng))


def training_config(
    obs: str = "", agents: int | None = None, cpa_side: str = "fixed", overrides: dict | None = None
) -> EnroutePairConfig:
    """The env config of a training run (``obs`` empty: ``rich``; the pair env has 2 agents, one side)."""
    return EnroutePairConfig(**{"obs": obs or "rich", **(overrides or {})})


def training_scenarios(config: EnroutePairConfig, size: int, seed: int) -> list:
    """A training run's scenarios: ``size`` Algorithm 1 scenarios on synthetic bases."""
    return list(generated_scenarios(size, seed, config.rpz_nm, config.hpz_ft))


def config_from_dict(saved: dict, agents: int | None = None) -> EnroutePairConfig:
    """The config a policy was trained with (its file's ``env.config``), playing every scenario given."""
    return EnroutePairConfig(**{**saved, "thresholds": GraphThresholds(**saved["thresholds"]), "split": "all"})


def scenario_config(scenarios: list) -> EnroutePairConfig:
    """The default config that plays a scenario set."""
    return EnroutePairConfig()


def enroute_pool(config: EnroutePairConfig, scenarios=None) -> ScenarioPool:
    """The scenario pool: Algorithm 1 scenarios from ``scenarios`` (list, file or folder), or a
    ready :class:`ScenarioPool` (its agents' types in OpenAP), else generated."""
    if isinstance(scenarios, ScenarioPool):
        if scenarios.n_agents != N_AGENTS:
            raise ValueError(f"an en-route scenario pool has {N_AGENTS} agents, got {scenarios.n_agents}")
        return scenarios
    if scenarios is None:
        return ScenarioPool.from_scenarios(
            list(generated_scenarios(config.pool_size, config.pool_seed, config.rpz_nm, config.hpz_ft)),
            N_AGENTS,
            "generated en-route scenarios",
        )
    scen, where = load_scenario_set(scenarios, config.split)
    wrong = [s for s in scen if not s.generator.startswith("enroute")]
    if wrong:
        raise ValueError(
            f"{where}: scenario {wrong[0].id!r} is not an en-route scenario (generator "
            f"{wrong[0].generator!r}); expected enroute-algorithm1"
        )
    pool = ScenarioPool.from_scenarios(scen, N_AGENTS, where)
    bad = np.flatnonzero(
        ~np.isin(pool.state.type[:, :N_AGENTS], _known_types(tuple(np.unique(pool.state.type[:, :N_AGENTS]))))
    )
    if bad.size:
        b = bad[0] // N_AGENTS
        raise ValueError(
            f"{where}: scenario {pool.ids[b]!r}: aircraft type {str(pool.state.type[b, bad[0] % N_AGENTS])!r} "
            "of a conflict aircraft is not in OpenAP (needed for the fuel term)"
        )
    return pool


def _known_types(types: tuple) -> list:
    return [t for t in types if known_type(str(t))]


# -- the batched env ------------------------------------------------------------------------------
class EnroutePairVec:
    """Batched en-route pair environment: ``num_envs`` scenarios at once, auto-reset.

    ``reset(seed) -> (obs (B, 2, D), info)``; ``step(actions (B, 2, 3)) -> (obs, rewards (B, 2),
    terminated (B,), truncated (B,), info)``. ``info`` holds (B, ...) arrays (see the module
    docstring); for rows whose episode ended this step ``final_obs`` and the ``episode_*`` totals
    before the row was reset. ``sequential=True`` plays the scenarios in order (evaluation).
    """

    n_agents = N_AGENTS

    def __init__(
        self,
        num_envs: int = 1,
        config: EnroutePairConfig | None = None,
        scenarios=None,
        auto_reset: bool = True,
        sequential: bool = False,
    ):
        self.config = cfg = config or EnroutePairConfig()
        self.pool = enroute_pool(cfg, scenarios)
        self.core = BatchedCore(
            self.pool,
            CoreConfig(
                minima=cfg.minima,
                decision_s=cfg.decision_s,
                substep_s=cfg.substep_s,
                max_decisions=cfg.max_decisions,
                clear_decisions=1,
                agent_pairs_only=True,
            ),
            num_envs,
            sequential,
        )
        self.num_envs = int(num_envs)
        self.auto_reset = auto_reset
        ps = self.pool.state
        self._fuel_pool = fuel_table(
            ps.type[:, :N_AGENTS], ps.alt[:, :N_AGENTS], ps.gs[:, :N_AGENTS], cfg.mass_fraction
        )
        self._conf = None
        z = np.zeros((self.num_envs, N_AGENTS))
        self.start_lat, self.start_lon, self.exit_lat, self.exit_lon = z.copy(), z.copy(), z.copy(), z.copy()
        self.fuel = np.zeros((self.num_envs, N_AGENTS, FUEL_GRID.size))
        self.totals = {  # (B, 2) per agent, or (B,) per row for the pair counts
            name: np.zeros(self.num_envs if name.endswith("_pairs") else (self.num_envs, N_AGENTS))
            for name in EPISODE_TOTALS
        }

    # -- per-episode route ------------------------------------------------------------------------
    def _start_rows(self, rows: np.ndarray) -> None:
        """Nominal route of the agents on ``rows``: start, exit point, fuel table; episode totals zeroed."""
        cfg, s0 = self.config, self.core.state0
        r = rows[:, None]
        lat, lon, trk, gs = (getattr(s0, k)[:, :N_AGENTS] for k in ("lat", "lon", "trk", "gs"))
        elat, elon = geo.destination(lat, lon, trk, gs * cfg.horizon_s)
        self.start_lat, self.start_lon = np.where(r, lat, self.start_lat), np.where(r, lon, self.start_lon)
        self.exit_lat, self.exit_lon = np.where(r, elat, self.exit_lat), np.where(r, elon, self.exit_lon)
        self.fuel = np.where(r[..., None], self._fuel_pool[self.core.scenario], self.fuel)
        for name, how in EPISODE_TOTALS.items():
            self.totals[name][rows] = np.inf if how == "min" else 0.0

    def _accumulate(self, values: dict[str, np.ndarray]) -> None:
        """Add one decision's ``values`` to the episode totals (minimum / maximum where so declared)."""
        for name, how in EPISODE_TOTALS.items():
            t = self.totals[name]
            self.totals[name] = (
                np.minimum(t, values[name])
                if how == "min"
                else (np.maximum(t, values[name]) if how == "max" else t + values[name])
            )

    def _exit_distance(self, s: TrafficState) -> np.ndarray:
        return geo.distance(s.lat[:, :N_AGENTS], s.lon[:, :N_AGENTS], self.exit_lat, self.exit_lon)

    # -- observation --------------------------------------------------------------------------------
    def _observe(self) -> np.ndarray:
        cfg, core = self.config, self.core
        s = core.state
        x, y = core.local_xy()
        r = cfg.obs_range_nm * NM
        own = np.stack(
            [0.5 + 0.5 * y / r, 0.5 + 0.5 * x / r, s.trk / (2 * math.pi), s.gs / (cfg.speed_norm_kt * KT)], axis=-1
        )[:, :N_AGENTS]
        own = np.clip(own, 0.0, 1.0)
        if cfg.obs == "report":
            return own.astype(np.float32)
        route = self._route_state(s)
        rel = relative(s, N_AGENTS)
        common = dict(
            range_m=cfg.neighbour_range_nm * NM,
            speed_ms=2 * cfg.speed_norm_kt * KT,
            lookahead_s=cfg.lookahead_s,
            rpz_m=cfg.rpz_nm * NM,
            alt_range_m=cfg.alt_range_ft * FT,
        )
        n = s.shape[1]
        agents_only = np.arange(n) < N_AGENTS
        other = neighbour_features(rel, self._conf, 1, candidates=agents_only, **common)
        near = neighbour_features(rel, self._conf, cfg.k_nearest, candidates=~agents_only, **common)
        return np.concatenate([own, route, other, near], axis=-1).astype(np.float32)

    def _route_state(self, s: TrafficState) -> np.ndarray:
        cfg, core = self.config, self.core
        lat, lon, trk, gs = (getattr(s, k)[:, :N_AGENTS] for k in ("lat", "lon", "trk", "gs"))
        xt = geo.cross_track(self.start_lat, self.start_lon, core.trk0[:, :N_AGENTS], lat, lon)
        nominal_trk = fly_straight(core.state0.select((slice(None), slice(0, N_AGENTS))), core.elapsed_s).trk
        dtrk = np.mod(trk - nominal_trk + math.pi, 2 * math.pi) - math.pi
        dv = gs / core.gs0[:, :N_AGENTS] - 1.0
        brg = geo.bearing(lat, lon, self.exit_lat, self.exit_lon)
        dbrg = np.mod(brg - trk + math.pi, 2 * math.pi) - math.pi
        dist = self._exit_distance(s)
        span = max(-cfg.speed_min_frac, cfg.speed_max_frac)
        f = np.stack(
            [xt / (cfg.xtrack_norm_nm * NM), dtrk / math.pi, dv / span, dbrg / math.pi, dist / (cfg.obs_range_nm * NM)],
            axis=-1,
        )
        return np.clip(f, -1.0, 1.0)

    # -- actions ------------------------------------------------------------------------------------
    def decode(self, actions) -> Commands:
        """(B, 2, 3) actions in [-1, 1] -> target track and speed of the agents (others: straight)."""
        core = self.core
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError):  # text, None, ragged lists: not numbers
            raise ValueError("actions must be finite numbers in [-1, 1]") from None
        if a.size != self.num_envs * N_AGENTS * 3:
            raise ValueError(f"actions must have shape ({self.num_envs}, {N_AGENTS}, 3), got {a.shape}")
        a = a.reshape(self.num_envs, N_AGENTS, 3)
        if not np.all(np.isfinite(a)):
            raise ValueError("actions must be finite numbers in [-1, 1]")
        return self._commands(a, core.state, core.gs0)

    def turn_and_speed(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(heading change [rad], speed fraction) of (..., 3) actions (clipped into the box first)."""
        cfg = self.config
        a = np.clip(a, -1.0, 1.0)
        turn = np.clip(np.arctan2(a[..., 0], a[..., 1]), -cfg.max_turn_deg * DEG, cfg.max_turn_deg * DEG)
        return turn, cfg.speed_min_frac + 0.5 * (a[..., 2] + 1.0) * (cfg.speed_max_frac - cfg.speed_min_frac)

    def _commands(self, a: np.ndarray, s: TrafficState, gs0: np.ndarray) -> Commands:
        """Commands of (B', 2, 3) actions for the (B', N) traffic ``s`` with nominal speeds ``gs0``."""
        turn, frac = self.turn_and_speed(a)
        trk = np.full(s.shape, np.nan)
        gs = np.full(s.shape, np.nan)
        # no turn: no track command, so the aircraft keeps flying its great circle (holding the
        # current true track instead would curve it by the meridian convergence)
        trk[:, :N_AGENTS] = np.where(turn == 0.0, np.nan, s.trk[:, :N_AGENTS] + turn)
        gs[:, :N_AGENTS] = gs0[:, :N_AGENTS] * (1.0 + frac)
        return Commands(trk=trk, gs=gs)

    # -- the safety shield ----------------------------------------------------------------------------
    def predicted_induced(
        self, actions: np.ndarray, rows: np.ndarray | None = None, flyout: bool = False
    ) -> tuple[np.ndarray, ...]:
        """What the next decision would count under ``actions`` (B', 2, 3) for ``rows`` (B' row
        indices, repeats allowed; default every row), without stepping: (induced conflicts (B', 2),
        as the ``new_conflicts`` term counts them; new LoS pairs (B',) of the interval, the other
        agent included). Exact: it flies the same simulation the step flies. ``flyout``: also
        (B',) the pairs that lose separation in the fly-out after the interval (the agents handed
        back to their route then, :func:`~skysep.envs.flyout.flyout_conflicts`): what the shield
        compares after the interval's LoS and the induced conflicts."""
        core, cfg = self.core, self.config
        rows = np.arange(self.num_envs) if rows is None else np.asarray(rows, np.int64)
        s = core.state.select(rows)
        adv, after = core.simulate(
            s, self._commands(np.asarray(actions, np.float64), s, core.gs0[rows]), core.config.n_substeps
        )
        once, back = np.unique(rows, return_inverse=True)  # the no-action traffic of each row, once
        nominal = fly_straight(core.state0.select(once), core.elapsed_s[once] + cfg.decision_s)
        conf_nominal = self._agent_conflicts(core.detect(nominal), nominal.shape)[back]
        induced = self._induced(adv.conflicts, conf_nominal, s.shape)
        if flyout:
            lost = self._flyout(rows, after, pairs=True)
            return induced, adv.los_pairs, lost.sum(axis=(1, 2)).astype(np.float64)
        return induced, adv.los_pairs

    def _induced(self, c, conf_nominal, shape) -> np.ndarray:
        """(B, 2) conflicts of each agent with surrounding aircraft whose LoS starts within the
        horizon and that the no-action traffic does not have (``conf_nominal``, its
        :meth:`_agent_conflicts`)."""
        n = shape[1]
        soon = (
            pair_matrix(c, shape, (c.t_in < self.config.new_conflict_horizon_s).astype(np.float64), 0.0)[:, :N_AGENTS]
            > 0
        )
        surrounding = np.arange(n)[None, None, :] >= N_AGENTS
        return (soon & ~conf_nominal & surrounding).sum(axis=2).astype(np.float64)

    def shield(self, actions: np.ndarray) -> np.ndarray:
        """:func:`skysep.envs.shield.shield` of ``actions`` in this env: (B, 2, 3) actions."""
        return shield.shield(self, actions)

    def actions_from_velocity(self, trk_target: np.ndarray, gs_target: np.ndarray) -> np.ndarray:
        """(B, 2, 3) actions that ask for a wanted track and speed of the agents (clipped by the env)."""
        cfg, core = self.config, self.core
        turn = np.mod(trk_target - core.state.trk[:, :N_AGENTS] + math.pi, 2 * math.pi) - math.pi
        frac = gs_target / core.gs0[:, :N_AGENTS] - 1.0
        a2 = np.clip(2.0 * (frac - cfg.speed_min_frac) / (cfg.speed_max_frac - cfg.speed_min_frac) - 1.0, -1.0, 1.0)
        return np.stack([np.sin(turn), np.cos(turn), a2], axis=-1)

    def baseline_actions(self, name: str, rng: np.random.Generator | None = None) -> np.ndarray:
        """(B, 2, 3) actions of a classical baseline: ``none`` (keep track and nominal speed),
        ``random`` (uniform in the box), ``mvp`` (:func:`skysep.conflicts.resolution.mvp_velocity`
        on the agents' current conflicts, as a track and speed), ``turn-right`` / ``turn-left`` (both
        agents turn by :data:`CONSTANT_TURN_DEG` every decision at nominal speed), ``vo``
        (:meth:`vo_tracks` at nominal speed) or ``search`` (:meth:`search_tracks`)."""
        B = self.num_envs
        if name in ("none", "turn-right", "turn-left"):
            turn = math.radians({"none": 0.0, "turn-right": CONSTANT_TURN_DEG, "turn-left": -CONSTANT_TURN_DEG}[name])
            a = np.array([math.sin(turn), math.cos(turn), self.config.a2_nominal])
            return np.broadcast_to(a, (B, N_AGENTS, 3)).copy()
        if name == "random":
            return (rng or np.random.default_rng()).uniform(-1.0, 1.0, (B, N_AGENTS, 3))
        if name == "mvp":
            s = self.core.state
            x, y = self.core.local_xy()
            vx, vy = mvp_velocity(x, y, s.gs * np.sin(s.trk), s.gs * np.cos(s.trk), self._conf, self.config.rpz_nm * NM)
            vx, vy = vx[:, :N_AGENTS], vy[:, :N_AGENTS]
            return self.actions_from_velocity(np.arctan2(vx, vy), np.hypot(vx, vy))
        if name == "vo":
            return self.actions_from_velocity(self.vo_tracks(), self.core.gs0[:, :N_AGENTS])
        if name == "search":
            return self.actions_from_velocity(self.search_tracks(), self.core.gs0[:, :N_AGENTS])
        raise ValueError(f"unknown baseline {name!r}; expected none, random, mvp, turn-right, turn-left, vo or search")

    def search_tracks(self, holds=SEARCH_HOLDS, offsets_deg=SEARCH_OFFSETS_DEG) -> np.ndarray:
        """(B, 2) tracks of a receding-horizon search on the env's own simulation (the reference for
        what the simulator allows). Each agent holds one macro-action -- a fixed track
        ``offsets_deg`` off its direct route to the exit point (as bearing now), at nominal speed --
        for one of ``holds`` decisions (the same for both), then both fly the env's fly-out (direct
        to the exit, :func:`~skysep.envs.flyout.flyout_conflicts`). Every joint macro-action
        (3 x 3 offsets x 2 holds) is flown on copies of the rows with the core's own code (the
        longer hold continues the shorter's copies); the one with the fewest LoS pair events, then
        no conflict left after the fly-out, then the least offset x hold, is chosen (ties: the
        shorter hold, all direct first) and its first decision returned. Compute per decision:
        ``rows x 9`` simulations of ``max(holds)`` decisions and one fly-out per hold."""
        cfg, core = self.config, self.core
        B, a = self.num_envs, slice(0, N_AGENTS)
        off = np.radians(np.asarray(offsets_deg, np.float64))
        off = off[np.argsort(np.abs(off), kind="stable")]  # direct first, so ties keep the least deviation
        grid = np.stack(np.meshgrid(off, off, indexing="ij"), axis=-1).reshape(-1, N_AGENTS)
        K = grid.shape[0]
        rep = np.repeat(np.arange(B), K)
        s = core.state.select(rep)
        elat, elon, gs0 = self.exit_lat[rep], self.exit_lon[rep], core.gs0[rep][:, a]
        trk = np.full(s.shape, np.nan)
        gs = np.full(s.shape, np.nan)
        trk[:, a] = geo.bearing(s.lat[:, a], s.lon[:, a], elat, elon) + np.tile(grid, (B, 1))
        gs[:, a] = gs0
        commands = Commands(trk=trk, gs=gs)
        prev = (core.los_prev[rep].copy(), core.nmac_prev[rep].copy())
        los = np.zeros(B * K)
        keys, done = [], 0  # per hold: (offset x hold, a conflict left, LoS pair events), (B, K) each
        dev = np.degrees(np.abs(grid).sum(axis=1))
        for hold in sorted(holds):
            adv, s = core.simulate(s, commands, (hold - done) * core.config.n_substeps, prev)
            done = hold
            los = los + adv.los_pairs
            left = flyout_conflicts(
                s, elat, elon, gs0, cfg.minima, core.config.limits, cfg.decision_s, cfg.flyout_max_s
            )
            keys.append((np.tile(dev * hold, B).reshape(B, K), left.reshape(B, K), los.reshape(B, K)))
        # lexicographic per row: LoS pair events, a conflict left, then offset x hold; a stable sort,
        # so ties go to the shorter hold, then the candidate listed first
        pick = np.lexsort([np.concatenate(k, axis=1) for k in zip(*keys)], axis=-1)[:, 0] % K
        return trk[:, a].reshape(B, K, N_AGENTS)[np.arange(B), pick]

    def vo_tracks(self, horizon_s: float = VO_HORIZON_S) -> np.ndarray:
        """(B, 2) tracks of the ``vo`` baseline: :func:`skysep.conflicts.resolution.vo_track` for
        each agent at its nominal speed, every aircraft within the vertical minimum over the horizon
        an intruder, the other agent a reciprocal one (the surrounding traffic does not manoeuvre),
        candidates within the env's ±``max_turn_deg`` every :data:`VO_STEP_DEG`, the track direct
        to the exit point preferred (the route the fly-out hands back to)."""
        cfg, core = self.config, self.core
        s = core.state
        rel = relative(s, N_AGENTS)
        vx, vy = s.gs * np.sin(s.trk), s.gs * np.cos(s.trk)
        a = slice(0, N_AGENTS)
        dvs = s.vs[:, None, :] - s.vs[:, a, None]
        near = rel.valid & vertical_overlap(rel.dalt, dvs, cfg.hpz_ft * FT, horizon_s)
        agents = np.arange(s.shape[1]) < N_AGENTS
        lat, lon = s.lat[:, a], s.lon[:, a]
        step = VO_STEP_DEG
        offsets = step * np.arange(-int(cfg.max_turn_deg // step), int(cfg.max_turn_deg // step) + 1)
        return vo_track(
            rel.dx,
            rel.dy,
            rel.dvx + vx[:, a, None],
            rel.dvy + vy[:, a, None],
            vx[:, a],
            vy[:, a],
            core.gs0[:, a],
            s.trk[:, a],
            geo.bearing(lat, lon, self.exit_lat, self.exit_lon),
            near,
            near & agents[None, None, :],
            cfg.rpz_nm * NM,
            horizon_s,
            offsets,
            factor=VO_FACTOR,
        )

    # -- API ------------------------------------------------------------------------------------------
    def reset(self, seed: int | None = None):
        self.core.reset(seed)
        self._start_rows(np.ones(self.num_envs, bool))
        self._conf = self.core.detect()
        clear = ~self._agent_conflicts(self._conf, self.core.state.shape).any(axis=(1, 2))
        return self._observe(), {"scenario": self.core.scenario.copy(), "clear": clear}

    def reset_rows(self, rows: np.ndarray) -> np.ndarray:
        """Start the next episode on the rows where ``rows`` (bool (B,)) is True: their nominal
        routes and episode totals start afresh (what auto-reset does; a face that resets rows itself,
        as TorchRL's partial resets do, calls it). Returns every row's observation."""
        rows = np.asarray(rows, bool)
        if rows.any():
            self.core.reset_rows(rows)
            self._start_rows(rows)
            self._conf = self.core.detect()
        return self._observe()

    def observe_traffic(self, state: TrafficState, decisions=0):
        """(obs, info) of traffic flown elsewhere (:meth:`BatchedCore.load_traffic`): ``state``
        (B, N) in the slots of the env's rows, ``decisions`` (B,) into each episode (the nominal
        route's track is that many decision intervals on from the episode start); ``info["clear"]``:
        no agent in conflict. Equal to what :meth:`step` returns when ``state`` is the env's own
        state after that step (tested)."""
        self.core.load_traffic(state, decisions)
        self._conf = self.core.detect()
        clear = ~self._agent_conflicts(self._conf, state.shape).any(axis=(1, 2))
        return self._observe(), {"clear": clear}

    def _strength(self, s: TrafficState) -> np.ndarray:
        """(B, 2) sum of each agent's interdependency weights with every other active aircraft."""
        rel_d = geo.distance(s.lat[:, :N_AGENTS, None], s.lon[:, :N_AGENTS, None], s.lat[:, None, :], s.lon[:, None, :])
        dv = s.alt[:, None, :] - s.alt[:, :N_AGENTS, None]
        _, _, w = pair_weights(rel_d, dv, self.config.thresholds)
        n = s.shape[1]
        ok = s.active[:, None, :] & ~np.eye(N_AGENTS, n, dtype=bool)[None]
        return np.where(ok, w, 0.0).sum(axis=2)

    @staticmethod
    def _agent_conflicts(c, shape: tuple[int, int]) -> np.ndarray:
        """(B, 2, N) bool of a (B, N) state's conflicts ``c``: agent i in conflict with slot j."""
        return pair_matrix(c, shape, 1.0, 0.0)[:, :N_AGENTS] > 0

    def step(self, actions):
        cfg, core = self.config, self.core
        B = self.num_envs
        before = core.state
        dist_before = self._exit_distance(before)
        adv = core.advance(self.decode(actions))
        self._conf = c = adv.conflicts
        s = core.state
        n = s.shape[1]
        # the no-action case: everyone straight and level from the episode start, flown exactly
        nominal = fly_straight(core.state0, core.elapsed_s)
        conf_now = self._agent_conflicts(c, (B, n))
        new_conf = self._induced(c, self._agent_conflicts(core.detect(nominal), (B, n)), (B, n))
        strength, strength0 = self._strength(s), self._strength(nominal)
        n_conf = conf_now.sum(axis=2).astype(np.float64)
        # deviation and fuel
        lat, lon, trk, gs = (getattr(s, k)[:, :N_AGENTS] for k in ("lat", "lon", "trk", "gs"))
        trk0, gs0 = core.trk0[:, :N_AGENTS], core.gs0[:, :N_AGENTS]
        xt = geo.cross_track(self.start_lat, self.start_lon, trk0, lat, lon)
        dev = rewards.heading_deviation_deg(trk, nominal.trk[:, :N_AGENTS])  # the route's course here
        dv = gs / gs0 - 1.0
        progress = dist_before - self._exit_distance(s)
        ff = interp_table(self.fuel, gs / gs0)
        ff0 = interp_table(self.fuel, np.ones_like(gs))
        fuel_used = ff * cfg.decision_s  # speed changes within the interval are a few seconds: v at its end
        extra = np.maximum(fuel_used - ff0 * progress / gs0, 0.0)
        terms = rewards.enroute_terms(
            cfg,
            n_conf,
            rewards.most_severe_dcpa(c, s.shape)[:, :N_AGENTS],
            rewards.first_t_in(c, s.shape)[:, :N_AGENTS],
            adv.los_s[:, :N_AGENTS],
            xt,
            dev,
            dv,
            extra,
            ff0,
            new_conf,
            strength,
            strength0,
        )
        # episode end: clear over the look-ahead, and still clear once flown back to the route
        clear = ~conf_now.any(axis=(1, 2))
        terminated = clear.copy()
        if clear.any():
            terminated[clear] = ~self._flyout(np.flatnonzero(clear))
        rew = rewards.total(terms)
        truncated = (core.t_decisions >= cfg.max_decisions) & ~terminated
        if truncated.any():  # cut off: the LoS its fly-out meets count in the episode, as for UAVs
            self._count_flyout_los(np.flatnonzero(truncated), adv)
        self._accumulate(
            {
                "episode_return": rew,
                "episode_los": adv.los_events[:, :N_AGENTS],
                "episode_los_s": adv.los_s[:, :N_AGENTS],
                "episode_nmac": adv.nmac_events[:, :N_AGENTS],
                "episode_extra_fuel_kg": extra,
                "episode_new_conflicts": new_conf,
                "episode_min_dist_m": adv.min_dist_m[:, :N_AGENTS],
                "episode_max_heading_dev_deg": dev,
                "episode_los_pairs": adv.los_pairs,
                "episode_nmac_pairs": adv.nmac_pairs,
                "episode_flown_m": geo.distance(before.lat[:, :N_AGENTS], before.lon[:, :N_AGENTS], lat, lon),
            }
        )
        # extra track: the path flown plus the direct route from here to the exit point, minus the
        # nominal route's length (the fly-out hands back direct to the exit)
        extra_track = self.totals["episode_flown_m"] + self._exit_distance(s) - gs0 * cfg.horizon_s
        info = {
            "reward_terms": terms,
            "n_conflicts": n_conf,
            "new_conflicts": new_conf,
            "cross_track_m": xt,
            "heading_dev_deg": dev,
            "speed_change": dv,
            "extra_fuel_kg": extra,
            "extra_track_m": extra_track,
            "strength": strength,
            "strength_nominal": strength0,
            "los_events": adv.los_events[:, :N_AGENTS],
            "los_s": adv.los_s[:, :N_AGENTS],
            "nmac_events": adv.nmac_events[:, :N_AGENTS],
            "min_dist_m": adv.min_dist_m[:, :N_AGENTS],
            "los_pair_events": adv.los_pairs,
            "nmac_pair_events": adv.nmac_pairs,
            "clear": clear,
            "solved": terminated & (self.totals["episode_los_pairs"] == 0),
            "decisions": core.t_decisions.copy(),
            "scenario": core.scenario.copy(),
            **{name: total.copy() for name, total in self.totals.items()},
        }
        obs = self._observe()
        done = terminated | truncated
        if self.auto_reset and done.any():
            info["final_obs"] = obs
            obs = self.reset_rows(done)
        return obs, rew.astype(np.float32), terminated, truncated, info

    def _count_flyout_los(self, rows: np.ndarray, adv) -> None:
        """Add to ``adv`` (this step's :class:`~skysep.envs.core.Advance`) the LoS that the fly-out
        of ``rows`` (truncated episodes) meets: each agent pair newly losing separation once (a LoS
        under way is not counted again), its agents' ``los_events`` too. At the time limit the
        nominal route has reached the exit point, so this fly-out heads for the route's point one
        more time limit on (the same great circle, twice as far from the start)."""
        cfg, core = self.config, self.core
        a = slice(0, N_AGENTS)
        elat, elon = geo.destination(
            self.start_lat[rows], self.start_lon[rows], core.trk0[rows][:, a], core.gs0[rows][:, a] * 2 * cfg.horizon_s
        )
        lost = flyout_conflicts(
            core.state.select(rows),
            elat,
            elon,
            core.gs0[rows][:, :N_AGENTS],
            cfg.minima,
            core.config.limits,
            cfg.decision_s,
            cfg.flyout_max_s,
            pairs=True,
        )
        new = lost & ~(core.los_prev[rows] | core.los_prev[rows].transpose(0, 2, 1))
        adv.los_pairs[rows] += new.sum(axis=(1, 2))
        adv.los_events[rows] += new.sum(axis=2) + new.sum(axis=1)

    def _flyout(self, rows: np.ndarray, state: TrafficState | None = None, pairs: bool = False) -> np.ndarray:
        """:func:`skysep.envs.flyout.flyout_conflicts` of the ``rows`` (their traffic now, or
        ``state``: copies of them elsewhere): True where the traffic, flown back to the route,
        still meets a conflict (``pairs``: the (B', N, N) pairs that lose separation)."""
        cfg, core = self.config, self.core
        return flyout_conflicts(
            core.state.select(rows) if state is None else state,
            self.exit_lat[rows],
            self.exit_lon[rows],
            core.gs0[rows][:, :N_AGENTS],
            cfg.minima,
            core.config.limits,
            cfg.decision_s,
            cfg.flyout_max_s,
            pairs=pairs,
        )
