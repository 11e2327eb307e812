"""Algorithm 2 of the report (§6): multi-UAV compound conflicts, vectorised over scenarios.

For each scenario: a reference UAV at (41.4 N, 2.15 E), speed U(spd_min, spd_max), heading
U(1, 360); then, while fewer than ``agents`` UAVs exist: pick a created UAV, a conflict angle
from [0, 45, 90, 135, 180, -45, -135, -90] + U(-10, 10) deg, a severity U(0.1, 1),
d_cpa = R - R * severity, t_los = 15 s, and CRECONF a new UAV; accept it only if it has no
conflict with any created UAV inside the 8 s look-ahead (the report's CONFLICT check),
otherwise sample again. ``cpa_side="random"`` (not the report's) puts each intruder on either
side of its target with equal odds. All scenarios grow together: each round proposes one UAV for every
scenario still short of one and re-samples only the rejected ones.

Two families beyond the report's, for the benchmark (issue 24):

* **mixed N** (``agents_max`` > ``agents``): each scenario's UAV count drawn uniformly in
  [``agents``, ``agents_max``], so one set holds 2 to 12 UAVs (an env plays it with
  ``agents_max`` slots, the smaller scenarios padded with inactive ones);
* **dense shared airspace** (``clusters`` > 1): each scenario is ``clusters`` independent
  Algorithm 2 compound conflicts of ``agents`` UAVs, each moved to a uniform point of a square
  whose side gives ``density_per_km2`` UAVs per km^2 and flown back ``U(0, stagger_s)`` seconds (its
  LoS due that much later), redrawn until no UAV of one cluster has a conflict with another's
  within the look-ahead at the start: several overlapping compound conflicts, not isolated ones.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np

from skysep import geo
from skysep.conflicts.detection import detect
from skysep.conflicts.minima import SeparationMinima
from skysep.scenarios.creconf import CPA_SIDES, creconf
from skysep.scenarios.scenario import IntendedConflict, Scenario
from skysep.traffic.state import TrafficState
from skysep.units import DEG, FT, KT, NM

ANGLES_DEG = (0.0, 45.0, 90.0, 135.0, 180.0, -45.0, -135.0, -90.0)
"""Conflict angles of Algorithm 2 (the report's listing)."""


@dataclass(frozen=True)
class UavConfig:
    """Parameters of Algorithm 2 (defaults: the report's UAV work)."""

    agents: int = 3
    """UAVs per scenario (the report used 3 and 4); any N >= 2."""
    lat_deg: float = 41.4
    """Reference UAV latitude [deg]."""
    lon_deg: float = 2.15
    """Reference UAV longitude [deg]."""
    alt_ft: float = 150.0
    """Altitude of every UAV [ft]."""
    spd_min_kt: float = 5.0
    """Lowest reference speed [kt]."""
    spd_max_kt: float = 15.0
    """Highest reference speed [kt]."""
    angle_jitter_deg: float = 10.0
    """Uniform jitter added to each listed conflict angle [deg]."""
    severity_min: float = 0.1
    """Lowest severity; d_cpa = R - R * severity."""
    tlos_s: float = 15.0
    """Time to loss of separation of each created conflict [s]."""
    rpz_m: float = 240.0
    """Protected radius R [m]."""
    lookahead_s: float = 8.0
    """Look-ahead of the acceptance check [s]."""
    max_rounds: int = 10_000
    """Give up (error) after this many rejection rounds for one agent."""
    patience_rounds: int = 2000
    """Give up at once when this many consecutive rounds accept no proposal at all (hopeless)."""
    cpa_side: str = "fixed"
    """``fixed``: every intruder on CRECONF's side of its target (the report's scenarios; a policy
    that always turns right resolves most of them); ``random``: each intruder's side drawn +-1
    with equal odds (creconf's ``side``), so no one-sided rule does."""

    agents_max: int = 0
    """Mixed N: when > ``agents``, each scenario's UAV count is drawn uniformly in [agents, agents_max]."""
    clusters: int = 1
    """Dense shared airspace: compound conflicts of ``agents`` UAVs per scenario (1: the report's)."""
    density_per_km2: float = 4.0
    """Dense: UAVs per km^2 of the square the clusters are spread over."""
    stagger_s: float = 30.0
    """Dense: each cluster flown back U(0, stagger_s) s, so its LoS come that much later [s]."""

    def __post_init__(self) -> None:
        if self.cpa_side not in CPA_SIDES:
            raise ValueError(f"UavConfig.cpa_side must be 'fixed' or 'random', got {self.cpa_side!r}")
        if self.agents_max and self.agents_max < self.agents:
            raise ValueError(f"UavConfig.agents_max must be 0 or >= agents ({self.agents}), got {self.agents_max}")
        if self.clusters < 1 or (self.clusters > 1 and self.agents_max):
            raise ValueError("UavConfig.clusters must be >= 1, and dense (clusters > 1) sets have one agent count")
        if not (self.density_per_km2 > 0 and self.stagger_s >= 0):
            raise ValueError("UavConfig.density_per_km2 must be > 0 and stagger_s >= 0")

    @property
    def max_uavs(self) -> int:
        """UAV slots an env needs for this config's scenarios."""
        return max(self.agents, self.agents_max) * self.clusters


def generate_uav(
    count: int, config: UavConfig | None = None, seed: int | np.random.Generator | None = None, progress=None
) -> list[Scenario]:
    """``count`` scenarios of ``config.agents`` UAVs in compound conflict (see module docstring).

    ``progress(n_done_agents)`` is called after each agent round when given.
    """
    cfg = config or UavConfig()
    if cfg.agents < 2:
        raise ValueError(f"generate_uav: agents must be >= 2, got {cfg.agents}")
    if count < 1:
        raise ValueError(f"generate_uav: count must be >= 1, got {count}")
    rng = np.random.default_rng(seed)
    if cfg.agents_max > cfg.agents:
        return _mixed(count, cfg, rng, seed, progress)
    if cfg.clusters > 1:
        return _dense(count, cfg, rng, seed, progress)
    n, B = cfg.agents, count
    minima = SeparationMinima.uav(horizontal_m=cfg.rpz_m, lookahead_s=cfg.lookahead_s)
    lat = np.zeros((B, n))
    lon = np.zeros((B, n))
    trk = np.zeros((B, n))
    gs = np.zeros((B, n))
    lat[:, 0] = np.radians(cfg.lat_deg)
    lon[:, 0] = np.radians(cfg.lon_deg)
    gs[:, 0] = rng.uniform(cfg.spd_min_kt, cfg.spd_max_kt, B) * KT
    trk[:, 0] = np.radians(rng.uniform(1.0, 360.0, B))
    alt = np.full((B, n), cfg.alt_ft * FT)
    chosen_rec = np.zeros((B, n), np.int64)
    angle_rec = np.zeros((B, n))
    dcpa_rec = np.zeros((B, n))
    side_rec = np.ones((B, n))
    for k in range(1, n):
        pending = np.arange(B)
        idle = 0
        for _ in range(cfg.max_rounds):
            m = pending.size
            chosen = rng.integers(0, k, m)
            angle = rng.choice(ANGLES_DEG, m) + rng.uniform(-cfg.angle_jitter_deg, cfg.angle_jitter_deg, m)
            severity = rng.uniform(cfg.severity_min, 1.0, m)
            dcpa = cfg.rpz_m - cfg.rpz_m * severity
            side = rng.choice(np.array([-1.0, 1.0]), m) if cfg.cpa_side == "random" else np.ones(m)
            tgt = TrafficState(
                id=np.full(m, "T"),
                lat=lat[pending, chosen],
                lon=lon[pending, chosen],
                alt=alt[pending, chosen],
                gs=gs[pending, chosen],
                trk=trk[pending, chosen],
                vs=np.zeros(m),
                type=np.full(m, ""),
                active=np.ones(m, bool),
            )
            new = creconf(tgt, angle * DEG, dcpa, cfg.tlos_s, cfg.rpz_m, on_degenerate="nan", side=side)
            ok = np.isfinite(new.lat)
            # CONFLICT check: the proposed UAV against the created ones, look-ahead 8 s
            sub = pending[ok]
            cols = lambda a, v: np.concatenate([a[sub, :k], v[ok, None]], axis=1)  # noqa: E731
            trial = TrafficState(
                id=np.broadcast_to(np.arange(k + 1).astype(str), (sub.size, k + 1)),
                lat=cols(lat, new.lat),
                lon=cols(lon, new.lon),
                alt=cols(alt, new.alt),
                gs=cols(gs, new.gs),
                trk=cols(trk, new.trk),
                vs=np.zeros((sub.size, k + 1)),
                type=np.full((sub.size, k + 1), ""),
                active=np.ones((sub.size, k + 1), bool),
            )
            c = detect(trial, minima, method="brute")
            bad = np.zeros(sub.size, bool)
            bad[c.batch[c.j == k]] = True
            accept_local = np.flatnonzero(ok)[~bad]
            acc = pending[accept_local]
            lat[acc, k], lon[acc, k] = new.lat[accept_local], new.lon[accept_local]
            gs[acc, k], trk[acc, k] = new.gs[accept_local], new.trk[accept_local]
            chosen_rec[acc, k], angle_rec[acc, k], dcpa_rec[acc, k] = (
                chosen[accept_local],
                angle[accept_local],
                dcpa[accept_local],
            )
            side_rec[acc, k] = side[accept_local]
            keep = np.ones(m, bool)
            keep[accept_local] = False
            pending = pending[keep]
            idle = 0 if accept_local.size else idle + 1
            if idle >= cfg.patience_rounds:
                raise ValueError(
                    f"generate_uav: UAV {k + 1} of {n}: no proposal accepted in {idle} consecutive rounds "
                    f"({pending.size} of {B} scenarios still short); the conflict check (look-ahead "
                    f"{cfg.lookahead_s:g} s vs t_los {cfg.tlos_s:g} s) rejects them all -- fewer agents "
                    "or a shorter look-ahead"
                )
            if pending.size == 0:
                break
        else:
            raise RuntimeError(
                f"generate_uav: {pending.size} scenarios found no acceptable UAV {k + 1} in {cfg.max_rounds} rounds"
            )
        if progress is not None:
            progress(k)
    ids = np.char.add("UAV", (np.arange(n) + 1).astype(str))
    params = {**asdict(cfg), "angles_deg": list(ANGLES_DEG)}
    mins = {"rpz_nm": cfg.rpz_m / NM, "hpz_ft": minima.vertical_m / FT, "lookahead_s": cfg.lookahead_s}
    width = len(str(B))
    out = []
    for b in range(B):  # packaging one record per scenario (the generation above is vectorised)
        state = TrafficState(
            id=ids,
            lat=lat[b],
            lon=lon[b],
            alt=alt[b],
            gs=gs[b],
            trk=trk[b],
            vs=np.zeros(n),
            type=np.full(n, "M600"),
            active=np.ones(n, bool),
        )
        conf = tuple(
            IntendedConflict(
                target=str(ids[chosen_rec[b, k]]),
                intruder=str(ids[k]),
                angle_deg=float(angle_rec[b, k]),
                dcpa_nm=float(dcpa_rec[b, k] / NM),
                tlos_s=cfg.tlos_s,
                side=int(side_rec[b, k]) if cfg.cpa_side == "random" else None,
            )
            for k in range(1, n)
        )
        out.append(
            Scenario(
                id=f"uav-{b + 1:0{width}d}",
                state=state,
                conflicts=conf,
                generator="uav-algorithm2",
                params=params,
                seed=None if isinstance(seed, np.random.Generator) else seed,
                minima=mins,
            )
        )
    return out


def _renumbered(scenarios: list[Scenario], cfg: UavConfig, seed) -> list[Scenario]:
    width = len(str(len(scenarios)))
    params = {**asdict(cfg), "angles_deg": list(ANGLES_DEG)}
    return [
        Scenario(
            **{
                **vars(s),
                "id": f"uav-{b + 1:0{width}d}",
                "params": params,
                "seed": None if isinstance(seed, np.random.Generator) else seed,
            }
        )
        for b, s in enumerate(scenarios)
    ]


def _mixed(count: int, cfg: UavConfig, rng: np.random.Generator, seed, progress) -> list[Scenario]:
    """Mixed N: each scenario's UAV count drawn in [agents, agents_max], each count's scenarios made
    together (Algorithm 2 as for a fixed N), then put back in the drawn order."""
    n = rng.integers(cfg.agents, cfg.agents_max + 1, count)
    out: list = [None] * count
    for k in np.unique(n):
        where = np.flatnonzero(n == k)
        made = generate_uav(where.size, replace(cfg, agents=int(k), agents_max=0), seed=rng, progress=progress)
        for b, sc in zip(where.tolist(), made):
            out[b] = sc
    return _renumbered(out, cfg, seed)


def _dense(count: int, cfg: UavConfig, rng: np.random.Generator, seed, progress) -> list[Scenario]:
    """Dense shared airspace (module docstring): ``clusters`` compound conflicts per scenario,
    spread and staggered, redrawn (vectorised over the scenarios still failing) until no two
    clusters have a conflict within the look-ahead at the start."""
    K, n = cfg.clusters, cfg.agents
    base = generate_uav(count * K, replace(cfg, clusters=1), seed=rng, progress=progress)
    st = TrafficState.stack([sc.state for sc in base])  # (B K, n): scenario b's clusters are rows b K ..
    lat0, lon0, trk, gs = (getattr(st, f).reshape(count, K, n) for f in ("lat", "lon", "trk", "gs"))
    side_m = 1000.0 * np.sqrt(K * n / cfg.density_per_km2)
    minima = SeparationMinima.uav(horizontal_m=cfg.rpz_m, lookahead_s=cfg.lookahead_s)
    cluster = np.repeat(np.arange(K), n)
    ref_lat, ref_lon = np.radians(cfg.lat_deg), np.radians(cfg.lon_deg)
    lat = np.zeros((count, K, n))
    lon = np.zeros((count, K, n))
    tau = np.zeros((count, K))
    pending = np.arange(count)
    for _ in range(cfg.max_rounds):
        m = pending.size
        east, north = rng.uniform(-0.5, 0.5, (2, m, K)) * side_m
        t = rng.uniform(0.0, cfg.stagger_s, (m, K))
        # back along the track by t (the cluster's LoS t later), then moved by (east, north), on the
        # reference's azimuthal-equidistant plane (distances kept to ~1e-7: a shift of the latitude
        # alone would change the east-west scale by ~1e-4, enough to move the LoS of a slowly
        # closing pair by seconds)
        ex, ny = geo.enu(lat0[pending], lon0[pending], ref_lat, ref_lon)
        back = gs[pending] * t[..., None]
        ex = ex - back * np.sin(trk[pending]) + east[..., None]
        ny = ny - back * np.cos(trk[pending]) + north[..., None]
        plat, plon = geo.enu_inverse(ex, ny, ref_lat, ref_lon)
        trial = TrafficState(
            id=np.broadcast_to(np.arange(K * n).astype(str), (m, K * n)),
            lat=plat.reshape(m, K * n),
            lon=plon.reshape(m, K * n),
            alt=np.full((m, K * n), cfg.alt_ft * FT),
            gs=gs[pending].reshape(m, K * n),
            trk=trk[pending].reshape(m, K * n),
            vs=np.zeros((m, K * n)),
            type=np.full((m, K * n), ""),
            active=np.ones((m, K * n), bool),
        )
        c = detect(trial, minima, method="brute")
        bad = np.zeros(m, bool)
        bad[c.batch[cluster[c.i] != cluster[c.j]]] = True
        ok = pending[~bad]
        lat[ok], lon[ok], tau[ok] = plat[~bad], plon[~bad], t[~bad]
        pending = pending[bad]
        if pending.size == 0:
            break
    else:
        raise ValueError(
            f"generate_uav: {pending.size} dense scenarios found no placement of {K} clusters without a "
            f"conflict between them in {cfg.max_rounds} rounds at {cfg.density_per_km2:g} UAVs/km^2 -- "
            "a lower density or fewer clusters"
        )
    ids = np.char.add("UAV", (np.arange(K * n) + 1).astype(str))
    out = []
    for b in range(count):  # packaging one record per scenario (the placement above is vectorised)
        state = TrafficState(
            id=ids,
            lat=lat[b].reshape(-1),
            lon=lon[b].reshape(-1),
            alt=np.full(K * n, cfg.alt_ft * FT),
            gs=gs[b].reshape(-1),
            trk=trk[b].reshape(-1),
            vs=np.zeros(K * n),
            type=np.full(K * n, "M600"),
            active=np.ones(K * n, bool),
        )
        rename = lambda c, u: str(ids[c * n + int(u[3:]) - 1])  # noqa: E731  (UAVk of cluster c)
        conf = tuple(
            IntendedConflict(
                target=rename(c, ic.target),
                intruder=rename(c, ic.intruder),
                angle_deg=ic.angle_deg,
                dcpa_nm=ic.dcpa_nm,
                tlos_s=float(ic.tlos_s + tau[b, c]),
                side=ic.side,
            )
            for c in range(K)
            for ic in base[b * K + c].conflicts
        )
        out.append(Scenario(id="", state=state, conflicts=conf, generator="uav-algorithm2", minima=base[b * K].minima))
    return _renumbered(out, cfg, seed)


def only_intended_fraction(scenarios: list[Scenario], lookahead_s: float, rpz_m: float = 240.0) -> float:
    """Fraction of scenarios whose conflicts detected at t = 0 (with ``lookahead_s``) are exactly
    the intended ones (as unordered pairs)."""
    if not scenarios:
        return float("nan")
    batch = TrafficState.stack([s.state for s in scenarios])
    c = detect(batch, SeparationMinima.uav(horizontal_m=rpz_m, lookahead_s=lookahead_s), method="brute")
    n = batch.n
    found = c.batch * n * n + c.i * n + c.j
    # intended pairs as the same keys (ids -> slot index per scenario; one record per conflict)
    rec = [
        (b, *sorted((int(np.flatnonzero(s.state.id == k.target)[0]), int(np.flatnonzero(s.state.id == k.intruder)[0]))))
        for b, s in enumerate(scenarios)
        for k in s.conflicts
    ]
    want = np.array([b * n * n + i * n + j for b, i, j in rec], dtype=np.int64)
    n_found = np.bincount(c.batch, minlength=len(scenarios))
    n_want = np.bincount(np.array([r[0] for r in rec], dtype=np.int64), minlength=len(scenarios))
    missing = np.bincount(
        np.array([r[0] for r in rec], dtype=np.int64)[~np.isin(want, found)], minlength=len(scenarios)
    )
    return float(np.mean((n_found == n_want) & (missing == 0)))
