"""What-if: a recorded day flown again with a resolution policy (issue 26).

The recorded traffic (resampled every decision interval of the policy's en-route env, 15 s; FL250
and up by default) flies as recorded. At every decision the engine detects conflicts on the
traffic as it now is (:func:`~skysep.conflicts.detection.detect`; R, H and look-ahead as options,
5 NM, 1000 ft, 300 s). Each conflict pair whose two aircraft are free (earliest loss of
separation first, an aircraft in one pair at a time) is handed to the policy: an en-route pair
episode (:class:`~skysep.envs.enroute_pair.EnroutePairVec`, the policy's own env configuration)
starts from the traffic picture at hand-over -- the pair and the aircraft within ``radius_nm``
(the nearest :data:`MAX_SURROUNDING`) --
and the policy steers the pair until the env finds it clear (or its 20 min run out). The pair
holds those headings until it has passed its closest point of approach (plus 30 s: turning back
earlier would meet the other again), then flies direct to the point of its recorded route
``rejoin_s`` ahead, and from there its recorded route again, late (or early) by what the detour
cost. Everyone else stays
on the record; an aircraft back on its route can be handed over again.

The env flies the surrounding traffic straight from the hand-over (what the policy was trained
on); the what-if world flies it as recorded, so the traffic after is judged by detection on the
flown traffic itself, not by the episode's verdict. Every step is one vectorised detection; the
hand-overs of one step play as one batch of episodes.

:func:`run_whatif` returns the traffic before and after (two grids), one row per resolved
aircraft (hand-over time and place, decisions, extra track miles, delay, extra fuel from OpenAP)
and the hand-over log.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from skysep import geo, units
from skysep.conflicts.detection import detect
from skysep.conflicts.minima import SeparationMinima
from skysep.errors import InputError
from skysep.scenarios.scenario import Scenario
from skysep.traffic import performance
from skysep.traffic.state import TrafficState
from skysep.traffic.trajectories import Filters, Samples, TrajectoryGrid, instant_span, resample

FIELDS = ("lat", "lon", "alt", "gs", "trk", "vs")
MAX_SURROUNDING = 48
"""Surrounding aircraft of a hand-over episode: the nearest ones within ``radius_nm``, at most this
many (the policy observes the 4 nearest; dense traffic would pad every episode of a batch to its
largest neighbourhood)."""
BATCH_PAIRS = 64
"""Hand-over episodes played as one batch at most (a busy step hands over more)."""


@dataclass(frozen=True)
class WhatIfConfig:
    """Options of a what-if run (aviation units at this edge)."""

    policy: str = "maddpg-enroute+shield"
    """Any en-route policy or baseline spec (:func:`~skysep.evaluation.baselines.resolve_policy`)."""
    rpz_nm: float = 5.0
    hpz_ft: float = 1000.0
    lookahead_s: float = 300.0
    """Hand-over detection: a pair predicted to lose separation within this look-ahead [s]."""
    radius_nm: float = 100.0
    """Surrounding traffic of a hand-over episode: the aircraft within this distance [NM]."""
    rejoin_s: float = 300.0
    """After resolution, head for the recorded route point this far ahead of the one left [s]."""
    fl_min: float | None = 250.0
    fl_max: float | None = None
    max_gap_s: float = 600.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("rpz_nm", "hpz_ft", "lookahead_s", "radius_nm", "rejoin_s", "max_gap_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"whatif: {name} must be a finite number > 0, got {v!r}")

    @property
    def minima(self) -> SeparationMinima:
        return SeparationMinima.enroute(
            horizontal_m=self.rpz_nm * units.NM, vertical_m=self.hpz_ft * units.FT, lookahead_s=self.lookahead_s
        )


@dataclass(frozen=True, eq=False)
class WhatIfResult:
    before: TrajectoryGrid
    after: TrajectoryGrid
    resolutions: pd.DataFrame
    """One row per resolved aircraft (see :func:`run_whatif`)."""
    decision_s: float


def _policy_and_env_config(spec: str, seed: int):
    from skysep.envs.enroute_pair import EnroutePairConfig, config_from_dict
    from skysep.evaluation.baselines import resolve_policy

    policy, meta = resolve_policy(spec, seed=seed)
    if meta is not None and meta["env"]["kind"] != "enroute_pair":
        raise InputError(f"whatif --policy {spec!r}: resolves {meta['env']['kind']} conflicts, not en-route pairs")
    cfg = config_from_dict(meta["env"]["config"]) if meta is not None else EnroutePairConfig()
    return policy, cfg


class _Record:
    """Each flight's recorded grid rows, by flight and time, for lookups off the grid (a shifted route)."""

    def __init__(self, grid: TrajectoryGrid):
        order = np.lexsort((grid.step, grid.flight))
        self.flight = grid.flight[order]
        self.t = grid.times[grid.step][order]
        self.cols = {f: getattr(grid, f)[order] for f in FIELDS}
        n = grid.flight_ids.size
        self.first = np.searchsorted(self.flight, np.arange(n))
        self.last = np.searchsorted(self.flight, np.arange(n), side="right") - 1

    def end(self, f: int) -> float:
        return float(self.t[self.last[f]]) if self.last[f] >= self.first[f] else -np.inf

    def at(self, f: int, t) -> dict:
        """The flight's recorded state at times ``t`` (linear between grid rows; inside its record)."""
        a, b = self.first[f], self.last[f] + 1
        ts = self.t[a:b]
        out = {}
        for name in FIELDS:
            v = self.cols[name][a:b]
            if name in ("lon", "trk"):  # the short way round
                v = np.unwrap(v)
                out[name] = np.mod(np.interp(t, ts, v) + (np.pi if name == "lon" else 0.0), 2 * np.pi) - (
                    np.pi if name == "lon" else 0.0
                )
            else:
                out[name] = np.interp(t, ts, v)
        return out


