import math

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from skysep.envs import rewards
from skysep.envs.core import splitmix64
from skysep.envs.uav_compound import UavCompoundConfig, UavCompoundVec
from skysep.envs.uav_compound_v0 import parallel_env
from skysep.scenarios.uav import UavConfig, generate_uav

SMALL = dict(pool_size=64)


@pytest.mark.parametrize("agents", [2, 3, 4, 8])
@pytest.mark.parametrize("obs", ["report", "rich"])
def test_pettingzoo_conformance(agents, obs):
    parallel_api_test(parallel_env(agents=agents, obs=obs, **SMALL), num_cycles=60)


@pytest.mark.parametrize("variant", [dict(), dict(speed_actions=True), dict(w_heading=0.0, heavy_penalty=3.0)])
def test_pettingzoo_seed_and_variants(variant):
    parallel_api_test(parallel_env(**SMALL, **variant), num_cycles=40)
    parallel_seed_test(lambda: parallel_env(**SMALL, **variant))


def test_constructs_with_no_arguments():
    env = parallel_env()
    obs, infos = env.reset(seed=3)
    assert set(obs) == {"uav_0", "uav_1", "uav_2"} and obs["uav_0"].shape == (4,)
    assert infos["uav_0"]["adjacency"].shape == (3, 3)


def test_batched_core_and_pettingzoo_agree_exactly():
    cfg = UavCompoundConfig(agents=3, obs="rich", **SMALL)
    vec = UavCompoundVec(4, cfg, auto_reset=False)
    env = parallel_env(cfg)
    ov, iv = vec.reset(seed=11)
    op, ip = env.reset(seed=11)
    rng = np.random.default_rng(5)
    for _ in range(12):
        np.testing.assert_array_equal(np.stack([op[a] for a in env.possible_agents]), ov[0])
        np.testing.assert_array_equal(ip["uav_0"]["adjacency"], iv["adjacency"][0])
        a = rng.integers(0, 3, (4, 3))
        ov, rv, tv, trv, iv = vec.step(a)
        op, rp, tp, trp, ip = env.step({x: int(a[0, k]) for k, x in enumerate(env.possible_agents)})
        assert [rp[x] for x in env.possible_agents] == rv[0].tolist()
        assert tp["uav_0"] == tv[0] and trp["uav_0"] == trv[0]
        if tv[0] or trv[0]:
            break


def test_episodes_do_not_depend_on_batch_size():
    cfg = UavCompoundConfig(**SMALL)
    a, b = UavCompoundVec(1, cfg), UavCompoundVec(8, cfg)
    _, ia = a.reset(seed=2)
    _, ib = b.reset(seed=2)
    assert ia["scenario"][0] == ib["scenario"][0]
    assert len(set(ib["scenario"].tolist())) > 1  # rows play different scenarios
    for _ in range(40):  # through several auto-resets: same scenario sequence on row 0
        _, _, _, _, ia = a.step(np.ones((1, 3), int))
        _, _, _, _, ib = b.step(np.ones((8, 3), int))
        assert ia["scenario"][0] == ib["scenario"][0]


def test_splitmix64_reference_values():
    # reference outputs of splitmix64 seeded with 0 (Vigna's splitmix64.c): state += golden, then mix
    assert int(splitmix64(np.array([0], np.uint64))[0]) == 0xE220A8397B1DCDAF
    assert int(splitmix64(np.array([0x9E3779B97F4A7C15], np.uint64))[0]) == 0x6E789E6AA1B965F4


def test_unmitigated_scenarios_lose_separation_near_15s():
    # Algorithm 2 places every intruder at t_los = 15 s: with no action, the intended LoS begins
    # just after 15 s (exactly R apart at 15 s is not yet a LoS), i.e. at the 16 s sub-step of
    # decision index 5 (15-18 s); an unintended pair may lose separation earlier, never later
    cfg = UavCompoundConfig(agents=3, max_decisions=8, clear_decisions=8, **SMALL)
    vec = UavCompoundVec(32, cfg, auto_reset=False)
    vec.reset(seed=0)
    first = np.full(32, -1)
    for d in range(8):
        _, _, _, _, info = vec.step(np.ones((32, 3), int))
        new = info["los_events"].sum(axis=1) > 0
        first = np.where((first < 0) & new, d, first)
    assert (first >= 0).all() and first.max() == 5 and (first == 5).mean() > 0.3


