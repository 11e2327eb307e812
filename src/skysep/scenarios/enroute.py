"""Algorithm 1 of the report (§6): pairwise en-route conflict augmentation, with an 80/20 split.

Base scenarios are one conflict pair plus surrounding traffic in conflict with nobody: from a
traffic snapshot (:func:`bases_from_snapshot`, conflicts found by the engine) or synthetic
(:func:`synthetic_bases`). :func:`augment` then, for each base scenario and each of its two
conflict aircraft, removes the other one and CRECONFs a new intruder with an intrusion angle
in [0, 30, 45, 60, 90] deg (random side), CPA in [1, 2, 4] NM and time to LoS in
[60, 120, 300, 600, 1200] s, keeping the surrounding traffic. Not every permutation: each
(base, aircraft) gets a few distinct combinations drawn without replacement, ``count`` in all
(about 1,000 by default). A combination whose intruder conflicts with the surrounding traffic
is rejected and the next one drawn, so each scenario has exactly one conflict -- the report's
"only one initial conflict" -- checked with the engine over a look-ahead that covers t_los and
the whole 20 min en-route episode (``clean_horizon_s``, 22 min).
Angle 0 (same track) needs a speed difference: the intruder then flies faster or slower by
10 kt up to the edge of its cruise envelope (the report's 40-80 kt overtake does not fit inside
one type's cruise envelope at one level), the target's speed otherwise.

Types, levels and speeds stay inside each type's flight envelope
(:mod:`skysep.traffic.performance`: A320 at FL250-FL350, A333 at FL360-FL400, cruise Mach and CAS
limits from OpenAP with margins), so a performance model -- BlueSky's included -- flies them as
written; the scenario parameters list the fleet and its ranges.

:func:`split` assigns whole base scenarios to train or test (default 80/20), so no test
scenario shares its surrounding traffic with a training one.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from skysep.conflicts.detection import detect
from skysep.conflicts.minima import SeparationMinima
from skysep.scenarios.creconf import CPA_SIDES, creconf
from skysep.scenarios.scenario import IntendedConflict, Scenario
from skysep.scenarios.synthetic import random_box
from skysep.traffic import performance
from skysep.traffic.state import TrafficState
from skysep.units import DEG, FT, KT, NM

ANGLES_DEG = (0.0, 30.0, 45.0, 60.0, 90.0)
CPAS_NM = (1.0, 2.0, 4.0)
TLOS_S = (60.0, 120.0, 300.0, 600.0, 1200.0)


@dataclass(frozen=True)
class EnrouteConfig:
    """Parameters of Algorithm 1 and of the synthetic base scenarios."""

    count: int = 1000
    """Augmented scenarios to make."""
    n_base: int = 100
    """Synthetic base scenarios (ignored when bases are given)."""
    n_surrounding: int = 30
    """Surrounding aircraft drawn per synthetic base (those in conflict are dropped)."""
    box_nm: float = 300.0
    """Side of the box of a synthetic base [NM]."""
    test_fraction: float = 0.2
    """Fraction of base scenarios held out for testing."""
    rpz_nm: float = 5.0
    """Protected radius [NM]."""
    hpz_ft: float = 1000.0
    """Protected half height [ft]."""
    lookahead_s: float = 300.0
    """Detection look-ahead stored with the scenarios [s]."""
    clean_horizon_s: float = 1320.0
    """The intended pair must be the only conflict of the intruder over at least this horizon [s]
    (flying straight): the 20 min of an en-route episode plus 2 min, so an episode starts with
    exactly one conflict whatever its t_los (the env's look-ahead, :mod:`skysep.envs.enroute_pair`)."""
    cpa_side: str = "fixed"
    """``fixed``: every intruder's closest point of approach on CRECONF's side of its target
    (Algorithm 1; a constant right turn of both aircraft resolves most pairs); ``random``: either
    side with equal odds (creconf's ``side``; recorded in each conflict's ``side``)."""

    def __post_init__(self) -> None:
        if self.cpa_side not in CPA_SIDES:
            raise ValueError(f"EnrouteConfig.cpa_side must be 'fixed' or 'random', got {self.cpa_side!r}")


def _minima(cfg: EnrouteConfig, lookahead_s: float | None = None) -> SeparationMinima:
    return SeparationMinima.enroute(
        horizontal_m=cfg.rpz_nm * NM, vertical_m=cfg.hpz_ft * FT, lookahead_s=lookahead_s or cfg.lookahead_s
    )


def fleet_summary() -> list[dict]:
    """The en-route fleet for scenario parameters: type, levels, cruise TAS window at each end."""
    out = []
    for t, lo, hi in performance.ENROUTE_FLEET:
        e = performance.envelope(t)
        tas = [performance.cruise_tas_range(t, fl * 100.0 * FT) for fl in (lo, hi)]
        out.append(
            {
                "type": t,
                "fl": [lo, hi],
                "ceiling_ft": round(e.ceiling_m / FT),
                "mach_max": round(min(e.cruise_mach_max, e.mmo - performance.MACH_MARGIN), 3),
                "cas_max_kt": round(performance.CAS_FRACTION * e.vmo_ms / KT, 1),
                "tas_kt_at_fl_min": [round(float(v) / KT, 1) for v in tas[0]],
                "tas_kt_at_fl_max": [round(float(v) / KT, 1) for v in tas[1]],
            }
        )
    return out


def synthetic_bases(cfg: EnrouteConfig, seed=None, first: int = 0) -> list[Scenario]:
    """Synthetic base scenarios: a conflict pair at the box centre plus conflict-free traffic.
    ``first``: number of the first base (ids ``base-NNNN``, aircraft ``BNNNN..``), so sets made in
    parts have unique ids."""
    rng = np.random.default_rng(seed)
    check = _minima(cfg, 1500.0)
    out = []
    for b in range(first, first + cfg.n_base):  # one base scenario per iteration; each is vectorised inside
        lat0, lon0 = rng.uniform(45.0, 55.0), rng.uniform(-5.0, 15.0)
        sur = random_box(
            cfg.n_surrounding, cfg.box_nm, center_lat_deg=lat0, center_lon_deg=lon0, climbing_fraction=0.0, seed=rng
        )
        sur_types = performance.fleet_type(sur.alt / FT / 100.0)
        sur = sur.replace(
            id=np.char.add(f"B{b:04d}S", np.arange(sur.n).astype(str)),
            type=sur_types,
            gs=performance.draw_cruise_speed(sur_types, sur.alt, rng),
        )
        fl_a = float(rng.integers(25, 41) * 10)
        type_a = performance.fleet_type(fl_a)
        gs_a = performance.draw_cruise_speed(type_a, fl_a * 100.0 * FT, rng)
        a = TrafficState.from_aviation(
            [f"B{b:04d}A"], [lat0], [lon0], [fl_a * 100.0], [gs_a[0] / KT], [rng.uniform(0, 360)], 0.0, str(type_a[0])
        )
        angle = rng.uniform(20.0, 160.0) * rng.choice([-1.0, 1.0])
        bb = creconf(
            a, angle * DEG, rng.uniform(0.0, 4.0) * NM, rng.uniform(60.0, 300.0), cfg.rpz_nm * NM, ids=[f"B{b:04d}B"]
        )
        pair = TrafficState.concat([a, bb])
        allac = TrafficState.concat([pair, sur])
        c = detect(allac, check)
        busy = c.in_conflict(allac.n)
        keep = np.r_[True, True, ~busy[2:]]
        # the pair itself must be in conflict and with nobody else
        out.append(
            Scenario(
                id=f"base-{b:04d}",
                state=allac.select(keep),
                generator="enroute-synthetic-base",
                params={"pair": [str(a.id[0]), str(bb.id[0])]},
                seed=None,
                minima={},
            )
        )
    return out


def bases_from_snapshot(
    state: TrafficState, radius_nm: float = 100.0, cfg: EnrouteConfig | None = None, name: str = "snap"
) -> list[Scenario]:
    """Base scenarios from real traffic: each conflict pair (look-ahead ``cfg.lookahead_s``) whose
    two aircraft are in no other conflict, with the aircraft within ``radius_nm`` of the pair's
    first aircraft that are in conflict with nobody over the episode (``cfg.clean_horizon_s``,
    flying straight): :func:`augment` can then place an intruder whose conflict is the only one."""
    from skysep import geo, units

    cfg = cfg or EnrouteConfig()
    c = detect(state, _minima(cfg))
    degree = np.bincount(np.r_[c.i, c.j], minlength=state.n)
    clean = np.flatnonzero((degree[c.i] == 1) & (degree[c.j] == 1))
    if not clean.size:
        return []
    busy = detect(state, _minima(cfg, max(cfg.lookahead_s, cfg.clean_horizon_s))).in_conflict(state.n)
    out = []
    for k in clean:  # one base per clean conflict pair
        i, j = int(c.i[k]), int(c.j[k])
        near = units.at_most(geo.distance(state.lat[i], state.lon[i], state.lat, state.lon), radius_nm * NM)
        sur = np.flatnonzero(near & ~busy)
        idx = np.r_[i, j, sur[(sur != i) & (sur != j)]]
        out.append(
            Scenario(
                id=f"{name}-{state.id[i]}-{state.id[j]}",
                state=state.select(idx),
                generator="enroute-snapshot-base",
                params={"pair": [str(state.id[i]), str(state.id[j])]},
                minima={},
            )
        )
    return out


SNAPSHOT_WINDOW = 240
"""Snapshots resampled at a time by :func:`bases_from_traffic` (a day of traffic never sits in memory whole)."""


def bases_from_traffic(
    samples,
    cfg: EnrouteConfig | None = None,
    snapshot_s: float = 60.0,
    radius_nm: float = 100.0,
    filters=None,
    max_gap_s: float | None = 600.0,
    name: str = "rt",
) -> list[Scenario]:
    """Base scenarios from recorded traffic (a :class:`~skysep.traffic.trajectories.Samples`): the
    traffic every ``snapshot_s`` through the period (resampled, ``filters``: FL250 and up by
    default), and in each snapshot the clean conflict pairs (:func:`bases_from_snapshot`). A pair is
    taken once, at the first snapshot that finds it (the most warning, its surrounding traffic as
    then). Types OpenAP does not know are flown as the fleet type of their level
    (:func:`skysep.traffic.performance.enroute_types`). Each base's ``params`` hold the pair, the
    snapshot's ``time_s`` (seconds, since the Unix epoch for ISO tables) and ``time`` as text."""
    from skysep.traffic.tables import format_instant
    from skysep.traffic.trajectories import Filters, check_period, instant_span, resample, window_samples

    cfg = cfg or EnrouteConfig()
    filters = filters or Filters()
    check_period(samples, snapshot_s)
    k_lo, k_hi = instant_span(samples, snapshot_s)
    seen: set[tuple[str, str]] = set()
    out: list[Scenario] = []
    for a in range(k_lo, k_hi, SNAPSHOT_WINDOW):  # a window of snapshots at a time
        span = (a, min(a + SNAPSHOT_WINDOW, k_hi))
        grid = resample(window_samples(samples, snapshot_s, span), snapshot_s, filters, max_gap_s, span=span)
        for k in range(grid.n_steps):  # one vectorised detection per snapshot
            state = grid.state_at(k)
            if state.n < 2:
                continue
            state = state.replace(type=performance.enroute_types(state.type, state.alt))
            t = float(grid.times[k])
            for base in bases_from_snapshot(state, radius_nm, cfg, name=f"{name}-{span[0] + k:07d}"):
                key = tuple(sorted(base.params["pair"]))
                if key in seen:
                    continue
                seen.add(key)
                params = {**base.params, "time_s": t, "time": format_instant(t, samples.time_kind)}
                out.append(Scenario(**{**vars(base), "params": params}))
    return out


def split_by_time(
    scenarios: list[Scenario],
    base_times: dict[str, float],
    test_fraction: float = 0.2,
    block_s: float = 3600.0,
    time_kind: str = "iso",
    seed=None,
) -> tuple[list[str], list[str], list[int]]:
    """(train ids, test ids, test blocks): a split of scenarios from recorded traffic by time of
    day, so no test conflict shares a ``block_s`` block (an hour by default) with a training one.
    A scenario's block is that of its base's snapshot (``base_times[scenario.base]``): the block of the
    UTC time of day for ISO tables, of the time itself for tables in seconds. Whole blocks, in a
    seeded random order, go to test until it holds ``test_fraction`` of the scenarios; at least
    one block stays for training. ValueError when the scenarios fall in one block."""
    if not 0.0 <= test_fraction < 1.0:
        raise ValueError(f"split: test_fraction must be in [0, 1), got {test_fraction}")
    if not block_s > 0:
        raise ValueError(f"split: the time block must be > 0 s, got {block_s:g}")
    t = np.array([float(base_times[s.base]) for s in scenarios])
    if time_kind == "iso":
        t = np.mod(t, 86400.0)
    block = np.floor(t / block_s).astype(np.int64)
    blocks, count = np.unique(block, return_counts=True)
    if test_fraction == 0.0:
        return [s.id for s in scenarios], [], []
    if blocks.size < 2:
        raise ValueError(f"all the conflicts fall in one time block of {block_s:g} s")
    order = np.random.default_rng(seed).permutation(blocks.size)
    test: list[int] = []
    n = 0
    for k in order[:-1]:  # the last block of the order always trains
        if n >= test_fraction * len(scenarios):
            break
        test.append(int(blocks[k]))
        n += int(count[k])
    held = np.isin(block, test)
    return [s.id for s, h in zip(scenarios, held) if not h], [s.id for s, h in zip(scenarios, held) if h], sorted(test)


def augment(bases: list[Scenario], cfg: EnrouteConfig | None = None, seed=None, progress=None) -> list[Scenario]:
    """Algorithm 1 (see module docstring). ``progress(n)`` is called with each new scenario count."""
    cfg = cfg or EnrouteConfig()
    if not bases:
        raise ValueError("augment: no base scenarios (no clean conflict pair found)")
    rng = np.random.default_rng(seed)
    combos = [(a, c, t) for a in ANGLES_DEG for c in CPAS_NM for t in TLOS_S]
    per = math.ceil(cfg.count / (2 * len(bases)))
    params = {
        **asdict(cfg),
        "angles_deg": list(ANGLES_DEG),
        "cpas_nm": list(CPAS_NM),
        "tlos_s": list(TLOS_S),
        "fleet": fleet_summary(),
    }
    mins = {"rpz_nm": cfg.rpz_nm, "hpz_ft": cfg.hpz_ft, "lookahead_s": cfg.lookahead_s}
    out: list[Scenario] = []
    for base in bases:  # per base scenario and conflict aircraft: a few vectorised detections
        pair = base.params["pair"]
        for keep_id, drop_id in ((pair[0], pair[1]), (pair[1], pair[0])):
            s = base.state
            target = s.select(s.id == keep_id)
            others = s.select((s.id != keep_id) & (s.id != drop_id))
            made = 0
            for ci in rng.permutation(len(combos)):
                if made == per or len(out) == cfg.count:
                    break
                ang, cpa, tl = combos[ci]
                side = rng.choice([-1.0, 1.0])
                cpa_side = rng.choice([-1.0, 1.0]) if cfg.cpa_side == "random" else 1.0  # no draw when fixed
                gs_i = None
                if ang == 0.0:  # overtake: a speed difference inside the type's cruise envelope
                    lo, hi = performance.cruise_tas_range(str(target.type[0]), target.alt)
                    room = np.where(side > 0, hi - target.gs, target.gs - lo)
                    if room[0] < 10.0 * KT:
                        side = -side
                        room = np.where(side > 0, hi - target.gs, target.gs - lo)
                    if room[0] < 10.0 * KT:
                        continue
                    gs_i = target.gs + side * rng.uniform(10.0 * KT, room)
                intr = creconf(
                    target,
                    side * ang * DEG,
                    cpa * NM,
                    tl,
                    cfg.rpz_nm * NM,
                    intruder_gs=gs_i,
                    ids=[f"{keep_id}_X{made + 1}"],
                    side=cpa_side,
                )
                scen_state = TrafficState.concat([target, intr, others])
                c = detect(scen_state, _minima(cfg, max(cfg.lookahead_s, tl + 120.0, cfg.clean_horizon_s)))
                if not (len(c) == 1 and c.i[0] == 0 and c.j[0] == 1):
                    continue  # the intruder meets surrounding traffic too: draw another combination
                made += 1
                out.append(
                    Scenario(
                        id=f"enr-{len(out) + 1:05d}",
                        state=scen_state,
                        conflicts=(
                            IntendedConflict(
                                target=keep_id,
                                intruder=str(intr.id[0]),
                                angle_deg=side * ang if ang else 0.0,
                                dcpa_nm=cpa,
                                tlos_s=tl,
                                intruder_gs_kt=None if gs_i is None else float(gs_i[0] / KT),
                                side=int(cpa_side) if cfg.cpa_side == "random" else None,
                            ),
                        ),
                        generator="enroute-algorithm1",
                        params=params,
                        seed=None if isinstance(seed, np.random.Generator) else seed,
                        base=base.id,
                        minima=mins,
                    )
                )
                if progress is not None:
                    progress(len(out))
    return out


def split(scenarios: list[Scenario], test_fraction: float = 0.2, seed=None) -> tuple[list[str], list[str]]:
    """(train ids, test ids): whole base scenarios go to one side (test ~ ``test_fraction``)."""
    if not 0.0 <= test_fraction < 1.0:
        raise ValueError(f"split: test_fraction must be in [0, 1), got {test_fraction}")
    rng = np.random.default_rng(seed)
    groups = sorted({s.base or s.id for s in scenarios})
    order = rng.permutation(len(groups))
    n_test = int(round(test_fraction * len(groups)))
    test_groups = {groups[k] for k in order[:n_test]}
    train = [s.id for s in scenarios if (s.base or s.id) not in test_groups]
    test = [s.id for s in scenarios if (s.base or s.id) in test_groups]
    return train, test
