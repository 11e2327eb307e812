"""Record one episode for the replay page: every aircraft at every decision, the agents' actions,
the conflict graph, LoS, rewards and (DGN) the attention weights.

:func:`record_episode` plays one scenario with a B = 1 env and returns a JSON-able dict; the
report layer draws it (:mod:`skysep.report.replay`) and computes nothing.
"""

from __future__ import annotations

import math

import numpy as np

from skysep.units import EARTH_RADIUS_M, FPM, FT, KT, NM


def _frame(vec, t_s: float, n_agents: int) -> dict:
    s = vec.core.state
    act = s.active[0]
    lat, lon, alt = s.lat[0][act], s.lon[0][act], s.alt[0][act]
    return {
        "t": t_s,
        "lat": np.degrees(lat).round(6).tolist(),
        "lon": np.degrees(lon).round(6).tolist(),
        "trk": np.degrees(s.trk[0][act]).round(2).tolist(),
        "gs_kt": (s.gs[0][act] / KT).round(2).tolist(),
        "fl": (alt / FT / 100.0).round(1).tolist(),
        "alt_ft": (alt / FT).round(0).tolist(),
        "vs_fpm": (s.vs[0][act] / FPM).round(0).tolist(),
        "closest": _closest(lat, lon, alt, n_agents, vec.core.config.minima.vertical_m),
    }


def _closest(lat, lon, alt, n_agents: int, vertical_m: float) -> list:
    """Per agent: ``[j, horizontal NM]`` of the nearest other aircraft within the vertical minimum
    (the ones that can cost separation), or ``None`` when no aircraft is that close vertically.
    Great-circle distances (haversine), all pairs of the agents with everyone."""
    if lat.size < 2:
        return [None] * n_agents
    a = slice(0, n_agents)
    dlat = lat[None, :] - lat[a, None]
    dlon = lon[None, :] - lon[a, None]
    h = np.sin(dlat / 2) ** 2 + np.cos(lat[a, None]) * np.cos(lat[None, :]) * np.sin(dlon / 2) ** 2
    d = 2 * EARTH_RADIUS_M * np.arcsin(np.sqrt(np.clip(h, 0.0, 1.0)))
    d[np.abs(alt[None, :] - alt[a, None]) >= vertical_m] = np.inf
    d[np.arange(n_agents), np.arange(n_agents)] = np.inf
    j = d.argmin(axis=1)
    best = d[np.arange(n_agents), j]
    return [None if not np.isfinite(b) else [int(k), round(float(b) / NM, 4)] for k, b in zip(j, best)]


def _conflicts(vec) -> list[dict]:
    c = vec.core.detect()
    return [
        {"i": int(i), "j": int(j), "tcpa_s": round(float(t), 1), "dcpa_nm": round(float(d) / NM, 3), "los": bool(los)}
        for i, j, t, d, los in zip(c.i, c.j, c.tcpa, c.dcpa, c.los)
    ]


def record_episode(vec, policy, seed: int = 0) -> dict:
    """Play row 0 of ``vec`` (a B = 1 env built with ``auto_reset=False``) to the end under
    ``policy``; returns the scenario, the minima and one frame per decision (frame 0: the start)."""
    if vec.num_envs != 1 or vec.auto_reset:
        raise ValueError("record_episode needs a B = 1 env with auto_reset=False")
    obs, info = vec.reset(seed)
    core = vec.core
    s = core.state
    act = s.active[0]
    ids = [str(x) for x in s.id[0][act]]
    m = core.config.minima
    na = int(vec.n_agents)
    frames = [
        {**_frame(vec, 0.0, na), "conflicts": _conflicts(vec), "actions": None, "rewards": None, "attention": None}
    ]
    done = False
    while not done:  # decisions of one episode
        a = policy.act(obs, info.get("adjacency"), env=vec)
        att = getattr(policy, "attention", None)
        obs, rew, term, trunc, info = vec.step(a)
        done = bool(term[0] or trunc[0])
        frames.append(
            {
                **_frame(vec, float(core.elapsed_s[0]), na),
                "conflicts": _conflicts(vec),
                "actions": _describe_actions(vec, np.asarray(a)[0]),
                "rewards": np.asarray(rew[0]).round(4).tolist(),
                "attention": None if att is None else np.asarray(att[-1][0]).mean(axis=0).round(4).tolist(),
                "los_pairs": float(info["los_pair_events"][0]),
            }
        )
    return {
        "scenario": str(core.pool.ids[core.scenario[0]]),
        "ids": ids,
        "n_agents": int(vec.n_agents),
        "policy": policy.name,
        "rpz_nm": m.horizontal_m / NM,
        "hpz_ft": m.vertical_m / FT,
        "decision_s": core.config.decision_s,
        "los_pairs": sum(f["los_pairs"] for f in frames[1:]),
        "solved": bool(term[0]) and not any(f["los_pairs"] for f in frames[1:]),
        "terminated": bool(term[0]),
        "frames": frames,
    }


def _describe_actions(vec, a: np.ndarray) -> list[str]:
    """Human-readable action of each agent."""
    if a.ndim == 2:  # continuous (en-route): sin, cos, speed
        cfg = vec.config
        out = []
        for sn, cs, sp in a:
            turn = max(-cfg.max_turn_deg, min(cfg.max_turn_deg, math.degrees(math.atan2(sn, cs))))
            frac = cfg.speed_min_frac + 0.5 * (max(-1.0, min(1.0, sp)) + 1.0) * (
                cfg.speed_max_frac - cfg.speed_min_frac
            )
            out.append(f"{turn:+.1f}° {100 * frac:+.1f} % speed")
        return out
    names = {0: "left 15°", 1: "keep", 2: "right 15°"}
    return [names[int(x) % 3] + ("" if not vec.config.speed_actions else f", speed {int(x) // 3 - 1:+d}") for x in a]
