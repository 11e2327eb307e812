"""The learning loop's own logic against oracles written here (issue 30's classes of surviving
mutants; ``tools/mutation/named.py`` writes each one out): DGN acts on the graph it is given, the
epsilon-greedy rate, what a stored transition holds (C of time t, the finished episode's last
observation, bootstrapping cut only by termination), the exploration schedule's step count in the
learner's loop and in the rollout workers, and an episode's team return."""

import numpy as np
import pytest
import torch

from skysep.agents.dgn import DGN, DgnConfig, DgnPolicy
from skysep.training import RolloutWorker, TrainConfig, Trainer, _episode_stats, run_segment

SMALL_NET = {"encoder": [16, 16], "heads": 2, "head_dim": 4}


def _dgn(obs_dim=6, n_actions=3, seed=0, **over):
    return DGN(obs_dim, n_actions, DgnConfig(**{**SMALL_NET, **over}), seed=seed)


def _graph(rng, b, n):
    adj = (rng.random((b, n, n)) < 0.4).astype(np.float32)
    adj = np.maximum(adj, adj.transpose(0, 2, 1))
    adj[:, np.arange(n), np.arange(n)] = 0.0
    return adj


def test_dgn_acts_on_the_graph_it_is_given():
    """The learner's and the policy's greedy actions are the argmax of Q on the given graph with
    self-loops (written out with the network), and another graph changes them."""
    rng = np.random.default_rng(0)
    learner = _dgn()
    obs = rng.normal(size=(256, 4, 6)).astype(np.float32)
    adj = _graph(rng, 256, 4)
    with torch.no_grad():
        eye = torch.eye(4)
        q_given, _ = learner.net(torch.as_tensor(obs), torch.clamp(torch.as_tensor(adj) + eye, max=1.0))
        q_full, _ = learner.net(torch.as_tensor(obs), torch.ones(256, 4, 4))
        q_self, _ = learner.net(torch.as_tensor(obs), eye.expand(256, 4, 4))
    want = q_given.argmax(-1).numpy()
    assert (want != q_full.argmax(-1).numpy()).any() and (want != q_self.argmax(-1).numpy()).any()
    assert np.array_equal(learner.act(obs, adj), want)
    policy = DgnPolicy(learner.net)
    assert np.array_equal(policy.act(obs, adj), want)
    att = policy.attention[-1]  # (B, heads, N, N): zero outside the given graph with self-loops
    outside = (adj + np.eye(4)[None]) == 0
    assert np.all(att[np.broadcast_to(outside[:, None], att.shape)] == 0)


@pytest.mark.parametrize("epsilon", [0.1, 0.5, 1.0])
def test_the_epsilon_greedy_rate(epsilon):
    """With probability epsilon an action is uniform over the n actions: the share that differs from
    the greedy one is epsilon (n - 1) / n (40,000 draws: within 4 standard errors)."""
    rng = np.random.default_rng(1)
    learner = _dgn(n_actions=4, seed=3)
    obs = rng.normal(size=(10_000, 4, 6)).astype(np.float32)
    adj = _graph(rng, 10_000, 4)
    greedy = learner.act(obs, adj)
    explored = learner.act(obs, adj, epsilon=epsilon)
    p = epsilon * 3 / 4
    share = float((explored != greedy).mean())
    assert abs(share - p) < 4 * np.sqrt(p * (1 - p) / greedy.size) + 1e-9


def _trainer(**over):
    cfg = TrainConfig(
        **{
            "algo": "dgn",
            "agents": 3,
            "num_envs": 16,
            "pool_size": 60,
            "eval_scenarios": 8,
            "log_every": 32,
            "eval_every": 32,
            "checkpoint_every": 32,
            "env_overrides": {"max_decisions": 4, "clear_decisions": 2, "flyout_s": 9.0},
            "agent_overrides": {**SMALL_NET, "learning_starts": 10**6},
            **over,
        }
    )
    return Trainer(cfg)


