"""The RL libraries' faces of the batched core (Gymnasium, SB3, TorchRL, PettingZoo's AEC and
render): each checked by the library's own conformance test, and each step compared with the
batched env it wraps, run separately with the same seed and actions, so a face that reshapes,
repeats, resets or reports a row wrongly fails here."""

from __future__ import annotations

import pickle

import gymnasium
import numpy as np
import pytest

from skysep.envs.enroute_pair import EnroutePairConfig, EnroutePairVec
from skysep.envs.uav_compound import UavCompoundConfig, UavCompoundVec
from skysep.errors import InputError

SMALL_UAV = dict(pool_size=64)
SMALL_ENR = dict(pool_size=32)
VECS = {
    "uav_compound": (UavCompoundVec, UavCompoundConfig, SMALL_UAV),
    "enroute_pair": (EnroutePairVec, EnroutePairConfig, SMALL_ENR),
}


def _actions(env: str, rng, rows: int, n: int) -> np.ndarray:
    if env == "uav_compound":
        return rng.integers(0, 3, (rows, n))
    return rng.uniform(-1, 1, (rows, n, 3)).astype(np.float32)


def _reference(env: str, rows: int, **kw):
    vec_cls, cfg_cls, small = VECS[env]
    return vec_cls(rows, cfg_cls(**small, **kw), auto_reset=True)


# -- Gymnasium ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("eid", ["skysep/UavCompound-v0", "skysep/EnroutePair-v0"])
def test_registered_joint_env_passes_gymnasiums_checker(eid):
    from gymnasium.utils.env_checker import check_env

    import skysep.envs.gymnasium  # noqa: F401  (registers the ids)

    env = gymnasium.make(eid, render_mode="rgb_array", **(SMALL_UAV if "Uav" in eid else SMALL_ENR))
    check_env(env.unwrapped)  # the render check included: rgb_array frames
    obs, _ = env.reset(seed=4)
    assert env.observation_space.contains(obs)
    frame = env.render()
    assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8 and frame.std() > 0
    # the module-prefixed id imports the module itself, as gymnasium documents
    assert gymnasium.make(f"skysep.envs.gymnasium:{eid}").unwrapped.vec.n_agents == obs.shape[0]


@pytest.mark.parametrize("env", ["uav_compound", "enroute_pair"])
def test_joint_env_is_row_0_of_the_batched_env_with_the_team_reward(env):
    from skysep.envs.gymnasium import JointEnv

    _, _, small = VECS[env]
    joint = JointEnv(env, **small)
    ref = _reference(env, 1)
    ref.auto_reset = False
    o, _ = joint.reset(seed=9)
    ro, _ = ref.reset(9)
    rng = np.random.default_rng(1)
    for _ in range(60):
        np.testing.assert_array_equal(o, ro[0])
        a = _actions(env, rng, 1, ref.n_agents)
        o, r, te, tr, info = joint.step(a[0])
        ro, rr, rte, rtr, rinfo = ref.step(a)
        assert r == pytest.approx(float(rr[0].sum()), rel=1e-6)
        np.testing.assert_array_equal(info["agent_rewards"], rr[0])
        np.testing.assert_array_equal(info["episode_los"], rinfo["episode_los"][0])
        assert (te, tr) == (bool(rte[0]), bool(rtr[0]))
        if te or tr:
            break
    else:
        pytest.fail("no episode ended in 60 decisions")
    with pytest.raises(RuntimeError, match="reset"):
        joint.step(a[0])