def test_reward_terms_hand_computed():
    assert rewards.heading_term(np.array([0.0, 45.0, 89.9, 90.0, 170.0]), 2.0).tolist() == pytest.approx(
        [0.0, -0.5, -89.9 / 90, -2.0, -2.0]
    )
    # sigma(x) = 1 - exp(1 - 1/sqrt(x)): x = 1 -> 0, x = 0.25 -> 1 - e^-1, x = 0 -> 1, no conflict -> 0
    s = rewards.severity_term(np.array([240.0, 60.0, 0.0, np.inf, 300.0]), 240.0)
    np.testing.assert_allclose(s, [0.0, 1 - math.exp(-1.0), 1.0, 0.0, 0.0], atol=1e-15)
    d = rewards.heading_deviation_deg(np.radians([350.0, 10.0, 180.0]), np.radians([10.0, 350.0, 0.0]))
    np.testing.assert_allclose(d, [20.0, 20.0, 180.0], atol=1e-9)


def test_most_severe_dcpa_and_conflict_count_by_hand():
    """Per aircraft the smallest d_cpa over its conflicts, on either side of the pair (i or j), per
    scenario; inf without a conflict. 2 scenarios of 4: in scenario 0 aircraft 1 is in (0, 1) at 900 m
    and (1, 3) at 300 m; in scenario 1 only (2, 3) at 50 m."""
    from skysep.conflicts.detection import Conflicts

    f = np.array
    c = Conflicts(
        f([0, 0, 1]),
        f([0, 1, 2]),
        f([1, 3, 3]),
        f([10.0, 20.0, 5.0]),
        f([900.0, 300.0, 50.0]),
        f([1.0, 2.0, 0.0]),
        f([30.0, 40.0, 9.0]),
        f([False, False, True]),
        f([False, False, False]),
    )
    inf = np.inf
    np.testing.assert_array_equal(
        rewards.most_severe_dcpa(c, (2, 4)), [[900.0, 300.0, inf, 300.0], [inf, inf, 50.0, 50.0]]
    )
    adj = c.adjacency(4, 2)
    np.testing.assert_array_equal(rewards.conflict_count(adj), [[1.0, 2.0, 0.0, 1.0], [0.0, 0.0, 1.0, 1.0]])
    assert rewards.conflict_count(adj).dtype == np.float64


def test_step_reward_matches_its_terms_and_the_formula():
    cfg = UavCompoundConfig(agents=4, w_conflicts=1.3, w_heading=0.7, w_severity=2.0, heavy_penalty=1.5, **SMALL)
    vec = UavCompoundVec(16, cfg, auto_reset=False)
    vec.reset(seed=4)
    rng = np.random.default_rng(1)
    for _ in range(6):
        obs, rew, term, trunc, info = vec.step(rng.integers(0, 3, (16, 4)))
        t = info["reward_terms"]
        np.testing.assert_allclose(rew, t["conflicts"] + t["heading"] + t["severity"], rtol=1e-6)
        adj = info["adjacency"]
        n_conf = adj.sum(axis=2) - 1  # self-loops
        np.testing.assert_allclose(t["conflicts"], -1.3 * n_conf)
        assert ((t["severity"] < 0) <= (n_conf > 0)).all()  # severity only with a conflict
        dev = info["heading_dev_deg"]
        np.testing.assert_allclose(t["heading"], np.where(dev < 90, -0.7 * dev / 90, -0.7 * 1.5))


