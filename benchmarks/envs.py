"""Environment throughput and the classical baselines' yardstick (issue #7).

    .venv/bin/python benchmarks/envs.py

Prints agent-steps/s with random actions for the multi-UAV env (N = 4) as a PettingZoo env
(B = 1) and batched (B = 256, 1024), and for the en-route pair env (PettingZoo, batched B = 64,
256, with random actions and with no action -- random actions clear conflicts often, and every
clear row runs the fly-out check), then LoS and NMAC per episode of no action, random and MVP on
freshly generated test sets (seed 12345, not the envs' pools): 1000 en-route pairs (Algorithm 1)
and 1000 3- and 4-agent UAV scenarios (Algorithm 2).

    .venv/bin/python benchmarks/envs.py --threads

Instead: the UAV env step (N = 4, random actions) with its decision kernel forced onto one thread
and onto every thread, at B = 1 ... 1024, for choosing ``skysep.envs.core.ONE_THREAD_WORK``.
"""

import sys
import time

import numpy as np

from skysep.envs import enroute_pair, enroute_pair_v0
from skysep.envs.uav_compound import UavCompoundConfig, UavCompoundVec
from skysep.envs.uav_compound_v0 import parallel_env
from skysep.evaluation.rollout import rollout_episodes
from skysep.scenarios.uav import UavConfig, generate_uav


def timed(fn, windows=5, window_s=1.0):
    """Median seconds per call over ``windows`` windows of ``window_s`` (a shared machine's
    noise moves single windows by tens of per cent)."""
    fn()
    per = []
    for _ in range(windows):
        t0, k = time.perf_counter(), 0
        while time.perf_counter() - t0 < window_s:
            fn()
            k += 1
        per.append((time.perf_counter() - t0) / k)
    return float(np.median(per))


def threads():
    from skysep.envs import core

    default = core.ONE_THREAD_WORK
    print(
        f"{'B':>5} {'one thread ms':>14} {'all threads ms':>15} {'one/all':>8} {'default ms':>11}"
        f"   (UAV env, N = 4, ms per step; default: ONE_THREAD_WORK = {default})"
    )
    rng = np.random.default_rng(0)
    for B in (1, 2, 4, 8, 16, 32, 64, 128, 256, 1024):
        ms = {}
        for mode, limit in (("one", 1 << 62), ("all", 0), ("default", default)):
            core.ONE_THREAD_WORK = limit
            vec = UavCompoundVec(B, UavCompoundConfig(agents=4))
            vec.reset(0)
            ms[mode] = timed(lambda: vec.step(rng.integers(0, 3, (B, 4))), windows=3, window_s=0.5) * 1e3
        print(f"{B:>5} {ms['one']:>14.3f} {ms['all']:>15.3f} {ms['one'] / ms['all']:>8.2f} {ms['default']:>11.3f}")
    core.ONE_THREAD_WORK = default


def main():
    if "--threads" in sys.argv[1:]:
        threads()
        return
    rng = np.random.default_rng(0)
    env = parallel_env(agents=4)
    env.reset(seed=0)

    def pz_step():
        if not env.agents:
            env.reset()
        env.step({a: int(rng.integers(0, 3)) for a in env.agents})

    dt = timed(pz_step)
    print(f"uav_compound_v0 PettingZoo B=1, N=4: {dt * 1e3:7.3f} ms/step  {4 / dt:12,.0f} agent-steps/s")
    for B in (1, 256, 1024):
        vec = UavCompoundVec(B, UavCompoundConfig(agents=4))
        vec.reset(0)
        dt = timed(lambda: vec.step(rng.integers(0, 3, (B, 4))))
        print(
            f"UavCompoundVec B={B:5d}, N=4:       {dt * 1e3:7.3f} ms/step  {B * 4 / dt:12,.0f} agent-steps/s "
            f"({B / dt:,.0f} env-steps/s)"
        )
    er_env = enroute_pair_v0.parallel_env()
    er_env.reset(seed=0)

    def er_step():
        if not er_env.agents:
            er_env.reset()
        er_env.step({a: rng.uniform(-1, 1, 3) for a in er_env.agents})

    dt = timed(er_step)
    print(f"enroute_pair_v0 PettingZoo B=1:     {dt * 1e3:7.3f} ms/step  {2 / dt:12,.0f} agent-steps/s")
    for B in (64, 256):
        vec = enroute_pair.EnroutePairVec(B)
        for name in ("random", "none"):
            vec.reset(0)
            dt = timed(lambda: vec.step(vec.baseline_actions(name, rng)))
            print(
                f"EnroutePairVec B={B:4d} {name:6s}:     {dt * 1e3:7.3f} ms/step  {B * 2 / dt:12,.0f} agent-steps/s "
                f"({B / dt:,.0f} env-steps/s)"
            )
    print()
    print(
        f"{'set':14s} {'policy':8s} {'episodes':>8s} {'LoS/ep':>8s} {'NMAC/ep':>8s} {'solved %':>9s} {'LoS s/ep':>9s}"
    )
    from skysep.scenarios.enroute import EnrouteConfig, augment, synthetic_bases

    ecfg = EnrouteConfig(count=1000)
    erng = np.random.default_rng(12345)
    er_scen = augment(synthetic_bases(ecfg, seed=erng), ecfg, seed=erng)
    for name in ("none", "random", "mvp"):
        vec = enroute_pair.EnroutePairVec(len(er_scen), scenarios=er_scen, auto_reset=False, sequential=True)
        r = np.random.default_rng(1)
        ep = rollout_episodes(vec, lambda o, i: vec.baseline_actions(name, r), seed=0)
        print(
            f"{'enroute pair':14s} {name:8s} {len(er_scen):8d} {ep['los'].mean():8.3f} {ep['nmac'].mean():8.3f} "
            f"{100 * ep['solved'].mean():9.1f} {ep['los_s'].mean():9.2f}"
        )
    for n in (3, 4):
        scen = generate_uav(1000, UavConfig(agents=n), seed=12345)
        for name in ("none", "random", "mvp"):
            vec = UavCompoundVec(
                len(scen), UavCompoundConfig(agents=n), scenarios=scen, auto_reset=False, sequential=True
            )
            r = np.random.default_rng(1)
            ep = rollout_episodes(vec, lambda o, i: vec.baseline_actions(name, r), seed=0)
            print(
                f"uav {n} agents   {name:8s} {len(scen):8d} {ep['los'].mean():8.3f} {ep['nmac'].mean():8.3f} "
                f"{100 * ep['solved'].mean():9.1f} {ep['los_s'].mean():9.2f}"
            )


if __name__ == "__main__":
    main()
