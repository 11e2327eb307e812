"""The en-route pair environment (enroute_pair_v0): conformance, one core for both faces,
actions through the kinematics, the no-action case, fuel against OpenAP, episode semantics."""

import math

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from skysep import geo
from skysep.envs.enroute_pair import EnroutePairConfig, EnroutePairVec
from skysep.envs.enroute_pair_v0 import parallel_env
from skysep.envs.flyout import fly_straight
from skysep.traffic.kinematics import step
from skysep.traffic.performance import FUEL_GRID, fuel_table, interp_table
from skysep.units import DEG, FT, KT, NM

SMALL = dict(pool_size=40)


@pytest.mark.parametrize(
    "variant",
    [
        dict(),
        dict(obs="report"),
        dict(k_nearest=1),
        dict(w_fuel=0.0, w_complexity=2.0),
        dict(decision_s=10.0, substep_s=2.0, max_decisions=20),
    ],
)
def test_pettingzoo_conformance(variant):
    parallel_api_test(parallel_env(**SMALL, **variant), num_cycles=40)


def test_pettingzoo_seed_test():
    parallel_seed_test(lambda: parallel_env(**SMALL))


def test_constructs_with_no_arguments():
    env = parallel_env()
    obs, infos = env.reset(seed=1)
    assert set(obs) == {"aircraft_0", "aircraft_1"}
    assert obs["aircraft_0"].shape == (4 + 5 + 10 * 5,) == env.observation_space("aircraft_0").shape
    assert env.action_space("aircraft_1").shape == (3,)
    assert env.state().shape == env.state_space.shape


def test_batched_core_and_pettingzoo_agree_exactly():
    cfg = EnroutePairConfig(**SMALL)
    vec = EnroutePairVec(3, cfg, auto_reset=False)
    env = parallel_env(cfg)
    ov, _ = vec.reset(seed=7)
    op, _ = env.reset(seed=7)
    rng = np.random.default_rng(1)
    for _ in range(15):
        np.testing.assert_array_equal(np.stack([op[a] for a in env.possible_agents]), ov[0])
        a = rng.uniform(-1, 1, (3, 2, 3))
        ov, rv, tv, trv, iv = vec.step(a)
        op, rp, tp, trp, ip = env.step({x: a[0, k] for k, x in enumerate(env.possible_agents)})
        assert [rp[x] for x in env.possible_agents] == rv[0].tolist()
        for term, v in iv["reward_terms"].items():
            assert ip["aircraft_1"]["reward_terms"][term] == v[0, 1]
        assert tp["aircraft_0"] == tv[0] and trp["aircraft_0"] == trv[0]
        if tv[0] or trv[0]:
            break


def test_episodes_do_not_depend_on_batch_size():
    cfg = EnroutePairConfig(**SMALL)
    a, b = EnroutePairVec(1, cfg), EnroutePairVec(5, cfg)
    oa, _ = a.reset(seed=4)
    ob, _ = b.reset(seed=4)
    rng = np.random.default_rng(2)
    for _ in range(30):
        act = rng.uniform(-1, 1, (5, 2, 3))
        oa, ra, *_ = a.step(act[:1])
        ob, rb, *_ = b.step(act)
        np.testing.assert_array_equal(oa[0], ob[0])
        np.testing.assert_array_equal(ra[0], rb[0])


def _one_decision(vec, actions):
    vec.reset(seed=0)
    s0 = vec.core.state
    vec.step(actions)
    return s0, vec.core.state