def test_turn_actions_turn_the_right_way():
    cfg = UavCompoundConfig(agents=2, **SMALL)
    vec = UavCompoundVec(1, cfg, auto_reset=False)
    vec.reset(seed=0)
    trk0 = vec.core.state.trk.copy()
    vec.step(np.array([[0, 2]]))  # UAV 0 left, UAV 1 right
    d = np.degrees(np.mod(vec.core.state.trk - trk0 + np.pi, 2 * np.pi) - np.pi)[0]
    assert d[0] == pytest.approx(-15.0, abs=0.05) and d[1] == pytest.approx(15.0, abs=0.05)


def test_observations_inside_their_space():
    env = parallel_env(agents=4, obs="rich", **SMALL)
    obs, _ = env.reset(seed=9)
    rng = np.random.default_rng(0)
    while env.agents:
        for a, o in obs.items():
            assert env.observation_space(a).contains(o)
        obs, *_ = env.step({a: int(rng.integers(0, 3)) for a in env.agents})


@pytest.mark.parametrize(
    "bad, match",
    [
        (dict(agents=1), "agents"),
        (dict(w_conflicts=-1.0), "w_conflicts"),
        (dict(obs="full"), "obs"),
        (dict(decision_s=float("nan")), "decision_s"),
        (dict(k_nearest=0), "k_nearest"),
    ],
)
def test_bad_config_names_the_field(bad, match):
    with pytest.raises(ValueError, match=match):
        UavCompoundConfig(**bad)


def test_scenario_file_of_the_wrong_kind(tmp_path):
    from skysep.scenarios.enroute import EnrouteConfig, augment, synthetic_bases
    from skysep.scenarios.io import write_scenarios

    cfg = EnrouteConfig(count=2, n_base=1)
    write_scenarios(augment(synthetic_bases(cfg, seed=1), cfg, seed=1), tmp_path / "er.jsonl")
    with pytest.raises(ValueError, match="not a UAV scenario"):
        UavCompoundVec(1, scenarios=tmp_path / "er.jsonl")
    write_scenarios(generate_uav(3, UavConfig(agents=4), seed=1), tmp_path / "u4.jsonl")
    with pytest.raises(ValueError, match="agents=3"):
        UavCompoundVec(1, scenarios=tmp_path / "u4.jsonl")
    vec = UavCompoundVec(2, UavCompoundConfig(agents=4), scenarios=tmp_path / "u4.jsonl")
    assert vec.reset(seed=0)[0].shape == (2, 4, 4)


def test_versioned_entry_point():
    from skysep.envs import uav_compound_v0

    env = uav_compound_v0.parallel_env(agents=2, pool_size=8)
    assert env.metadata["name"] == "uav_compound_v0"
    obs, _ = env.reset(seed=1)
    assert set(obs) == {"uav_0", "uav_1"}


def test_sequential_rollout_plays_every_scenario_once():
    from skysep.evaluation.rollout import rollout_episodes

    scen = generate_uav(10, UavConfig(agents=3), seed=7)
    vec = UavCompoundVec(10, UavCompoundConfig(), scenarios=scen, auto_reset=False, sequential=True)
    _, info = vec.reset(seed=0)
    assert info["scenario"].tolist() == list(range(10))
    ep = rollout_episodes(vec, lambda o, i: vec.baseline_actions("none"), seed=0)
    assert (ep["los"] >= 1).all()  # every Algorithm 2 scenario loses separation unmitigated
    with pytest.raises(ValueError, match="sequential"):
        rollout_episodes(UavCompoundVec(10, UavCompoundConfig(), scenarios=scen, auto_reset=False), lambda o, i: None)


