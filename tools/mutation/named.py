"""Named mutants of the learning half: the plausible bugs of issue 30's classes, each written out.

mutmut's operators change one token at a time (``<`` for ``<=``, a number plus one); the bugs that
hurt a learning environment are often a line the wrong way round -- termination one decision late,
an auto-reset that carries the episode return, observation axes swapped, the shield's criteria in
the wrong order, the induced-conflict definition without its no-action reference. Each mutant here
is one such bug (a patch of one source line or block, applied to a scratch copy of the package)
with the class it belongs to; the tool runs the tests on each and reports which survive.

    .venv/bin/python tools/mutation/named.py [--tests focused|suite] [--only ID,...] [--workers 2]

``--tests focused`` (default) runs :data:`FOCUSED` -- the fast tests aimed at the learning half's
logic; ``suite`` the test folders of the mutated area (:data:`AREAS`), the check of what the rest of
the suite catches. Verdicts go to ``.mutation/named-<tests>.json`` (a cache ignored by git; a mutant
whose patched source is unchanged is not run again) and are printed as a table. Not CI.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from runner import make_scratches, map_on_scratches, pytest_subprocess  # noqa: E402 -- the tools folder

ROOT = Path(__file__).resolve().parents[2]

FOCUSED = [
    "tests/envs/test_env_logic.py",
    "tests/agents/test_learning_logic.py",
    "tests/evaluation/test_evaluation_logic.py",
]
"""The fast tests aimed at the named classes (seconds each)."""

AREAS = {
    "envs": ["tests/envs"],
    "agents": ["tests/agents", "tests/test_training.py"],
    "training": ["tests/test_training.py", "tests/agents"],
    "evaluation": ["tests/evaluation", "tests/jobs"],
    "parallel": ["tests/test_parallel.py"],
    "jobs": ["tests/test_parallel.py", "tests/evaluation"],
}
"""The existing test folders of each mutated area (``--tests suite``)."""

U, E, C, S = "envs/uav_compound.py", "envs/enroute_pair.py", "envs/core.py", "envs/shield.py"
MUTANTS = [
    # -- episode ends ---------------------------------------------------------------------------
    (
        "uav-term-late",
        "termination one decision late",
        U,
        "terminated = core.clear_streak >= cfg.clear_decisions",
        "terminated = core.clear_streak > cfg.clear_decisions",
    ),
    (
        "uav-term-and-trunc",
        "truncation and termination both set",
        U,
        "truncated = (core.t_decisions >= cfg.max_decisions) & ~terminated",
        "truncated = core.t_decisions >= cfg.max_decisions",
    ),
    (
        "uav-streak-kept",
        "termination: the clear streak survives a conflict",
        U,
        "np.where(any_conf, 0, core.clear_streak + 1)",
        "np.where(any_conf, core.clear_streak, core.clear_streak + 1)",
    ),
    (
        "uav-flyout-ignored",
        "success judged at the episode's end, not after the fly-out",
        U,
        "terminated[rows] &= fly.los_s.sum(axis=1) == 0",
        "pass",
    ),
    (
        "uav-trunc-late",
        "truncation one decision late",
        U,
        "(core.t_decisions >= cfg.max_decisions) & ~terminated",
        "(core.t_decisions > cfg.max_decisions) & ~terminated",
    ),
    (
        "en-term-and-trunc",
        "truncation and termination both set",
        E,
        "truncated = (core.t_decisions >= cfg.max_decisions) & ~terminated",
        "truncated = core.t_decisions >= cfg.max_decisions",
    ),
    (
        "en-flyout-ignored",
        "success judged at the episode's end, not after the fly-out",
        E,
        "terminated[clear] = ~self._flyout(np.flatnonzero(clear))",
        "pass",
    ),
    (
        "en-solved-any-los",
        "solved counts an episode with LoS",
        E,
        'terminated & (self.totals["episode_los_pairs"] == 0)',
        "terminated",
    ),
    # -- auto-reset -----------------------------------------------------------------------------
    (
        "uav-return-carried",
        "auto-reset carries the episode return",
        U,
        "for a in (self.ep_los, self.ep_los_s, self.ep_nmac, self.ep_return):",
        "for a in (self.ep_los, self.ep_los_s, self.ep_nmac):",
    ),
    (
        "uav-min-dist-carried",
        "auto-reset carries the episode's closest approach",
        U,
        "self.ep_min_dist[done] = np.inf",
        "pass",
    ),
    (
        "uav-final-obs-next",
        "auto-reset returns the finished episode's observation",
        U,
        "            self.ep_min_dist[done] = np.inf\n            obs = self._observe()",
        "            self.ep_min_dist[done] = np.inf",
    ),
    (
        "core-episode-start-skipped",
        "auto-reset skips a row's route set-up",
        C,
        "        self.state0 = _set_rows(self.state0, idx, fresh)\n        self._episode_start(rows)",
        "        self.state0 = _set_rows(self.state0, idx, fresh)",
    ),
    (
        "core-trk0-kept",
        "auto-reset keeps the last episode's reference track",
        C,
        "self.trk0 = np.where(r, s.trk, self.trk0)",
        "self.trk0 = self.trk0",
    ),
    (
        "core-state0-kept",
        "auto-reset keeps the last episode's no-action start",
        C,
        "self.state0 = _set_rows(self.state0, idx, fresh)",
        "pass",
    ),
    (
        "core-los-prev-kept",
        "auto-reset carries the last episode's LoS flags",
        C,
        "        self.los_prev[rows] = False\n",
        "",
    ),
    (
        "core-origin-kept",
        "auto-reset keeps the last episode's plane origin",
        C,
        "self.lat0 = np.where(rows, s.lat[:, 0], self.lat0)",
        "self.lat0 = self.lat0",
    ),
    ("en-start-rows-skipped", "auto-reset skips a row's route set-up", E, "            self._start_rows(done)\n", ""),
    (
        "en-totals-min-zeroed",
        "auto-reset zeroes a minimum total",
        E,
        'self.totals[name][rows] = np.inf if how == "min" else 0.0',
        "self.totals[name][rows] = 0.0",
    ),
    # -- observations ---------------------------------------------------------------------------
    (
        "uav-obs-axes",
        "observation axes swapped",
        U,
        "[0.5 + 0.5 * y / r, 0.5 + 0.5 * x / r, s.trk",
        "[0.5 + 0.5 * x / r, 0.5 + 0.5 * y / r, s.trk",
    ),
    (
        "uav-obs-speed-unit",
        "observation speed in the wrong unit",
        U,
        "s.gs / (SPEED_NORM_KT * KT)",
        "s.gs / SPEED_NORM_KT",
    ),
    (
        "en-obs-axes",
        "observation axes swapped",
        E,
        "[0.5 + 0.5 * y / r, 0.5 + 0.5 * x / r, s.trk",
        "[0.5 + 0.5 * x / r, 0.5 + 0.5 * y / r, s.trk",
    ),
    (
        "en-obs-speed-unit",
        "observation speed in the wrong unit",
        E,
        "s.gs / (cfg.speed_norm_kt * KT)",
        "s.gs / cfg.speed_norm_kt",
    ),
    (
        "en-route-state-offset",
        "route-state offset (the slots after the agents)",
        E,
        'lat, lon, trk, gs = (getattr(s, k)[:, :N_AGENTS] for k in ("lat", "lon", "trk", "gs"))\n'
        "        xt = geo.cross_track(",
        'lat, lon, trk, gs = (getattr(s, k)[:, 1 : N_AGENTS + 1] for k in ("lat", "lon", "trk", "gs"))\n'
        "        xt = geo.cross_track(",
    ),
    (
        "en-route-dtrk-nominal",
        "route state: track change against the start track",
        E,
        "dtrk = np.mod(trk - nominal_trk + math.pi",
        "dtrk = np.mod(trk - core.trk0[:, :N_AGENTS] + math.pi",
    ),
    (
        "obs-neighbour-frame",
        "neighbour position not rotated into the observer's frame",
        "envs/observations.py",
        "take(rel.dx * c - rel.dy * s) / range_m,",
        "take(rel.dx) / range_m,",
    ),
    (
        "obs-neighbour-speed-unit",
        "neighbour velocity not normalised",
        "envs/observations.py",
        "take(rel.dvx * c - rel.dvy * s) / speed_ms,",
        "take(rel.dvx * c - rel.dvy * s),",
    ),
    # -- rewards --------------------------------------------------------------------------------
    (
        "reward-los-substep",
        "a reward term scaled by the sub-step, not the decision interval",
        "envs/rewards.py",
        '"los": -cfg.w_los * los_s / cfg.decision_s,',
        '"los": -cfg.w_los * los_s / cfg.substep_s,',
    ),
    (
        "reward-fuel-substep",
        "a reward term scaled by the sub-step, not the decision interval",
        "envs/rewards.py",
        "extra_fuel_kg / (nominal_fuel_flow * cfg.decision_s)",
        "extra_fuel_kg / (nominal_fuel_flow * cfg.substep_s)",
    ),
    (
        "en-fuel-substep",
        "fuel of the interval over the sub-step",
        E,
        "fuel_used = ff * cfg.decision_s",
        "fuel_used = ff * cfg.substep_s",
    ),
    # -- the shield and induced conflicts ---------------------------------------------------------
    (
        "shield-order",
        "the shield's criteria in the wrong order",
        S,
        "c_los.reshape(m, K + 1) * 1e4 + c_ind.sum(axis=1).reshape(m, K + 1) * 10.0",
        "c_los.reshape(m, K + 1) * 10.0 + c_ind.sum(axis=1).reshape(m, K + 1) * 1e4",
    ),
    (
        "shield-dist-straight",
        "the shield's distance to straight, not to the proposal",
        S,
        "np.abs(turn_all - prop_turn[:, None, :])",
        "np.abs(turn_all)",
    ),
    ("shield-los-ignored", "the shield ignores new LoS", S, "c_los.reshape(m, K + 1) * 1e4 + ", ""),
    (
        "induced-no-reference",
        "an induced conflict the no-action traffic also has",
        E,
        "(soon & ~conf_nominal & surrounding)",
        "(soon & surrounding)",
    ),
    (
        "induced-agents-too",
        "an induced conflict with the other agent",
        E,
        "(soon & ~conf_nominal & surrounding)",
        "(soon & ~conf_nominal)",
    ),
    (
        "induced-nominal-now",
        "the no-action reference one decision behind",
        E,
        "fly_straight(core.state0.select(once), core.elapsed_s[once] + cfg.decision_s)",
        "fly_straight(core.state0.select(once), core.elapsed_s[once])",
    ),
    # -- agents and training ----------------------------------------------------------------------
    (
        "dgn-graph-ignored",
        "DGN acts on the full graph, not the given one (learner)",
        "agents/dgn.py",
        "q, _ = self.net(\n            torch.as_tensor(np.asarray(obs, np.float32)),\n            _with_self_loops(",
        "q, _ = self.net(\n            torch.as_tensor(np.asarray(obs, np.float32)),\n            1 + 0 * (",
    ),
    (
        "dgn-policy-graph-ignored",
        "DGN acts on the full graph, not the given one (policy)",
        "agents/dgn.py",
        "q, atts = self.net(\n            torch.as_tensor(np.asarray(obs, np.float32)),\n            _with_self_loops(",
        "q, atts = self.net(\n            torch.as_tensor(np.asarray(obs, np.float32)),\n            1 + 0 * (",
    ),
    (
        "dgn-policy-graph-none",
        "DGN acts on no graph, self-loops only (policy)",
        "agents/dgn.py",
        "q, atts = self.net(\n            torch.as_tensor(np.asarray(obs, np.float32)),\n            _with_self_loops(",
        "q, atts = self.net(\n            torch.as_tensor(np.asarray(obs, np.float32)),\n            _with_self_loops(0 * ",
    ),
    (
        "train-adj-next",
        "C of time t+1 stored, not C kept over the two steps",
        "training.py",
        '            tr["adj"] = adj\n',
        '            tr["adj"] = info2["adjacency"]\n',
    ),
    (
        "train-next-obs-reset",
        "next_obs of a finished row is the new episode's",
        "training.py",
        'next_obs = np.where(done[:, None, None], info2["final_obs"], obs2) if done.any() else obs2',
        "next_obs = obs2",
    ),
    (
        "train-done-on-trunc",
        "bootstrapping cut at truncation",
        "training.py",
        '"done": term.astype(np.float32)',
        '"done": done.astype(np.float32)',
    ),
    (
        "train-eps-env-steps",
        "the epsilon-greedy rate per env-step, not per agent-step",
        "training.py",
        "a_steps = (env_steps0 + env_steps) * trainer.n_agents",
        "a_steps = env_steps0 + env_steps",
    ),
    (
        "worker-eps-local-envs",
        "rollout accounting: a worker counts its own rows only",
        "training.py",
        "(env_steps0 + t * self.cfg.num_envs) * s.n_agents",
        "(env_steps0 + t * s.vec.num_envs) * s.n_agents",
    ),
    (
        "train-return-per-agent",
        "an episode's return per agent, not the team's",
        "training.py",
        'info2["episode_return"][done].sum(axis=1)',
        'info2["episode_return"][done].mean(axis=1)',
    ),
    (
        "dgn-eps-greedy-rate",
        "the epsilon-greedy rate",
        "agents/dgn.py",
        "explore = self.rng.random(a.shape) < epsilon",
        "explore = self.rng.random(a.shape) < epsilon / 2",
    ),
    # -- evaluation -----------------------------------------------------------------------------
    (
        "rollout-after-done",
        "rollout accounting after a row finishes",
        "evaluation/rollout.py",
        'out["return"] += np.where(live, rew.sum(axis=1), 0.0)',
        'out["return"] += rew.sum(axis=1)',
    ),
    (
        "rollout-los-after-done",
        "rollout accounting after a row finishes",
        "evaluation/rollout.py",
        'out["los"] += np.where(live, info["los_pair_events"], 0.0)',
        'out["los"] += info["los_pair_events"]',
    ),
    (
        "rollout-final-last",
        "the final numbers of the last decision, not each row's own",
        "evaluation/rollout.py",
        "ending = live & (term | trunc)",
        "ending = term | trunc",
    ),
    (
        "summary-per-agent-row",
        "summaries per agent row, not per episode",
        "evaluation/episodes.py",
        'ep = t[t["agent"] == 0]',
        "ep = t",
    ),
    (
        "summary-induced-per-row",
        "induced-conflict share per agent row",
        "evaluation/episodes.py",
        'induced = t.groupby("scenario")["new_conflicts"].sum() > 0',
        'induced = t["new_conflicts"] > 0',
    ),
    # -- chunk streams -------------------------------------------------------------------------
    (
        "generate-one-stream",
        "chunk streams of generate: every chunk the same stream",
        "jobs/generate.py",
        "rng = np.random.default_rng([seed, chunk])",
        "rng = np.random.default_rng(seed)",
    ),
    (
        "evaluate-one-baseline-seed",
        "baseline seeds per evaluation chunk: every chunk the same",
        "jobs/evaluate.py",
        "pol, meta = resolve_policy(spec, seed=_item_seed(seed, index))",
        "pol, meta = resolve_policy(spec, seed=seed)",
    ),
]
"""(id, class, module under src/skysep, the source text, its replacement)."""

EQUIVALENT = {
    "uav-padding-rewarded": "dropping the mask of padding slots' reward terms changes nothing: a padding "
    "slot is never in a conflict (detection skips inactive slots), its heading deviation is already "
    "masked to 0 and rho(0) = 0, and its d_cpa is inf (severity 0)",
    "rollout-terminated-after-done": "``terminated |= term`` for rows already done: a row done by termination "
    "is terminated already, and one done by truncation reached max_decisions, which every row of a "
    "rollout reaches on the same decision (they start together), so the loop ends there",
    "replay-chunk-seed": "a replay (B = 1) consumes the random baseline's stream differently from its "
    "chunk's batched table anyway: which seed it takes is a convention no result depends on",
}
"""Bugs of these classes written out and found equivalent (so not in :data:`MUTANTS`), with why."""


def _area(module: str) -> str:
    head = module.split("/")[0].removesuffix(".py")
    return head if head in AREAS else "envs"


def _sha(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _patched(module: str, old: str, new: str) -> str:
    src = (ROOT / "src" / "skysep" / module).read_text()
    if src.count(old) != 1:
        raise SystemExit(f"{module}: the text to mutate occurs {src.count(old)} times, expected once: {old!r}")
    return src.replace(old, new)


def _run(job, tests: list[str], timeout: float):
    (mid, _cls, module, _old, _new, code), scratch = job
    verdict, killer, dt = pytest_subprocess(Path(scratch), module, code, tests, timeout)
    return mid, verdict, killer, dt


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tests", choices=("focused", "suite"), default="focused")
    ap.add_argument("--only", default="", help="Comma-separated mutant ids.")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--timeout", type=float, default=900.0)
    ap.add_argument("--rerun", action="store_true")
    args = ap.parse_args(argv)
    only = {m for m in args.only.split(",") if m}
    jobs = [(mid, cls, mod, old, new, _patched(mod, old, new)) for mid, cls, mod, old, new in MUTANTS]
    jobs = [j for j in jobs if not only or j[0] in only]
    out = ROOT / ".mutation" / f"named-{args.tests}.json"
    done = {} if args.rerun or not out.is_file() else json.loads(out.read_text())
    todo = [j for j in jobs if done.get(j[0], {}).get("sha") != _sha(j[5]) or j[0] in only]
    print(
        f"{len(jobs) - len(todo)} of {len(jobs)} named mutants already recorded in {out.relative_to(ROOT)}", flush=True
    )
    made = make_scratches(args.workers, "skysep-named")

    def run(job, scratch):
        own = {"envs": 0, "agents": 1, "training": 1}.get(_area(job[2]), 2)  # the area's file first
        tests = (
            [FOCUSED[own]] + [t for t in FOCUSED if t != FOCUSED[own]]
            if args.tests == "focused"
            else AREAS[_area(job[2])]
        )
        tests = [t for t in tests if (ROOT / t).exists()]
        if args.tests == "suite":  # what the rest of the suite catches: the focused files left out
            tests += [f"--ignore={t}" for t in FOCUSED]
        return _run((job, scratch), tests, args.timeout)

    def save():
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_suffix(".tmp")
        tmp.write_text(json.dumps(done, indent=1))
        os.replace(tmp, out)

    shas = {j[0]: _sha(j[5]) for j in jobs}
    try:
        for mid, verdict, killer, dt in map_on_scratches(run, todo, [str(d) for d in made]):
            done[mid] = {"sha": shas[mid], "verdict": verdict, "killer": killer, "s": round(dt, 1)}
            save()
            print(f"{verdict:9s} {mid} ({dt:.0f} s) {killer}", flush=True)
    finally:
        for d in made:
            shutil.rmtree(d, ignore_errors=True)
    rows = [(mid, cls, done.get(mid, {}).get("verdict", "not run")) for mid, cls, *_ in MUTANTS]
    killed = sum(v in ("killed", "timeout") for _, _, v in rows)
    print(f"\n{killed} of {len(rows)} named mutants killed by the {args.tests} tests")
    for mid, cls, v in rows:
        if v not in ("killed", "timeout"):
            print(f"  {v:9s} {mid}: {cls}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
