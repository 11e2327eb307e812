"""A skysep scenario set flown in BlueSky, headless, with one conflict resolution method; run in
BlueSky's own Python (which needs skysep installed) by ``skysep bluesky evaluate``::

    python -m skysep.interop.bluesky.fly --scenarios DIR --method M --out episodes.jsonl

Each scenario is written as a ``.scn`` (:func:`skysep.scenarios.scn.to_scn`, what ``skysep
generate --scn`` writes), loaded with ``IC``, then flown with the method for the skysep env's
whole episode and its fly-out (UAV: 20 decisions x 3 s + 120 s = 180 s; en-route: 80 x 15 s +
240 s = 1,440 s), BlueSky's dynamics and performance model doing the flying. Methods:

* a skysep resolver (``dgn-uav-sides``, ``maddpg-enroute``, ``mvp``, ``vo``, ``none``, a
  ``policy.pt`` ...): ``CDMETHOD SKYSEP``, ``RESO SKYSEP``, ``SKYSEPRESO <method>`` (the plugin);
* ``bluesky-mvp``: BlueSky's own ``CDMETHOD STATEBASED`` and ``RESO MVP``;
* ``bluesky-off``: BlueSky's detection, no resolution.

The traffic is sampled every ``sample_s`` (1 s) and measured with skysep's separation rule
(:func:`skysep.conflicts.detection.separation`, the env's own; the env's minima): LoS and NMAC
pair events (a pair counts each time it enters), seconds each agent spent in LoS (summed), the
closest approach within the vertical minimum, the largest track change of an agent from its
start, and the seconds some agent was under the resolver's command. The agents are the env's:
every UAV; the en-route scenario's conflict pair (its first two aircraft), whose pairs with
every aircraft count. One JSON line per scenario.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from skysep.conflicts.detection import separation
from skysep.envs.registry import ENVS, scenario_kind
from skysep.interop.bluesky import install_plugin
from skysep.scenarios.io import load_scenario_set
from skysep.scenarios.scn import to_scn
from skysep.traffic.state import TrafficState
from skysep.units import FPM, FT, KT, NM

BLUESKY_METHODS = {
    "bluesky-mvp": ("CDMETHOD STATEBASED", "RESO MVP"),
    "bluesky-off": ("CDMETHOD STATEBASED", "RESO OFF"),
}
"""BlueSky's own methods, by the name a table gives them."""


def method_commands(method: str) -> tuple[str, ...]:
    """The stack commands that select ``method`` after a scenario's ``IC``."""
    if method in BLUESKY_METHODS:
        return BLUESKY_METHODS[method]
    return ("CDMETHOD SKYSEP", "RESO SKYSEP", f"SKYSEPRESO {method}")


def horizon_s(config) -> float:
    """An episode and its fly-out [s] in the env ``config`` (UAV: ``flyout_s``; en-route: ``flyout_max_s``)."""
    return config.max_decisions * config.decision_s + getattr(config, "flyout_s", getattr(config, "flyout_max_s", 0.0))


def measure(samples: TrafficState, controlled: np.ndarray, minima, agents: int | None, sample_s: float) -> dict:
    """The episode's numbers from its (T, N) samples (see the module docstring)."""
    T, n = samples.shape
    sep = separation(samples, minima, agents=agents)
    pid = sep.i * n + sep.j
    pairs = np.unique(pid)
    col = np.searchsorted(pairs, pid)
    los = np.zeros((T, pairs.size), bool)
    nmac = np.zeros((T, pairs.size), bool)
    los[sep.batch, col] = sep.los
    nmac[sep.batch, col] = sep.nmac
    enter = lambda m: int((m & ~np.vstack([np.zeros((1, m.shape[1]), bool), m[:-1]])).sum())  # noqa: E731
    in_los = np.zeros((T, n), bool)
    np.logical_or.at(in_los, (sep.batch[sep.los], sep.i[sep.los]), True)
    np.logical_or.at(in_los, (sep.batch[sep.los], sep.j[sep.los]), True)
    near = sep.dalt_m < minima.vertical_m
    k = n if agents is None else agents
    dtrk = np.degrees(np.abs(np.mod(samples.trk[:, :k] - samples.trk[:1, :k] + math.pi, 2 * math.pi) - math.pi))
    return {
        "los": enter(los),
        "nmac": enter(nmac),
        "los_s": float(in_los[:, :k].sum() * sample_s),
        "min_dist_nm": float(sep.dist_m[near].min() / NM) if near.any() else math.inf,
        "max_heading_change_deg": float(dtrk.max()),
        "controlled_s": float(controlled[:, :k].any(axis=1).sum() * sample_s),
    }