def _reference_advance(core, commands):
    """The decision interval as composed numpy calls of the public API (the core's code before it
    was fused into one kernel): kinematics.step per sub-step, separation() for LoS/NMAC, the
    brute detector at the end."""
    from skysep.conflicts.detection import detect, separation
    from skysep.traffic.kinematics import step

    cfg = core.config
    state, (B, n) = core.state, core.state.shape
    agents = core.detect_agents
    los_prev, nmac_prev = core.los_prev.copy(), core.nmac_prev.copy()
    los_events, nmac_events, los_s = np.zeros((B, n)), np.zeros((B, n)), np.zeros((B, n))
    los_pairs, nmac_pairs = np.zeros(B), np.zeros(B)
    min_dist = np.full((B, n), np.inf)
    for _ in range(cfg.n_substeps):
        state = step(state, commands, cfg.substep_s, cfg.limits)
        sep = separation(state, cfg.minima, agents)
        los = np.zeros((B, n, n), bool)
        nm = np.zeros((B, n, n), bool)
        los[sep.batch[sep.los], sep.i[sep.los], sep.j[sep.los]] = True
        nm[sep.batch[sep.nmac], sep.i[sep.nmac], sep.j[sep.nmac]] = True
        los |= los.transpose(0, 2, 1)
        nm |= nm.transpose(0, 2, 1)
        new_los, new_nmac = los & ~los_prev, nm & ~nmac_prev
        los_events += new_los.sum(axis=2)
        nmac_events += new_nmac.sum(axis=2)
        los_pairs += new_los.sum(axis=(1, 2)) / 2
        nmac_pairs += new_nmac.sum(axis=(1, 2)) / 2
        los_s += los.any(axis=2) * cfg.substep_s
        los_prev, nmac_prev = los, nm
        near = sep.dalt_m < cfg.minima.vertical_m - 1e-6
        d = np.full((B, n, n), np.inf)
        d[sep.batch[near], sep.i[near], sep.j[near]] = sep.dist_m[near]
        min_dist = np.minimum(min_dist, np.minimum(d.min(axis=2), d.min(axis=1)))
    if agents is not None:
        min_dist[:, agents:] = np.inf
    c = detect(state, cfg.minima, method="brute", agents=agents)
    return state, c, (los_events, los_s, nmac_events, los_pairs, nmac_pairs, min_dist), los_prev, nmac_prev


def _assert_same_conflicts(got, want):
    for f in ("batch", "i", "j", "los", "nmac"):
        assert np.array_equal(getattr(got, f), getattr(want, f)), f
    for f in ("tcpa", "dcpa", "t_in", "t_out"):  # numpy's SIMD sin/cos and libm's differ in the last bit
        np.testing.assert_allclose(getattr(got, f), getattr(want, f), rtol=1e-9, atol=1e-6, err_msg=f)


def _climbing_uav_core(B):
    """A core on UAV scenarios with altitudes spread over +-60 ft, vertical speeds and an NMAC
    height (30 ft) unlike the LoS one (100 ft): the vertical rules are told apart."""
    from dataclasses import replace

    from skysep.conflicts.minima import SeparationMinima
    from skysep.envs.core import BatchedCore, CoreConfig, ScenarioPool

    rng = np.random.default_rng(8)
    scen = generate_uav(200, UavConfig(agents=5), seed=4)
    scen = [
        replace(
            s,
            state=s.state.replace(
                alt=s.state.alt + rng.uniform(-18.0, 18.0, s.state.n), vs=rng.uniform(-1.0, 1.0, s.state.n)
            ),
        )
        for s in scen
    ]
    minima = SeparationMinima.uav(nmac_vertical_m=9.144)
    return BatchedCore(ScenarioPool.from_scenarios(scen, 5), CoreConfig(minima=minima), B)


