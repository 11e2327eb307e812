"""The en-route env's fly-out and no-action traffic: what the traffic does after the agents hand
back to their route, and what it would have done without any action (report §7: a resolution
counts when the traffic, flown on, stays separated)."""

from __future__ import annotations

import math

import numpy as np

from skysep import geo
from skysep.conflicts.detection import detect
from skysep.conflicts.minima import SeparationMinima
from skysep.traffic.kinematics import Commands, KinematicLimits, step, turn_rate
from skysep.traffic.state import TrafficState

N_AGENTS = 2
"""The agents are the first two slots of each row (the conflict pair)."""


def flyout_conflicts(
    state: TrafficState,
    exit_lat: np.ndarray,
    exit_lon: np.ndarray,
    gs0: np.ndarray,
    minima: SeparationMinima,
    limits: KinematicLimits,
    decision_s: float,
    flyout_max_s: float,
    pairs: bool = False,
) -> np.ndarray:
    """For each row of the (B, N) ``state``: fly a copy with the agents direct to their exit point at
    nominal speed until turned back and at speed (at most ``flyout_max_s``), in steps of
    ``decision_s``; a step counts as a LoS when detection at its start predicts one before its
    end (t_in < step: continuous in time, exact for straight flight), then look for any conflict
    of the settled traffic within the look-ahead. True where one is found. Rows are sorted by
    the time they need, so each step flies only the rows still turning.

    ``pairs=True``: instead, (B, N, N) bool, the pairs (i < j) that lose separation in the fly-out
    -- in a step, or predicted once settled (straight and level: a conflict within the look-ahead
    is a LoS to come)."""
    s, elat, elon = state, exit_lat, exit_lon
    a = slice(0, N_AGENTS)
    brg = geo.bearing(s.lat[:, a], s.lon[:, a], elat, elon)
    turn = np.abs(np.mod(brg - s.trk[:, a] + math.pi, 2 * math.pi) - math.pi)
    need_s = turn / turn_rate(s.gs[:, a], limits.bank_angle_rad) + np.abs(s.gs[:, a] - gs0) / limits.accel_ms2
    dt = decision_s
    need = np.minimum(np.ceil(need_s.max(axis=1) / dt), math.ceil(flyout_max_s / dt))
    order = np.argsort(-need, kind="stable")
    s, elat, elon, gs0, need = s.select(order), elat[order], elon[order], gs0[order], need[order].astype(np.int64)
    rows = np.arange(state.shape[0])
    hit = np.zeros(rows.size, bool)
    n = state.shape[1]
    lost = np.zeros((rows.size, n, n), bool) if pairs else None  # only when asked: (B, N, N) per call
    for k in range(int(need.max(initial=0))):  # sub-steps in time over the still-turning prefix of rows
        m = int(np.count_nonzero(need > k))
        p = s.select(slice(0, m))
        trk = np.full(p.shape, np.nan)
        gs = np.full(p.shape, np.nan)
        trk[:, a] = geo.bearing(p.lat[:, a], p.lon[:, a], elat[:m], elon[:m])
        gs[:, a] = gs0[:m]
        c = detect_agents(p, minima)
        soon = c.t_in < dt
        hit[c.batch[soon]] = True
        if pairs:
            lost[c.batch[soon], c.i[soon], c.j[soon]] = True
        p = step(p, Commands(trk=trk, gs=gs), dt, limits)
        s = TrafficState.concat_rows([p, s.select(slice(m, None))]) if m < rows.size else p
    c = detect_agents(s, minima)
    hit[c.batch] = True
    if pairs:
        lost[c.batch, c.i, c.j] = True
        out = np.zeros_like(lost)
        out[order] = lost
        return out
    out = np.zeros(rows.size, bool)
    out[order] = hit
    return out


def detect_agents(state: TrafficState, minima: SeparationMinima):
    """The conflicts of the (B, N) traffic that involve one of its first two slots (the agents)."""
    return detect(state, minima, method="brute", agents=N_AGENTS)


def fly_straight(state0: TrafficState, elapsed_s: np.ndarray) -> TrafficState:
    """Every aircraft straight (great circle), level, at constant speed for ``elapsed_s`` (B,)
    seconds from ``state0``: the no-action traffic, exact for the point-mass model."""
    e = np.broadcast_to(np.asarray(elapsed_s, np.float64)[:, None], state0.shape)
    lat, lon = geo.destination(state0.lat, state0.lon, state0.trk, state0.gs * e)
    # the local track of a great circle turns as it goes: the bearing at the end of the arc
    back = geo.bearing(lat, lon, state0.lat, state0.lon)
    trk = np.where(state0.gs * e > 0, np.mod(back + math.pi, 2 * math.pi), state0.trk)
    return state0.replace(lat=lat, lon=lon, trk=trk, alt=state0.alt + state0.vs * e)