def test_heading_action_turns_at_the_bank_angle_rate_and_is_clipped():
    cfg = EnroutePairConfig(**SMALL)
    vec = EnroutePairVec(2, cfg, auto_reset=False)
    nominal = cfg.a2_nominal
    # row actions: agent 0 asks +30 deg, agent 1 asks 180 deg (clipped to +45); both keep speed
    act = np.array([[math.sin(30 * DEG), math.cos(30 * DEG), nominal], [0.0, -1.0, nominal]])[None].repeat(2, 0)
    s0, s1 = _one_decision(vec, act)
    gs = s0.gs[:, :2]
    omega = 9.80665 * math.tan(25 * DEG) / gs  # rad/s, independent of the kinematics module
    want = np.minimum(np.array([30.0, 45.0]) * DEG, omega * 15.0)
    turned = np.mod(s1.trk[:, :2] - s0.trk[:, :2] + math.pi, 2 * math.pi) - math.pi
    # plus the course drift of a great circle (meridian convergence): dlon sin(mean lat)
    drift = (s1.lon[:, :2] - s0.lon[:, :2]) * np.sin(0.5 * (s1.lat[:, :2] + s0.lat[:, :2]))
    np.testing.assert_allclose(turned, want + drift, atol=1e-4 * DEG)
    # surrounding traffic is not commanded: it keeps its (great-circle) course and speed
    np.testing.assert_allclose(s1.gs[:, 2:][s0.active[:, 2:]], s0.gs[:, 2:][s0.active[:, 2:]])


@pytest.mark.parametrize("a2, frac", [(-1.0, -0.06), (1.0, 0.03), (1 / 3, 0.0), (-0.2, -0.06 + 0.4 * 0.09)])
def test_speed_action_maps_linearly_to_minus6_plus3_percent(a2, frac):
    cfg = EnroutePairConfig(**SMALL, decision_s=60.0, substep_s=5.0)  # long enough to reach the speed
    vec = EnroutePairVec(1, cfg, auto_reset=False)
    s0, s1 = _one_decision(vec, np.array([[[0.0, 1.0, a2]] * 2]))
    np.testing.assert_allclose(s1.gs[0, :2], s0.gs[0, :2] * (1 + frac), rtol=1e-12, atol=1e-9)


def test_no_action_costs_nothing_but_the_conflict():
    cfg = EnroutePairConfig(**SMALL)
    vec = EnroutePairVec(8, cfg, auto_reset=False)
    vec.reset(seed=3)
    for _ in range(6):
        _, _, _, _, info = vec.step(vec.baseline_actions("none"))
        t = info["reward_terms"]
        for term in ("track", "heading", "speed", "new_conflicts", "complexity"):
            np.testing.assert_allclose(t[term], 0.0, atol=1e-6, err_msg=term)
        np.testing.assert_allclose(t["fuel"], 0.0, atol=1e-6)
        np.testing.assert_allclose(info["strength"], info["strength_nominal"], atol=1e-9)
        np.testing.assert_allclose(info["cross_track_m"], 0.0, atol=1e-3)
        assert (info["n_conflicts"] >= 1).all()  # nobody resolves: the pair stays in conflict


def test_fly_straight_equals_stepping_the_kinematics():
    vec = EnroutePairVec(4, EnroutePairConfig(**SMALL), auto_reset=False)
    vec.reset(seed=5)
    s0 = vec.core.state
    s = s0
    for _ in range(48):  # 4 min in 5 s steps, no commands
        s = step(s, None, 5.0)
    f = fly_straight(s0, np.full(4, 240.0))
    act = s0.active
    d = geo.distance(s.lat, s.lon, f.lat, f.lon)
    assert d[act].max() < 1e-3
    np.testing.assert_allclose(np.cos(s.trk[act] - f.trk[act]), 1.0, atol=1e-12)