@pytest.mark.parametrize("env", ["uav4", "uav8-speed", "enroute", "uav-climbing"])
def test_fused_decision_kernel_equals_the_composed_public_functions(env):
    """The core's one-kernel decision interval flies, samples LoS/NMAC and detects as
    kinematics.step + separation + detect(brute) do, on 64 rows for 12 decisions with random
    actions: UAVs (4, and 8 with speed actions) and en-route pairs among padded surrounding
    traffic (agent pairs only)."""
    from skysep.envs.enroute_pair import EnroutePairVec
    from skysep.traffic.kinematics import Commands

    rng = np.random.default_rng(3)
    if env == "uav-climbing":
        vec, core = None, _climbing_uav_core(64)
        core.reset(5)
    else:
        if env == "enroute":
            vec = EnroutePairVec(64)
        else:
            n = 4 if env == "uav4" else 8
            vec = UavCompoundVec(64, UavCompoundConfig(agents=n, speed_actions=env != "uav4", pool_size=200))
        vec.reset(5)
        core = vec.core
    assert not core.state.active.all() or env != "enroute"  # padding slots are exercised
    totals = np.zeros(3)
    for _ in range(12):
        if vec is None:  # track, altitude and climb-rate commands, some absent (NaN)
            shape = core.state.shape
            commands = Commands(
                trk=core.state.trk + rng.uniform(-0.5, 0.5, shape),
                alt=np.where(rng.random(shape) < 0.5, np.nan, core.state.alt + rng.uniform(-20, 20, shape)),
                vs=np.where(rng.random(shape) < 0.5, np.nan, rng.uniform(0.5, 3.0, shape)),
            )
        else:
            commands = vec.decode(vec.baseline_actions("random", rng))
        state, c, events, los_prev, nmac_prev = _reference_advance(core, commands)
        adv = core.advance(commands)
        for f in ("lat", "lon", "alt", "gs", "trk", "vs"):
            assert np.array_equal(getattr(core.state, f), getattr(state, f)), f
        _assert_same_conflicts(adv.conflicts, c)
        assert np.array_equal(adv.adjacency, c.adjacency(core.n, core.num_envs))
        for got, want in zip(
            (adv.los_events, adv.los_s, adv.nmac_events, adv.los_pairs, adv.nmac_pairs, adv.min_dist_m), events
        ):
            np.testing.assert_allclose(got, want, rtol=1e-12)
        assert np.array_equal(core.los_prev, los_prev) and np.array_equal(core.nmac_prev, nmac_prev)
        _assert_same_conflicts(core.detect(), c)
        totals += [adv.los_events.sum(), adv.nmac_events.sum(), len(adv.conflicts)]
    assert totals[0] > 0 and totals[2] > 0  # LoS and conflicts happened (the comparison saw them)
    if env != "enroute":
        assert totals[1] > 0


def test_a_decision_intervals_work_grows_linearly_with_the_rows():
    """The fused kernel does each row's work once: 16 times the rows take about 16 times as long
    (15x measured on 2 cores, 256 -> 4,096 four-UAV rows; 34x with two busy loops beside it; the
    bound is 128x). Not a benchmark -- a guard against work that grows with B^2, which no result
    shows: a row that also recomputed every earlier row's sines and velocities (the same floats)
    was 338x (mutation check, issue #13). The fastest of 7 runs of each size."""
    import time

    def fastest(B):
        vec = UavCompoundVec(B, UavCompoundConfig(agents=4))
        vec.reset(5)
        commands = vec.decode(vec.baseline_actions("random", np.random.default_rng(3)))
        vec.core.advance(commands)  # compiled, warm
        runs = []
        for _ in range(7):
            t0 = time.perf_counter()
            vec.core.advance(commands)
            runs.append(time.perf_counter() - t0)
        return min(runs)

    small, large = fastest(256), fastest(4096)
    assert large < 128 * small, (small, large)


def test_conflicts_after_auto_reset_are_those_of_the_new_episodes():
    """After rows reset, only those rows are detected again (the others keep the interval's end
    conflicts): at every step the env's conflicts and adjacency equal a fresh brute detection of
    the whole state, while rows reset at different steps."""
    from skysep.conflicts.detection import detect

    rng = np.random.default_rng(11)
    vec = UavCompoundVec(48, UavCompoundConfig(agents=3, pool_size=300))
    vec.reset(2)
    resets = 0
    for _ in range(40):
        _, _, term, trunc, info = vec.step(rng.integers(0, 3, (48, 3)))
        resets += int((term | trunc).sum())
        want = detect(vec.core.state, vec.config.minima, method="brute")
        _assert_same_conflicts(vec._conf, want)
        assert np.array_equal(info["adjacency"], (want.adjacency(3, 48) | np.eye(3, dtype=bool)).astype(np.float32))
    assert resets > 48  # rows ended and restarted, at different steps