@pytest.mark.parametrize("env", ["uav_compound", "enroute_pair"])
def test_per_agent_vector_env_flattens_rows_and_agents_and_resets_in_the_same_step(env):
    from skysep.envs.gymnasium import agent_vector_env

    rows = 6
    _, _, small = VECS[env]
    ref = _reference(env, rows)
    n = ref.n_agents
    venv = agent_vector_env(num_envs=rows * n, env=env, **small)
    assert venv.num_envs == rows * n and venv.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.SAME_STEP
    o, info = venv.reset(seed=3)
    ro, rinfo = ref.reset(3)
    np.testing.assert_array_equal(o, ro.reshape(rows * n, -1))
    np.testing.assert_array_equal(info["scenario"], np.repeat(rinfo["scenario"], n))
    rng = np.random.default_rng(2)
    ended = 0
    for _ in range(80):
        a = _actions(env, rng, rows, n)
        o, r, te, tr, info = venv.step(a.reshape(rows * n, *a.shape[2:]))
        ro, rr, rte, rtr, rinfo = ref.step(a)
        np.testing.assert_array_equal(o, ro.reshape(rows * n, -1))
        np.testing.assert_array_equal(r, rr.reshape(-1))
        np.testing.assert_array_equal(te, np.repeat(rte, n))
        np.testing.assert_array_equal(tr, np.repeat(rtr, n))
        np.testing.assert_array_equal(info["episode_los"], rinfo["episode_los"].reshape(-1))
        np.testing.assert_array_equal(info["decisions"], np.repeat(rinfo["decisions"], n))
        done = np.repeat(rte | rtr, n)
        if done.any():
            ended += 1
            np.testing.assert_array_equal(info["_final_obs"], done)
            final = rinfo["final_obs"].reshape(rows * n, -1)
            for i in range(rows * n):
                if done[i]:
                    np.testing.assert_array_equal(info["final_obs"][i], final[i])
                else:
                    assert info["final_obs"][i] is None
        else:
            assert "final_obs" not in info
        assert venv.observation_space.contains(o)
    assert ended >= 3


def test_make_vec_builds_the_batched_faces_and_registering_twice_changes_nothing():
    import skysep.envs.gymnasium as g

    g.register_envs()
    joint = gymnasium.make_vec("skysep/UavCompound-v0", num_envs=5, **SMALL_UAV)
    assert isinstance(joint, g.BatchedVectorEnv) and not joint.per_agent
    o, _ = joint.reset(seed=0)
    assert o.shape == (5, 3, 4) and joint.single_action_space == gymnasium.spaces.MultiDiscrete([3, 3, 3])
    agents = gymnasium.make_vec("skysep/UavCompoundAgents-v0", num_envs=12, agents=4, **SMALL_UAV)
    assert agents.per_agent and agents.rows == 3 and agents.reset(seed=0)[0].shape == (12, 4)
    with pytest.raises(ValueError, match=r"actions must have shape \(12,\) \(one per sub-env\), got \(11,\)"):
        agents.step(np.ones(11, int))
    with pytest.raises(ValueError, match=r"actions must be integers in \[0, 3\)"):
        agents.step(np.full(12, 7))
    with pytest.raises(InputError, match="multiple of the 4 agents"):
        gymnasium.make_vec("skysep/UavCompoundAgents-v0", num_envs=10, agents=4, **SMALL_UAV)
    # unseeded resets follow the face's generator: reset(seed=s) then reset() repeats
    a = [joint.reset(seed=7)[0], joint.reset()[0]]
    b = [joint.reset(seed=7)[0], joint.reset()[0]]
    np.testing.assert_array_equal(a[1], b[1])


def test_per_agent_face_refuses_a_mixed_n_set_in_one_line():
    from skysep.envs.gymnasium import BatchedVectorEnv
    from skysep.scenarios.uav import UavConfig, generate_uav

    scen = generate_uav(12, UavConfig(agents=2, agents_max=4), seed=3)
    with pytest.raises(
        InputError,
        match=r"^a per-agent vector env needs every scenario to have the same number of agents; "
        r"this set mixes agent counts \(use the joint view, or one set per N\)$",
    ):
        BatchedVectorEnv("uav_compound", rows=2, per_agent=True, scenarios=scen, agents=4)
    joint = BatchedVectorEnv("uav_compound", rows=2, scenarios=scen, agents=4)  # the joint view pads
    assert joint.reset(seed=0)[0].shape == (2, 4, 4)