def test_fuel_table_matches_openap_at_any_speed():
    from openap import FuelFlow, prop

    types = np.array(["A320", "A333", "A320"])
    alt = np.array([33000.0, 38000.0, 25000.0]) * FT
    gs0 = np.array([450.0, 470.0, 420.0]) * KT
    table = fuel_table(types, alt, gs0, 0.8)
    ratio = np.array([0.943, 1.0, 1.027])
    got = interp_table(table, ratio)
    for k, t in enumerate(types):
        ff = FuelFlow(t).enroute(mass=0.8 * prop.aircraft(t)["mtow"], tas=gs0[k] * ratio[k] / KT, alt=alt[k] / FT, vs=0)
        assert got[k] == pytest.approx(float(ff), rel=2e-4)
    assert (np.diff(table, axis=1) > 0).all()  # faster burns more per second at cruise
    assert interp_table(table, np.full(3, 0.5)).tolist() == table[:, 0].tolist()  # clamped below the grid
    assert FUEL_GRID[0] < 0.94 and FUEL_GRID[-1] > 1.03


def test_a_detour_costs_fuel_and_a_speed_change_costs_speed():
    cfg = EnroutePairConfig(**SMALL)
    vec = EnroutePairVec(4, cfg, auto_reset=False)
    vec.reset(seed=1)
    turn = [math.sin(45 * DEG), math.cos(45 * DEG), cfg.a2_nominal]
    for _ in range(3):
        _, _, _, _, info = vec.step(np.array([[turn, [0.0, 1.0, 1.0]]] * 4))
    assert (info["extra_fuel_kg"][:, 0] > 0).all() and (info["reward_terms"]["fuel"][:, 0] < 0).all()
    assert (info["extra_fuel_kg"] >= 0).all()
    np.testing.assert_allclose(info["speed_change"][:, 1], 0.03, rtol=1e-9)
    np.testing.assert_allclose(info["reward_terms"]["speed"][:, 1], -cfg.w_speed * 0.03 / 0.06, rtol=1e-9)
    assert (info["reward_terms"]["track"][:, 0] < 0).all() and (info["heading_dev_deg"][:, 0] > 10).all()


def test_cross_track_sign_and_size():
    lat, lon = 50 * DEG, 5 * DEG
    for course in (0.0, 40 * DEG, 250 * DEG):
        p_lat, p_lon = geo.destination(lat, lon, course + 90 * DEG, 10 * NM)  # 10 NM to the right
        assert geo.cross_track(lat, lon, course, p_lat, p_lon) == pytest.approx(10 * NM, rel=1e-6)
        q_lat, q_lon = geo.destination(lat, lon, course, 100 * NM)  # on the course
        assert abs(geo.cross_track(lat, lon, course, q_lat, q_lon)) < 1e-6
        l_lat, l_lon = geo.destination(lat, lon, course - 90 * DEG, 3 * NM)
        assert geo.cross_track(lat, lon, course, l_lat, l_lon) == pytest.approx(-3 * NM, rel=1e-6)


def test_terminated_means_clear_and_solved_means_no_los():
    cfg = EnroutePairConfig(**SMALL)
    vec = EnroutePairVec(40, cfg, auto_reset=False, sequential=True)
    vec.reset(seed=0)
    done = np.zeros(40, bool)
    ep_los = np.zeros(40)
    seen_term = 0
    for _ in range(cfg.max_decisions):
        _, _, term, trunc, info = vec.step(vec.baseline_actions("mvp"))
        live = ~done
        ep_los += np.where(live, info["los_pair_events"], 0)
        new_term = term & live
        if new_term.any():
            c = vec.core.detect()
            assert not np.isin(c.batch, np.flatnonzero(new_term)).any()  # no agent conflict left
            np.testing.assert_array_equal(info["solved"][new_term], ep_los[new_term] == 0)
            seen_term += new_term.sum()
        done |= term | trunc
        if done.all():
            break
    assert seen_term >= 10


def test_mvp_beats_no_action_on_los():
    cfg = EnroutePairConfig(**SMALL)
    from skysep.evaluation.rollout import rollout_episodes

    res = {}
    for name in ("none", "mvp"):
        vec = EnroutePairVec(40, cfg, auto_reset=False, sequential=True)
        res[name] = rollout_episodes(vec, lambda o, i, v=vec, n=name: v.baseline_actions(n), seed=0)
    assert res["none"]["los"].mean() > 0.6  # t_los <= 1200 s: most unmitigated pairs lose separation
    assert res["mvp"]["los"].mean() < 0.5 * res["none"]["los"].mean()
    assert res["mvp"]["solved"].mean() > res["none"]["solved"].mean() + 0.3