def test_cpa_side_feature_is_the_side_each_intruder_was_placed_on():
    """With intruders on either side (cpa_side="random"), the rich observation's CPA-side feature
    of a 2-UAV conflict is, for both UAVs, the side the generator placed the intruder on (its
    recorded ``side``, checked by flight in test_scenarios); 0 when there is no conflict; the
    observation stays in its space and grows by one feature per neighbour."""
    scen = generate_uav(200, UavConfig(agents=2, cpa_side="random"), seed=6)
    side = np.array([s.conflicts[0].side for s in scen], dtype=float)
    cfg = UavCompoundConfig(agents=2, obs="rich", cpa_side_feature=True)
    assert cfg.obs_dim == 4 + 3 * 9 == UavCompoundConfig(agents=2, obs="rich").obs_dim + 3
    vec = UavCompoundVec(len(scen), cfg, scenarios=scen, auto_reset=False, sequential=True)
    obs, info = vec.reset(0)
    assert (obs[:, :, 4 + 7] == 0).all()  # LoS at 15 s: not yet within the 8 s look-ahead
    for _ in range(3):  # fly on for 9 s: every intended pair is now in conflict
        obs, _, _, _, info = vec.step(vec.baseline_actions("none"))
    f = obs[:, :, 4:].reshape(len(scen), 2, 3, 9)
    assert (info["adjacency"][:, 0, 1] > 0).all()
    assert np.array_equal(f[:, 0, 0, 7], side) and np.array_equal(f[:, 1, 0, 7], side)
    assert (f[:, :, 1:, :] == 0).all()  # one neighbour only: the rest is padding
    assert 60 < (side < 0).sum() < 140
    env = parallel_env(agents=2, obs="rich", cpa_side_feature=True)
    o, _ = env.reset(seed=0)
    assert all(env.observation_space(a).contains(o[a]) for a in env.agents)
    for _ in range(12):  # once resolved (no conflict), the feature is 0
        o, _, term, trunc, inf = env.step({a: 2 if k else 0 for k, a in enumerate(env.agents)})
        if not env.agents:
            break
        if inf["uav_0"]["adjacency"][0, 1] == 0:
            assert o["uav_0"][4 + 7] == 0.0


def _head_on(gap_m: float, kt: float = 15.0):
    """Two UAVs head-on on the equator ``gap_m`` apart at ``kt`` each, level at 150 ft: LoS (240 m)
    begins after (gap - 240 m) / (2 v)."""
    from skysep.scenarios.scenario import Scenario
    from skysep.traffic.state import TrafficState
    from skysep.units import EARTH_RADIUS_M

    dlon = math.degrees(gap_m / EARTH_RADIUS_M)
    s = TrafficState.from_aviation(["A", "B"], [0.0, 0.0], [0.0, dlon], 150.0, kt, [90.0, 270.0])
    return Scenario(id="head-on", state=s, generator="uav-algorithm2")


def _play(scen, **cfg):
    from skysep.evaluation.rollout import rollout_episodes

    vec = UavCompoundVec(1, UavCompoundConfig(agents=2, **cfg), scenarios=[scen], auto_reset=False, sequential=True)
    return rollout_episodes(vec, lambda obs, info: vec.baseline_actions("none"), seed=0)


def test_an_episode_whose_uavs_still_converge_is_not_solved_and_its_flyout_los_counts():
    """Head-on, LoS due at 30 s: no conflict is predicted within the 8 s look-ahead until 22 s, so
    the report's rule (no fly-out) ends the episode after 5 clear decisions (15 s) as solved, with
    the UAVs still converging. With the fly-out the episode goes on (they meet at 30 s: one LoS,
    not solved); cut at 3 decisions (9 s), the fly-out's LoS still counts in that episode, once."""
    v = 15.0 * 1852.0 / 3600.0
    scen = _head_on(240.0 + 2 * v * 30.0)
    old = _play(scen, flyout_s=0.0)
    assert old["terminated"][0] and old["solved"][0] and old["los"][0] == 0 and old["decisions"][0] == 5
    new = _play(scen)
    assert not new["solved"][0] and new["los"][0] == 1 and new["decisions"][0] > 5
    assert new["los_s"][0] > 2 * 20.0  # both UAVs, in LoS for ~31 s each
    cut = _play(scen, max_decisions=3)
    assert not cut["terminated"][0] and cut["decisions"][0] == 3 and cut["los"][0] == 1 and cut["nmac"][0] == 1
    assert cut["los_s"][0] == pytest.approx(2 * 2 * 240.0 / (2 * v), abs=2 * 2.0)  # whole LoS of both, 1 s steps
    assert _play(scen, max_decisions=3, flyout_s=0.0)["los"][0] == 0