# -- Stable-Baselines3 ------------------------------------------------------------------------------
def test_sb3_vecenv_reports_terminal_observations_and_truncation_per_agent():
    pytest.importorskip("stable_baselines3")
    from skysep.envs.sb3 import SkysepVecEnv

    rows = 4
    venv = SkysepVecEnv("uav_compound", rows=rows, **SMALL_UAV)
    ref = _reference("uav_compound", rows)
    venv.seed(5)
    np.testing.assert_array_equal(venv.reset(), ref.reset(5)[0].reshape(rows * 3, -1))
    rng = np.random.default_rng(0)
    saw_truncation = saw_termination = False
    for _ in range(60):
        a = _actions("uav_compound", rng, rows, 3)
        obs, rew, dones, infos = venv.step(a.reshape(-1))
        ro, rr, rte, rtr, rinfo = ref.step(a)
        np.testing.assert_array_equal(obs, ro.reshape(rows * 3, -1))
        np.testing.assert_array_equal(dones, np.repeat(rte | rtr, 3))
        for i, info in enumerate(infos):
            row = i // 3
            assert ("terminal_observation" in info) == bool(rte[row] | rtr[row])
            if "terminal_observation" in info:
                np.testing.assert_array_equal(info["terminal_observation"], rinfo["final_obs"][row, i % 3])
                assert info["TimeLimit.truncated"] == bool(rtr[row])
                saw_truncation |= bool(rtr[row])
                saw_termination |= bool(rte[row])
    assert saw_truncation and saw_termination


def test_sb3_ppo_trains_one_shared_policy_on_the_batched_env():
    pytest.importorskip("stable_baselines3")
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from skysep.envs.sb3 import SkysepVecEnv

    torch.manual_seed(0)
    venv = VecMonitor(SkysepVecEnv("uav_compound", rows=16, **SMALL_UAV))
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=256, n_epochs=2, seed=0, device="cpu")
    model.learn(16 * 3 * 32 * 2)
    assert model.num_timesteps == 16 * 3 * 32 * 2
    assert len(model.ep_info_buffer) > 0  # episodes ended and were seen by SB3's monitor
    act, _ = model.predict(venv.reset(), deterministic=True)
    assert act.shape == (48,) and set(np.unique(act)) <= {0, 1, 2}


# -- TorchRL -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("env", ["uav_compound", "enroute_pair"])
def test_torchrl_env_passes_check_env_specs(env):
    pytest.importorskip("torchrl")
    from torchrl.envs.utils import check_env_specs

    from skysep.envs.torchrl import SkysepTorchEnv

    _, _, small = VECS[env]
    tenv = SkysepTorchEnv(env, rows=4, **small)
    check_env_specs(tenv)
    td = tenv.rollout(5)
    assert td.batch_size == (4, 5)
    assert td["next", "agents", "reward"].shape == (4, 5, tenv.n_agents, 1)


@pytest.mark.parametrize("env", ["uav_compound", "enroute_pair"])
def test_torchrl_partial_resets_equal_the_batched_auto_reset(env):
    pytest.importorskip("torchrl")
    import torch

    from skysep.envs.torchrl import SkysepTorchEnv

    rows = 5
    _, _, small = VECS[env]
    tenv = SkysepTorchEnv(env, rows=rows, seed=8, **small)
    ref = _reference(env, rows)
    n = ref.n_agents
    td = tenv.reset()
    ro, _ = ref.reset(8)
    rng = np.random.default_rng(3)
    resets = 0
    for _ in range(70):
        np.testing.assert_array_equal(td["agents", "observation"].numpy(), ro)
        if env == "uav_compound":
            np.testing.assert_array_equal(td["agents", "adjacency"].numpy(), ref.adjacency())
        a = _actions(env, rng, rows, n)
        td["agents", "action"] = torch.as_tensor(a)
        out, td = tenv.step_and_maybe_reset(td)
        ro, rr, rte, rtr, _ = ref.step(a)
        np.testing.assert_array_equal(out["next", "agents", "reward"].numpy()[..., 0], rr)
        np.testing.assert_array_equal(out["next", "terminated"].numpy()[:, 0], rte)
        np.testing.assert_array_equal(out["next", "truncated"].numpy()[:, 0], rtr)
        resets += int((rte | rtr).any())
    assert resets >= 3