@pytest.mark.parametrize(
    "bad, match",
    [
        (dict(obs="full"), "obs"),
        (dict(w_fuel=-1.0), "w_fuel"),
        (dict(w_los=float("nan")), "w_los"),
        (dict(max_turn_deg=0.0), "max_turn_deg"),
        (dict(speed_min_frac=0.02), "speed_min_frac"),
        (dict(decision_s=15.0, substep_s=4.0), "multiple"),
        (dict(k_nearest=0), "k_nearest"),
        (dict(split="val"), "split"),
        (dict(pool_size=0), "pool_size"),
    ],
)
def test_bad_config_names_the_field(bad, match):
    with pytest.raises(ValueError, match=match):
        EnroutePairConfig(**bad)


def test_scenario_sources_and_their_errors(tmp_path):
    from skysep.jobs.generate import generate_set
    from skysep.scenarios.io import read_scenarios

    man = generate_set("enroute", tmp_path / "er", count=30, agents=2, seed=3)
    test_ids = set(man["split"]["test"])
    vec = EnroutePairVec(
        len(test_ids), EnroutePairConfig(split="test"), scenarios=tmp_path / "er", auto_reset=False, sequential=True
    )
    assert set(vec.pool.ids) == test_ids
    with pytest.raises(ValueError, match="manifest.json"):
        scen = tmp_path / "only.jsonl"
        scen.write_bytes((tmp_path / "er" / "scenarios.jsonl").read_bytes())
        EnroutePairVec(1, EnroutePairConfig(split="train"), scenarios=scen)
    generate_set("uav", tmp_path / "u", count=5, agents=3, seed=1)
    with pytest.raises(ValueError, match="not an en-route scenario"):
        EnroutePairVec(1, scenarios=tmp_path / "u" / "scenarios.jsonl")
    with pytest.raises(ValueError, match="no scenarios"):
        EnroutePairVec(1, scenarios=[])
    assert len(read_scenarios(tmp_path / "er" / "scenarios.jsonl")) == 30


def test_actions_out_of_range_are_clipped_and_nan_refused():
    vec = EnroutePairVec(1, EnroutePairConfig(**SMALL), auto_reset=False)
    vec.reset(seed=0)
    a = vec.decode(np.array([[[5.0, 0.0, 9.0], [0.0, 1.0, -7.0]]]))
    b = vec.decode(np.array([[[1.0, 0.0, 1.0], [0.0, 1.0, -1.0]]]))
    np.testing.assert_array_equal(a.trk, b.trk)
    np.testing.assert_array_equal(a.gs, b.gs)
    with pytest.raises(ValueError, match="finite"):
        vec.decode(np.full((1, 2, 3), np.nan))
    with pytest.raises(ValueError, match="shape"):
        vec.decode(np.zeros((1, 2, 2)))