def test_a_flyout_that_stays_separated_terminates_the_episode():
    """Diverging UAVs (tail to tail, 400 m apart): never a conflict; the fly-out is clean, so the
    episode terminates after the 5 clear decisions, solved, with and without the fly-out."""
    from skysep.scenarios.scenario import Scenario
    from skysep.traffic.state import TrafficState

    s = TrafficState.from_aviation(
        ["A", "B"], [0.0, 0.0], [0.0, math.degrees(400.0 / 6371008.8)], 150.0, 10.0, [270.0, 90.0]
    )
    scen = Scenario(id="apart", state=s, generator="uav-algorithm2")
    for fly in (0.0, 120.0):
        ep = _play(scen, flyout_s=fly)
        assert ep["terminated"][0] and ep["solved"][0] and ep["decisions"][0] == 5 and ep["los"][0] == 0


def test_decisions_to_resolve_run_from_the_first_predicted_conflict_to_the_last():
    """The metric that replaces the UAV "cleared in one decision" (issue 24), against the conflict
    flags recorded by hand (those a policy sees before each decision, and the last step's): head-on
    pairs with LoS due at 40 and 50 s, a 30 s look-ahead, resolved by turning right while in
    conflict -- from the first predicted conflict (decision 4 and 7) to the last; the report's
    ``decisions_to_clear`` says 1 for both."""
    from skysep.conflicts.minima import SeparationMinima
    from skysep.evaluation.rollout import rollout_episodes

    v = 15.0 * 1852.0 / 3600.0
    scen = [_head_on(240.0 + 2 * v * t_los) for t_los in (40.0, 50.0)]
    scen[1] = type(scen[1])(id="head-on-2", state=scen[1].state, generator="uav-algorithm2")
    cfg = UavCompoundConfig(agents=2, minima=SeparationMinima.uav(lookahead_s=30.0))
    vec = UavCompoundVec(2, cfg, scenarios=scen, auto_reset=False, sequential=True)
    flags = []

    def act(obs, info):
        flags.append(~info["clear"])
        return np.where(info["clear"][:, None], 1, 2) * np.ones((2, 2), np.int64)

    ep = rollout_episodes(vec, act, seed=0)
    for b, first in ((0, 4), (1, 7)):
        seq = [f[b] for f in flags[: int(ep["decisions"][b])]]
        seq.append(not ep["final"]["clear"][b])
        k = np.flatnonzero(seq)
        assert ep["solved"][b] and k[0] == first
        assert ep["decisions_to_resolve"][b] == k[-1] - k[0] + 1 >= 2
        assert ep["decisions_to_clear"][b] == 1


def test_search_finds_the_sustained_turn_that_a_late_manoeuvre_misses():
    """Head-on at 15 kt, LoS due at 30 s, 8 s look-ahead: acting once the conflict is predicted
    (MVP at 22 s) is too late to open 240 m at the UAVs' turn, and no action meets head-on; the
    search over held macro-actions, judged with the fly-out, turns early and stays separated."""
    v = 15.0 * 1852.0 / 3600.0
    scen = _head_on(240.0 + 2 * v * 30.0)
    got = {}
    for name in ("none", "mvp", "search"):
        from skysep.evaluation.rollout import rollout_episodes

        vec = UavCompoundVec(1, UavCompoundConfig(agents=2), scenarios=[scen], auto_reset=False, sequential=True)
        got[name] = rollout_episodes(vec, lambda obs, info: vec.baseline_actions(name), seed=0)
    assert got["none"]["los"][0] == 1 and got["mvp"]["los"][0] == 1 and not got["mvp"]["solved"][0]
    assert got["search"]["solved"][0] and got["search"]["los"][0] == 0 and got["search"]["los_s"][0] == 0


