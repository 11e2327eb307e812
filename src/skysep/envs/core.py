"""The batched simulator every skysep environment stands on (report §5, §7).

B scenarios x N aircraft are one (B, N) :class:`~skysep.traffic.state.TrafficState`; the first
``n_agents`` slots of each row are the agents, the others fly straight (surrounding traffic),
padding slots are ``active=False``. :meth:`BatchedCore.advance` moves the traffic under
:class:`~skysep.traffic.kinematics.Commands` for one decision interval in sub-steps of
``substep_s`` with :func:`~skysep.traffic.kinematics.step`'s per-aircraft code, samples LoS and
NMAC events and their durations after every sub-step with the rule of
:func:`~skysep.conflicts.detection.separation`, and predicts the conflicts at the end of the
interval with :func:`~skysep.conflicts.detection.detect`'s per-pair code -- all in one compiled
pass over the rows (:func:`_decision_kernel`; tested equal to those public functions composed).
There is no Python loop over scenarios or aircraft.

Scenarios come from a :class:`ScenarioPool` (a scenario file, or a generator run once with a
seed). Row ``b``'s ``k``-th episode plays pool scenario ``h(h(h(seed) + b) + k) mod P`` (h: splitmix64),
so the episodes of a row do not depend on the batch size: a B = 1 environment with seed s plays
exactly the episodes of row 0 of a batched one with seed s (tested). For evaluation,
``sequential=True`` plays the pool in order instead (B = P rows: every scenario exactly once).
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass, field, fields

import numba
import numpy as np

from skysep._jit import njit, one_thread
from skysep.conflicts.detection import Conflicts
from skysep.conflicts.minima import SeparationMinima
from skysep.conflicts.pairs import PairTraffic, geodetic_offset, pair_cpa, pair_minima, pair_template
from skysep.resources import check_memory
from skysep.scenarios.scenario import Scenario
from skysep.traffic.kinematics import (
    Commands,
    KinematicLimits,
    flat_commands,
    flat_traffic,
    step_limits,
    step_one,
    unflat,
)
from skysep.traffic.state import TrafficState
from skysep.units import EARTH_RADIUS_M


def splitmix64(x: np.ndarray) -> np.ndarray:
    """The splitmix64 finaliser (Steele et al. 2014), vectorised on uint64: a counter-based hash.
    numpy has no vectorised counter-based generator that takes one key per element."""
    z = np.asarray(x, dtype=np.uint64) + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@dataclass(frozen=True, eq=False)
class ScenarioPool:
    """Scenarios stacked as one (P, N) state (padded), with their ids and the agent count."""

    state: TrafficState
    ids: tuple[str, ...]
    n_agents: int

    @classmethod
    def from_scenarios(
        cls, scenarios: list[Scenario], n_agents: int, where: str = "scenarios", padded: bool = False
    ) -> ScenarioPool:
        """The pool of ``scenarios`` whose first ``n_agents`` slots are the agents; ``padded``: a
        scenario may have fewer aircraft (a mixed-N set), its missing agents inactive slots."""
        if not scenarios:
            raise ValueError(f"{where}: no scenarios")
        small = [s.id for s in scenarios if s.state.n < n_agents]
        if small and not padded:
            raise ValueError(f"{where}: scenario {small[0]!r} has fewer than {n_agents} aircraft")
        state = TrafficState.stack([s.state for s in scenarios], width=n_agents)
        return cls(state, tuple(s.id for s in scenarios), n_agents)

    @property
    def size(self) -> int:
        return int(self.state.shape[0])

    def pick(self, seed: int, rows: np.ndarray, episode: np.ndarray, sequential: bool = False) -> np.ndarray:
        """Pool index of each row's ``episode``-th episode (see the module docstring). ``sequential``:
        ``(row + episode * B) mod P`` instead, so B rows play every scenario once, in order (evaluation)."""
        if sequential:
            return ((rows + episode * rows.size) % self.size).astype(np.int64)
        h = splitmix64(np.full(rows.shape, seed & 0xFFFFFFFFFFFFFFFF, dtype=np.uint64))
        h = splitmix64(h + rows.astype(np.uint64))
        h = splitmix64(h + episode.astype(np.uint64))
        return (h % np.uint64(self.size)).astype(np.int64)


@dataclass(frozen=True)
class CoreConfig:
    """Timing, minima and limits of a batched simulation."""

    minima: SeparationMinima = field(default_factory=SeparationMinima.uav)
    """Separation minima: LoS, NMAC and the conflict look-ahead."""
    decision_s: float = 3.0
    """Decision interval [s]."""
    substep_s: float = 1.0
    """Kinematics/LoS sub-step [s]; ``decision_s`` must be a whole multiple of it."""
    max_decisions: int = 20
    """Truncation after this many decisions."""
    clear_decisions: int = 5
    """Terminated after this many consecutive decisions with no conflict of any agent."""
    limits: KinematicLimits = field(default_factory=KinematicLimits)
    """Turn, acceleration and climb limits of the point-mass model."""
    agent_pairs_only: bool = False
    """Detect (and measure separation) only for pairs that involve an agent: the surrounding
    traffic's conflicts among itself are nobody's business in the env (en-route: 61 of 496 pairs)."""

    def __post_init__(self) -> None:
        if not (self.decision_s > 0 and self.substep_s > 0):
            raise ValueError(
                f"CoreConfig: decision_s and substep_s must be > 0, got {self.decision_s}, {self.substep_s}"
            )
        n = self.decision_s / self.substep_s
        if abs(n - round(n)) > 1e-9:
            raise ValueError(
                f"CoreConfig.decision_s ({self.decision_s}) must be a multiple of substep_s ({self.substep_s})"
            )
        if self.max_decisions < 1 or self.clear_decisions < 1:
            raise ValueError("CoreConfig: max_decisions and clear_decisions must be >= 1")

    @property
    def n_substeps(self) -> int:
        return int(round(self.decision_s / self.substep_s))


@dataclass(frozen=True, eq=False)
class Advance:
    """What one decision interval did, as (B, ...) arrays."""

    conflicts: Conflicts
    """Conflicts predicted at the end of the interval (look-ahead of the minima)."""
    adjacency: np.ndarray
    """(B, N, N) bool conflict graph at the end of the interval (no self-loops)."""
    los_events: np.ndarray
    """(B, N) new losses of separation each aircraft entered during the interval."""
    los_s: np.ndarray
    """(B, N) seconds each aircraft spent in LoS during the interval (sub-step resolution)."""
    nmac_events: np.ndarray
    """(B, N) new NMACs each aircraft entered during the interval."""
    los_pairs: np.ndarray
    """(B,) new losses of separation during the interval, each pair counted once."""
    nmac_pairs: np.ndarray
    """(B,) new NMACs during the interval, each pair counted once."""
    min_dist_m: np.ndarray
    """(B, N) smallest horizontal distance to any aircraft within the vertical minimum seen at the
    sub-steps (inf where none)."""


BYTES_PER_CELL = 200
"""Memory of a step per (row, slot, slot) cell: the (B, N, N) LoS/NMAC/distance matrices, the
pair arrays of ``separation`` and ``detect`` and the observations built from them."""

BYTES_PER_SLOT = 1_000
"""Memory per (row, slot): states, nominal routes, observations. Both constants bound the peak of
``tracemalloc`` over construction, reset and four steps: UAV env (B = 512, N = 4/16/24) 143 B per
cell + 263 B per slot; en-route (B = 512, 32 slots, agent pairs only) 1,477 B per slot in all
(``tests/test_hostile.py::test_the_environment_memory_estimate_bounds_what_a_step_uses``)."""


ONE_THREAD_WORK = 6144
"""Decision-kernel calls of fewer (row x (slots + pairs) x sub-steps) units than this run on the
calling thread alone (:func:`skysep._jit.one_thread`; ``benchmarks/envs.py --threads``)."""


def estimated_bytes(num_envs: int, n: int) -> int:
    """Memory a :class:`BatchedCore` of ``num_envs`` rows of ``n`` slots needs to step."""
    return int(num_envs) * n * (BYTES_PER_CELL * n + BYTES_PER_SLOT)


class BatchedCore:
    """The (B, N) simulation: state, nominal routes, episode counters, auto-reset."""

    def __init__(self, pool: ScenarioPool, config: CoreConfig, num_envs: int = 1, sequential: bool = False):
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        n = pool.state.shape[1]
        check_memory(
            f"{int(num_envs):,} scenarios at once of {n} aircraft slots",
            estimated_bytes(num_envs, n),
            "fewer scenarios at once (num_envs / --num-envs) or fewer aircraft per scenario",
        )
        self.pool, self.config, self.num_envs = pool, config, int(num_envs)
        self.sequential = sequential
        """Play the pool in order (row b, episode k: scenario b + k B) rather than hashed."""
        self.n = pool.state.shape[1]
        self.n_agents = pool.n_agents
        self.seed = 0
        self.episode = np.zeros(self.num_envs, np.int64)
        self.scenario = np.zeros(self.num_envs, np.int64)
        self._state: TrafficState | None = None
        self._stale = np.ones(self.num_envs, bool)
        """Rows whose conflicts in the buffers below are not those of the current state."""
        self._pairs = pair_template(self.n, self.detect_agents)
        P = self._pairs[0].size
        self._keep = np.zeros(self.num_envs * P, bool)
        self._vals = np.zeros((self.num_envs * P, 6))
        self._adj = np.zeros((self.num_envs, self.n, self.n), bool)
        self.state0: TrafficState | None = None
        """Each row's traffic at its episode start (the no-action case flies it straight)."""
        shape = (self.num_envs, self.n)
        self.trk0, self.gs0 = np.zeros(shape), np.zeros(shape)
        """Nominal (episode-start) track [rad] and ground speed [m/s] of every slot."""
        self.lat0, self.lon0 = np.zeros(self.num_envs), np.zeros(self.num_envs)
        """Origin of each row's local plane [rad]: the first agent's start."""
        self.t_decisions = np.zeros(self.num_envs, np.int64)
        self.clear_streak = np.zeros(self.num_envs, np.int64)
        self.los_prev = np.zeros((self.num_envs, self.n, self.n), bool)
        self.nmac_prev = np.zeros((self.num_envs, self.n, self.n), bool)

    def require_reset(self) -> None:
        """One clear error for a use before the first ``reset``, not a None deep inside."""
        if self._state is None:
            raise RuntimeError(
                "the environment has not been reset: call reset() before step(), an action or a baseline"
            )

    @property
    def state(self) -> TrafficState:
        """The (B, N) traffic now."""
        self.require_reset()
        return self._state

    @state.setter
    def state(self, value: TrafficState) -> None:
        self._state = value
        self._stale[:] = True

    # -- resets -----------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        """Start every row on its first episode of ``seed`` (0 when None)."""
        self.seed = 0 if seed is None else int(seed)
        self.episode[:] = 0
        self.scenario = self.pool.pick(self.seed, np.arange(self.num_envs), self.episode, self.sequential)
        self.state = self.pool.state.select(self.scenario)
        self.state0 = self.state
        self._episode_start(np.ones(self.num_envs, bool))

    def reset_rows(self, rows: np.ndarray) -> None:
        """Start the next episode on the rows where ``rows`` (bool (B,)) is True."""
        if not rows.any():
            return
        self.episode = np.where(rows, self.episode + 1, self.episode)
        self.scenario = np.where(
            rows, self.pool.pick(self.seed, np.arange(self.num_envs), self.episode, self.sequential), self.scenario
        )
        idx = np.flatnonzero(rows)
        fresh = self.pool.state.select(self.scenario[idx])
        self._state = _set_rows(self._state, idx, fresh)
        self._stale[idx] = True
        self.state0 = _set_rows(self.state0, idx, fresh)
        self._episode_start(rows)

    def _episode_start(self, rows: np.ndarray) -> None:
        s = self.state
        r = rows[:, None]
        self.trk0 = np.where(r, s.trk, self.trk0)
        self.gs0 = np.where(r, s.gs, self.gs0)
        self.lat0 = np.where(rows, s.lat[:, 0], self.lat0)
        self.lon0 = np.where(rows, s.lon[:, 0], self.lon0)
        self.t_decisions = np.where(rows, 0, self.t_decisions)
        self.clear_streak = np.where(rows, 0, self.clear_streak)
        self.los_prev[rows] = False
        self.nmac_prev[rows] = False

    def load_traffic(self, state: TrafficState, decisions: np.ndarray | int) -> None:
        """Replace the traffic of every row by ``state`` (the rows' and slots' shape, the same
        aircraft in the same slots), ``decisions`` (B,) into their episodes: traffic flown by
        another simulator (BlueSky), observed as this core would observe its own. The episodes'
        starts (nominal tracks, origins) stay; LoS under way stays as it was."""
        self.require_reset()
        if state.shape != self._state.shape:
            raise ValueError(f"load_traffic: state has shape {state.shape}, the core's rows are {self._state.shape}")
        if not np.array_equal(state.id, self._state.id):
            raise ValueError("load_traffic: the state's aircraft ids are not the core's, slot for slot")
        self.state = state
        self.t_decisions = np.broadcast_to(np.asarray(decisions, np.int64), (self.num_envs,)).copy()

    # -- geometry ---------------------------------------------------------------------------
    def local_xy(self) -> tuple[np.ndarray, np.ndarray]:
        """(east, north) [m] of every aircraft on the flat plane of its row's origin (first agent's
        start): equirectangular, exact enough for the few-km extent of an episode's traffic."""
        s = self.state
        dlon = np.mod(s.lon - self.lon0[:, None] + np.pi, 2 * np.pi) - np.pi
        return EARTH_RADIUS_M * dlon * np.cos(self.lat0)[:, None], EARTH_RADIUS_M * (s.lat - self.lat0[:, None])

    @property
    def elapsed_s(self) -> np.ndarray:
        """(B,) seconds since each row's episode start."""
        return self.t_decisions * self.config.decision_s

    @property
    def detect_agents(self) -> int | None:
        """The ``agents`` argument of :func:`detect` under :attr:`CoreConfig.agent_pairs_only`."""
        return self.n_agents if self.config.agent_pairs_only else None

    def detect(self, state: TrafficState | None = None, minima: SeparationMinima | None = None) -> Conflicts:
        """Conflicts of ``state`` (default: the current one) under the core's pair rule: exactly
        :func:`~skysep.conflicts.detection.detect`'s (its per-pair kernel), batched. For the
        current state only the rows changed since the last detection (reset rows) are detected
        again."""
        if state is None and minima is None:
            return self._run(self._state, Commands(), 0, self.config.minima, self._stale)[0]
        return self._run(self.state if state is None else state, Commands(), 0, minima or self.config.minima)[0]

    # -- stepping ---------------------------------------------------------------------------
    def advance(self, commands: Commands) -> Advance:
        """Fly one decision interval under ``commands`` (see the module docstring): LoS, NMAC and
        the minimum separation are sampled after every sub-step (detection's own LoS/NMAC rule, no
        prediction); the conflicts are predicted once, at the end of the interval."""
        conf, adj, state, ev = self._run(
            self._state, commands, self.config.n_substeps, self.config.minima, np.ones(self.num_envs, bool)
        )
        self.t_decisions = self.t_decisions + 1
        return Advance(conf, adj, *ev)

    def predict(self, state: TrafficState, commands: Commands) -> Advance:
        """What :meth:`advance` would do to ``state`` (any (B', N) state, e.g. copies of some rows
        under candidate commands) with no LoS carried in; the core does not change."""
        conf, adj, _, ev = self._run(state, commands, self.config.n_substeps, self.config.minima)
        return Advance(conf, adj, *ev)

    def simulate(
        self,
        state: TrafficState,
        commands: Commands,
        n_substeps: int,
        prev: tuple[np.ndarray, np.ndarray] | None = None,
        tail: bool = False,
    ) -> tuple[Advance, TrafficState]:
        """Any (B', N) ``state`` (copies of rows: a planner's candidates) flown ``n_substeps``
        sub-steps under ``commands`` with the core's own code, LoS / NMAC flags ``prev`` carried in
        (and updated in place); returns what happened and the state after. The core does not change.
        ``tail``: a row's sub-steps after all its aircraft have settled are sampled on straight
        relative motion (:func:`_decision_kernel`), for long fly-outs."""
        conf, adj, after, ev = self._run(state, commands, int(n_substeps), self.config.minima, prev=prev, tail=tail)
        return Advance(conf, adj, *ev), after

    def fly_on(self, rows: np.ndarray, commands: Commands, duration_s: float, tail: bool = False) -> Advance:
        """The traffic of ``rows`` (indices) flown on for ``duration_s`` (whole sub-steps) under
        ``commands`` -- the fly-out after an episode's last decision -- with the LoS and NMAC that
        are under way carried in, so one that continues is not counted again; the core does not
        change. ``tail``: as :meth:`simulate`'s."""
        n_sub = int(round(duration_s / self.config.substep_s))
        conf, adj, _, ev = self._run(
            self._state.select(rows),
            commands,
            n_sub,
            self.config.minima,
            prev=(self.los_prev[rows].copy(), self.nmac_prev[rows].copy()),
            tail=tail,
        )
        return Advance(conf, adj, *ev)

    def _run(
        self,
        state: TrafficState,
        commands: Commands,
        n_substeps: int,
        m: SeparationMinima,
        rows: np.ndarray | None = None,
        prev: tuple[np.ndarray, np.ndarray] | None = None,
        tail: bool = False,
    ):
        """The fused decision kernel: ``n_substeps`` sub-steps of ``state``, then detection. With
        ``rows`` (bool (B,)) the state is the core's own: only those rows are run, the core's
        conflict buffers updated and its state replaced; without, ``state`` is any other (B, N)
        state (fresh buffers, nothing of the core changes; ``prev``: its LoS / NMAC flags of the
        last sub-step, (B, N, N) each, else none)."""
        cfg = self.config
        B, n = state.shape
        if n != self.n:  # the kernel's pair template is the core's
            raise ValueError(f"BatchedCore: a state of {n} aircraft slots, expected {self.n}")
        ti, tj = self._pairs
        P = ti.size
        own = rows is not None
        if own:
            keep, vals, adj = self._keep, self._vals, self._adj
            los_prev, nmac_prev = self.los_prev, self.nmac_prev
        else:
            rows = np.ones(B, bool)
            keep, vals, adj = np.zeros(B * P, bool), np.empty((B * P, 6)), np.zeros((B, n, n), bool)
            los_prev, nmac_prev = prev if prev is not None else (np.zeros((B, n, n), bool), np.zeros((B, n, n), bool))
        flat = flat_traffic(state)
        buf = DecisionBuffers(
            los_prev,
            nmac_prev,
            los_events=np.zeros(B * n),
            nmac_events=np.zeros(B * n),
            los_s=np.zeros(B * n),
            los_pairs=np.zeros(B),
            nmac_pairs=np.zeros(B),
            min_dist=np.full(B * n, np.inf),
            keep=keep,
            vals=vals,
            adj=adj,
        )
        one_thread(
            _decision_kernel,
            int(np.count_nonzero(rows)) * (n + P) * max(int(n_substeps), 1),
            ONE_THREAD_WORK,
            rows,
            flat,
            flat_commands(commands, (B, n)),
            int(n_substeps),
            float(cfg.substep_s),
            step_limits(cfg.limits),
            ti,
            tj,
            n,
            pair_minima(m),
            buf,
            bool(tail),
        )
        sel = np.flatnonzero(keep)
        p = sel % P
        conf = Conflicts.from_values(sel // P, ti[p], tj[p], vals[sel])
        los_events, nmac_events, los_s = buf.los_events, buf.nmac_events, buf.los_s
        los_pairs, nmac_pairs, min_dist = buf.los_pairs, buf.nmac_pairs, buf.min_dist
        if n_substeps:
            state = unflat(state, flat)
        if own:
            self._state = state
            self._stale[rows] = False
        min_dist = min_dist.reshape(B, n)
        if self.detect_agents is not None:  # only the agents' separation is measured
            min_dist[:, self.detect_agents :] = np.inf
        events = (
            los_events.reshape(B, n),
            los_s.reshape(B, n),
            nmac_events.reshape(B, n),
            los_pairs,
            nmac_pairs,
            min_dist,
        )
        return conf, adj.copy() if own else adj, state, events


# One decision interval of every row in one compiled pass: numpy would make ~100 array passes
# per sub-step over (B, N, N) temporaries (the cost of a step at B = 1024, N = 4 was 14 ms, 3 %
# of it arithmetic); here each row's aircraft and pairs are moved, sampled and detected while in
# cache, rows in parallel. Aircraft move with kinematics.step's own per-aircraft code (step_one)
# and pairs are predicted with detection's own per-pair code (pair_cpa), so the environments
# fly and detect exactly as the public functions do.
DecisionBuffers = namedtuple(
    "DecisionBuffers", "los_prev nmac_prev los_events nmac_events los_s los_pairs nmac_pairs min_dist keep vals adj"
)
"""What the fused kernel reads and writes besides the traffic: (B, N, N) LoS / NMAC flags of the
last sub-step (read and updated), the (B * N) events, LoS seconds and nearest distance, the (B,)
pair events, the (B * P) kept flags and (B * P, 6) values of the pair template's pairs at the
end (:data:`~skysep.conflicts.pairs.PAIR_VALUES`) and the (B, N, N) conflict graph."""


SETTLED_TRACK_RAD = 1e-6
"""An aircraft counts as settled (:func:`_decision_kernel`'s ``tail``) when its track is within this
of its target, plus twice the drift of its great-circle course over one sub-step (``gs dt
|tan(lat)| / R_E``: the step model flies a great circle each sub-step and turns back onto the
target track at the next, so on track it sits that far off it -- 1.8e-6 rad at 20 kt heading west
at 48 N), at its target speed (within 1e-9 m/s) and at a constant vertical speed."""


@njit(nogil=True)
def _settled(k, lat, gs, trk, vs, alt, ctrk, cgs, calt, dt, lim):
    """Whether aircraft ``k`` flies on at constant velocity under its command: on its track (see
    :data:`SETTLED_TRACK_RAD`), at its speed, and climbing at a constant rate (no altitude target,
    or at it and level)."""
    trk_t = trk[k] if math.isnan(ctrk[k]) else ctrk[k]
    drift = 2.0 * gs[k] * dt * abs(math.tan(lat[k])) / EARTH_RADIUS_M
    if abs((trk_t - trk[k] + math.pi) % (2.0 * math.pi) - math.pi) > SETTLED_TRACK_RAD + min(drift, 1e-4):
        return False
    gs_t = max(gs[k] if math.isnan(cgs[k]) else cgs[k], lim.vmin)
    if abs(gs_t - gs[k]) > 1e-9:
        return False
    return math.isnan(calt[k]) or (alt[k] == calt[k] and vs[k] == 0.0)


@njit(nogil=True)
def _sample_pair(b, a, c, i, j, d2, adh, mn, buf, in_los):
    """One sub-step's LoS / NMAC sample of the pair (a, c) of row ``b`` (flat indices i, j) at
    squared horizontal distance ``d2`` and altitude difference ``adh``: detection's LoS/NMAC rule
    (skysep.conflicts.detection), new events counted once per pair, the nearest distance within the
    vertical minimum kept."""
    los = d2 < mn.Rd * mn.Rd and adh < mn.H
    nm = d2 < mn.Rn * mn.Rn and adh < mn.Hn
    if adh < mn.H:  # the nearest aircraft within the vertical minimum
        d = math.sqrt(d2)
        buf.min_dist[i] = min(buf.min_dist[i], d)
        buf.min_dist[j] = min(buf.min_dist[j], d)
    if los and not buf.los_prev[b, a, c]:
        buf.los_events[i] += 1.0
        buf.los_events[j] += 1.0
        buf.los_pairs[b] += 1.0
    if nm and not buf.nmac_prev[b, a, c]:
        buf.nmac_events[i] += 1.0
        buf.nmac_events[j] += 1.0
        buf.nmac_pairs[b] += 1.0
    buf.los_prev[b, a, c] = buf.los_prev[b, c, a] = los
    buf.nmac_prev[b, a, c] = buf.nmac_prev[b, c, a] = nm
    if los:
        in_los[i] = in_los[j] = True


@njit(nogil=True, parallel=True)
def _decision_kernel(rows, st, cmd, n_sub, dt, lim, ti, tj, n, mn, buf, tail):
    """``n_sub`` sub-steps of ``dt`` of the rows where ``rows``, then their conflicts: ``st`` the
    :class:`~skysep.traffic.kinematics.FlatTraffic` (moved in place) under ``cmd``
    (:class:`~skysep.traffic.kinematics.FlatCommands`) within ``lim``; the pairs ``(ti, tj)`` of
    each row of ``n`` slots under the :class:`~skysep.conflicts.pairs.PairMinima` ``mn``; results
    in ``buf`` (:class:`DecisionBuffers`).

    ``tail``: once every aircraft of a row is settled (:func:`_settled`: constant velocity from
    then on), its remaining sub-steps are sampled on each pair's straight relative motion in the
    pair's local plane (detection's flat earth at the settling instant) instead of being flown one by
    one, and its aircraft then make the rest of the interval in one step of the point-mass model
    (a great circle on their track). Same samples, same rule; the positions differ from the
    sub-stepped ones by the flat earth's curvature over the tail (about a centimetre per 100 m of
    separation per km flown; ``tests/envs/test_env_logic.py``)."""
    lat, lon, alt, gs, trk, vs, active = st.lat, st.lon, st.alt, st.gs, st.trk, st.vs, st.active
    ctrk, cgs, calt, cvs = cmd.trk, cmd.gs, cmd.alt, cmd.vs
    los_s, keep, vals, adj = buf.los_s, buf.keep, buf.vals, buf.adj
    B = lat.size // n
    P = ti.size
    ch = np.empty_like(lat)
    sh = np.empty_like(lat)
    vx = np.empty_like(lat)
    vy = np.empty_like(lat)
    tr = PairTraffic(True, lon, lat, ch, sh, vx, vy, alt, vs)
    in_los = np.zeros(lat.size, numba.boolean)
    for b in numba.prange(B):
        if not rows[b]:
            continue
        o = b * n
        done = 0
        while done < n_sub:
            for k in range(o, o + n):
                if active[k]:
                    lat[k], lon[k], alt[k], gs[k], trk[k], vs[k] = step_one(
                        lat[k], lon[k], alt[k], gs[k], trk[k], vs[k], ctrk[k], cgs[k], calt[k], cvs[k], dt, lim
                    )
                ch[k] = math.cos(0.5 * lat[k])
                sh[k] = math.sin(0.5 * lat[k])
                in_los[k] = False
            for q in range(P):
                a, c = ti[q], tj[q]
                i, j = o + a, o + c
                if active[i] and active[j]:
                    # detection's LoS/NMAC rule on its local flat earth (skysep.conflicts.detection)
                    _, dx, dy = geodetic_offset(tr, i, j)
                    _sample_pair(b, a, c, i, j, dx * dx + dy * dy, abs(alt[j] - alt[i]), mn, buf, in_los)
                else:
                    _sample_pair(b, a, c, i, j, np.inf, np.inf, mn, buf, in_los)
            for k in range(o, o + n):
                if in_los[k]:
                    los_s[k] += dt
            done += 1
            if tail and done < n_sub:
                settled = True
                for k in range(o, o + n):
                    if active[k] and not _settled(k, lat, gs, trk, vs, alt, ctrk, cgs, calt, dt, lim):
                        settled = False
                        break
                if settled:
                    break
        rest = n_sub - done
        if rest > 0:  # the settled tail: straight relative motion of every pair, sampled as above
            for k in range(o, o + n):
                course = trk[k] if math.isnan(ctrk[k]) else ctrk[k]
                vx[k] = gs[k] * math.sin(course) if active[k] else 0.0
                vy[k] = gs[k] * math.cos(course) if active[k] else 0.0
            p0 = np.empty((P, 6))
            for q in range(P):
                i, j = o + ti[q], o + tj[q]
                _, dx, dy = geodetic_offset(tr, i, j)
                p0[q, 0], p0[q, 1], p0[q, 2] = dx, dy, alt[j] - alt[i]
                p0[q, 3], p0[q, 4], p0[q, 5] = vx[j] - vx[i], vy[j] - vy[i], vs[j] - vs[i]
            for t in range(1, rest + 1):
                tt = t * dt
                for k in range(o, o + n):
                    in_los[k] = False
                for q in range(P):
                    a, c = ti[q], tj[q]
                    i, j = o + a, o + c
                    if active[i] and active[j]:
                        dx = p0[q, 0] + p0[q, 3] * tt
                        dy = p0[q, 1] + p0[q, 4] * tt
                        _sample_pair(b, a, c, i, j, dx * dx + dy * dy, abs(p0[q, 2] + p0[q, 5] * tt), mn, buf, in_los)
                    else:
                        _sample_pair(b, a, c, i, j, np.inf, np.inf, mn, buf, in_los)
                for k in range(o, o + n):
                    if in_los[k]:
                        los_s[k] += dt
            for k in range(o, o + n):
                if active[k]:
                    lat[k], lon[k], alt[k], gs[k], trk[k], vs[k] = step_one(
                        lat[k], lon[k], alt[k], gs[k], trk[k], vs[k], ctrk[k], cgs[k], calt[k], cvs[k], rest * dt, lim
                    )
                ch[k] = math.cos(0.5 * lat[k])
                sh[k] = math.sin(0.5 * lat[k])
        # the conflicts predicted at the end of the interval: detect's per-pair kernel
        for k in range(o, o + n):
            if n_sub == 0:  # else the last sub-step left them
                ch[k] = math.cos(0.5 * lat[k])
                sh[k] = math.sin(0.5 * lat[k])
            vx[k] = gs[k] * math.sin(trk[k])
            vy[k] = gs[k] * math.cos(trk[k])
        adj[b] = False
        for q in range(P):
            i, j = o + ti[q], o + tj[q]
            keep[b * P + q] = False
            if active[i] and active[j] and pair_cpa(tr, i, j, mn, vals[b * P + q]):
                keep[b * P + q] = True
                adj[b, ti[q], tj[q]] = adj[b, tj[q], ti[q]] = True


@dataclass(frozen=True, eq=False)
class Relative:
    """Every aircraft relative to each of the first K ("observers"), (B, K, N) arrays [m, m/s]."""

    dx: np.ndarray
    """East offset of j from observer i [m] (equirectangular at the pair's mean latitude, as detection)."""
    dy: np.ndarray
    """North offset [m]."""
    dvx: np.ndarray
    """East relative velocity v_j - v_i [m/s]."""
    dvy: np.ndarray
    """North relative velocity [m/s]."""
    dalt: np.ndarray
    """Altitude difference alt_j - alt_i [m]."""
    valid: np.ndarray
    """Both active and j != i."""
    trk: np.ndarray
    """(B, K) observer's track [rad], for its own frame."""


def relative(state: TrafficState, k: int) -> Relative:
    """:class:`Relative` of a (B, N) state for observers ``0..k-1``, on the local flat earth that
    detection uses for a pair (equirectangular at the pair's mean latitude)."""
    lat, lon = state.lat, state.lon
    dlon = np.mod(lon[:, None, :] - lon[:, :k, None] + np.pi, 2 * np.pi) - np.pi
    dx = EARTH_RADIUS_M * dlon * np.cos(0.5 * (lat[:, None, :] + lat[:, :k, None]))
    dy = EARTH_RADIUS_M * (lat[:, None, :] - lat[:, :k, None])
    vx, vy = state.gs * np.sin(state.trk), state.gs * np.cos(state.trk)
    n = state.shape[1]
    valid = state.active[:, None, :] & state.active[:, :k, None] & ~np.eye(k, n, dtype=bool)[None]
    return Relative(
        dx,
        dy,
        vx[:, None, :] - vx[:, :k, None],
        vy[:, None, :] - vy[:, :k, None],
        state.alt[:, None, :] - state.alt[:, :k, None],
        valid,
        state.trk[:, :k],
    )


def _set_rows(state: TrafficState, idx: np.ndarray, fresh: TrafficState) -> TrafficState:
    """``state`` with rows ``idx`` replaced by the rows of ``fresh`` (states are immutable: copies)."""
    out = {}
    for f in fields(TrafficState):
        a = getattr(state, f.name).copy()
        a[idx] = getattr(fresh, f.name)
        out[f.name] = a
    return TrafficState(**out)
