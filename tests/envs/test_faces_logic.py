"""The Gymnasium face's own logic, each piece checked against what it must be (written against the
survivors of a mutation run of ``envs/gymnasium.py``): the registered ids and what they build,
the joint spaces exactly, config and scenarios reaching the batched env, the episode end of the
joint env, per-row info (nested reward terms included), the batched face's sums and reshapes."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import skysep.envs.gymnasium as g
from skysep.envs.enroute_pair import EnroutePairConfig
from skysep.envs.uav_compound import UavCompoundConfig
from skysep.errors import InputError
from skysep.scenarios.uav import UavConfig, generate_uav

SMALL = dict(pool_size=32)


def test_register_envs_registers_each_id_with_its_entry_points_and_kind(monkeypatch):
    registry = dict(gymnasium.envs.registry)
    for name in ("UavCompound", "EnroutePair"):
        for suffix in ("-v0", "Agents-v0"):
            monkeypatch.delitem(gymnasium.envs.registry, f"skysep/{name}{suffix}")
    g.register_envs()
    for name, kind in g.IDS.items():
        spec = gymnasium.spec(f"skysep/{name}-v0")
        assert spec.entry_point == "skysep.envs.gymnasium:JointEnv"
        assert spec.vector_entry_point == "skysep.envs.gymnasium:joint_vector_env"
        assert spec.kwargs == {"env": kind} and spec.disable_env_checker is False
        agents = gymnasium.spec(f"skysep/{name}Agents-v0")
        assert agents.entry_point is None and agents.vector_entry_point == "skysep.envs.gymnasium:agent_vector_env"
        assert agents.kwargs == {"env": kind}
    assert gymnasium.make("skysep/EnroutePair-v0", **SMALL).unwrapped.kind.name == "enroute_pair"
    v = gymnasium.make_vec("skysep/EnroutePairAgents-v0", num_envs=4, **SMALL)
    assert v.kind.name == "enroute_pair" and v.rows == 2
    before = {k: gymnasium.envs.registry[k] for k in gymnasium.envs.registry if k.startswith("skysep/")}
    g.register_envs()  # a second call keeps the registered specs
    assert all(gymnasium.envs.registry[k] is s for k, s in before.items())
    assert set(registry) <= set(gymnasium.envs.registry)


def test_joint_spaces_are_exact():
    uav = UavCompoundConfig(agents=4, obs="rich", **SMALL)
    a = g._joint_action_space(uav)
    assert a == gymnasium.spaces.MultiDiscrete([3, 3, 3, 3]) and a.dtype == np.int64
    o = g._joint_observation_space(uav)
    assert o.shape == (4, uav.obs_dim) and o.dtype == np.float32
    np.testing.assert_array_equal(o.low[:, :4], 0.0)
    np.testing.assert_array_equal(o.low[:, 4:], -1.0)
    np.testing.assert_array_equal(o.high, 1.0)
    enr = EnroutePairConfig(**SMALL)
    b = g._joint_action_space(enr)
    assert b.shape == (2, 3) and b.dtype == np.float32
    np.testing.assert_array_equal(b.low, -1.0)
    np.testing.assert_array_equal(b.high, 1.0)
    assert g._joint_observation_space(enr).dtype == np.float32


def test_config_and_scenarios_reach_the_batched_env_and_defaults_are_the_uav_env():
    cfg = UavCompoundConfig(agents=4, obs="rich", **SMALL)
    assert g.JointEnv(config=cfg).vec.config is cfg
    assert g.JointEnv(**SMALL).kind.name == "uav_compound"
    with pytest.raises(InputError, match="^pass either config or config fields as keyword arguments, not both$"):
        g.JointEnv(config=cfg, agents=3)
    scen = generate_uav(5, UavConfig(agents=3), seed=4)
    env = g.JointEnv(scenarios=scen)
    assert list(env.vec.core.pool.ids) == [s.id for s in scen]
    assert env.vec.auto_reset is False
    v = g.BatchedVectorEnv(config=cfg)
    assert v.rows == 64 and not v.per_agent and v.vec.config is cfg and v.vec.auto_reset is True
    assert v.action_space == gymnasium.vector.utils.batch_space(v.single_action_space, 64)
    assert g.BatchedVectorEnv(rows=1, scenarios=scen).rows == 1  # one row is a batch
    assert list(g.BatchedVectorEnv(rows=2, scenarios=scen).vec.core.pool.ids) == [s.id for s in scen]
    with pytest.raises(InputError, match="rows must be at least 1, got 0"):
        g.BatchedVectorEnv(rows=0)
    jv = g.joint_vector_env(**SMALL)
    assert jv.num_envs == 64 and not jv.per_agent and jv.kind.name == "uav_compound"
    jv = g.joint_vector_env(num_envs=2, env="enroute_pair", pool_size=24)
    assert jv.kind.name == "enroute_pair" and jv.vec.config.pool_size == 24
    av = g.agent_vector_env(num_envs=8, config=UavCompoundConfig(agents=4, **SMALL))  # N from the config given
    assert av.rows == 2 and isinstance(av.rows, int) and av.vec.config.agents == 4
    assert g.agent_vector_env(num_envs=3, **SMALL).rows == 1  # exactly N sub-envs: one scenario
    av = g.agent_vector_env(rows=2, scenarios=scen)
    assert av.kind.name == "uav_compound" and list(av.vec.core.pool.ids) == [s.id for s in scen]


def test_the_joint_env_ends_its_episode_and_renders_a_human_window_each_step():
    import matplotlib

    matplotlib.use("Agg")
    with pytest.raises(InputError, match="render_mode must be 'human', 'rgb_array' or None, got 'ansi'"):
        g.JointEnv(render_mode="ansi", **SMALL)
    env = g.JointEnv(render_mode="human", **SMALL)
    with pytest.raises(RuntimeError, match=r"^step\(\) after the episode ended: call reset\(\)$"):
        env.step(np.ones(3, int))  # before the first reset too
    obs, info = env.reset(seed=2)
    assert isinstance(info["scenario"], (int, np.integer))  # row 0's value, not the (1,) array
    assert env._renderer is None  # human frames are drawn by step (and render)
    env.step(np.ones(3, int))
    fig = env._renderer.fig
    assert "t = 3 s" in fig.axes[0].get_title()
    env.step(np.ones(3, int))
    assert "t = 6 s" in fig.axes[0].get_title()
    env.close()


def test_row_info_takes_one_row_through_nested_tables():
    info = {
        "a": np.array([[1, 2], [3, 4]]),
        "terms": {"x": np.array([[5, 6], [7, 8]]), "deeper": {"y": np.array([9, 10])}},
        "note": "kept",
    }
    out = g._row_info(info, 1)
    np.testing.assert_array_equal(out["a"], [3, 4])
    np.testing.assert_array_equal(out["terms"]["x"], [7, 8])
    assert out["terms"]["deeper"]["y"] == 10 and out["note"] == "kept"


def test_the_batched_faces_sum_flatten_and_repeat_as_documented():
    rows = 3
    joint = g.BatchedVectorEnv(rows=rows, **SMALL)
    per = g.BatchedVectorEnv(rows=rows, per_agent=True, **SMALL)
    oj, _ = joint.reset(seed=1)
    op, ip = per.reset(seed=1)
    assert oj.shape == (rows, 3, 4) and op.shape == (rows * 3, 4)
    np.testing.assert_array_equal(op, oj.reshape(rows * 3, 4))
    a = np.random.default_rng(0).integers(0, 3, (rows, 3))
    oj, rj, tj, uj, ij = joint.step(a)
    op, rp, tp, up, ip = per.step(a.reshape(-1))
    assert rj.dtype == rp.dtype == np.float32 and rj.shape == (rows,) and rp.shape == (rows * 3,)
    np.testing.assert_allclose(rj, ij["agent_rewards"].sum(axis=1), rtol=1e-6)
    np.testing.assert_array_equal(ij["agent_rewards"].reshape(-1), rp)
    # per-agent info: (B, N) flattened, (B,) repeated, (B, N, N) one row of C per agent, tables too
    np.testing.assert_array_equal(ip["adjacency"], ij["adjacency"].reshape(rows * 3, 3))
    np.testing.assert_array_equal(ip["decisions"], np.repeat(ij["decisions"], 3))
    for term, v in ij["reward_terms"].items():
        np.testing.assert_array_equal(ip["reward_terms"][term], v.reshape(-1))
    kept = per._info({"note": "kept", "short": np.arange(2), "wide": np.arange(rows * 5).reshape(rows, 5)})
    assert kept["note"] == "kept" and kept["short"].tolist() == [0, 1]  # not a row array: as it is
    np.testing.assert_array_equal(kept["wide"], np.repeat(np.arange(rows * 5).reshape(rows, 5), 3, axis=0))


def test_one_agents_spaces_and_the_state_space_are_exact():
    from skysep.envs import spaces as sp

    enr, uav = EnroutePairConfig(**SMALL), UavCompoundConfig(agents=3, obs="rich", **SMALL)
    for cfg in (enr, uav):
        lo, hi = sp.observation_bounds(cfg)
        assert lo.dtype == hi.dtype == np.float32 and lo.shape == hi.shape == (cfg.obs_dim,)
        np.testing.assert_array_equal(lo[:4], 0.0)
        np.testing.assert_array_equal(lo[4:], -1.0)
        np.testing.assert_array_equal(hi, 1.0)
    a = sp.action_space(enr)
    assert a.shape == (3,) and a.dtype == np.float32
    np.testing.assert_array_equal(a.low, -1.0)
    np.testing.assert_array_equal(a.high, 1.0)
    assert sp.action_space(uav) == gymnasium.spaces.Discrete(3)
    assert sp.action_space(UavCompoundConfig(speed_actions=True, **SMALL)) == gymnasium.spaces.Discrete(9)
    assert sp.n_agents(enr) == 2 and sp.n_agents(uav) == 3
    s = sp.state_space(uav)
    d = uav.obs_dim
    assert s.shape == (3 * d + 9,)
    np.testing.assert_array_equal(s.low[: 3 * d], np.tile(sp.observation_bounds(uav)[0], 3))
    np.testing.assert_array_equal(s.low[3 * d :], 0.0)
    np.testing.assert_array_equal(s.high, 1.0)
    se = sp.state_space(enr)
    assert se.shape == (2 * enr.obs_dim,)
    np.testing.assert_array_equal(se.low, np.tile(sp.observation_bounds(enr)[0], 2))


def test_the_sb3_vecenv_answers_sb3s_own_calls():
    pytest.importorskip("stable_baselines3")
    from skysep.envs.sb3 import SkysepVecEnv

    assert SkysepVecEnv(rows=2, **SMALL).venv.kind.name == "uav_compound"
    assert SkysepVecEnv(**SMALL).num_envs == 64 * 3  # 64 scenarios by default, each UAV an env
    venv = SkysepVecEnv("enroute_pair", rows=2, **SMALL)
    assert venv.venv.kind.name == "enroute_pair" and venv.num_envs == 4
    venv.reset()
    assert venv.reset_infos == [{}, {}, {}, {}]
    assert venv.get_attr("render_mode") == [None] * 4 and venv.get_attr("num_envs", indices=[1, 3]) == [4, 4]
    assert venv.get_attr("num_envs", indices=2) == [4]
    venv.set_attr("note", 7)
    assert venv.note == 7
    assert venv.env_is_wrapped(object) == [False] * 4 and venv.env_is_wrapped(object, indices=(0, 1)) == [False] * 2
    with pytest.raises(AttributeError, match="^SkysepVecEnv has no per-env method 'render': its envs are rows"):
        venv.env_method("render")
    # an ended episode's LoS and NMAC counts reach SB3's infos as the batched env's totals
    uav = SkysepVecEnv(rows=4, **SMALL)
    uav.seed(3)
    uav.reset()
    seen = 0
    for _ in range(25):
        _, _, dones, infos = uav.step(np.ones(12, int))
        for i in np.flatnonzero(dones):
            assert isinstance(infos[i]["episode_los"], float) and infos[i]["episode_los"] >= 0
            assert isinstance(infos[i]["episode_nmac"], float)
            seen += infos[i]["episode_los"] > 0
    assert seen > 0  # going straight, some UAVs lose separation: their counts are not zero


def test_torchrl_specs_seed_and_config_are_exact():
    pytest.importorskip("torchrl")
    import torch

    from skysep.envs.enroute_pair import EnroutePairVec
    from skysep.envs.spaces import observation_bounds
    from skysep.envs.torchrl import SkysepTorchEnv
    from skysep.envs.uav_compound import UavCompoundVec

    cfg = UavCompoundConfig(agents=4, obs="rich", **SMALL)
    assert SkysepTorchEnv(**SMALL).batch_size == torch.Size([64])  # 64 scenarios by default
    e = SkysepTorchEnv(rows=1, config=cfg)  # one row is a batch
    assert e.vec.config is cfg and e.vec.auto_reset is False
    assert e.batch_size == torch.Size([1]) and e.device == torch.device("cpu")
    obs = e.observation_spec["agents", "observation"]
    lo, hi = observation_bounds(cfg)
    assert obs.shape == (1, 4, cfg.obs_dim) and obs.dtype == torch.float32
    np.testing.assert_array_equal(obs.space.low.numpy(), np.broadcast_to(lo, (1, 4, lo.size)))
    np.testing.assert_array_equal(obs.space.high.numpy(), np.broadcast_to(hi, (1, 4, hi.size)))
    adj = e.observation_spec["agents", "adjacency"]
    assert adj.shape == (1, 4, 4) and adj.dtype == torch.float32
    assert float(adj.space.low.min()) == 0.0 and float(adj.space.high.max()) == 1.0
    act = e.action_spec["agents", "action"]
    assert act.shape == (1, 4) and act.dtype == torch.int64 and act.space.n == 3
    assert e.reward_spec["agents", "reward"].shape == (1, 4, 1) and e.reward_spec["agents"].shape == (1, 4)
    for key in ("done", "terminated", "truncated"):
        spec = e.full_done_spec[key]
        assert spec.shape == (1, 1) and spec.dtype == torch.bool and spec.space.n == 2
    enr = SkysepTorchEnv("enroute_pair", rows=2, pool_size=16)
    a = enr.action_spec["agents", "action"]
    assert a.shape == (2, 2, 3) and a.dtype == torch.float32
    assert float(a.space.low.min()) == float(a.space.low.max()) == -1.0 and float(a.space.high.max()) == 1.0
    # the seed: 0 by default and after set_seed(None), else the one given, as the batched env plays it
    ref = UavCompoundVec(1, cfg, auto_reset=False)
    np.testing.assert_array_equal(e.reset()["agents", "observation"].numpy(), ref.reset(0)[0])
    e.set_seed(5)
    np.testing.assert_array_equal(e.reset()["agents", "observation"].numpy(), ref.reset(5)[0])
    e.set_seed(None)
    np.testing.assert_array_equal(e.reset()["agents", "observation"].numpy(), ref.reset(0)[0])
    td = enr.reset()
    np.testing.assert_array_equal(
        td["agents", "observation"].numpy(), EnroutePairVec(2, enr.config, auto_reset=False).reset(0)[0]
    )
    with pytest.raises(InputError, match="^rows must be at least 1, got 0$"):
        SkysepTorchEnv(rows=0)
    scen = generate_uav(12, UavConfig(agents=2, agents_max=4), seed=3)
    with pytest.raises(
        InputError,
        match=r"^a TorchRL group has one shape: this scenario set mixes agent counts \(use one set per N\)$",
    ):
        SkysepTorchEnv(rows=2, scenarios=scen, agents=4)


def test_the_rllib_env_reads_its_env_config():
    pytest.importorskip("ray.rllib")
    from skysep.envs.rllib import SkysepMultiAgentEnv

    env = SkysepMultiAgentEnv({"pool_size": 16})  # no "env": the UAV env
    assert env.par.metadata["name"] == "uav_compound_v0" and env.agents == []
    assert set(env.observation_spaces) == set(env.action_spaces) == {"uav_0", "uav_1", "uav_2"}
    assert env.observation_spaces["uav_1"] == env.par.observation_space("uav_1")
    assert env.action_spaces["uav_2"] == gymnasium.spaces.Discrete(3)
    scen = generate_uav(4, UavConfig(agents=3), seed=8)
    played = SkysepMultiAgentEnv({"scenarios": scen})
    assert list(played.par.vec.core.pool.ids) == [s.id for s in scen]
    assert SkysepMultiAgentEnv({"env": "enroute_pair", "pool_size": 16}).possible_agents == ["aircraft_0", "aircraft_1"]
    with pytest.raises(InputError, match=r"^env_config\['env'\] must be one of uav_compound, enroute_pair, got 'atc'$"):
        SkysepMultiAgentEnv({"env": "atc"})