def test_search_enumerates_joint_macros_and_prefers_going_straight():
    """Two UAVs far apart, nothing to resolve: every joint macro-action is flown and the all-straight
    one wins (fewest turning agents); the candidate set is all 3^N up to the cap, a small one beyond."""
    from skysep.scenarios.scenario import Scenario
    from skysep.traffic.state import TrafficState

    s = TrafficState.from_aviation(["A", "B"], [0.0, 0.0], [0.0, 0.05], 150.0, 10.0, [270.0, 90.0])
    vec = UavCompoundVec(
        1,
        UavCompoundConfig(agents=2),
        scenarios=[Scenario(id="x", state=s, generator="uav-algorithm2")],
        auto_reset=False,
        sequential=True,
    )
    vec.reset(0)
    calls = []
    real = vec.core.simulate

    def spy(state, commands, n_substeps, prev=None, tail=False):
        calls.append(state.shape[0])
        return real(state, commands, n_substeps, prev, tail)

    vec.core.simulate = spy
    assert vec.search_actions().tolist() == [[1, 1]]
    assert calls == [9] * 6  # 3^2 candidates, 5 decisions and the fly-out
    calls.clear()
    vec.search_actions(max_joint=8)
    assert calls[0] == 1 + 2 * 2 + 2  # straight, each agent's two turns alone, all left, all right


def test_vo_turns_early_on_a_head_on_pair():
    """The head-on of the search test (LoS due at 30 s, 8 s look-ahead, where MVP is too late): the
    velocity obstacle over its 120 s horizon sees it from the start, both UAVs turn right, and the
    pair stays separated through the fly-out, with a modest manoeuvre (30 deg)."""
    from skysep.evaluation.rollout import rollout_episodes

    v = 15.0 * 1852.0 / 3600.0
    vec = UavCompoundVec(
        1, UavCompoundConfig(agents=2), scenarios=[_head_on(240.0 + 2 * v * 30.0)], auto_reset=False, sequential=True
    )
    first = []

    def act(obs, info):
        a = vec.baseline_actions("vo")
        first.append(a[0].tolist())
        return a

    ep = rollout_episodes(vec, act, seed=0)
    assert first[0] == [2, 2]  # both right at once
    assert ep["solved"][0] and ep["los"][0] == 0 and ep["los_s"][0] == 0
    assert ep["final"]["heading_dev_deg"][0].max() == pytest.approx(30.0)


# PettingZoo's heuristic expects every possible agent to finish in every episode; here a 2-UAV
# episode never has uav_2 and uav_3 (as in any env whose agents vary by episode)
@pytest.mark.filterwarnings("ignore:No agents present but not all possible_agents")
def test_pettingzoo_face_of_a_mixed_n_set_lists_each_episodes_own_uavs():
    """A 2-4 UAV set in a 4-slot env: PettingZoo's conformance test passes, and each episode's
    ``agents`` are its scenario's UAVs (a 2-UAV episode has uav_0 and uav_1 only)."""
    from pettingzoo.test import parallel_api_test

    from skysep.envs.uav_compound_v0 import parallel_env
    from skysep.scenarios.uav import UavConfig, generate_uav

    scen = generate_uav(12, UavConfig(agents=2, agents_max=4), seed=3)
    parallel_api_test(parallel_env(scenarios=scen, agents=4), num_cycles=30)
    env = parallel_env(scenarios=scen, agents=4)
    sizes = {len(s.state.id) for s in scen}
    seen = set()
    for seed in range(30):
        obs, _ = env.reset(seed=seed)
        seen.add(len(env.agents))
        assert env.agents == [f"uav_{k}" for k in range(len(env.agents))] and set(obs) == set(env.agents)
        obs, rew, *_ = env.step({a: 2 for a in env.agents})
        assert set(rew) == set(env.agents)
    assert seen == sizes and len(sizes) == 3