def _recording_step(vec):
    """Wrap ``vec.step`` so a test sees the terminated / truncated flags the trainer got."""
    step, flags = vec.step, {}

    def wrapped(actions):
        out = step(actions)
        flags["term"], flags["trunc"] = out[2].copy(), out[3].copy()
        return out

    vec.step = wrapped
    return flags


def test_a_stored_transition_holds_c_of_time_t_the_final_observation_and_cuts_bootstrap_at_termination():
    """Over 12 batched steps with truncations and terminations: ``adj`` is the graph the action was
    chosen on (C held over the two steps, not the next one), ``next_obs`` of a finished row is its
    episode's last observation (not the next episode's first), ``done`` is terminated only
    (a truncated episode is bootstrapped)."""
    t = _trainer()
    flags = _recording_step(t.vec)
    obs, info = t.vec.reset(0)
    seen = {"adj_changed": 0, "term": 0, "trunc": 0}
    for k in range(12):
        tr, obs2, info2, ep = t.step(obs, info, agent_steps=k * 48)
        term, trunc = flags["term"], flags["trunc"]
        done = term | trunc
        assert np.array_equal(tr["obs"], obs) and np.array_equal(tr["adj"], info["adjacency"])
        assert np.array_equal(tr["done"], term.astype(np.float32))
        assert np.array_equal(tr["next_obs"][~done], obs2[~done])
        if done.any():
            assert np.array_equal(tr["next_obs"][done], info2["final_obs"][done])
            assert not np.array_equal(tr["next_obs"][done], obs2[done])
            assert len(ep["return"]) == int(done.sum())
        seen["adj_changed"] += int((info["adjacency"] != info2["adjacency"]).any(axis=(1, 2)).sum())
        seen["term"] += int(term.sum())
        seen["trunc"] += int(trunc.sum())
        obs, info = obs2, info2
    assert min(seen.values()) > 0, seen


def test_exploration_runs_on_agent_steps_in_the_loop_and_in_rollout_workers():
    """The schedule's argument is the run's agent-steps: env-steps x agents, env-steps counting
    every scenario of the run at each batched step -- in a rollout worker too, which steps only
    its share of the scenarios."""
    t = _trainer(num_envs=8)
    got = []
    explore = t.agent.explore
    t.agent.explore = lambda obs, adj, e: (got.append(e), explore(obs, adj, e))[1]
    run_segment(t, 0, 400, None)  # log_every 32 / num_envs 8: four batched steps from env-step 400
    assert got == [t.agent.epsilon((400 + 8 * k) * 3) for k in range(4)]
    assert len(set(got)) == 4
    w = RolloutWorker(TrainConfig(**{**t.cfg.__dict__, "rollout_workers": 2}), index=1)
    assert w.trainer.vec.num_envs == 4
    got.clear()
    explore_w = w.trainer.agent.explore
    w.trainer.agent.explore = lambda obs, adj, e: (got.append(e), explore_w(obs, adj, e))[1]
    w.start_segment(0)
    w.collect(t.agent.policy_tensors(), 1000, 3)
    assert got == [w.trainer.agent.epsilon((1000 + 8 * k) * 3) for k in range(3)]


def test_an_episodes_return_is_the_teams():
    """``return`` of a finished episode: the sum of its agents' returns (the team reward), per
    finished row, in row order."""
    info = {
        "episode_return": np.array([[1.0, 2.0, 3.0], [10.0, 20.0, 30.0], [5.0, 5.0, 5.0]]),
        "episode_los_pairs": np.array([0.0, 2.0, 0.0]),
        "episode_nmac_pairs": np.array([0.0, 1.0, 0.0]),
        "decisions": np.array([4, 9, 2]),
    }
    term, done = np.array([True, False, False]), np.array([True, True, False])
    st = _episode_stats(info, term, done)
    assert st == {
        "return": [6.0, 60.0],
        "los": [0.0, 2.0],
        "nmac": [0.0, 1.0],
        "solved": [1.0, 0.0],
        "decisions": [4, 9],
    }