def test_turning_into_surrounding_traffic_is_an_induced_conflict():
    from skysep.conflicts.detection import detect
    from skysep.scenarios.creconf import creconf
    from skysep.scenarios.scenario import Scenario
    from skysep.traffic.state import TrafficState

    a = TrafficState.from_aviation(["A"], [50.0], [5.0], [35000.0], [450.0], [90.0], 0.0, "A320")
    b = creconf(a, 90 * DEG, 2 * NM, 900.0, 5 * NM, ids=["B"])
    lat, lon = geo.destination(a.lat, a.lon, 135 * DEG, 25 * NM)  # S: 25 NM south-east of A, flying north-west
    s = TrafficState.from_aviation(["S"], np.degrees(lat), np.degrees(lon), [35000.0], [450.0], [315.0], 0.0, "A320")
    state = TrafficState.concat([a, b, s])
    cfg = EnroutePairConfig()
    c = detect(state, cfg.minima)
    assert [(int(i), int(j)) for i, j in zip(c.i, c.j)] == [(0, 1)]  # only the intended conflict, straight ahead
    scen = [Scenario(id="x", state=state, generator="enroute-algorithm1")]
    runs = {}
    for name, turn in (("none", 0.0), ("right", 45.0)):
        vec = EnroutePairVec(1, cfg, scenarios=scen, auto_reset=False, sequential=True)
        vec.reset(0)
        new = []
        for _ in range(6):
            want = np.clip(90.0 + turn - np.degrees(vec.core.state.trk[0, 0]), -45, 45) if turn else 0.0  # A to 135 deg
            act = np.array([[[math.sin(want * DEG), math.cos(want * DEG), cfg.a2_nominal], [0.0, 1.0, cfg.a2_nominal]]])
            _, _, _, _, info = vec.step(act)
            new.append(info["new_conflicts"][0].tolist())
            if max(new[-1]) and name == "right":
                break
        runs[name] = (new, info)
    assert all(n == [0.0, 0.0] for n in runs["none"][0])
    assert max(n[0] for n in runs["right"][0]) >= 1 and all(n[1] == 0 for n in runs["right"][0])
    assert runs["right"][1]["reward_terms"]["new_conflicts"][0, 0] == -cfg.w_new_conflicts * runs["right"][0][-1][0]
    assert runs["right"][1]["reward_terms"]["new_conflicts"][0, 0] < 0


def _induced_geometry():
    """A flies east in conflict with B; S, 25 NM south-east of A, flies north-west: a 45 deg
    right turn of A induces a conflict with S, flying on does not."""
    from skysep.scenarios.creconf import creconf
    from skysep.scenarios.scenario import Scenario
    from skysep.traffic.state import TrafficState

    a = TrafficState.from_aviation(["A"], [50.0], [5.0], [35000.0], [450.0], [90.0], 0.0, "A320")
    b = creconf(a, 90 * DEG, 2 * NM, 900.0, 5 * NM, ids=["B"])
    lat, lon = geo.destination(a.lat, a.lon, 135 * DEG, 25 * NM)
    s = TrafficState.from_aviation(["S"], np.degrees(lat), np.degrees(lon), [35000.0], [450.0], [315.0], 0.0, "A320")
    return [Scenario(id="x", state=TrafficState.concat([a, b, s]), generator="enroute-algorithm1")]


def test_the_shield_predicts_what_the_step_then_counts():
    """predicted_induced flies the step's own simulation: its induced conflicts equal the step's
    new_conflicts exactly, and its new LoS pairs the step's where no LoS was carried in."""
    rng = np.random.default_rng(21)
    vec = EnroutePairVec(96)
    vec.reset(3)
    seen = np.zeros(2)
    for _ in range(8):
        a = vec.baseline_actions("random", rng)
        induced, los = vec.predicted_induced(a)
        fresh = ~vec.core.los_prev.any(axis=(1, 2))
        _, _, term, trunc, info = vec.step(a)
        assert np.array_equal(induced, info["new_conflicts"])
        assert np.array_equal(los[fresh], info["los_pair_events"][fresh])
        seen += [induced.sum(), los.sum()]
    assert seen[0] > 0 and seen[1] > 0