def test_torchrl_face_refuses_mixed_n_and_bad_rows():
    pytest.importorskip("torchrl")
    from skysep.envs.torchrl import SkysepTorchEnv
    from skysep.scenarios.uav import UavConfig, generate_uav

    scen = generate_uav(12, UavConfig(agents=2, agents_max=4), seed=3)
    with pytest.raises(InputError, match="mixes agent counts"):
        SkysepTorchEnv("uav_compound", rows=2, scenarios=scen, agents=4)
    with pytest.raises(InputError, match="rows must be at least 1"):
        SkysepTorchEnv("uav_compound", rows=0)


# -- PettingZoo: AEC, render, pickling -----------------------------------------------------------
@pytest.mark.parametrize("module", ["uav_compound_v0", "enroute_pair_v0"])
def test_pettingzoo_aec_env_passes_the_api_test(module):
    import importlib

    from pettingzoo.test import api_test

    m = importlib.import_module(f"skysep.envs.{module}")
    api_test(m.env(**(SMALL_UAV if "uav" in module else SMALL_ENR)), num_cycles=40)


@pytest.mark.parametrize("module", ["uav_compound_v0", "enroute_pair_v0"])
def test_render_rgb_array_draws_the_agents_and_pickling_keeps_the_env(module):
    import importlib

    from pettingzoo.test import render_test

    m = importlib.import_module(f"skysep.envs.{module}")
    small = SMALL_UAV if "uav" in module else SMALL_ENR
    env = m.parallel_env(render_mode="rgb_array", **small)
    obs, _ = env.reset(seed=1)
    frame = env.render()
    assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8
    # the agents' colours are on the frame (a blank or constant canvas would fail)
    assert (np.abs(frame.astype(int) - [31, 119, 180]).sum(axis=2) < 30).sum() > 20
    env.step({a: env.action_space(a).sample() for a in env.agents})
    assert not np.array_equal(env.render(), frame)  # the picture follows the traffic
    copy = pickle.loads(pickle.dumps(env))
    assert copy._renderer is None and env._renderer is not None  # the copy draws its own figure
    o2, _ = copy.reset(seed=1)
    assert all(np.array_equal(obs[a], o2[a]) for a in obs)
    env.close()
    env.close()  # closing twice is harmless
    assert env._renderer is None
    render_test(lambda render_mode=None: m.env(render_mode=render_mode, **small))
    with pytest.raises(ValueError, match="render_mode"):
        m.parallel_env(render_mode="ansi", **small)
    from skysep.envs.render import Renderer

    with pytest.raises(ValueError, match="^render_mode must be 'human' or 'rgb_array', got 'ansi'$"):
        Renderer(env.vec, "ansi")
    with pytest.warns(UserWarning, match="render_mode"):
        assert m.parallel_env(**small).render() is None


def test_render_human_draws_in_a_pyplot_window(monkeypatch):
    import matplotlib

    matplotlib.use("Agg")  # no display here: pyplot's machinery still runs
    import matplotlib.pyplot as plt

    from skysep.envs import uav_compound_v0

    env = uav_compound_v0.parallel_env(render_mode="human", **SMALL_UAV)
    env.reset(seed=0)
    fig = env._renderer.fig
    assert fig is not None and plt.fignum_exists(fig.number)
    env.step({a: 1 for a in env.agents})
    assert "t = 3 s" in fig.axes[0].get_title()
    env.close()
    assert not plt.fignum_exists(fig.number)