def test_load_policy_takes_names_files_and_run_folders_and_names_the_file_in_every_error(tmp_path):
    """``load_policy``: a shipped name, a file and a run folder (its ``policy.pt``), the policy named
    as the user gave it; then each refusal as one exact line naming the file: an unknown kind (with
    the kinds there are), each size key out of [1, MAX_SIZE] or not an integer (its bounds accepted),
    a missing size key, a config value out of range (prefixed once), weights of another size (the
    checkpoint's message, not prefixed again)."""
    import json
    from pathlib import Path

    from skysep.agents import checkpoint
    from skysep.agents.algorithms import ALGORITHMS
    from skysep.agents.policy import MAX_SIZE, _check_meta, load_policy, shipped_path

    tensors, meta = checkpoint.load(shipped_path("dgn-uav"))

    def write(path, change=lambda m: None):
        m = json.loads(json.dumps(meta))
        change(m)
        checkpoint.save(path, tensors, m)
        return path

    def refusal(path):
        with pytest.raises(ValueError) as err:
            load_policy(path)
        return str(err.value)

    shipped, m = load_policy("dgn-uav")
    assert shipped.name == "dgn-uav" and m == meta
    run = tmp_path / "run"
    run.mkdir()
    write(run / "policy.pt")
    for spec in (run, str(run), run / "policy.pt"):
        pol, _ = load_policy(spec)
        assert pol.name == str(spec)
        for a, b in zip(pol.net.parameters(), shipped.net.parameters()):
            assert torch.equal(a, b)

    f = write(tmp_path / "kind.pt", lambda m: m.__setitem__("kind", "ppo"))
    kinds = ", ".join(repr(k) for k in ALGORITHMS)
    assert refusal(f) == f"{f}: unknown policy kind 'ppo'; expected one of {kinds}"
    for key in ("obs_dim", "n_actions", "act_dim", "n_agents"):
        for bad in (0, MAX_SIZE + 1, True, 2.0, "3"):
            f = write(tmp_path / f"{key}.pt", lambda m: m.__setitem__(key, bad))
            assert refusal(f) == f"{f}: the policy's {key} must be an integer in [1, 100,000], got {bad!r}"
        for ok in (1, MAX_SIZE):
            _check_meta({**meta, key: ok}, Path("p.pt"))  # the bounds themselves are sizes
    f = write(tmp_path / "nosize.pt", lambda m: m.pop("obs_dim"))
    assert refusal(f) == f"{f}: the policy's metadata has no 'obs_dim' (a damaged or hand-edited file)"
    f = write(tmp_path / "gamma.pt", lambda m: m["config"].__setitem__("gamma", 1.5))
    assert refusal(f) == f"{f}: DgnConfig.gamma must be in [0, 1), got 1.5"
    f = write(tmp_path / "size.pt", lambda m: m.__setitem__("obs_dim", meta["obs_dim"] + 1))
    msg = refusal(f)
    assert msg.startswith(f"{f}: net.") and msg.count(str(f)) == 1 and "the network needs" in msg


def test_agent_spaces_take_exactly_one_kind_of_action():
    from skysep.agents.learner import AgentSpaces

    assert AgentSpaces(2, 10, act_dim=1).n_actions == 0  # the smallest of each kind is a space
    assert AgentSpaces(3, 10, n_actions=1).act_dim == 0
    for act_dim, n_actions in ((0, 0), (1, 1), (2, 3), (0, -1), (-1, 0)):
        with pytest.raises(ValueError) as err:
            AgentSpaces(2, 10, act_dim=act_dim, n_actions=n_actions)
        assert str(err.value) == (
            "AgentSpaces: exactly one of act_dim and n_actions must be > 0, got "
            f"AgentSpaces(n_agents=2, obs_dim=10, act_dim={act_dim}, n_actions={n_actions})"
        )