def test_the_shield_turns_less_to_avoid_an_induced_conflict_and_leaves_safe_actions():
    from skysep.envs.shield import SHIELD_TURNS_DEG

    cfg = EnroutePairConfig()
    vec = EnroutePairVec(1, cfg, scenarios=_induced_geometry(), auto_reset=False, sequential=True)
    vec.reset(0)
    right = np.array([[[math.sin(45 * DEG), math.cos(45 * DEG), cfg.a2_nominal], [0.0, 1.0, cfg.a2_nominal]]])
    for _ in range(6):  # A turns right (towards S) until the next turn would induce a conflict
        if vec.predicted_induced(right)[0][0, 0] >= 1:
            break
        vec.step(right)
    assert vec.predicted_induced(right)[0][0, 0] >= 1  # the unshielded turn induces one
    none = vec.baseline_actions("none")
    assert np.array_equal(vec.shield(none), none)  # safe actions pass unchanged
    out = vec.shield(right)
    assert vec.predicted_induced(out)[0].sum() == 0
    # the nearest safe joint heading change of the candidates (brute force over them, one by one)
    best = None
    for t0 in SHIELD_TURNS_DEG:
        for t1 in SHIELD_TURNS_DEG:
            cand = np.array(
                [
                    [
                        [math.sin(t0 * DEG), math.cos(t0 * DEG), cfg.a2_nominal],
                        [math.sin(t1 * DEG), math.cos(t1 * DEG), cfg.a2_nominal],
                    ]
                ]
            )
            ind, los = vec.predicted_induced(cand)
            if ind.sum() == 0 and los.sum() == 0:
                d = abs(t0 - 45.0) + abs(t1)
                best = d if best is None else min(best, d)
    got = np.degrees(np.arctan2(out[0, :, 0], out[0, :, 1]))
    assert best is not None and best > 0 and abs(abs(got[0] - 45.0) + abs(got[1]) - best) < 1e-9
    _, _, _, _, info = vec.step(out)  # and the step agrees: nothing induced
    assert info["new_conflicts"].sum() == 0


def test_a_shielded_policy_induces_no_conflict_on_fresh_pairs():
    """Random actions induce conflicts with surrounding traffic in some of 150 fresh Algorithm 1
    episodes; behind the shield (spec ``random+shield``) in none, through the same evaluation."""
    from skysep.evaluation.baselines import resolve_policy
    from skysep.evaluation.rollout import rollout_policy
    from skysep.scenarios.enroute import EnrouteConfig, augment, synthetic_bases

    ecfg = EnrouteConfig(count=150, n_base=15)  # random induces 7 here
    rng = np.random.default_rng(777)
    scen = augment(synthetic_bases(ecfg, seed=rng), ecfg, seed=rng)
    induced = {}
    for spec in ("random", "random+shield"):
        pol, _ = resolve_policy(spec, seed=4)
        vec = EnroutePairVec(len(scen), scenarios=scen, auto_reset=False, sequential=True)
        ep = rollout_policy(vec, pol, seed=0)
        induced[spec] = int((ep["final"]["episode_new_conflicts"].sum(axis=1) > 0).sum())
    assert induced["random"] > 0 and induced["random+shield"] == 0, induced
    assert resolve_policy("dgn-uav+shield")[0].name == "dgn-uav+shield"  # each env has its own shield
    pol, _ = resolve_policy("none+shield")
    with pytest.raises(ValueError, match="pass env= an EnroutePairVec or UavCompoundVec"):
        pol.act(np.zeros((1, 3, 4)), None, env=None)


def test_vo_resolves_a_pair_among_traffic_without_inducing_a_conflict():
    """The induced-conflict geometry: A meets B ahead, and S waits where a hard right turn of A
    would go. The velocity obstacle (B reciprocal, S not) resolves the pair with no LoS, induces
    no conflict, hands back to the route (solved) and costs less deviation than the 45 deg limit."""
    from skysep.evaluation.rollout import rollout_episodes

    vec = EnroutePairVec(1, EnroutePairConfig(), scenarios=_induced_geometry(), auto_reset=False, sequential=True)
    ep = rollout_episodes(vec, lambda obs, info: vec.baseline_actions("vo"), seed=0)
    f = ep["final"]
    assert ep["solved"][0] and ep["los"][0] == 0
    assert f["episode_new_conflicts"][0].sum() == 0
    assert 0 < f["episode_max_heading_dev_deg"][0].max() < 45.0


