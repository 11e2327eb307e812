"""Throughput of each RL library's face of the batched core, beside the native batched env (issue #28).

    .venv/bin/python benchmarks/faces.py [--quick]

Random actions (drawn before the timing), the multi-UAV env with N = 4 UAVs and the en-route pair
env, at the batch sizes a user of each library would pick: B = 1 for the PettingZoo faces (the
parallel env and the AEC env through PettingZoo's ``parallel_to_aec``); B = 64, 256, 1024 scenarios
for the native batched env, the Gymnasium per-agent ``VectorEnv``, the SB3 ``VecEnv`` and the
TorchRL ``EnvBase`` (``step_and_maybe_reset``, the collectors' call). Prints ms per step,
agent-steps/s and each face's ratio to the native env at the same B. Run it on an idle machine.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).parent))
from envs import timed  # noqa: E402  (the env benchmark's median-of-windows timer)

from skysep.envs import enroute_pair_v0, uav_compound_v0
from skysep.envs.enroute_pair import EnroutePairConfig, EnroutePairVec
from skysep.envs.gymnasium import agent_vector_env
from skysep.envs.sb3 import SkysepVecEnv
from skysep.envs.torchrl import SkysepTorchEnv
from skysep.envs.uav_compound import UavCompoundConfig, UavCompoundVec


def actions(env, rng, rows, n, k=64):
    """``k`` action arrays (rows, n, ...) drawn ahead, cycled through by the timed calls."""
    if env == "uav_compound":
        return [rng.integers(0, 3, (rows, n)) for _ in range(k)]
    return [rng.uniform(-1, 1, (rows, n, 3)).astype(np.float32) for _ in range(k)]


def cycle(seq):
    state = {"i": 0}

    def nxt():
        state["i"] = (state["i"] + 1) % len(seq)
        return seq[state["i"]]

    return nxt


def row(label, b, n, dt, native=None):
    ratio = "" if native is None else f"  {native / dt:6.2f} of native speed"
    print(f"{label:34s} B={b:5d}: {dt * 1e3:8.3f} ms/step {b * n / dt:12,.0f} agent-steps/s{ratio}")


def pettingzoo(module, n, rng, kw):
    env = module.parallel_env(**kw)
    env.reset(seed=0)
    space = env.action_space(env.possible_agents[0])
    space.seed(0)
    acts = cycle([{a: space.sample() for a in env.possible_agents} for _ in range(64)])

    def par_step():
        if not env.agents:
            env.reset()
        env.step({a: v for a, v in acts().items() if a in env.agents})

    row(f"{module.__name__.split('.')[-1]} PettingZoo parallel", 1, n, timed(par_step))
    aec = module.env(**kw)
    aec.reset(seed=0)

    def aec_cycle():  # one decision of every agent: N AEC steps
        for _ in range(n):
            agent = aec.agent_selection
            if aec.terminations[agent] or aec.truncations[agent]:
                aec.step(None)
                if not aec.agents:
                    aec.reset()
                return
            aec.step(space.sample())

    row(f"{module.__name__.split('.')[-1]} PettingZoo AEC", 1, n, timed(aec_cycle))


def batched(env, n, sizes, rng, cfg, kw):
    vec_cls = UavCompoundVec if env == "uav_compound" else EnroutePairVec
    for b in sizes:
        acts = cycle(actions(env, rng, b, n))
        vec = vec_cls(b, cfg)
        vec.reset(0)
        native = timed(lambda vec=vec: vec.step(acts()))
        row(f"{env} native batched", b, n, native)

        g = agent_vector_env(env=env, rows=b, **kw)
        g.reset(seed=0)
        flat = cycle([a.reshape(b * n, *a.shape[2:]) for a in actions(env, rng, b, n)])
        row(f"{env} Gymnasium per-agent VectorEnv", b, n, timed(lambda g=g: g.step(flat())), native)

        s = SkysepVecEnv(env, rows=b, **kw)
        s.reset()
        row(f"{env} SB3 VecEnv", b, n, timed(lambda s=s: s.step(flat())), native)

        t = SkysepTorchEnv(env, rows=b, **kw)
        td = {"td": t.reset()}
        tacts = cycle([torch.as_tensor(a) for a in actions(env, rng, b, n)])

        def torch_step(t=t, td=td):
            td["td"]["agents", "action"] = tacts()
            _, td["td"] = t.step_and_maybe_reset(td["td"])

        row(f"{env} TorchRL EnvBase", b, n, timed(torch_step), native)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="B = 64 and 256 only, shorter windows")
    args = ap.parse_args()
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    sizes = (64, 256) if args.quick else (64, 256, 1024)
    print("multi-UAV, N = 4 UAVs")
    pettingzoo(uav_compound_v0, 4, rng, {"agents": 4})
    batched("uav_compound", 4, sizes, rng, UavCompoundConfig(agents=4), {"agents": 4})
    print("\nen-route pair")
    pettingzoo(enroute_pair_v0, 2, rng, {})
    batched("enroute_pair", 2, sizes[:2], rng, EnroutePairConfig(), {})


if __name__ == "__main__":
    main()