# -- RLlib ------------------------------------------------------------------------------------------
def test_rllib_env_passes_rllibs_check_and_plays_the_pettingzoo_episodes():
    pytest.importorskip("ray.rllib")
    from ray.rllib.utils.pre_checks.env import check_multiagent_environments

    from skysep.envs.rllib import SkysepMultiAgentEnv
    from skysep.envs.uav_compound_v0 import parallel_env

    env = SkysepMultiAgentEnv({"env": "uav_compound", "agents": 4, **SMALL_UAV})
    check_multiagent_environments(env)
    ref = parallel_env(agents=4, **SMALL_UAV)
    obs, _ = env.reset(seed=6)
    robs, _ = ref.reset(seed=6)
    assert env.agents == ref.agents == [f"uav_{k}" for k in range(4)]
    for _ in range(40):
        assert all(np.array_equal(obs[a], robs[a]) for a in robs)
        act = {a: k % 3 for k, a in enumerate(env.agents)}
        obs, rew, term, trunc, _ = env.step(act)
        robs, rrew, rterm, rtrunc, _ = ref.step(act)
        assert rew == rrew
        ended = any(rterm.values()) or any(rtrunc.values())
        assert term["__all__"] == any(rterm.values())
        assert trunc["__all__"] == (ended and not term["__all__"])
        if ended:
            assert env.agents == [] and (term["__all__"] != trunc["__all__"])
            break
    else:
        pytest.fail("no episode ended in 40 decisions")
    with pytest.raises(InputError, match="env_config"):
        SkysepMultiAgentEnv({"env": "atc"})


RLLIB_SCRIPT = """
import json, sys
import ray
from ray.rllib.algorithms.ppo import PPOConfig
from skysep.envs.rllib import SkysepMultiAgentEnv

ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
config = (
    PPOConfig()
    .environment(SkysepMultiAgentEnv, env_config={"env": "uav_compound", "pool_size": 64})
    .multi_agent(policies={"shared"}, policy_mapping_fn=lambda agent_id, episode, **kw: "shared")
    .env_runners(num_env_runners=0, rollout_fragment_length=100)
    .training(train_batch_size_per_learner=200, minibatch_size=100, num_epochs=1)
    .debugging(seed=0)
)
algo = config.build_algo()
r = algo.train()
er = r["env_runners"]
print(json.dumps({"episodes": int(er["num_episodes"]), "steps": int(er["num_env_steps_sampled_lifetime"]),
                  "agent_steps": int(er["num_agent_steps_sampled_lifetime"]["uav_0"])}))
algo.stop()
ray.shutdown()
"""


def test_rllib_ppo_trains_a_shared_policy_on_loopback(tmp_path):
    pytest.importorskip("ray.rllib")
    import json

    from loopback import require_loopback_namespace, run_in_loopback

    require_loopback_namespace()
    home = tmp_path / "home"
    home.mkdir()
    r = run_in_loopback(RLLIB_SCRIPT, [], home)
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    # one PPO iteration: its batch of env-steps sampled, every UAV acting in each, episodes ended
    assert out["steps"] >= 200 and out["agent_steps"] == out["steps"] and out["episodes"] >= 5


@pytest.mark.filterwarnings("ignore:Creating .*WeightUpdater:DeprecationWarning")  # torchrl's own, on import
def test_torchrls_collector_gathers_batches_across_partial_resets():
    pytest.importorskip("torchrl")
    from torchrl.collectors import Collector

    from skysep.envs.torchrl import SkysepTorchEnv

    env = SkysepTorchEnv("uav_compound", rows=8, pool_size=64)
    col = Collector(env, None, frames_per_batch=8 * 12, total_frames=8 * 36)
    batches = list(col)
    col.shutdown()
    assert [b.batch_size for b in batches] == [(8, 12)] * 3
    done = sum(int(b["next", "done"].sum()) for b in batches)
    assert done >= 8  # 36 decisions: every row ended at least one episode (the time limit is 20)
    # after a row's episode ends, the next step starts from the reset observation, not the last one
    b = batches[1]
    rows, t = torch_nonzero(b["next", "done"][..., 0])
    for r, k in zip(rows, t):
        if k + 1 < b.batch_size[1]:
            assert not bool((b["agents", "observation"][r, k + 1] == b["next", "agents", "observation"][r, k]).all())


def torch_nonzero(mask):
    idx = mask.nonzero()
    return idx[:, 0].tolist(), idx[:, 1].tolist()