class _World:
    """The traffic as it is flown: the record, with the steered flights' own rows from their hand-over on."""

    def __init__(self, grid: TrajectoryGrid):
        self.grid = grid
        n = grid.flight_ids.size
        self.cover_lo = np.full(n, np.iinfo(np.int64).max)  # steps of a flight taken over by its own rows
        self.busy_until = np.full(n, -1)  # last step of a flight's current episode
        self.rows = {k: np.zeros(0) for k in ("flight", "k", *FIELDS)}

    def replace(self, flights: list[int], k_from: int, rows: list[dict]) -> None:
        """Each of ``flights`` flies its ``rows`` (steps k_from ..) from step ``k_from`` on, none of
        the record nor of its earlier rows there: one concatenation and one sort for a step's hand-overs."""
        if not flights:
            return
        f = np.asarray(flights, dtype=np.int64)
        keep = ~(np.isin(self.rows["flight"], f) & (self.rows["k"] >= k_from))
        sizes = [r["k"].size for r in rows]
        for key in self.rows:
            add = np.repeat(f, sizes) if key == "flight" else np.concatenate([r[key] for r in rows])
            self.rows[key] = np.concatenate([self.rows[key][keep], add])
        order = np.argsort(self.rows["k"], kind="stable")
        self.rows = {key: v[order] for key, v in self.rows.items()}
        self.cover_lo[f] = np.minimum(self.cover_lo[f], k_from)

    def state(self, k: int) -> tuple[np.ndarray, TrafficState]:
        """(flight index per aircraft, the traffic at step k)."""
        g = self.grid
        a, b = int(g.offsets[k]), int(g.offsets[k + 1])
        rec = np.arange(a, b)[self.cover_lo[g.flight[a:b]] > k]
        lo, hi = np.searchsorted(self.rows["k"], [k, k + 1])
        flights = np.r_[g.flight[rec], self.rows["flight"][lo:hi].astype(np.int64)]
        cols = {f: np.r_[getattr(g, f)[rec], self.rows[f][lo:hi]] for f in FIELDS}
        types = performance.enroute_types(g.types[flights], cols["alt"])
        return flights, TrafficState(id=g.flight_ids[flights], type=types, active=np.ones(flights.size, bool), **cols)

    def flown(self) -> TrajectoryGrid:
        """The whole period as flown (a grid on the record's steps)."""
        g = self.grid
        step = g.step
        rec = self.cover_lo[g.flight] > step
        k = np.r_[step[rec], self.rows["k"].astype(np.int64)]
        keep = (k >= 0) & (k < g.n_steps)
        fl = np.r_[g.flight[rec], self.rows["flight"].astype(np.int64)][keep]
        cols = {f: np.r_[getattr(g, f)[rec], self.rows[f]][keep] for f in FIELDS}
        k = k[keep]
        order = np.lexsort((fl, k))
        offsets = np.searchsorted(k[order], np.arange(g.n_steps + 1)).astype(np.int64)
        return TrajectoryGrid(
            g.times, offsets, fl[order], g.flight_ids, g.types, *(cols[f][order] for f in FIELDS), g.time_kind
        )


