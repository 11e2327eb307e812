"""BlueSky's conflict database from skysep's detection, with no BlueSky import (the plugin's
``CDMETHOD SKYSEP`` returns :func:`conflict_database` from its ``detect``)."""

from __future__ import annotations

import numpy as np

from skysep.conflicts.detection import detect
from skysep.conflicts.minima import SeparationMinima
from skysep.geo import bearing, distance
from skysep.traffic.state import TrafficState


def bluesky_state(ids, lat_deg, lon_deg, alt_m, gs_ms, trk_deg, vs_ms, types=None) -> TrafficState:
    """BlueSky's traffic arrays (deg, m, m/s, deg, m/s) as a skysep state (SI, radians)."""
    ids = np.asarray(ids, dtype=str).reshape(-1)
    n = ids.size
    f = lambda v: np.asarray(v, dtype=np.float64).reshape(n)  # noqa: E731
    return TrafficState(
        id=ids,
        lat=np.radians(f(lat_deg)),
        lon=np.mod(np.radians(f(lon_deg)) + np.pi, 2 * np.pi) - np.pi,
        alt=f(alt_m),
        gs=f(gs_ms),
        trk=np.mod(np.radians(f(trk_deg)), 2 * np.pi),
        vs=f(vs_ms),
        type=np.full(n, "") if types is None else np.asarray(types, dtype=str).reshape(n),
        active=np.ones(n, bool),
    )


def directed_conflicts(state: TrafficState, rpz, hpz, dtlookahead) -> dict[str, np.ndarray]:
    """Every directed conflict pair (i, j) under BlueSky's per-aircraft zones: the pair uses
    max(rpz_i, rpz_j), max(hpz_i, hpz_j) and i's look-ahead, as BlueSky's StateBased does. One
    skysep detection per combination of distinct zone values (one when the zones are global, BlueSky's
    default).
    Arrays ``i``, ``j``, ``tcpa``, ``dcpa``, ``t_in`` (negative in LoS), ``los``."""
    n = state.n
    rpz, hpz, look = (np.broadcast_to(np.asarray(v, np.float64), (n,)) for v in (rpz, hpz, dtlookahead))
    # a pair's zones mix two aircraft's (R of one, H of the other): every combination of the
    # distinct values, each detected once (one combination with global zones)
    grid = np.meshgrid(np.unique(rpz), np.unique(hpz), np.unique(look), indexing="ij")
    triples = np.stack([g.ravel() for g in grid], axis=1) if n >= 2 else np.zeros((0, 3))
    out = {k: [np.zeros(0)] for k in ("i", "j", "tcpa", "dcpa", "t_in", "los")}
    for R, H, T in triples:
        c = detect(state, SeparationMinima(horizontal_m=R, vertical_m=H, lookahead_s=T))
        for i, j in ((c.i, c.j), (c.j, c.i)):  # BlueSky records each conflict from both sides
            keep = (np.maximum(rpz[i], rpz[j]) == R) & (np.maximum(hpz[i], hpz[j]) == H) & (look[i] == T)
            for k, v in (("i", i), ("j", j), ("tcpa", c.tcpa), ("dcpa", c.dcpa), ("t_in", c.t_in), ("los", c.los)):
                out[k].append(np.asarray(v)[keep])
    cat = {k: np.concatenate(v) for k, v in out.items()}
    cat["i"], cat["j"], cat["los"] = cat["i"].astype(np.int64), cat["j"].astype(np.int64), cat["los"].astype(bool)
    return cat


def conflict_database(ids, lat_deg, lon_deg, alt_m, gs_ms, trk_deg, vs_ms, rpz, hpz, dtlookahead):
    """What BlueSky's ``ConflictDetection.detect`` returns: ``confpairs`` (id pairs, both
    directions), ``lospairs``, ``inconf`` (n,), ``tcpamax`` (n,: largest t_cpa of the aircraft's
    conflicts, 0 without), and per conflict ``qdr`` [deg, (-180, 180]: bearing from i to j],
    ``dist`` [m], ``dcpa`` [m], ``tcpa`` [s], ``tLOS`` [s]."""
    s = bluesky_state(ids, lat_deg, lon_deg, alt_m, gs_ms, trk_deg, vs_ms)
    n = s.n
    c = directed_conflicts(s, rpz, hpz, dtlookahead)
    i, j = c["i"], c["j"]
    confpairs = list(zip(s.id[i].tolist(), s.id[j].tolist()))  # BlueSky's format: a list of id tuples
    lospairs = list(zip(s.id[i[c["los"]]].tolist(), s.id[j[c["los"]]].tolist()))
    inconf = np.zeros(n, bool)
    inconf[i] = True
    tcpamax = np.zeros(n)
    np.maximum.at(tcpamax, i, c["tcpa"])
    qdr = np.degrees(bearing(s.lat[i], s.lon[i], s.lat[j], s.lon[j]))
    qdr = np.where(qdr > 180.0, qdr - 360.0, qdr)
    dist = distance(s.lat[i], s.lon[i], s.lat[j], s.lon[j])
    return confpairs, lospairs, inconf, tcpamax, qdr, dist, c["dcpa"], c["tcpa"], c["t_in"]