def fly(
    scenarios,
    method: str,
    workdir: str | None = None,
    sample_s: float = 1.0,
    dt: float | None = None,
    lookahead_s: float | None = None,
):
    """One dict per scenario of the set, flown in BlueSky with ``method`` (yielded as each ends);
    ``lookahead_s``: BlueSky's ``DTLOOK`` for the flight instead of the scenario's (the resolver
    engages when BlueSky's detection first reports a conflict)."""
    scen, where = load_scenario_set(scenarios)
    kind = scenario_kind(scen, where)
    cfg = ENVS[kind].scenario_config(scen)
    minima = cfg.minima
    agents = None if kind == "uav_compound" else 2
    T = horizon_s(cfg)
    work = Path(workdir or tempfile.mkdtemp(prefix="skysep-bluesky-"))
    install_plugin(work)
    os.chdir(work)  # BlueSky writes its output folders in the working directory
    import bluesky as bs

    bs.init(mode="sim", detached=True, workdir=str(work))
    bs.stack.stack("PLUGIN LOAD SKYSEP")
    bs.sim.step()
    (work / "scenario").mkdir(exist_ok=True)
    for s in scen:
        path = work / "scenario" / f"{s.id}.scn"
        path.write_text(to_scn(s), encoding="utf-8")
        t0 = time.perf_counter()
        bs.sim.reset()
        bs.stack.stack(f"IC {path}")
        for _ in range(10):  # IC loads the file, the next steps run its t = 0 commands (zones, aircraft)
            bs.sim.step()
            if bs.traf.ntraf == s.state.n:
                break
        extra = ((f"DTLOOK {lookahead_s:g}",) if lookahead_s is not None else ()) + ((f"DT {dt:g}",) if dt else ())
        for cmd in method_commands(method) + extra:  # after IC, which resets DT and the methods
            bs.stack.stack(cmd)
        bs.sim.step()
        t_start = float(bs.sim.simt)
        ids = [str(a).upper() for a in s.state.id]
        n, nt = len(ids), int(math.floor(T / sample_s + 1e-9)) + 1
        rec = {k: np.zeros((nt, n)) for k in ("lat", "lon", "alt", "gs", "trk", "vs")}
        ctl = np.zeros((nt, n), bool)
        steps = 0
        for k in range(nt):
            while bs.sim.simt + 1e-6 < t_start + k * sample_s:
                bs.sim.step()
                steps += 1
            index = {a: m for m, a in enumerate(bs.traf.id)}
            at = np.array([index.get(a, -1) for a in ids])
            if (at < 0).any():
                raise RuntimeError(f"{where}: scenario {s.id!r}: BlueSky lost aircraft {ids[int(np.argmin(at))]!r}")
            for name in rec:
                rec[name][k] = np.asarray(getattr(bs.traf, name), np.float64)[at]
            ctl[k] = np.asarray(bs.traf.cr.active, bool)[at]
        samples = TrafficState.from_aviation(
            np.broadcast_to(np.array(ids), (nt, n)),
            rec["lat"],
            rec["lon"],
            rec["alt"] / FT,
            rec["gs"] / KT,
            rec["trk"],
            rec["vs"] / FPM,
        )
        row = {"scenario": s.id, "method": method, "agents": n if agents is None else agents}
        row.update(measure(samples, ctl, minima, agents, sample_s))
        row.update(
            solved=row["los"] == 0, flown_s=float(bs.sim.simt) - t_start, steps=steps, wall_s=time.perf_counter() - t0
        )
        yield row


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m skysep.interop.bluesky.fly", description=__doc__.split("\n")[0])
    p.add_argument("--scenarios", required=True, help="a skysep scenario folder or scenarios.jsonl")
    p.add_argument("--method", required=True, help="a skysep resolver, bluesky-mvp or bluesky-off")
    p.add_argument("--out", required=True, help="JSON lines, one per scenario")
    p.add_argument("--workdir", default=None, help="BlueSky's working folder (default: a new temporary one)")
    p.add_argument("--dt", type=float, default=None, help="BlueSky's simulation step [s] (default: its own, 0.05)")
    p.add_argument("--lookahead-s", type=float, default=None, help="BlueSky's DTLOOK [s] (default: the scenario's)")
    a = p.parse_args(argv)
    out = Path(a.out).resolve()
    with open(out, "w", encoding="utf-8") as f:
        for row in fly(Path(a.scenarios).resolve(), a.method, a.workdir, dt=a.dt, lookahead_s=a.lookahead_s):
            f.write(json.dumps(row) + "\n")
            f.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