def _pick_pairs(c, flights: np.ndarray, free: np.ndarray) -> list[tuple[int, int]]:
    """Conflict pairs to hand over now: both aircraft free, earliest loss of separation first, an
    aircraft in one pair at most (state indices)."""
    taken: set[int] = set()
    out = []
    for q in np.argsort(c.t_in, kind="stable"):  # a handful of conflicts per step, one pass
        i, j = int(c.i[q]), int(c.j[q])
        if free[i] and free[j] and i not in taken and j not in taken:
            taken.update((i, j))
            out.append((i, j))
    return out


def _episodes(policy, env_cfg, scenarios: list[Scenario], seed: int):
    """Play one hand-over episode per scenario (a batch); per row, the pair's states after each
    decision (list of (decisions, 2) arrays per field), the decisions, solved and LoS."""
    from skysep.envs.enroute_pair import EnroutePairVec

    vec = EnroutePairVec(len(scenarios), env_cfg, scenarios=scenarios, auto_reset=False, sequential=True)
    obs, info = vec.reset(seed)
    B = len(scenarios)
    done = np.zeros(B, bool)
    frames = {f: [] for f in FIELDS}
    n_dec = np.zeros(B, np.int64)
    los = np.zeros(B)
    term_all = np.zeros(B, bool)
    while not done.all():  # decisions, vectorised over the batch
        a = policy.act(obs, info.get("adjacency"), env=vec)
        obs, _, term, trunc, info = vec.step(a)
        s = vec.core.state
        for f in FIELDS:
            frames[f].append(getattr(s, f)[:, :2].copy())
        live = ~done
        n_dec += live
        los += live * np.asarray(info["los_pair_events"], float)
        term_all |= live & term
        done |= term | trunc
    stacked = {f: np.stack(v, axis=1) for f, v in frames.items()}  # (B, decisions, 2)
    return stacked, n_dec, term_all & (los == 0), los


def _pad(a: np.ndarray, n: int) -> np.ndarray:
    """(B, d, 2) decisions padded to ``n`` with the last one (rows past their end are never read)."""
    return a if a.shape[1] == n else np.concatenate([a, np.repeat(a[:, -1:], n - a.shape[1], axis=1)], axis=1)


def _path_nm(lat, lon) -> float:
    return float(geo.distance(lat[:-1], lon[:-1], lat[1:], lon[1:]).sum() / units.NM) if lat.size > 1 else 0.0


def run_whatif(samples: Samples, cfg: WhatIfConfig, period: tuple[float, float] | None = None, progress=None):
    """Fly ``samples`` again with ``cfg.policy`` resolving its conflicts (module docstring).
    ``period`` (t0, t1) in the table's seconds; ``progress(k, n)`` after each step.

    ``resolutions``: one row per resolved aircraft -- ``time``, ``flight_id``, ``other``, ``lat``,
    ``lon`` (deg, at hand-over), ``decisions``, ``solved`` (the episode's verdict), ``episode_los``,
    ``extra_nm`` (flown from hand-over to rejoining minus the recorded route over the same part),
    ``delay_s`` (late at the rejoin point; negative: early), ``extra_fuel_kg`` (OpenAP cruise fuel
    flow, 0.8 MTOW, over the flown part minus over the recorded part), ``rejoined``."""
    policy, env_cfg = _policy_and_env_config(cfg.policy, cfg.seed)
    dt = float(env_cfg.decision_s)
    span = None
    if period is not None:
        k_lo, k_hi = instant_span(samples, dt)
        span = (max(k_lo, int(math.ceil(period[0] / dt - 1e-9))), min(k_hi, int(math.floor(period[1] / dt + 1e-9)) + 1))
        if span[1] <= span[0]:
            raise InputError(f"--period {period[0]:g} .. {period[1]:g}: no traffic then")
    grid = resample(samples, dt, Filters(cfg.fl_min, cfg.fl_max), cfg.max_gap_s, span=span)
    if grid.n_steps == 0 or grid.lat.size == 0:
        raise InputError("whatif: no traffic left after the filters")
    record, world, minima = _Record(grid), _World(grid), cfg.minima
    rows = []
    for k in range(grid.n_steps):  # decisions of the day, in order: each one detection, then the hand-overs
        flights, state = world.state(k)
        if state.n >= 2:
            c = detect(state, minima)
            pairs = _pick_pairs(c, flights, world.busy_until[flights] < k) if len(c) else []
            if pairs:
                rows += _hand_over(pairs, k, flights, state, policy, env_cfg, cfg, grid, record, world)
        if progress is not None:
            progress(k + 1, grid.n_steps)
    res = pd.DataFrame(
        rows,
        columns=["time", "flight_id", "other", "lat", "lon", "decisions", "solved", "episode_los", "extra_nm",
                 "delay_s", "extra_fuel_kg", "rejoined"],
    )  # fmt: skip
    return WhatIfResult(grid, world.flown(), res, dt)