def test_search_holds_a_vector_and_neither_loses_separation_nor_induces_a_conflict():
    """The induced-conflict geometry again: A's hard right turn would meet S, going straight meets
    B. The search over held track offsets (flown on copies with the env's own simulation, then
    the fly-out) resolves the pair with no LoS and no induced conflict, and hands back to the
    route (solved); the first decision of each agent is one of its macro-actions' offsets."""
    from skysep.envs.enroute_pair import SEARCH_OFFSETS_DEG
    from skysep.evaluation.rollout import rollout_episodes

    vec = EnroutePairVec(1, EnroutePairConfig(), scenarios=_induced_geometry(), auto_reset=False, sequential=True)
    vec.reset(0)
    s = vec.core.state
    direct = geo.bearing(s.lat[0, :2], s.lon[0, :2], vec.exit_lat[0], vec.exit_lon[0])
    off = np.degrees(np.mod(vec.search_tracks()[0] - direct + math.pi, 2 * math.pi) - math.pi)
    assert all(np.isclose(o, SEARCH_OFFSETS_DEG, atol=1e-9).any() for o in off) and np.abs(off).sum() > 0
    ep = rollout_episodes(vec, lambda obs, info: vec.baseline_actions("search"), seed=0)
    assert ep["solved"][0] and ep["los"][0] == 0
    assert ep["final"]["episode_new_conflicts"][0].sum() == 0
    nothing = rollout_episodes(
        EnroutePairVec(1, EnroutePairConfig(), scenarios=_induced_geometry(), auto_reset=False, sequential=True),
        lambda obs, info: np.broadcast_to([0.0, 1.0, EnroutePairConfig().a2_nominal], (1, 2, 3)),
        seed=0,
    )
    assert nothing["los"][0] == 1 and not nothing["solved"][0]


def test_a_truncated_episode_counts_the_los_its_flyout_meets_once():
    """A meets B ahead and nobody acts. Cut off long before the LoS, the episode still counts it
    (its fly-out, direct to the exit, meets B): one LoS, as when flown to the end; cut off while
    the LoS is under way, it is not counted twice."""
    from skysep.evaluation.rollout import rollout_episodes

    keep = np.broadcast_to([0.0, 1.0, EnroutePairConfig().a2_nominal], (1, 2, 3))

    def play(max_decisions):
        cfg = EnroutePairConfig(max_decisions=max_decisions)
        vec = EnroutePairVec(1, cfg, scenarios=_induced_geometry(), auto_reset=False, sequential=True)
        return rollout_episodes(vec, lambda obs, info: keep, seed=0)

    full = play(80)
    assert full["los"][0] == 1 and not full["solved"][0]  # ends once the LoS has passed, not solved
    # the decision at which the LoS begins: from the unmitigated episode's own per-step counts
    vec = EnroutePairVec(1, EnroutePairConfig(), scenarios=_induced_geometry(), auto_reset=False, sequential=True)
    vec.reset(0)
    k_los = next(k for k in range(1, 81) if vec.step(keep)[4]["los_pair_events"][0] > 0)
    assert k_los > 3
    for cut in (2, k_los, k_los + 1):  # before the LoS, as it begins, while it is under way
        ep = play(cut)
        assert ep["decisions"][0] == cut and not ep["terminated"][0]
        assert ep["los"][0] == 1, cut
        assert ep["final"]["episode_los"][0].tolist() == [1, 1], cut  # once for each of its agents
    zero = EnroutePairConfig(max_decisions=2)
    vec = EnroutePairVec(1, zero, scenarios=_induced_geometry(), auto_reset=False, sequential=True)
    vec.reset(0)
    vec.step(keep)
    assert vec.step(keep)[4]["los_pair_events"][0] == 1  # counted in the last step
