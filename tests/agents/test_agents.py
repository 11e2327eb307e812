"""MADDPG and DGN: the mechanics a wrong implementation breaks (masking, locality, permutation,
fixed C, targets), learning on toy problems with known answers, and safe, exact files."""

import os
import pickle

import numpy as np
import pytest
import torch

from skysep.agents import checkpoint
from skysep.agents.buffers import ReplayBuffer
from skysep.agents.dgn import DGN, DgnConfig, DGNNet, DgnPolicy
from skysep.agents.maddpg import MADDPG, MaddpgConfig, MaddpgPolicy
from skysep.agents.policy import Policy, load_policy

torch.set_num_threads(1)
SMALL_DGN = DgnConfig(encoder=(32, 32), heads=4, head_dim=8)


def _net(obs_dim=5, seed=0):
    torch.manual_seed(seed)
    return DGNNet(obs_dim, 3, SMALL_DGN)


def test_attention_is_zero_outside_the_neighbourhood_and_rows_sum_to_one():
    net = _net()
    obs = torch.randn(2, 4, 5)
    adj = torch.tensor([[1, 1, 0, 0], [1, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=torch.float32).repeat(2, 1, 1)
    _, atts = net(obs, adj)
    for a in atts:
        assert a.shape == (2, 4, 4, 4)
        assert torch.all(a[:, :, adj[0] == 0] == 0)
        torch.testing.assert_close(a.sum(-1), torch.ones(2, 4, 4))
        torch.testing.assert_close(a[:, :, 2, 2], torch.ones(2, 4))  # isolated: attends to itself only


def test_q_of_an_agent_depends_only_on_its_neighbourhood_within_two_hops():
    net = _net()
    obs = torch.randn(1, 5, 5)
    # a path 0-1-2 and a pair 3-4; two layers reach two hops
    adj = torch.eye(5)
    for i, j in ((0, 1), (1, 2), (3, 4)):
        adj[i, j] = adj[j, i] = 1
    adj = adj[None]
    q0, _ = net(obs, adj)
    moved = obs.clone()
    moved[0, 4] += 3.0  # agent 4 is not connected to 0, 1, 2
    q1, _ = net(moved, adj)
    torch.testing.assert_close(q1[0, :3], q0[0, :3])
    assert not torch.allclose(q1[0, 3], q0[0, 3])
    moved2 = obs.clone()
    moved2[0, 2] += 3.0  # two hops from agent 0
    q2, _ = net(moved2, adj)
    assert not torch.allclose(q2[0, 0], q0[0, 0])


def test_permuting_the_agents_permutes_the_q_values():
    net = _net()
    obs = torch.randn(3, 6, 5)
    adj = (torch.rand(3, 6, 6) > 0.5).float()
    adj = torch.clamp(adj + adj.transpose(1, 2) + torch.eye(6), max=1)
    perm = torch.tensor([3, 0, 5, 1, 4, 2])
    q, _ = net(obs, adj)
    qp, _ = net(obs[:, perm], adj[:, perm][:, :, perm])
    torch.testing.assert_close(qp, q[:, perm], rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("n", [2, 5, 10])
def test_one_network_serves_any_number_of_agents(n):
    pol = DgnPolicy(_net())
    a = pol.act(np.random.default_rng(0).random((4, n, 5)), np.zeros((4, n, n)))
    assert a.shape == (4, n) and a.dtype == np.int64 and ((a >= 0) & (a < 3)).all()
    assert pol.attention[0].shape == (4, 4, n, n)


def test_td_target_uses_the_adjacency_of_time_t():
    agent = DGN(5, 3, SMALL_DGN, seed=1)
    o2 = torch.randn(4, 3, 5)
    r = torch.randn(4, 3)
    d = torch.tensor([0.0, 1.0, 0.0, 0.0])
    c_t = torch.eye(3).repeat(4, 1, 1)
    y = agent.td_targets(o2, c_t, r, d)
    q2, _ = agent.target(o2, c_t)
    want = r + 0.96 * (1 - d)[:, None] * q2.max(-1).values
    torch.testing.assert_close(y, want)
    torch.testing.assert_close(y[1], r[1])  # terminal: no bootstrap
    c_other = torch.ones(4, 3, 3)
    assert not torch.allclose(agent.td_targets(o2, c_other, r, d), y)


def _dgn_batch(rng, n=3, s=64, same_next=False):
    obs = rng.random((s, n, 5)).astype(np.float32)
    act = rng.integers(0, 3, (s, n))
    return {
        "obs": obs,
        "act": act,
        "rew": (act == 2).astype(np.float32),
        "next_obs": obs if same_next else rng.random((s, n, 5)).astype(np.float32),
        "adj": np.eye(n, dtype=np.float32)[None].repeat(s, 0),
        "done": np.ones(s, np.float32),
    }


def test_dgn_learns_a_one_step_bandit():
    agent = DGN(5, 3, DgnConfig(encoder=(32, 32), heads=2, head_dim=8, lr=3e-3), seed=0)
    rng = np.random.default_rng(0)
    for _ in range(300):
        out = agent.update(_dgn_batch(rng))
    assert "trr" not in out  # trr_lambda 0 (the default): no TRR term computed or reported
    obs = rng.random((16, 3, 5)).astype(np.float32)
    assert (agent.act(obs, np.zeros((16, 3, 3))) == 2).all()
    with torch.no_grad():
        q, _ = agent.net(torch.as_tensor(obs), torch.eye(3).repeat(16, 1, 1))
    assert float(q[..., 2].mean()) == pytest.approx(1.0, abs=0.15)
    assert float(q[..., 0].mean()) == pytest.approx(0.0, abs=0.15)


def test_trr_term_is_reported_and_vanishes_when_nothing_changes():
    agent = DGN(5, 3, DgnConfig(encoder=(32, 32), heads=2, head_dim=8, trr_lambda=0.03), seed=0)
    rng = np.random.default_rng(1)
    b = _dgn_batch(rng, same_next=True)
    b["adj"][:, 0, 1] = b["adj"][:, 1, 0] = b["adj"][:, 1, 2] = b["adj"][:, 2, 1] = 1.0  # a path 0-1-2
    with torch.no_grad():  # sharpen the attention so that it depends visibly on the input
        for conv in agent.net.convs:
            for lin in (conv.q, conv.k):
                lin.weight.mul_(50.0)
    assert agent.update(b)["trr"] == pytest.approx(0.0, abs=1e-7)
    assert agent.update(_dgn_batch(rng) | {"adj": b["adj"]})["trr"] > 1e-5


def test_maddpg_actors_learn_the_best_continuous_action():
    # one-step episodes, reward -(a_i - target_i)^2: the critic must learn it and the actors follow
    agent = MADDPG(2, 4, 3, MaddpgConfig(hidden=(64, 64), lr_actor=3e-3, lr_critic=3e-3, batch_size=256), seed=0)
    target = np.array([[0.5, -0.3, 0.0], [-0.6, 0.2, 0.7]])
    rng = np.random.default_rng(0)
    for _ in range(600):
        obs = rng.random((256, 2, 4)).astype(np.float32)
        act = rng.uniform(-1, 1, (256, 2, 3)).astype(np.float32)
        rew = -((act - target) ** 2).sum(-1).astype(np.float32)
        agent.update({"obs": obs, "act": act, "rew": rew, "next_obs": obs, "done": np.ones(256, np.float32)})
    assert agent.updates == 600
    got = agent.act(rng.random((32, 2, 4)).astype(np.float32))
    np.testing.assert_allclose(got.mean(0), target, atol=0.1)
    assert agent.act(np.zeros((1, 2, 4)), sigma=0.0).shape == (1, 2, 3)


def test_maddpg_exploration_noise_anneals_and_stays_in_the_box():
    agent = MADDPG(2, 4, 3, MaddpgConfig(noise_start=0.3, noise_end=0.05, noise_decay_steps=100), seed=0)
    assert (
        agent.noise_sigma(0) == 0.3
        and agent.noise_sigma(50) == pytest.approx(0.175)
        and agent.noise_sigma(10**6) == pytest.approx(0.05)
    )
    a = agent.act(np.zeros((500, 2, 4)), sigma=2.0)
    assert a.min() >= -1 and a.max() <= 1 and a.std() > 0.5


def test_dgn_epsilon_anneals_linearly_then_stays():
    agent = DGN(5, 3, DgnConfig(encoder=(8,), heads=1, head_dim=2, eps_start=0.6, eps_end=0.01, eps_decay_steps=1000))
    assert agent.epsilon(0) == 0.6
    assert agent.epsilon(250) == pytest.approx(0.6 - 0.25 * 0.59, rel=1e-12)
    assert agent.epsilon(1000) == pytest.approx(0.01, rel=1e-12) and agent.epsilon(10**7) == pytest.approx(
        0.01, rel=1e-12
    )


def test_replay_ring_sampling_and_state_roundtrip():
    spec = {"x": ((2,), "float32"), "k": ((), "int64")}
    b = ReplayBuffer(5, spec, seed=3)
    for t in range(3):
        b.add(x=np.full((3, 2), t, np.float32), k=np.arange(3) + 10 * t)
    assert len(b) == 5 and sorted(b.data["k"].tolist()) == [11, 12, 20, 21, 22]  # oldest overwritten
    arrays, meta = b.state_dict()
    c = ReplayBuffer(5, spec, seed=99)
    c.load_state_dict(arrays, meta)
    for _ in range(3):
        x, y = b.sample(4), c.sample(4)
        np.testing.assert_array_equal(x["k"], y["k"])
    with pytest.raises(ValueError, match="fields"):
        b.add(x=np.zeros((1, 2)))


def test_checkpoint_roundtrip_and_clear_errors(tmp_path):
    agent = MADDPG(2, 4, 3, seed=0)
    path = checkpoint.save(tmp_path / "p.pt", agent.policy_tensors(), agent.meta())
    assert oct(path.stat().st_mode & 0o777) == oct(0o666 & ~_umask())
    pol = MaddpgPolicy.from_tensors(*checkpoint.load(path), where=str(path))
    obs = np.random.default_rng(0).random((3, 2, 4))
    np.testing.assert_array_equal(pol.act(obs), agent.act(obs))
    assert isinstance(pol, Policy)
    wrong = MADDPG(2, 7, 3, seed=0)
    with pytest.raises(ValueError, match="shape"):
        checkpoint.load_module_state(wrong.actors, checkpoint.load(path)[0], "actors.", str(path))
    with pytest.raises(ValueError, match="no such file"):
        checkpoint.load(tmp_path / "missing.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="not a skysep checkpoint"):
        checkpoint.load(tmp_path / "junk.pt")
    torch.save({"weights": torch.zeros(3)}, tmp_path / "foreign.pt")
    with pytest.raises(ValueError, match="header"):
        checkpoint.load(tmp_path / "foreign.pt")


class _Evil:
    def __reduce__(self):
        return (os.system, (f"touch {os.environ.get('SKYSEP_EVIL_MARK', '/tmp/skysep-evil-mark')}",))


def test_a_malicious_pickle_is_refused_and_never_runs(tmp_path, monkeypatch):
    mark = tmp_path / "pwned"
    monkeypatch.setenv("SKYSEP_EVIL_MARK", str(mark))
    with open(tmp_path / "evil.pt", "wb") as f:
        pickle.dump({"format": "skysep.checkpoint", "version": 1, "meta": "{}", "tensors": {"x": _Evil()}}, f)
    with pytest.raises(ValueError, match="not a skysep checkpoint"):
        load_policy(tmp_path / "evil.pt")
    assert not mark.exists()


def test_dgn_train_state_roundtrip_continues_identically(tmp_path):
    rng = np.random.default_rng(0)
    a = DGN(5, 3, SMALL_DGN, seed=4)
    for _ in range(5):
        a.update(_dgn_batch(rng))
    assert a.updates == 5
    checkpoint.save(tmp_path / "c.pt", a.train_tensors(), a.meta())
    b = DGN(5, 3, SMALL_DGN, seed=123)
    b.load_train_tensors(checkpoint.load(tmp_path / "c.pt")[0], "c.pt")
    batch = _dgn_batch(rng)
    la, lb = a.update(batch), b.update(batch)
    assert la == lb
    for (k, v), (_, w) in zip(a.net.state_dict().items(), b.net.state_dict().items()):
        torch.testing.assert_close(v, w, rtol=0, atol=0, msg=k)


def _umask():
    m = os.umask(0o022)
    os.umask(m)
    return m


# -- one update, re-derived from the formulas (the modules' forward passes are checked above; what
# is checked here is the loss, the target, the clip, the optimiser step and the soft update) --------
def _clipped_adam_step(params, opt, max_norm):
    """torch's clip_grad_norm_ written out (coef = max_norm / (norm + 1e-6), at most 1), then the step."""
    grads = [p.grad for p in params if p.grad is not None]
    norm = torch.sqrt(sum((g.double() ** 2).sum() for g in grads))
    coef = min(1.0, max_norm / (float(norm) + 1e-6))
    for g in grads:
        g.mul_(coef)
    opt.step()
    return float(norm)


def _polyak(target_old, source_new, tau):
    return {k: (1.0 - tau) * v + tau * source_new[k] for k, v in target_old.items()}


def test_dgn_update_is_the_td_loss_plus_trr_then_one_clipped_adam_step_and_a_soft_update():
    import copy

    cfg = DgnConfig(
        encoder=(16, 16), heads=2, head_dim=4, layers=3, lr=1e-3, gamma=0.9, beta=0.2, grad_clip=0.05, trr_lambda=0.5
    )  # 3 layers: the TRR reads the top one (index 2, not 1)
    agent = DGN(5, 3, cfg, seed=2)
    with (
        torch.no_grad()
    ):  # sharpen the attention: at the initial weights it is near uniform (TRR ~1e-8, too small to tell formulas apart)
        for conv in agent.net.convs:
            for lin in (conv.q, conv.k):
                lin.weight.mul_(50.0)
    agent.target.load_state_dict(agent.net.state_dict())
    rng = np.random.default_rng(7)
    s, n = 16, 4
    adj = (rng.random((s, n, n)) < 0.5).astype(np.float32)
    adj = np.triu(adj, 1)
    adj = adj + adj.transpose(0, 2, 1)  # symmetric, no self-loops: the env's conflict graph
    batch = {
        "obs": rng.normal(size=(s, n, 5)).astype(np.float32),
        "act": rng.integers(0, 3, (s, n)),
        "rew": rng.normal(size=(s, n)).astype(np.float32),
        "next_obs": rng.normal(size=(s, n, 5)).astype(np.float32),
        "adj": adj,
        "done": (rng.random(s) < 0.3).astype(np.float32),
    }
    net, target = copy.deepcopy(agent.net), copy.deepcopy(agent.target)
    target_before = {k: v.clone() for k, v in target.state_dict().items()}
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)

    out = agent.update(batch)

    o, o2 = torch.as_tensor(batch["obs"]), torch.as_tensor(batch["next_obs"])
    r, d = torch.as_tensor(batch["rew"]), torch.as_tensor(batch["done"])
    c = torch.as_tensor(adj) + torch.eye(n)  # C + I: every agent in its own neighbourhood
    q, atts = net(o, c)
    si, ni = np.meshgrid(np.arange(s), np.arange(n), indexing="ij")
    q_taken = q[si, ni, torch.as_tensor(batch["act"])]
    with torch.no_grad():
        y = r + cfg.gamma * (1.0 - d)[:, None] * target(o2, c)[0].max(dim=-1).values  # C of time t, both steps
        p_next = net(o2, c)[1][-1]  # the current network on O', the same C: the TRR target
    p = atts[-1]
    inside = (c > 0)[:, None].expand_as(p)
    kl = torch.zeros_like(p)
    kl[inside] = p[inside] * torch.log(p[inside] / p_next[inside])
    trr = kl.sum(-1).mean()  # mean over samples, heads, agents of KL(G(O) || G(O'))
    td = ((q_taken - y) ** 2).mean()
    assert out["td_loss"] == pytest.approx(td.item(), rel=1e-5)
    assert out["trr"] == pytest.approx(trr.item(), rel=1e-4) and trr.item() > 1e-4
    assert out["q"] == pytest.approx(q_taken.mean().item(), rel=1e-5, abs=1e-7)
    (td + cfg.trr_lambda * trr).backward()
    assert _clipped_adam_step(list(net.parameters()), opt, cfg.grad_clip) > 2 * cfg.grad_clip  # the clip acts
    for k, v in net.state_dict().items():
        if k.endswith(".k.bias"):  # softmax ignores q.b_k (the same for every j): the true gradient is 0, and
            continue  # Adam's first step turns the rounding noise left into +-lr: not comparable
        torch.testing.assert_close(agent.net.state_dict()[k], v, msg=k)
    for k, v in _polyak(target_before, net.state_dict(), cfg.beta).items():
        if not k.endswith(".k.bias"):
            torch.testing.assert_close(agent.target.state_dict()[k], v, msg=k)
    assert agent.updates == 1


def test_maddpg_update_is_each_agents_critic_then_actor_step_and_soft_targets():
    import copy

    cfg = MaddpgConfig(
        hidden=(16, 16), lr_actor=2e-3, lr_critic=3e-3, gamma=0.8, tau=0.3, grad_clip=0.01, action_reg=0.1
    )
    n_agents, obs_dim, act_dim, s = 2, 4, 3, 32
    agent = MADDPG(n_agents, obs_dim, act_dim, cfg, seed=5)
    rng = np.random.default_rng(3)
    batch = {
        "obs": rng.normal(size=(s, n_agents, obs_dim)).astype(np.float32),
        "act": rng.uniform(-1, 1, (s, n_agents, act_dim)).astype(np.float32),
        "rew": rng.normal(size=(s, n_agents)).astype(np.float32),
        "next_obs": rng.normal(size=(s, n_agents, obs_dim)).astype(np.float32),
        "done": (rng.random(s) < 0.3).astype(np.float32),
    }
    actors, critics = copy.deepcopy(agent.actors), copy.deepcopy(agent.critics)
    t_actors, t_critics = copy.deepcopy(agent.target_actors), copy.deepcopy(agent.target_critics)
    ta_before = {k: v.clone() for k, v in t_actors.state_dict().items()}
    tc_before = {k: v.clone() for k, v in t_critics.state_dict().items()}

    out = agent.update(batch)

    o, a = torch.as_tensor(batch["obs"]), torch.as_tensor(batch["act"])
    r, o2, d = torch.as_tensor(batch["rew"]), torch.as_tensor(batch["next_obs"]), torch.as_tensor(batch["done"])

    def q_of(critic, obs, act):  # the centralised critic reads every observation and every action
        return critic.net(torch.cat([obs.reshape(s, -1), act.reshape(s, -1)], dim=1))[:, 0]

    with torch.no_grad():  # the next joint action from the target actors, before any of this update's steps
        a2 = torch.stack([torch.tanh(t_actors[j].net(o2[:, j])) for j in range(n_agents)], dim=1)
    clipped = []
    for i in range(n_agents):
        opt_c = torch.optim.Adam(critics[i].parameters(), lr=cfg.lr_critic)
        with torch.no_grad():
            y = r[:, i] + cfg.gamma * (1.0 - d) * q_of(t_critics[i], o2, a2)
        q = q_of(critics[i], o, a)
        critic_loss = ((q - y) ** 2).mean()
        critic_loss.backward()
        clipped.append(_clipped_adam_step(list(critics[i].parameters()), opt_c, cfg.grad_clip))
        opt_a = torch.optim.Adam(actors[i].parameters(), lr=cfg.lr_actor)
        u = actors[i].net(o[:, i])
        joint = a.clone()
        joint = torch.cat([joint[:, :i], torch.tanh(u)[:, None], joint[:, i + 1 :]], dim=1)  # only agent i's own
        actor_loss = -q_of(critics[i], o, joint).mean() + cfg.action_reg * (u**2).mean()  # the updated critic
        actors[i].zero_grad()
        actor_loss.backward()
        clipped.append(_clipped_adam_step(list(actors[i].parameters()), opt_a, cfg.grad_clip))
        assert out[f"critic_loss_{i}"] == pytest.approx(critic_loss.item(), rel=1e-5)
        assert out[f"actor_loss_{i}"] == pytest.approx(actor_loss.item(), rel=1e-5)
        assert out[f"q_{i}"] == pytest.approx(q.mean().item(), rel=1e-5, abs=1e-7)
    assert min(clipped) > 2 * cfg.grad_clip  # every one of the four clips acts
    for mine, ref in ((agent.actors, actors), (agent.critics, critics)):
        for k, v in ref.state_dict().items():
            torch.testing.assert_close(mine.state_dict()[k], v, msg=k)
    for mine, before, src in ((agent.target_actors, ta_before, actors), (agent.target_critics, tc_before, critics)):
        for k, v in _polyak(before, src.state_dict(), cfg.tau).items():
            torch.testing.assert_close(mine.state_dict()[k], v, msg=k)
    assert agent.updates == 1


def test_relation_kernel_is_the_documented_multi_head_attention_written_out():
    """alpha^m_ij = softmax over j in B+i of tau (W_Q^m h_i . W_K^m h_j), tau = 1/sqrt(d_k), ReLU on
    Q, K and V; h'_i = ReLU(W_O (concat_m sum_j alpha^m_ij v^m_j)) -- per head, agent and neighbour
    in plain loops over the layer's own weight matrices (the module docstring's formula)."""
    import math as m

    from skysep.agents.dgn import RelationKernel

    torch.manual_seed(3)
    heads, hd, d, n = 2, 3, 6, 4
    conv = RelationKernel(d, heads, hd)
    h = torch.randn(1, n, d)
    adj = torch.eye(n)
    for i, j in ((0, 1), (1, 2), (0, 3)):
        adj[i, j] = adj[j, i] = 1.0
    out, att = conv(h, adj[None])
    relu = lambda x: x.clamp_min(0.0)  # noqa: E731
    with torch.no_grad():
        q, k, v = (relu(lin.weight @ h[0].T + lin.bias[:, None]).T for lin in (conv.q, conv.k, conv.v))  # (n, heads*hd)
        mixed = torch.zeros(n, heads * hd)
        for hh in range(heads):
            sl = slice(hh * hd, (hh + 1) * hd)
            for i in range(n):
                nbrs = [j for j in range(n) if adj[i, j] > 0]
                logits = [float(q[i, sl] @ k[j, sl]) / m.sqrt(hd) for j in nbrs]
                z = sum(m.exp(x - max(logits)) for x in logits)
                for j in range(n):
                    a = m.exp(logits[nbrs.index(j)] - max(logits)) / z if j in nbrs else 0.0
                    assert float(att[0, hh, i, j]) == pytest.approx(a, rel=1e-5, abs=1e-7), (hh, i, j)
                    mixed[i, sl] += a * v[j, sl]
        want = relu(conv.out.weight @ mixed.T + conv.out.bias[:, None]).T
    torch.testing.assert_close(out[0], want, rtol=1e-5, atol=1e-6)
    assert att[0].max() < 1.0  # the attention is not one-hot (the test would not see tau otherwise)


def _payload(path):
    return torch.load(path, map_location="cpu", weights_only=True)


def test_a_changed_or_poisoned_policy_file_is_refused_with_one_line(tmp_path):
    """The shipped DGN, copied and damaged as a hostile user or a bad disk would: flipped bytes in
    its weights, a weight edited by hand, a NaN, a tensor replaced by a number, metadata of the
    wrong type, a version of another type. Each is one ValueError naming the file; the intact copy
    still loads and a version-1 file (no digest) still loads."""
    from skysep.agents.policy import load_policy, shipped_path

    src = shipped_path("dgn-uav")
    good = _payload(src)
    assert good["version"] == 2 and len(good["digest"]) == 64
    cases = {}
    data = bytearray(src.read_bytes())
    # flip 64 bytes inside the largest tensor's storage (found by its bytes), not the zip directory
    big = max(good["tensors"].values(), key=lambda t: t.numel())
    at = bytes(data).find(big.contiguous().view(torch.uint8).numpy().tobytes()[:64])
    assert at > 0
    data[at : at + 64] = bytes(b ^ 0xFF for b in data[at : at + 64])
    (tmp_path / "flipped.pt").write_bytes(bytes(data))
    cases["flipped.pt"] = "corrupted"

    def variant(name, change, why):
        p = {**good, "tensors": dict(good["tensors"])}
        change(p)
        torch.save(p, tmp_path / name)
        cases[name] = why

    first = sorted(good["tensors"])[0]
    variant("edited.pt", lambda p: p["tensors"].__setitem__(first, p["tensors"][first] + 1e-3), "corrupted")
    variant("meta.pt", lambda p: p.__setitem__("meta", p["meta"].replace("dgn", "dgm", 1)), "corrupted")

    def nan(p):
        t = p["tensors"][first].clone()
        t.view(-1)[0] = float("nan")
        p["tensors"][first] = t
        p["digest"] = checkpoint.digest(p["meta"], p["tensors"])  # a consistent file, written with NaN

    variant("nan.pt", nan, "NaN or infinite")
    variant("number.pt", lambda p: p["tensors"].__setitem__(first, 1.5), "is not a tensor")
    variant(
        "list.pt",
        lambda p: (p.__setitem__("meta", "[1, 2]"), p.pop("digest"), p.__setitem__("version", 1)),
        "JSON list",
    )
    variant("bool.pt", lambda p: p.__setitem__("version", True), "version True")
    for name, why in cases.items():
        with pytest.raises(ValueError) as err:
            load_policy(tmp_path / name)
        msg = str(err.value)
        assert str(tmp_path / name) in msg and why in msg and "\n" not in msg, (name, msg)
    old = {k: v for k, v in good.items() if k != "digest"}
    torch.save({**old, "version": 1}, tmp_path / "v1.pt")
    load_policy(tmp_path / "v1.pt")
    load_policy(src)