def _hand_over(pairs, k, flights, state, policy, env_cfg, cfg, grid, record, world) -> list:
    """Play the episodes of this step's pairs and give the world their flown rows; the rows of the
    resolutions table."""
    dt = float(env_cfg.decision_s)
    radius = cfg.radius_nm * units.NM
    pi, pj = np.array(pairs, dtype=np.int64).T
    d = geo.distance(state.lat[pi, None], state.lon[pi, None], state.lat[None, :], state.lon[None, :])  # (P, N)
    d[np.arange(pi.size), pi] = d[np.arange(pi.size), pj] = np.inf
    near = np.argsort(d, axis=1, kind="stable")[:, :MAX_SURROUNDING]
    inside = units.at_most(np.take_along_axis(d, near, axis=1), radius)
    scen = [  # one scenario per pair: the pair first, then its nearest surrounding traffic
        Scenario(id=f"h{k}-{i}-{j}", state=state.select(np.r_[i, j, nb[ok]]), generator="enroute-whatif")
        for i, j, nb, ok in zip(pi, pj, near, inside)
    ]
    parts = [
        _episodes(policy, env_cfg, scen[b : b + BATCH_PAIRS], cfg.seed + k + b)
        for b in range(0, len(scen), BATCH_PAIRS)
    ]
    fr = {f: np.concatenate([_pad(p[0][f], max(q[0][f].shape[1] for q in parts)) for p in parts]) for f in FIELDS}
    n_dec, solved, los = (np.concatenate([p[q] for p in parts]) for q in (1, 2, 3))
    hold = _hold_decisions(fr, n_dec, dt)
    t_h = float(grid.times[k])
    out, moved, moved_rows = [], [], []
    for b, (i, j) in enumerate(pairs):  # per resolved pair, then each of its two aircraft
        for slot, (me, other) in enumerate(((i, j), (j, i))):
            f = int(flights[me])
            n = int(n_dec[b])
            path = _held({name: fr[name][b, :n, slot] for name in FIELDS}, int(hold[b]), dt)
            world.busy_until[f] = k + n
            n += int(hold[b])
            k_e = k + n
            t_e = t_h + n * dt
            rows = {"k": np.arange(k + 1, k_e + 1, dtype=float), **path}
            lat_path = np.r_[state.lat[me], path["lat"]]
            lon_path = np.r_[state.lon[me], path["lon"]]
            gs_path = np.r_[state.gs[me], path["gs"]]
            t_target = min(t_e + cfg.rejoin_s, record.end(f))
            rejoined = t_target > t_e
            extra_nm = delay = fuel = 0.0
            if rejoined:  # direct to the recorded route point ahead, then the record, shifted
                tgt = record.at(f, np.array([t_target]))
                lat1, lon1 = path["lat"][-1], path["lon"][-1]
                dist = float(geo.distance(lat1, lon1, tgt["lat"][0], tgt["lon"][0]))
                gs = max(float(tgt["gs"][0]), 50.0 * units.KT)
                t_arrive = t_e + dist / gs
                delay = t_arrive - t_target
                kk = np.arange(k_e + 1, grid.n_steps)
                t = grid.times[0] + kk * dt
                leg = t <= t_arrive
                brg = geo.bearing(lat1, lon1, tgt["lat"][0], tgt["lon"][0])
                frac = np.clip((t[leg] - t_e) / max(t_arrive - t_e, 1e-9), 0.0, 1.0)
                llat, llon = geo.destination(lat1, lon1, brg, frac * dist)
                alt1 = path["alt"][-1]
                legs = {
                    "lat": llat, "lon": llon, "alt": alt1 + frac * (tgt["alt"][0] - alt1),
                    "gs": np.full(frac.size, gs), "trk": np.full(frac.size, brg), "vs": np.zeros(frac.size),
                }  # fmt: skip
                later = ~leg & (t - delay <= record.end(f) + 1e-3)  # a delay of rounding size keeps the last step
                shifted = record.at(f, t[later] - delay)
                for name in FIELDS:
                    rows[name] = np.r_[rows[name], legs[name], shifted[name]]
                rows["k"] = np.r_[rows["k"], kk[leg], kk[later]].astype(float)
                flown_lat = np.r_[lat_path, llat, tgt["lat"]]
                flown_lon = np.r_[lon_path, llon, tgt["lon"]]
                rec_t = np.r_[np.arange(t_h, t_target, dt), t_target]
                rec = record.at(f, rec_t)
                extra_nm = _path_nm(flown_lat, flown_lon) - _path_nm(rec["lat"], rec["lon"])
                typ, alt0 = str(state.type[me]), float(state.alt[me])
                flown = _fuel_kg(typ, alt0, gs_path[1:], np.full(n, dt)) + _fuel_kg(
                    typ, alt0, np.array([gs]), np.array([t_arrive - t_e])
                )
                fuel = flown - _fuel_kg(typ, alt0, rec["gs"][:-1], np.diff(rec_t))
            moved.append(f)
            moved_rows.append(rows)
            out.append(
                {
                    "time": t_h,
                    "flight_id": str(state.id[me]),
                    "other": str(state.id[other]),
                    "lat": float(np.degrees(state.lat[me])),
                    "lon": float(np.degrees(state.lon[me])),
                    "decisions": n,
                    "solved": bool(solved[b]),
                    "episode_los": float(los[b]),
                    "extra_nm": extra_nm,
                    "delay_s": delay,
                    "extra_fuel_kg": fuel,
                    "rejoined": bool(rejoined),
                }
            )
    world.replace(moved, k + 1, moved_rows)
    return out


