r"""skysep's resolvers -- the shipped policies, a user's ``policy.pt`` and the classical baselines --
acting on traffic flown by another simulator (BlueSky), with no BlueSky import: arrays in, track
and speed commands out. :mod:`skysep.interop.bluesky.plugin` feeds it BlueSky's traffic arrays.

**How a policy sees foreign traffic.** Every decision (the policy's env's ``decision_s``: UAV 3 s,
en-route 15 s) the aircraft that need resolving are cut into the rows the policy was trained on,
and each row is handed to that env's own code (:meth:`UavCompoundVec.observe_traffic`,
:meth:`EnroutePairVec.observe_traffic`), so the observation, the conflict graph and the actions'
meaning are exactly the env's. Nothing of the env's maths is copied here.

* **Episodes.** An aircraft enters an episode when it is in a predicted conflict (the pairs the
  simulator's own detection reports). Its *reference* is taken then: position, altitude, and the
  track and speed it was told to fly (BlueSky: the autopilot's ``ap.trk``/``ap.tas``, the route it
  resumes afterwards) -- the env's episode start, nominal track and speed. It leaves its episode
  after ``clear_decisions`` consecutive decisions in which its row has no conflict (UAV: 5, the
  env's termination rule; en-route: 1), and the simulator resumes its navigation.
* **UAV rows** (DGN, any N): the connected components of the conflict graph, joined with the
  groups of the previous decision (an aircraft stays with the aircraft it is resolving with); each
  component is one row, its aircraft the agents in their order of entry.
* **En-route rows** (MADDPG: two agents among surrounding traffic): each aircraft in an episode has
  one partner; conflicts are paired by urgency (earliest predicted LoS first) among aircraft with
  no partner yet; an aircraft whose conflict partner already acts in another pair gets its own
  row with that partner, and only its own command is used. The ``n_slots - 2`` horizontally
  nearest other aircraft are the row's surrounding traffic.
* **Zones** are the simulator's (BlueSky's ``ZONER``, ``ZONEDH``, ``DTLOOK``): they replace the env
  config's minima, so a policy's features are normalised by the zones in force;
  :attr:`Controller.zone_note` says when they differ from the policy's training zones.

Unknown aircraft types (outside OpenAP) are given ``A320`` in the en-route rows: the type enters only
the env's fuel reward, never an observation.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from skysep.conflicts.minima import SeparationMinima
from skysep.envs.core import ScenarioPool
from skysep.envs.registry import env_kind
from skysep.evaluation.baselines import resolve_policy
from skysep.traffic.performance import envelope
from skysep.traffic.state import TrafficState
from skysep.units import DEG, FPM, FT, KT, NM

UAV_ZONE_MAX_M = 1.0 * NM
"""Zones below this radius are UAV zones: a baseline (no env of its own) then acts in the UAV env."""
ENROUTE_SLOTS = 32
"""Slots of an en-route row: the pair and the 30 nearest aircraft (the training scenarios' width)."""
FALLBACK_TYPE = "A320"


@dataclass(frozen=True)
class Decision:
    """One decision for the ``n`` aircraft given to :meth:`Controller.decide` (their order)."""

    controlled: np.ndarray
    """(n,) bool: aircraft whose track and speed the resolver sets until the next decision."""
    trk_deg: np.ndarray
    """(n,) commanded track [deg, 0-360) (the current track where not controlled)."""
    gs_ms: np.ndarray
    """(n,) commanded ground speed [m/s] (the current one where not controlled)."""
    released: np.ndarray
    """(n,) bool: aircraft that left their episode at this decision (navigation resumes)."""
    rows: int
    """Env rows this decision played."""


@dataclass
class _Ref:
    """An aircraft's episode: its reference (the env's episode start) and bookkeeping."""

    order: int
    t0: float
    lat: float
    lon: float
    alt: float
    trk: float
    gs: float
    type: str
    clear: int = 0
    group: int = -1
    partner: str = ""


class Controller:
    """A policy, a policy file or a baseline (``skysep evaluate``'s names: ``mvp``, ``vo``,
    ``dgn-uav-sides``, a ``policy.pt`` ...) resolving conflicts of external traffic.

    ``minima``: the simulator's zones and look-ahead. ``kind``: the env a baseline acts in
    (``uav_compound`` or ``enroute_pair``; default by the zone: UAV below 1 NM); a learned policy
    acts in the env it was trained in."""

    def __init__(self, spec: str, minima: SeparationMinima, kind: str | None = None, seed: int = 0):
        self.spec = spec
        self.policy, meta = resolve_policy(spec, seed)
        if meta is not None:
            kind = meta["env"]["kind"]
        elif kind is None:
            kind = "uav_compound" if minima.horizontal_m < UAV_ZONE_MAX_M else "enroute_pair"
        self.kind = env_kind(kind)
        base = self.kind.config_from_dict(meta["env"]["config"]) if meta is not None else self.kind.config()
        self.trained_minima = _minima(base)
        self.config = _with_minima(base, minima)
        self.minima = minima
        self.decision_s = float(self.config.decision_s)
        self.clear_decisions = int(getattr(self.config, "clear_decisions", 1))
        self.enroute = self.kind.name == "enroute_pair"
        self.refs: dict[str, _Ref] = {}
        self._entries = 0
        self._groups = 0
        m, t = minima, self.trained_minima
        self.zone_note = (
            ""
            if meta is None
            or np.allclose(
                (m.horizontal_m, m.vertical_m, m.lookahead_s), (t.horizontal_m, t.vertical_m, t.lookahead_s), rtol=1e-6
            )
            else (
                f"{spec} was trained with R = {t.horizontal_m / NM:.4g} NM, H = {t.vertical_m / FT:.4g} ft, "
                f"look-ahead {t.lookahead_s:g} s; the zones now are R = {m.horizontal_m / NM:.4g} NM, "
                f"H = {m.vertical_m / FT:.4g} ft, {m.lookahead_s:g} s (its features are scaled by them)"
            )
        )

    def reset(self) -> None:
        """Forget every episode (a new simulation)."""
        self.refs.clear()

    # -- one decision ------------------------------------------------------------------------------
    def decide(
        self,
        t_s: float,
        ids,
        lat_deg,
        lon_deg,
        alt_m,
        gs_ms,
        trk_deg,
        vs_ms,
        conf_i,
        conf_j,
        t_in_s=None,
        ref_trk_deg=None,
        ref_gs_ms=None,
        types=None,
        can_act=None,
    ) -> Decision:
        """Commands for the traffic now: ``ids`` and its state (deg, m, m/s), the predicted
        conflicts as index pairs ``conf_i``/``conf_j`` (either or both orders) with their time to
        LoS ``t_in_s``, the tracks and speeds each aircraft resumes (``ref_*``, default: current),
        ``types`` and ``can_act`` (False: the aircraft is traffic to the others, never commanded --
        BlueSky's ``RESOOFF``)."""
        ids = np.asarray(ids, dtype=str)
        n = ids.size
        f = lambda v: np.asarray(v, dtype=np.float64).reshape(n)  # noqa: E731
        lat, lon, alt, gs, trk, vs = (f(v) for v in (lat_deg, lon_deg, alt_m, gs_ms, trk_deg, vs_ms))
        ref_trk = trk if ref_trk_deg is None else f(ref_trk_deg)
        ref_gs = gs if ref_gs_ms is None else f(ref_gs_ms)
        types = np.full(n, "", dtype=object) if types is None else np.asarray(types, dtype=str)
        act = np.ones(n, bool) if can_act is None else np.asarray(can_act, bool).reshape(n)
        ci, cj = np.asarray(conf_i, np.int64).ravel(), np.asarray(conf_j, np.int64).ravel()
        tin = np.zeros(ci.size) if t_in_s is None else np.asarray(t_in_s, np.float64).ravel()
        index = {a: k for k, a in enumerate(ids.tolist())}
        for gone in [a for a in self.refs if a not in index]:  # deleted aircraft
            del self.refs[gone]
        for a in [a for a, r in self.refs.items() if r.partner and r.partner not in index]:
            self.refs[a].partner = ""
        # aircraft that enter an episode: in a conflict now, not in one yet, allowed to act
        in_conf = np.zeros(n, bool)
        in_conf[ci], in_conf[cj] = True, True
        for k in np.flatnonzero(in_conf & act):
            a = str(ids[k])
            if a not in self.refs:
                self._entries += 1
                self.refs[a] = _Ref(
                    self._entries,
                    t_s,
                    lat[k],
                    lon[k],
                    alt[k],
                    ref_trk[k],
                    ref_gs[k],
                    str(types[k]),
                )
        now = TrafficState.from_aviation(ids, lat, lon, alt / FT, gs / KT, trk, vs / FPM, types)
        rows = self._enroute_rows(ids, index, ci, cj, tin) if self.enroute else self._uav_rows(ids, index, ci, cj)
        out_trk, out_gs = trk.copy(), gs.copy()
        controlled = np.zeros(n, bool)
        released = np.zeros(n, bool)
        for a in [a for a, r in self.refs.items() if self.enroute and not r.partner]:  # no pair left to resolve
            released[index[a]] = True
            del self.refs[a]
        if rows:
            slots, acting, clear, tc, gc = self._play(rows, now, t_s, index)
            b, w = np.nonzero(acting)
            k = slots[b, w]
            keep = np.isin(ids[k], list(self.refs))
            b, w, k = b[keep], w[keep], k[keep]
            t_k, g_k = tc[b, w], gc[b, w]
            out_trk[k] = np.where(np.isfinite(t_k), np.mod(np.degrees(t_k), 360.0), trk[k])
            out_gs[k] = np.where(np.isfinite(g_k), g_k, gs[k])
            controlled[k] = True
            for a, ok in zip(ids[k].tolist(), clear[b].tolist()):
                r = self.refs[a]
                r.clear = r.clear + 1 if ok else 0
        for k in np.flatnonzero(controlled):
            if self.refs[ids[k]].clear >= self.clear_decisions:
                released[k], controlled[k] = True, False
                out_trk[k], out_gs[k] = trk[k], gs[k]
        for k in np.flatnonzero(released & np.isin(ids, list(self.refs))):
            partner = self.refs.pop(ids[k]).partner
            if partner in self.refs and self.refs[partner].partner == ids[k]:
                self.refs[partner].partner = ""
        return Decision(controlled, out_trk, out_gs, released, len(rows))

    # -- rows --------------------------------------------------------------------------------------
    def _uav_rows(self, ids, index, ci, cj):
        """(slots, acting) per connected component of the conflicts and the previous groups."""
        members = [index[a] for a in self.refs]
        if not members:
            return []
        n = ids.size
        gi, gj = [ci], [cj]
        by_group: dict[int, list[int]] = {}
        for a, r in self.refs.items():
            by_group.setdefault(r.group, []).append(index[a])
        for g, ks in by_group.items():  # keep last decision's groups together
            if g >= 0 and len(ks) > 1:
                gi.append(np.asarray(ks[:-1]))
                gj.append(np.asarray(ks[1:]))
        i, j = np.concatenate(gi), np.concatenate(gj)
        graph = coo_matrix((np.ones(i.size), (i, j)), shape=(n, n))
        _, label = connected_components(graph, directed=False)
        rows = []
        for lab in np.unique(label[members]):
            slots = np.flatnonzero(label == lab)
            slots = slots[np.argsort([self.refs[ids[k]].order if ids[k] in self.refs else 1 << 60 for k in slots])]
            self._groups += 1
            for k in slots:
                if ids[k] in self.refs:
                    self.refs[ids[k]].group = self._groups
            rows.append((slots, np.array([ids[k] in self.refs for k in slots])))
        return rows

    def _enroute_rows(self, ids, index, ci, cj, tin):
        """(slots, acting) per partnered pair: [a, b, nearest others...]."""
        for k in np.argsort(tin, kind="stable"):  # pair the most urgent conflicts first
            a, b = ids[ci[k]], ids[cj[k]]
            ra, rb = self.refs.get(a), self.refs.get(b)
            if ra is not None and rb is not None and not ra.partner and not rb.partner:
                ra.partner, rb.partner = b, a
        for k in np.argsort(tin, kind="stable"):  # a partner already acting in another pair
            for a, b in ((ids[ci[k]], ids[cj[k]]), (ids[cj[k]], ids[ci[k]])):
                r = self.refs.get(a)
                if r is not None and not r.partner:
                    r.partner = b
        pairs = {}
        for a, r in self.refs.items():
            if r.partner:
                key = tuple(sorted((a, r.partner), key=lambda x: self.refs[x].order if x in self.refs else 1 << 60))
                pairs[key] = True
        rows = []
        for a, b in pairs:
            acting = np.array([x in self.refs and self.refs[x].partner == y for x, y in ((a, b), (b, a))])
            rows.append((np.array([index[a], index[b]]), acting))
        return rows

    # -- playing the rows in the policy's env ----------------------------------------------------------
    def _play(self, rows, now: TrafficState, t_s: float, index: dict[str, int]):
        """(slots, acting, clear, commanded track [rad], speed [m/s]) of each row: one env of all
        rows, built from their episode starts, the traffic now loaded into it, the policy's actions
        decoded by the env. Vectorised over rows and slots (a decision of 5,000 en-route aircraft
        plays some 3,000 rows)."""
        B = len(rows)
        if self.enroute:
            pairs = np.array([s for s, _ in rows], np.int64)  # (B, 2)
            width = ENROUTE_SLOTS
            slots = np.concatenate([pairs, _nearest(now, pairs, width - 2)], axis=1)
        else:
            width = max(2, *(s.size for s, _ in rows))  # the env has >= 2 agents
            slots = np.full((B, width), -1, np.int64)
            for b, (sl, _) in enumerate(rows):
                slots[b, : sl.size] = sl
        acting = np.zeros((B, width), bool)
        for b, (_, acts) in enumerate(rows):
            acting[b, : acts.size] = acts
        # each aircraft's reference (episode start), where it is in an episode
        n = now.n
        has = np.zeros(n, bool)
        ref = {k: np.zeros(n) for k in ("t0", "lat", "lon", "alt", "trk", "gs")}
        for a, r in self.refs.items():
            k = index[a]
            has[k] = True
            for name in ref:
                ref[name][k] = getattr(r, name)
        ok = slots >= 0
        take = np.where(ok, slots, 0)
        cur = {f: np.where(ok, getattr(now, f)[take], 0.0) for f in ("lat", "lon", "alt", "gs", "trk", "vs")}
        types = np.where(ok, now.type[take], "").astype(object)  # room for a fallback type
        if self.enroute:
            types[:, :2] = _known(types[:, :2])
        ids = np.where(ok, now.id[take], "")
        current = TrafficState(id=ids, type=types, active=ok, **cur)
        at = ok & has[take]  # slots whose aircraft is in an episode: its reference
        start = current.replace(
            lat=np.where(at, ref["lat"][take] * DEG, current.lat),
            lon=np.where(at, ref["lon"][take] * DEG, current.lon),
            alt=np.where(at, ref["alt"][take], current.alt),
            trk=np.where(at, np.mod(ref["trk"][take] * DEG, 2 * math.pi), current.trk),
            gs=np.where(at, ref["gs"][take], current.gs),
            vs=np.where(at, 0.0, current.vs),
        )
        t0 = np.where(at, ref["t0"][take], np.inf).min(axis=1)
        decisions = np.round((t_s - t0) / self.decision_s).astype(np.int64)
        cfg = self.config
        if not self.enroute:
            cfg = dataclasses.replace(cfg, agents=width)
        pool = ScenarioPool(start, tuple(f"row-{b}" for b in range(B)), 2 if self.enroute else width)
        env = self.kind.vec(B, cfg, scenarios=pool, auto_reset=False, sequential=True)
        env.reset(0)
        obs, info = env.observe_traffic(current, decisions)
        cmd = env.decode(self.policy.act(obs, info.get("adjacency"), env=env))
        trk = np.full((B, width), np.nan) if cmd.trk is None else np.broadcast_to(cmd.trk, (B, width))
        gs = np.full((B, width), np.nan) if cmd.gs is None else np.broadcast_to(cmd.gs, (B, width))
        return slots, acting & ok, np.asarray(info["clear"], bool), trk, gs


def _minima(config) -> SeparationMinima:
    return config.minima


def _with_minima(config, m: SeparationMinima):
    """The env config with the simulator's zones and look-ahead."""
    if hasattr(config, "rpz_nm"):  # en-route: zones in aviation units
        return dataclasses.replace(
            config, rpz_nm=m.horizontal_m / NM, hpz_ft=m.vertical_m / FT, lookahead_s=m.lookahead_s
        )
    return dataclasses.replace(
        config,
        minima=dataclasses.replace(
            config.minima, horizontal_m=m.horizontal_m, vertical_m=m.vertical_m, lookahead_s=m.lookahead_s
        ),
    )


def _nearest(now: TrafficState, pairs: np.ndarray, k: int) -> np.ndarray:
    """(B, k) indices of the ``k`` aircraft horizontally nearest to each pair's first aircraft
    (the pair excluded; -1 where there are fewer), nearest first. A k-d tree on the unit sphere:
    the chord orders aircraft exactly as the great-circle distance does."""
    B, n = pairs.shape[0], now.n
    out = np.full((B, k), -1, np.int64)
    m = min(k, n - 2)
    if m <= 0 or B == 0:
        return out
    cl = np.cos(now.lat)
    xyz = np.stack([cl * np.cos(now.lon), cl * np.sin(now.lon), np.sin(now.lat)], axis=1)
    q = min(n, m + 2)  # the pair itself may be among them
    _, idx = cKDTree(xyz).query(xyz[pairs[:, 0]], k=q)
    idx = np.asarray(idx).reshape(B, q)
    own = (idx == pairs[:, :1]) | (idx == pairs[:, 1:2])
    order = np.argsort(own, axis=1, kind="stable")[:, :m]  # the others, nearest first
    out[:, :m] = np.take_along_axis(idx, order, axis=1)
    return out


def _known(types: np.ndarray) -> np.ndarray:
    """Types with those outside OpenAP replaced by :data:`FALLBACK_TYPE` (one lookup per type)."""
    out = np.asarray(types, dtype=object).copy()
    for t in set(out.ravel().tolist()):
        try:
            envelope(str(t))
        except ValueError:
            out[out == t] = FALLBACK_TYPE
    return out