def test_replay_buffer_of_one_its_default_seed_and_its_refusals(monkeypatch):
    """A buffer of capacity 1 is a ring of one (the newest transition); the default seed is 0 (the
    same draws as seed=0, others differ); capacity 0 and a buffer larger than the machine are one
    line each, the latter with the per-transition size of a field of shape () counted as 1 item."""
    import skysep.resources as res
    from skysep.agents.buffers import ReplayBuffer

    one = ReplayBuffer(1, {"r": ((), "float32")})
    one.add(r=np.array([1.0, 2.0, 3.0], np.float32))
    assert len(one) == 1 and one.sample(4)["r"].tolist() == [3.0] * 4
    spec = {"obs": ((3, 2), "float32"), "done": ((), "bool")}
    draws = []
    for kw in ({}, {"seed": 0}, {"seed": 1}):
        b = ReplayBuffer(50, spec, **kw)
        b.add(obs=np.arange(50 * 6, dtype=np.float32).reshape(50, 3, 2), done=np.zeros(50, bool))
        draws.append(b.sample(20)["obs"][:, 0, 0].tolist())
    assert draws[0] == draws[1] != draws[2]
    with pytest.raises(ValueError, match=r"^ReplayBuffer: capacity must be >= 1, got 0$"):
        ReplayBuffer(0, spec)
    monkeypatch.setattr(res, "physical_memory_bytes", lambda: 1 << 30)
    with pytest.raises(ValueError) as err:
        ReplayBuffer(100_000_000, spec)  # 25 B each: 2.3 GiB
    assert str(err.value).startswith("a replay buffer of 100,000,000 transitions (25 B each) needs about 2.3 GiB")
    assert str(err.value).endswith(": a smaller buffer_size, or fewer agents")


def test_replay_buffer_fields_positions_sampling_and_checkpoint_refusals():
    """Fields keep their dtypes; an empty buffer starts at slot 0 with size 0; ``sample(n)`` draws n
    rows uniformly over the filled part only (every filled slot, none beyond); a checkpoint of
    another capacity or field shape is one exact line."""
    from skysep.agents.buffers import ReplayBuffer

    spec = {"obs": ((2,), "float32"), "act": ((), "int64"), "done": ((), "bool")}
    b = ReplayBuffer(100, spec, seed=5)
    assert {k: v.dtype for k, v in b.data.items()} == {"obs": np.float32, "act": np.int64, "done": np.bool_}
    assert (len(b), b.pos) == (0, 0) and b.state_dict()[1]["size"] == 0
    b.add(obs=np.array([[1.0, 2.0]], np.float32), act=np.array([7]), done=np.array([True]))
    assert (len(b), b.pos) == (1, 1) and b.data["act"][0] == 7 and b.data["obs"][0].tolist() == [1.0, 2.0]
    b.add(obs=np.array([[3.0, 4.0], [5.0, 6.0]], np.float32), act=np.array([8, 9]), done=np.array([False, True]))
    draw = b.sample(3000)
    assert draw["obs"].shape == (3000, 2) and draw["act"].shape == (3000,) and draw["done"].dtype == np.bool_
    counts = np.bincount(draw["act"] - 7, minlength=3)
    assert counts.size == 3 and counts.min() > 900  # slots 0, 1 and 2 alike, nothing from the empty 97
    assert np.array_equal(draw["obs"][:, 0], 2.0 * (draw["act"] - 7) + 1.0)  # whole rows, not mixed
    arrays, meta = b.state_dict()
    with pytest.raises(ValueError) as err:
        ReplayBuffer(50, spec).load_state_dict(arrays, meta)
    assert str(err.value) == "replay buffer capacity 100 in the checkpoint, 50 configured"
    bad = {**arrays, "obs": np.zeros((3, 5), np.float32)}
    with pytest.raises(ValueError) as err:
        ReplayBuffer(100, spec).load_state_dict(bad, meta)
    assert str(err.value) == "replay field 'obs': shape (3, 5) in the checkpoint, expected (3, 2)"
    again = ReplayBuffer(100, spec, seed=99)
    again.load_state_dict(arrays, meta)
    for k in spec:
        assert again.data[k].dtype == b.data[k].dtype and np.array_equal(again.data[k], b.data[k])
    assert np.array_equal(again.sample(10)["act"], b.sample(10)["act"])  # the generator's state came back