HOLD_MARGIN_S = 30.0
"""After the closest point of approach, the pair holds its headings this much longer before rejoining [s]."""


def _hold_decisions(fr: dict, n_dec: np.ndarray, dt: float) -> np.ndarray:
    """Per pair: decisions to hold the resolution headings after the episode, until the two have
    passed their closest point of approach (flying straight from the episode's end) plus
    :data:`HOLD_MARGIN_S`: turning back to the route before that would meet the other again. At
    most 80 decisions."""
    last = np.maximum(n_dec - 1, 0)
    b = np.arange(n_dec.size)
    end = {name: fr[name][b, last] for name in FIELDS}  # (B, 2)
    lat, lon = end["lat"], end["lon"]
    dlon = np.mod(lon[:, 1] - lon[:, 0] + np.pi, 2 * np.pi) - np.pi
    dx = units.EARTH_RADIUS_M * dlon * np.cos(0.5 * (lat[:, 0] + lat[:, 1]))
    dy = units.EARTH_RADIUS_M * (lat[:, 1] - lat[:, 0])
    vx, vy = end["gs"] * np.sin(end["trk"]), end["gs"] * np.cos(end["trk"])
    dvx, dvy = vx[:, 1] - vx[:, 0], vy[:, 1] - vy[:, 0]
    v2 = dvx**2 + dvy**2
    tcpa = np.where(v2 > 0, -(dx * dvx + dy * dvy) / np.where(v2 > 0, v2, 1.0), 0.0)
    return np.minimum(np.ceil((np.maximum(tcpa, 0.0) + HOLD_MARGIN_S) / dt), 80).astype(np.int64)


def _held(path: dict, hold: int, dt: float) -> dict:
    """``path`` (the episode's states) followed by ``hold`` decisions straight and level on its last
    track and speed."""
    if hold <= 0:
        return path
    s = np.arange(1, hold + 1) * dt
    gs, trk = path["gs"][-1], path["trk"][-1]
    lat, lon = geo.destination(path["lat"][-1], path["lon"][-1], trk, gs * s)
    add = {"lat": lat, "lon": lon, "alt": np.full(hold, path["alt"][-1]), "gs": np.full(hold, gs),
           "trk": np.full(hold, trk), "vs": np.zeros(hold)}  # fmt: skip
    return {name: np.r_[path[name], add[name]] for name in FIELDS}


def _fuel_kg(aircraft_type: str, alt_m: float, gs_ms: np.ndarray, seconds: np.ndarray) -> float:
    """Cruise fuel [kg] at the ground speeds ``gs_ms`` (TAS = GS, level, 0.8 MTOW) for ``seconds`` each."""
    if gs_ms.size == 0:
        return 0.0
    return float((performance.fuel_flow(aircraft_type, alt_m, gs_ms) * seconds).sum())
