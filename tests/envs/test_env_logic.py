"""The environments' own logic against oracles written here: episode ends, auto-reset, observation
values, reward scaling, the induced-conflict definition and the shield's choice rule (issue 30's
classes of surviving mutants; ``tools/mutation/named.py`` writes each one out).

The auto-reset oracle: a batched env that resets its rows itself must play every episode exactly
as a fresh B = 1 env of that scenario does, step by step, under a policy that reads only the row's
own observation -- whatever the previous episode of the row left behind."""

import math

import numpy as np
import pytest

from skysep import geo
from skysep.envs.enroute_pair import EnroutePairConfig, EnroutePairVec
from skysep.envs.uav_compound import UavCompoundConfig, UavCompoundVec
from skysep.scenarios.scenario import Scenario
from skysep.scenarios.uav import UavConfig, generate_uav
from skysep.traffic.state import TrafficState
from skysep.units import EARTH_RADIUS_M, KT, NM

R_EARTH = 6371008.8  # the same sphere, written out


def _uav(ids, north_m, east_m, trk_deg, kt=10.0, lat0=0.0, lon0=0.0, alt_ft=150.0):
    lat = lat0 + np.degrees(np.asarray(north_m, float) / R_EARTH)
    lon = lon0 + np.degrees(np.asarray(east_m, float) / (R_EARTH * math.cos(math.radians(lat0))))
    return TrafficState.from_aviation(ids, lat, lon, alt_ft, kt, trk_deg)


def _scenario(sid, state):
    return Scenario(id=sid, state=state, generator="uav-algorithm2")


def _formation(lat0=10.0, lon0=20.0):
    """Two UAVs side by side 100 m apart on the same track: in LoS from the start, for ever."""
    return _scenario(f"formation{lat0:g}", _uav(["F1", "F2"], [0, 0], [0, 100], [0, 0], lat0=lat0, lon0=lon0))


def _apart():
    """Two UAVs tail to tail 400 m apart, diverging: never a conflict."""
    return Scenario(
        id="apart",
        state=_uav(["P1", "P2"], [0, 0], [0, 400], [270, 90], lat0=-5.0, lon0=7.0),
        generator="uav-algorithm2",
    )


def _converging(los_at_s=30.0, kt=15.0):
    """Head-on, LoS (240 m) at ``los_at_s``: beyond the 8 s look-ahead until 22 s."""
    v = kt * 1852.0 / 3600.0
    return _scenario("converging", _uav(["C1", "C2"], [0, 0], [0, 240.0 + 2 * v * los_at_s], [90, 270], kt))


def _obs_policy(obs):
    """Actions from the row's own observation only (so rows are independent): a pseudo-random
    turn per UAV from its track and position features."""
    key = np.floor(obs[..., 2] * 7919.0) + np.floor(obs[..., 0] * 104729.0)
    return (key.astype(np.int64) % 3).astype(np.int64)


# -- auto-reset: every episode as a fresh env plays it ----------------------------------------------
def _fresh_episode(scen, cfg, actions_fn, env=UavCompoundVec):
    """One episode of ``scen`` in a fresh B = 1 env: (observations, last rewards, flags, info)."""
    vec = env(1, cfg, scenarios=[scen], auto_reset=False, sequential=True)
    obs, _ = vec.reset(0)
    seen = [obs[0].copy()]
    while True:
        obs, rew, term, trunc, info = vec.step(actions_fn(obs))
        seen.append(obs[0].copy())
        if term[0] or trunc[0]:
            return seen, rew, term[0], trunc[0], info


def test_uav_auto_reset_plays_every_episode_as_a_fresh_env():
    """Rows reset themselves after episodes of every kind (terminated, truncated, in LoS at the
    start, elsewhere on the globe): each finished episode's observations, flags and ``episode_*``
    totals, and the first observation of the next one, equal a fresh B = 1 env's."""
    scen = generate_uav(6, UavConfig(agents=2), seed=3) + [
        _formation(),
        _apart(),
        _converging(),
        _formation(-30.0, 100.0),
    ]
    cfg = UavCompoundConfig(agents=2, obs="rich", max_decisions=7, clear_decisions=3, flyout_s=30.0)
    vec = UavCompoundVec(4, cfg, scenarios=scen)
    obs, info = vec.reset(5)
    history = [[o.copy()] for o in obs]
    checked = {"term": 0, "trunc": 0, "formation": 0}
    ret, near = np.zeros((4, 2)), np.full((4, 2), np.inf)
    for _ in range(60):
        obs, rew, term, trunc, info = vec.step(_obs_policy(obs))
        ret, near = ret + rew, np.minimum(near, info["min_dist_m"])
        assert np.allclose(info["episode_return"], ret, rtol=1e-6) and np.array_equal(info["episode_min_dist_m"], near)
        ret[term | trunc], near[term | trunc] = 0.0, np.inf
        for b in np.flatnonzero(term | trunc):
            s = scen[int(info["scenario"][b])]
            seen, f_rew, f_term, f_trunc, f_info = _fresh_episode(s, cfg, _obs_policy)
            steps = history[b] + [info["final_obs"][b]]
            assert len(steps) == len(seen), s.id
            assert all(np.array_equal(a, c) for a, c in zip(steps, seen)), s.id
            assert (term[b], trunc[b]) == (f_term, f_trunc)
            assert np.array_equal(rew[b], f_rew[0])
            for k in ("episode_return", "episode_los", "episode_los_s", "episode_nmac", "episode_min_dist_m"):
                assert np.array_equal(info[k][b], f_info[k][0]), (s.id, k)
            # the next episode starts as a fresh env's reset
            nxt = scen[int(vec.core.scenario[b])]
            fresh = UavCompoundVec(1, cfg, scenarios=[nxt], auto_reset=False, sequential=True)
            assert np.array_equal(obs[b], fresh.reset(0)[0][0]), nxt.id
            checked["term" if term[b] else "trunc"] += 1
            checked["formation"] += s.id.startswith("formation")
            history[b] = [obs[b].copy()]
        for b in np.flatnonzero(~(term | trunc)):
            history[b].append(obs[b].copy())
    assert min(checked.values()) >= 2, checked


def _enroute_policy(obs):
    """Continuous actions from the row's own observation: a turn from the route features."""
    turn = np.tanh(40.0 * obs[..., 5] + 3.0 * obs[..., 2] - 1.5)  # (B, 2)
    return np.stack([np.sin(0.7 * turn), np.cos(0.7 * turn), 0.5 * turn], axis=-1)


def test_enroute_auto_reset_plays_every_episode_as_a_fresh_env():
    """The same oracle for the en-route pair env: route start, exit point, fuel table and every
    episode total (minimum distance included) are the new episode's own."""
    from skysep.envs.enroute_pair import generated_scenarios

    scen = list(generated_scenarios(24, 1))[:8]
    cfg = EnroutePairConfig(max_decisions=6, pool_size=24)
    vec = EnroutePairVec(3, cfg, scenarios=scen)
    obs, info = vec.reset(2)
    history = [[o.copy()] for o in obs]
    ends = 0
    ret, los, near = np.zeros((3, 2)), np.zeros((3, 2)), np.full((3, 2), np.inf)
    for _ in range(20):
        obs, rew, term, trunc, info = vec.step(_enroute_policy(obs))
        ret, los, near = ret + rew, los + info["los_events"], np.minimum(near, info["min_dist_m"])
        assert np.allclose(info["episode_return"], ret, rtol=1e-6) and np.array_equal(info["episode_los"], los)
        assert np.array_equal(info["episode_min_dist_m"], near) and np.isfinite(near).all()
        d = term | trunc
        ret[d], los[d], near[d] = 0.0, 0.0, np.inf
        for b in np.flatnonzero(term | trunc):
            s = scen[int(info["scenario"][b])]
            seen, f_rew, f_term, f_trunc, f_info = _fresh_episode(s, cfg, _enroute_policy, EnroutePairVec)
            steps = history[b] + [info["final_obs"][b]]
            assert len(steps) == len(seen) and all(np.array_equal(a, c) for a, c in zip(steps, seen)), s.id
            assert (term[b], trunc[b]) == (f_term, f_trunc) and np.array_equal(rew[b], f_rew[0])
            for k in [k for k in info if k.startswith("episode_")] + ["extra_track_m", "solved", "new_conflicts"]:
                assert np.array_equal(info[k][b], f_info[k][0]), (s.id, k)
            nxt = scen[int(vec.core.scenario[b])]
            fresh = EnroutePairVec(1, cfg, scenarios=[nxt], auto_reset=False, sequential=True)
            assert np.array_equal(obs[b], fresh.reset(0)[0][0])
            ends += 1
            history[b] = [obs[b].copy()]
        for b in np.flatnonzero(~(term | trunc)):
            history[b].append(obs[b].copy())
    assert ends >= 6


# -- episode ends -----------------------------------------------------------------------------------
def _play_uav(scen, actions="none", **cfg):
    vec = UavCompoundVec(1, UavCompoundConfig(agents=2, **cfg), scenarios=[scen], auto_reset=False, sequential=True)
    obs, info = vec.reset(0)
    flags = []
    while True:
        obs, rew, term, trunc, info = vec.step(vec.baseline_actions(actions))
        flags.append((bool(info["clear"][0]), bool(term[0]), bool(trunc[0])))
        if term[0] or trunc[0]:
            return flags, info


@pytest.mark.parametrize("clear_decisions", [1, 3, 5])
def test_termination_is_exactly_the_clear_streak_and_never_with_truncation(clear_decisions):
    """Never in conflict: terminated at exactly ``clear_decisions``; at the time limit on the same
    decision it is terminated, not truncated (never both). Always in conflict: truncated at exactly
    ``max_decisions``, never terminated."""
    flags, _ = _play_uav(_apart(), clear_decisions=clear_decisions)
    assert len(flags) == clear_decisions and flags[-1] == (True, True, False)
    flags, _ = _play_uav(_apart(), clear_decisions=clear_decisions, max_decisions=clear_decisions)
    assert len(flags) == clear_decisions and flags[-1] == (True, True, False)
    flags, _ = _play_uav(_formation(), clear_decisions=clear_decisions, max_decisions=4)
    assert len(flags) == 4 and flags[-1] == (False, False, True) and not any(f[1] for f in flags)


def test_the_clear_streak_restarts_at_every_conflict():
    """Against the streak recounted from the recorded clear flags, on generated compound conflicts
    under pseudo-random turns (the fly-out off, so termination is the streak alone): terminated
    exactly when the last ``clear_decisions`` decisions were all clear."""
    cfg = UavCompoundConfig(agents=3, clear_decisions=3, max_decisions=20, flyout_s=0.0)
    scen = generate_uav(48, UavConfig(agents=3), seed=11)
    vec = UavCompoundVec(48, cfg, scenarios=scen, auto_reset=False, sequential=True)
    obs, info = vec.reset(0)
    clear_hist, live = [], np.ones(48, bool)
    broken = np.zeros(48, bool)  # rows whose streak a conflict broke after a clear decision
    while live.any():
        obs, _, term, trunc, info = vec.step(_obs_policy(obs))
        clear_hist.append(info["clear"].copy())
        h = np.array(clear_hist)
        streak_rule = h[-3:].all(axis=0) if len(h) >= 3 else np.zeros(48, bool)
        assert np.array_equal(term[live], streak_rule[live])
        if len(h) > 1:
            broken |= live & h[-2] & ~h[-1]
        live &= ~(term | trunc)
    assert broken.sum() > 0  # some rows were clear, then in conflict again


def test_every_episode_of_a_row_counts_its_own_los():
    """A pool of one scenario in LoS from its start: every episode of every row, the first and
    those after an auto-reset, counts one LoS per UAV (the LoS flags of the last episode do not
    carry over to hide the new one)."""
    vec = UavCompoundVec(2, UavCompoundConfig(agents=2, max_decisions=2), scenarios=[_formation()])
    vec.reset(0)
    ends = 0
    for _ in range(8):
        _, _, term, trunc, info = vec.step(np.ones((2, 2), np.int64))
        for b in np.flatnonzero(term | trunc):
            assert info["episode_los"][b].tolist() == [1.0, 1.0]
            ends += 1
    assert ends == 8


def test_an_episode_ends_only_once_its_flyout_stays_separated():
    """Converging head-on beyond the look-ahead: 5 clear decisions, but the fly-out meets the LoS,
    so the episode is not terminated then (with the fly-out off it is: the report's rule)."""
    flags, info = _play_uav(_converging())
    assert not flags[4][1] and len(flags) > 5 and info["episode_los"][0].sum() > 0
    flags, _ = _play_uav(_converging(), flyout_s=0.0)
    assert len(flags) == 5 and flags[-1][1]


def test_enroute_ends_are_exclusive_and_solved_needs_no_los():
    """En-route: never both flags; ``solved`` is terminated without a LoS pair in the episode."""
    vec = EnroutePairVec(64, EnroutePairConfig(max_decisions=12, pool_size=64), auto_reset=False, sequential=True)
    obs, _ = vec.reset(0)
    rng = np.random.default_rng(4)
    live, seen = np.ones(64, bool), {"solved": 0, "unsolved_term": 0, "trunc": 0}
    while live.any():
        obs, _, term, trunc, info = vec.step(vec.baseline_actions("random", rng))
        assert not (term & trunc).any()
        assert np.array_equal(info["solved"], term & (info["episode_los_pairs"] == 0))
        ending = live & (term | trunc)
        seen["solved"] += int((ending & info["solved"]).sum())
        seen["unsolved_term"] += int((ending & term & ~info["solved"]).sum())
        seen["trunc"] += int((ending & trunc).sum())
        live &= ~(term | trunc)
    assert seen["solved"] > 0 and seen["trunc"] > 0, seen


def test_an_enroute_pair_clear_now_but_meeting_again_on_the_route_is_not_terminated():
    """A pair clear over the look-ahead after turning away, whose route back meets the intruder:
    not terminated (the fly-out judges), and terminated where the route back is clear."""
    vec = EnroutePairVec(32, EnroutePairConfig(pool_size=32), auto_reset=False, sequential=True)
    obs, _ = vec.reset(0)
    rejected = 0
    for _ in range(30):
        a = np.zeros((32, 2, 3))
        a[..., 0], a[..., 1] = math.sin(math.radians(45)), math.cos(math.radians(45))  # hard right
        obs, _, term, trunc, info = vec.step(a)
        rejected += int((info["clear"] & ~term).sum())
        assert not (term & ~info["clear"]).any()
    assert rejected > 0


# -- observations: values, not only ranges -----------------------------------------------------------
def test_uav_observation_values_by_hand():
    """A at 45 N 10 E flying east at 10 kt; B 500 m north and 300 m east of it flying south at
    10 kt; C 2 km south and 2.5 km east, outside the 1.5 km range: own features [north, east, track,
    speed] (C's clipped into [0, 1]) and A's view of B in A's frame (ahead = east, right = south),
    written out from the geometry; the ``report`` layout is the own features alone; a scenario with
    fewer UAVs than the env's agents leaves its padding slots' observations all zero."""
    scen = _scenario("x", _uav(["A", "B", "C"], [0, 500, -2000], [0, 300, 2500], [90, 180, 0], lat0=45.0, lon0=10.0))
    cfg = UavCompoundConfig(agents=3, obs="rich", k_nearest=1)
    vec = UavCompoundVec(1, cfg, scenarios=[scen], auto_reset=False)
    obs, _ = vec.reset(0)
    v = 10 * 1852.0 / 3600.0
    assert obs[0, 0, :4] == pytest.approx([0.5, 0.5, 90 / 360, 10 / 20], abs=1e-6)
    assert obs[0, 1, :4] == pytest.approx([0.5 + 0.5 * 500 / 1500, 0.5 + 0.5 * 300 / 1500, 180 / 360, 0.5], abs=1e-5)
    assert obs[0, 2, :4] == pytest.approx([0.0, 1.0, 0.0, 0.5], abs=1e-6)
    # neighbour of A: right, ahead (/1500 m), v_right, v_ahead (/40 kt), in_conflict, tcpa, dcpa, mask
    vb = np.array([0.0, -v]) - np.array([v, 0.0])  # B's velocity relative to A (east, north)
    right, ahead = -500.0, 300.0
    v_right, v_ahead = -vb[1], vb[0]
    got = obs[0, 0, 4:]
    assert got[:4] == pytest.approx([right / 1500, ahead / 1500, v_right / (40 * KT), v_ahead / (40 * KT)], abs=2e-4)
    assert got[-1] == 1.0
    report = UavCompoundVec(1, UavCompoundConfig(agents=3), scenarios=[scen], auto_reset=False)
    own = report.reset(0)[0]
    assert own.dtype == np.float32 and obs.dtype == np.float32 and np.array_equal(own, obs[..., :4])
    sided = UavCompoundVec(1, UavCompoundConfig(agents=3, obs="rich", k_nearest=1, cpa_side_feature=True), [scen])
    o = sided.reset(0)[0]  # the side (0: not in conflict) before the mask
    assert o.shape[-1] == 4 + 9 and np.array_equal(o[..., :11], obs[..., :11]) and (o[..., 11] == 0).all()
    assert np.array_equal(o[..., 12], obs[..., 11])
    two = _scenario("y", _uav(["A", "B"], [0, 500], [0, 300], [90, 180], lat0=45.0, lon0=10.0))
    padded = UavCompoundVec(1, cfg, scenarios=[two], auto_reset=False)
    o, _ = padded.reset(0)
    assert np.isfinite(o).all() and not o[0, 2].any() and o[0, :2, :4] == pytest.approx(obs[0, :2, :4], abs=1e-6)


def test_enroute_observation_values_by_hand():
    """Own features of the en-route layout and the route state: at the start every route feature
    but the distance to the exit is 0; flying on with no action over 20 decisions the track and
    cross-track stay on the route (a great circle: the true track changes, the route's too)."""
    cfg = EnroutePairConfig(pool_size=8)
    vec = EnroutePairVec(8, cfg, auto_reset=False, sequential=True)
    obs, _ = vec.reset(0)
    s = vec.core.state
    lat0, lon0 = s.lat[:, :1], s.lon[:, :1]  # the plane's origin: the first agent's start
    assert obs[:, 0, :2] == pytest.approx(0.5)
    north = (s.lat - lat0)[:, :2] * EARTH_RADIUS_M
    assert obs[..., 0] == pytest.approx(np.clip(0.5 + 0.5 * north / (cfg.obs_range_nm * NM), 0, 1), abs=1e-6)
    east = (s.lon - lon0)[:, :2] * EARTH_RADIUS_M * np.cos(lat0)
    assert obs[..., 1] == pytest.approx(np.clip(0.5 + 0.5 * east / (cfg.obs_range_nm * NM), 0, 1), abs=1e-6)
    assert obs[..., 3] == pytest.approx(s.gs[:, :2] / (cfg.speed_norm_kt * KT), abs=1e-6)
    assert obs.shape == (8, 2, cfg.obs_dim) and obs.dtype == np.float32
    route = obs[..., 4:9]
    assert np.abs(route[..., :4]).max() < 1e-6
    dist = geo.distance(s.lat[:, :2], s.lon[:, :2], vec.exit_lat, vec.exit_lon)
    assert route[..., 4] == pytest.approx(np.minimum(dist / (cfg.obs_range_nm * NM), 1.0), abs=1e-6)
    for _ in range(20):
        obs, *_ = vec.step(np.tile([0.0, 1.0, 0.0], (8, 2, 1)))
        assert np.abs(obs[..., 4:6]).max() < 1e-4  # cross-track, track change from the route's course
    turned = np.abs(np.mod(vec.core.state.trk[:, :2] - vec.core.trk0[:, :2] + math.pi, 2 * math.pi) - math.pi)
    assert turned.max() / math.pi > 2e-3  # the great circles' true tracks did change (meridian convergence)


def _pair_scenario(sid: str, north_nm: float, east_nm: float) -> Scenario:
    """A320 A at 50 N 5 E heading east at 450 kt, FL350; B ``north_nm`` / ``east_nm`` of it, 500 ft
    above, heading west at 400 kt."""
    a = TrafficState.from_aviation(["A"], [50.0], [5.0], [35000.0], [450.0], [90.0], 0.0, "A320")
    lat = 50.0 + math.degrees(north_nm * NM / EARTH_RADIUS_M)  # on A's local plane (the env's)
    lon = 5.0 + math.degrees(east_nm * NM / (EARTH_RADIUS_M * math.cos(math.radians(50.0))))
    b = TrafficState.from_aviation(["B"], [lat], [lon], [35500.0], [400.0], [270.0], 0.0, "A320")
    return Scenario(id=sid, state=TrafficState.concat([a, b]), generator="enroute-algorithm1")


def test_enroute_neighbour_and_own_features_by_hand():
    """The other agent's block in each agent's frame, from the geometry by hand: B 2 NM left of and
    10 NM ahead of A, closing at 850 kt, 500 ft above (in conflict: d_cpa 2 NM at t_cpa = 10 NM /
    850 kt, LoS from sqrt(5^2 - 2^2) NM out); the track feature, the report layout and the clipping
    of positions beyond the observation range."""
    cfg = EnroutePairConfig(k_nearest=1)
    vec = EnroutePairVec(1, cfg, scenarios=[_pair_scenario("x", 2.0, 10.0)], auto_reset=False)
    obs, _ = vec.reset(0)
    closing = 850 * KT
    t_cpa = 10 * NM / closing
    t_in = (10 - math.sqrt(21.0)) * NM / closing
    # right, ahead, v_right, v_ahead, dalt, in_conflict, tcpa, dcpa, t_in, mask
    for k, dalt in ((0, 500.0), (1, -500.0)):
        want = [-2 / 60, 10 / 60, 0.0, -closing / (1200 * KT), dalt / 3000, 1.0, t_cpa / 1320, 2 / 5, t_in / 1320, 1.0]
        assert obs[0, k, 9:19] == pytest.approx(want, abs=1e-3), k
    assert obs[0, :, 19:] == pytest.approx(0.0)  # no surrounding traffic: the k nearest are empty
    assert obs[0, :, 2] == pytest.approx([0.25, 0.75])  # track / 2 pi: east, west
    report = EnroutePairVec(1, EnroutePairConfig(obs="report"), scenarios=[_pair_scenario("x", 2.0, 10.0)])
    robs, _ = report.reset(0)
    assert robs.shape == (1, 2, 4) and robs.dtype == np.float32
    assert robs == pytest.approx(obs[..., :4])
    # positions beyond obs_range_nm clip to the range's edge, each way
    near = EnroutePairConfig(obs_range_nm=1.0)
    vec = EnroutePairVec(
        2, near, scenarios=[_pair_scenario("ne", 1.5, 1.2), _pair_scenario("sw", -1.5, -1.2)], sequential=True
    )
    obs, _ = vec.reset(0)
    assert obs[:, 0, :2] == pytest.approx(0.5)
    assert obs[0, 1, :2].tolist() == [1.0, 1.0] and obs[1, 1, :2].tolist() == [0.0, 0.0]


def test_enroute_route_state_after_turns_across_north_by_hand():
    """A heads 10 deg and turns left across north while slowing, B turns right: the track change
    (wrapped to (-180, 180], not 343 deg), the speed change over the larger of the speed range's
    sides, the exit's bearing off the track (wrapped: +17 deg, not -343), and cross-track values
    beyond the scale clipped to -1 and +1."""

    def wrap(x):
        return (x + math.pi) % (2 * math.pi) - math.pi

    state = TrafficState.from_aviation(
        ["A", "B"], [50.0, 50.0], [5.0, 6.0], [35000.0] * 2, [450.0] * 2, [10.0] * 2, 0.0, "A320"
    )
    scen = [Scenario(id="r", state=state, generator="enroute-algorithm1")]
    for norm in (10.0, 1e-4):
        cfg = EnroutePairConfig(xtrack_norm_nm=norm)
        vec = EnroutePairVec(1, cfg, scenarios=scen, auto_reset=False)
        vec.reset(0)
        trk0, gs0 = vec.core.state.trk[0, :2].copy(), vec.core.state.gs[0, :2].copy()
        obs, *_ = vec.step(np.array([[[-1.0, 1.0, -1.0], [1.0, 1.0, cfg.a2_nominal]]]))
        s = vec.core.state
        trk, gs = s.trk[0, :2], s.gs[0, :2]
        assert math.degrees(trk[0]) > 340.0  # A crossed north
        route = obs[0, :, 4:9]
        assert route[:, 1] == pytest.approx(wrap(trk - trk0) / math.pi, abs=1e-3)
        assert route[0, 1] < -0.05 and route[1, 1] > 0.05
        assert route[:, 2] == pytest.approx((gs / gs0 - 1.0) / 0.06, abs=1e-4)  # span: max(6 %, 3 %)
        assert route[0, 2] < -0.05 and route[1, 2] == pytest.approx(0.0, abs=1e-6)
        # the exit lies ~150 NM on along the start track: its bearing is ~10 deg from anywhere here
        assert route[:, 3] == pytest.approx(wrap(math.radians(10.0) - trk) / math.pi, abs=1e-2)
        if norm < 1.0:
            assert route[:, 0].tolist() in ([-1.0, 1.0], [1.0, -1.0])
        else:
            assert 0.0 < np.abs(route[:, 0]).min() and np.abs(route[:, 0]).max() < 1.0
            assert np.sign(route[0, 0]) == -np.sign(route[1, 0])


# -- rewards: scaled by the decision interval --------------------------------------------------------
def test_enroute_los_and_fuel_terms_are_per_decision_interval():
    """An agent in LoS for the whole interval gets -w_los (not -w_los x sub-steps); a speed change
    costs the interval's extra fuel over the interval's nominal fuel, by hand from the fuel table."""
    from skysep.traffic.performance import interp_table

    a = TrafficState.from_aviation(["A"], [50.0], [5.0], [35000.0], [450.0], [90.0], 0.0, "A320")
    lat, lon = geo.destination(a.lat, a.lon, 0.0, 2 * NM)
    b = TrafficState.from_aviation(["B"], np.degrees(lat), np.degrees(lon), [35000.0], [450.0], [90.0], 0.0, "A320")
    scen = [Scenario(id="x", state=TrafficState.concat([a, b]), generator="enroute-algorithm1")]
    cfg = EnroutePairConfig(decision_s=15.0, substep_s=5.0)
    vec = EnroutePairVec(1, cfg, scenarios=scen, auto_reset=False)
    vec.reset(0)
    act = np.array([[[0.0, 1.0, 1.0], [0.0, 1.0, cfg.a2_nominal]]])  # A: +3 % speed, B: no action
    before = vec.core.state
    d0 = geo.distance(before.lat[:, :2], before.lon[:, :2], vec.exit_lat, vec.exit_lon)
    _, rew, _, _, info = vec.step(act)
    terms = info["reward_terms"]
    assert info["los_s"][0] == pytest.approx([15.0, 15.0])
    assert terms["los"][0] == pytest.approx([-cfg.w_los, -cfg.w_los])
    s = vec.core.state
    progress = (d0 - geo.distance(s.lat[:, :2], s.lon[:, :2], vec.exit_lat, vec.exit_lon))[0]
    gs0 = vec.core.gs0[0, :2]
    ff = interp_table(vec.fuel, (s.gs[:, :2] / vec.core.gs0[:, :2]))[0]
    ff0 = interp_table(vec.fuel, np.ones((1, 2)))[0]
    extra = np.maximum(ff * 15.0 - ff0 * progress / gs0, 0.0)  # kg over the 15 s interval
    assert extra[0] > 0.01 and extra[1] == pytest.approx(0.0, abs=1e-6)
    assert info["extra_fuel_kg"][0] == pytest.approx(extra, rel=1e-6, abs=1e-9)
    assert terms["fuel"][0] == pytest.approx(-cfg.w_fuel * info["extra_fuel_kg"][0] / (ff0 * 15.0))
    assert rew[0] == pytest.approx(sum(t[0] for t in terms.values()))


# -- induced conflicts ---------------------------------------------------------------------------------
def _enroute_scenario(*aircraft):
    parts = [
        TrafficState.from_aviation([i], [la], [lo], [35000.0], [450.0], [t], 0.0, "A320") for i, la, lo, t in aircraft
    ]
    return [Scenario(id="x", state=TrafficState.concat(parts), generator="enroute-algorithm1")]


def test_an_induced_conflict_is_with_surrounding_traffic_and_not_in_the_no_action_traffic():
    """(1) A in conflict with surrounding S when both fly on: flying on induces nothing. (2) A and
    B, 12 NM apart abeam, A turning 45 deg towards B: a conflict between the agents is not induced.
    (3) A turning towards S, who would pass clear: induced, and the step counts what the shield's
    prediction said."""
    lat_s, lon_s = geo.destination(np.radians(50.0), np.radians(5.0), math.radians(90.0), 40 * NM)
    # (1): S head-on with A, 40 NM ahead on A's track; B far away
    scen = _enroute_scenario(
        ("A", 50.0, 5.0, 90.0), ("B", 52.0, 5.0, 90.0), ("S", math.degrees(lat_s), math.degrees(lon_s), 270.0)
    )
    vec = EnroutePairVec(1, EnroutePairConfig(), scenarios=scen, auto_reset=False)
    vec.reset(0)
    _, _, _, _, info = vec.step(np.tile([0.0, 1.0, 0.0], (1, 2, 1)))
    assert info["n_conflicts"][0, 0] >= 1 and info["new_conflicts"][0].tolist() == [0.0, 0.0]
    # (2): B 12 NM north of A, same track; A turns 45 deg left towards it, nobody else around
    lat_b, lon_b = geo.destination(np.radians(50.0), np.radians(5.0), 0.0, 12 * NM)
    scen = _enroute_scenario(("A", 50.0, 5.0, 90.0), ("B", math.degrees(lat_b), math.degrees(lon_b), 90.0))
    vec = EnroutePairVec(1, EnroutePairConfig(), scenarios=scen, auto_reset=False)
    vec.reset(0)
    left = [math.sin(math.radians(-45)), math.cos(math.radians(-45)), 0.0]
    for _ in range(3):
        _, _, _, _, info = vec.step(np.array([[left, [0.0, 1.0, 0.0]]]))
    assert info["n_conflicts"][0].sum() >= 1 and info["new_conflicts"][0].tolist() == [0.0, 0.0]
    # (3): S 25 NM south-east of A flying north-west passes clear of A flying on; A turns right
    lat_s, lon_s = geo.destination(np.radians(50.0), np.radians(5.0), math.radians(135.0), 25 * NM)
    scen = _enroute_scenario(
        ("A", 50.0, 5.0, 90.0), ("B", 52.0, 5.0, 90.0), ("S", math.degrees(lat_s), math.degrees(lon_s), 315.0)
    )
    vec = EnroutePairVec(1, EnroutePairConfig(), scenarios=scen, auto_reset=False)
    vec.reset(0)
    right = np.array([[[math.sin(math.radians(45)), math.cos(math.radians(45)), 0.0], [0.0, 1.0, 0.0]]])
    counted = 0
    straight = np.array([[[0.0, 1.0, 0.0], [0.0, 1.0, 0.0]]])
    for _ in range(4):
        predicted, _ = vec.predicted_induced(right)
        # candidates of one row, repeated (as the shield asks): each predicted on its own
        many, _ = vec.predicted_induced(np.concatenate([right, straight, right]), rows=np.array([0, 0, 0]))
        assert np.array_equal(many, np.concatenate([predicted, vec.predicted_induced(straight)[0], predicted]))
        _, _, _, _, info = vec.step(right)
        assert np.array_equal(predicted, info["new_conflicts"])
        counted += info["new_conflicts"][0, 0]
    assert counted >= 1
    # the env's shield is the shield of this env, and it never adds an induced conflict
    from skysep.envs.shield import shield

    vec.reset(0)
    for _ in range(4):
        predicted, _ = vec.predicted_induced(right)
        safe = vec.shield(right)
        assert np.array_equal(safe, shield(vec, right))
        assert vec.predicted_induced(safe)[0].sum() <= predicted.sum()
        vec.step(right)


def test_enroute_episode_maximum_heading_deviation_is_a_maximum():
    """Turn right twice, back left twice, then fly on: the episode's largest heading deviation is
    the largest of the decisions' (by hand from the tracks), not their sum; the other totals sum."""
    scen = _enroute_scenario(("A", 50.0, 5.0, 90.0), ("B", 53.0, 5.0, 90.0))
    vec = EnroutePairVec(1, EnroutePairConfig(), scenarios=scen, auto_reset=False)
    vec.reset(0)
    trk0 = vec.core.state.trk[0, :2].copy()
    right = [math.sin(math.radians(20)), math.cos(math.radians(20)), 0.0]
    left = [-right[0], right[1], 0.0]
    straight = [0.0, 1.0, 0.0]
    devs, ret = [], 0.0
    for act in (right, right, left, left, straight, straight):
        _, rew, _, _, _ = vec.step(np.array([[act, straight]]))
        trk = vec.core.state.trk[0, :2]
        devs.append(np.degrees(np.abs(np.mod(trk - trk0 + math.pi, 2 * math.pi) - math.pi)))
        ret = ret + rew[0]
        t = vec.totals
        # by hand against the start track; the env's against the great circle's course (0.1 deg apart here)
        assert t["episode_max_heading_dev_deg"][0, 0] == pytest.approx(np.max(devs, axis=0)[0], abs=0.25)
        assert t["episode_max_heading_dev_deg"][0, 1] < 0.01  # B flies its route
        assert t["episode_return"][0] == pytest.approx(ret)
    assert np.max(devs, axis=0)[0] > 20.0 and np.sum(devs, axis=0)[0] > 2 * np.max(devs, axis=0)[0]


def test_enroute_baseline_actions():
    """The rule baselines' actions: none, the constant turns (10 deg a decision, nominal speed), the
    seeded random box, MVP pushing a nearly head-on pair apart (each turns right, away from the
    other's side) and nothing for a pair with no conflict; an unknown name is one line."""
    lat_b = 50.0 + math.degrees(0.5 * NM / EARTH_RADIUS_M)
    lon_b = 5.0 + math.degrees(40 * NM / (EARTH_RADIUS_M * math.cos(math.radians(50.0))))
    scen = _enroute_scenario(("A", 50.0, 5.0, 90.0), ("B", lat_b, lon_b, 270.0))
    far = _enroute_scenario(("A", 50.0, 5.0, 90.0), ("B", 53.0, 5.0, 90.0))
    cfg = EnroutePairConfig()
    vec = EnroutePairVec(2, cfg, scenarios=[*scen, *far], sequential=True)
    vec.reset(0)
    n = cfg.a2_nominal
    t = math.radians(10.0)
    for name, want in (
        ("none", [0.0, 1.0, n]),
        ("turn-right", [math.sin(t), math.cos(t), n]),
        ("turn-left", [-math.sin(t), math.cos(t), n]),
    ):
        a = vec.baseline_actions(name)
        assert a.shape == (2, 2, 3) and a == pytest.approx(np.broadcast_to(want, (2, 2, 3))), name
    r = vec.baseline_actions("random", np.random.default_rng(3))
    assert np.array_equal(r, np.random.default_rng(3).uniform(-1.0, 1.0, (2, 2, 3)))
    u = vec.baseline_actions("random")
    assert u.shape == (2, 2, 3) and np.abs(u).max() <= 1.0 and not np.array_equal(u, r)
    mvp = vec.baseline_actions("mvp")
    turn, _ = vec.turn_and_speed(mvp)
    assert (np.degrees(turn[0]) > 1.0).all()  # both right: A (east) south, B (west) north
    assert np.degrees(np.abs(turn[1])).max() < 1e-6  # no conflict, no manoeuvre
    # vo and search: their tracks at nominal speed, through the wanted-velocity map
    for name, tracks in (("vo", vec.vo_tracks), ("search", vec.search_tracks)):
        want = vec.actions_from_velocity(tracks(), vec.core.gs0[:, :2])
        assert np.array_equal(vec.baseline_actions(name), want), name
        assert want[..., 2] == pytest.approx(n)
    with pytest.raises(ValueError) as e:
        vec.baseline_actions("TURN-RIGHT")
    assert (
        str(e.value) == "unknown baseline 'TURN-RIGHT'; expected none, random, mvp, turn-right, turn-left, vo or search"
    )


def test_enroute_actions_from_a_wanted_velocity():
    """The action that asks for a track (the short way round, across north too) and a speed (the
    speed output's map inverted, clipped to the box)."""
    scen = _enroute_scenario(("A", 50.0, 5.0, 350.0), ("B", 52.0, 5.0, 90.0))
    cfg = EnroutePairConfig()
    vec = EnroutePairVec(1, cfg, scenarios=scen, auto_reset=False)
    vec.reset(0)
    trk, gs0 = vec.core.state.trk[0, :2], vec.core.gs0[0, :2]
    want = np.radians(np.array([[10.0, 60.0]]))  # A: +20 deg across north; B: -30 deg
    a = vec.actions_from_velocity(want, np.array([gs0 * [1.03, 0.94]]))
    d = np.radians([20.0, -30.0]) + (np.radians([350.0, 90.0]) - trk)  # from the true start tracks
    assert a[0, :, 0] == pytest.approx(np.sin(d), abs=1e-9) and a[0, :, 1] == pytest.approx(np.cos(d), abs=1e-9)
    assert a[0, :, 2] == pytest.approx([1.0, -1.0])
    turn, frac = vec.turn_and_speed(a)
    assert np.degrees(turn[0]) == pytest.approx(np.degrees(d)) and frac[0] == pytest.approx([0.03, -0.06])
    keep = vec.actions_from_velocity(trk[None], gs0[None])
    assert keep[0, :, :2].tolist() == [[0.0, 1.0], [0.0, 1.0]] and keep[0, :, 2] == pytest.approx(cfg.a2_nominal)
    fast = vec.actions_from_velocity(trk[None], np.array([gs0 * [1.5, 0.5]]))
    assert fast[0, :, 2].tolist() == [1.0, -1.0]
    assert vec.actions_from_velocity(trk[None], np.array([gs0 * [1.015, 1.0]]))[0, 0, 2] == pytest.approx(
        2.0 * (0.015 + 0.06) / 0.09 - 1.0
    )


# -- the shield's choice rule ------------------------------------------------------------------------------
class _FakeEnv:
    """The shield's view of an env: ``predicted_induced`` answers from a table of designed
    outcomes per joint heading change (one table per row), ``turn_and_speed`` is the en-route env's."""

    def __init__(self, outcome, proposal_outcome, *more_rows):
        self.rows = [(outcome, proposal_outcome), *more_rows]
        self.num_envs, self.config = len(self.rows), EnroutePairConfig()

    @property
    def outcome(self):
        return self.rows[0][0]

    @outcome.setter
    def outcome(self, table):
        self.rows[0] = (table, self.rows[0][1])

    turn_and_speed = EnroutePairVec.turn_and_speed

    def predicted_induced(self, actions, rows=None, flyout=False):
        a = np.asarray(actions).reshape(-1, 2, 3)
        rows = np.arange(self.num_envs) if rows is None else np.asarray(rows)
        first = np.r_[True, rows[1:] != rows[:-1]]  # a row's first candidate is its proposal
        turn, _ = self.turn_and_speed(a)
        ind, los, fly = np.zeros((len(a), 2)), np.zeros(len(a)), np.zeros(len(a))
        for k, t in enumerate(np.round(np.degrees(turn)).astype(int)):
            table, proposal = self.rows[rows[k]]
            got = table.get(tuple(t), proposal if first[k] else (5, 5))
            ind[k, 0], los[k] = got[:2]
            fly[k] = got[2] if len(got) > 2 else 0.0  # (induced, LoS, fly-out LoS); no third: none
        return (ind, los, fly) if flyout else (ind, los)


def _turn(deg):
    return [math.sin(math.radians(deg)), math.cos(math.radians(deg)), 0.3]


def test_the_shield_picks_fewest_los_then_fewest_induced_then_nearest_the_proposal():
    from skysep.envs.shield import shield

    proposal = np.array([[_turn(30), _turn(30)]])
    # fewer new LoS beats fewer induced conflicts: (0, 0) has no LoS but two induced, (45, 45) one LoS
    env = _FakeEnv({(0, 0): (2, 0), (45, 45): (0, 1), (30, 30): (1, 1)}, (1, 1))
    got = np.degrees(env.turn_and_speed(shield(env, proposal))[0])
    assert got[0] == pytest.approx([0.0, 0.0], abs=1e-9)
    # equal on both: the candidate nearest the proposal (30, 15), not the one nearest straight (0, 0)
    env = _FakeEnv({(0, 0): (0, 0), (30, 15): (0, 0), (30, 30): (1, 0)}, (1, 0))
    got = shield(env, proposal)
    assert np.degrees(env.turn_and_speed(got)[0])[0] == pytest.approx([30.0, 15.0], abs=1e-9)
    assert got[0, :, 2] == pytest.approx([0.3, 0.3])  # the proposed speeds are kept
    # as few LoS and induced conflicts: the fewer fly-out LoS wins over closeness (issue #25: a
    # replacement must not trade an induced conflict now for a loss of separation later)
    env = _FakeEnv({(30, 15): (0, 0, 1), (-45, -45): (0, 0, 0)}, (1, 0, 0))
    assert np.degrees(env.turn_and_speed(shield(env, proposal))[0])[0] == pytest.approx([-45.0, -45.0], abs=1e-9)
    env = _FakeEnv({(30, 15): (0, 0, 1), (-45, -45): (1, 0, 0)}, (1, 0, 2))  # induced still comes first
    assert np.degrees(env.turn_and_speed(shield(env, proposal))[0])[0] == pytest.approx([30.0, 15.0], abs=1e-9)
    # nothing better than the proposal: it stays, clipped into the box (a policy may overshoot it)
    wild = np.array([[[0.5, 2.0, -3.0], [-2.0, 0.5, 4.0]]])
    env = _FakeEnv({}, (1, 0))
    env.outcome = {(a, b): (1, 0) for a in range(-45, 46, 15) for b in range(-45, 46, 15)}
    assert np.array_equal(shield(env, wild), np.clip(wild, -1, 1))
    env = _FakeEnv({}, (0, 0))  # nothing induced: the proposal, clipped
    assert np.array_equal(shield(env, wild), np.clip(wild, -1, 1))
    # equal candidates: the first agent's left-most turn, then the second's; a corner candidate
    # keeps the proposed speeds too
    straight = np.array([[_turn(0), _turn(0)]])
    env = _FakeEnv({(15, 0): (0, 0), (0, 15): (0, 0)}, (1, 0))
    assert np.degrees(env.turn_and_speed(shield(env, straight))[0])[0] == pytest.approx([0.0, 15.0], abs=1e-9)
    env = _FakeEnv({(-45, -45): (0, 0)}, (1, 0))
    got = shield(env, proposal)
    assert np.degrees(env.turn_and_speed(got)[0])[0] == pytest.approx([-45.0, -45.0], abs=1e-9)
    assert got[0, :, 2].tolist() == [0.3, 0.3]
    # rows apart: a row that induces nothing keeps its proposal, LoS or not, whatever the others do
    keep = ({(0, 0): (0, 0)}, (0, 3))  # no induced conflict but 3 new LoS: not the shield's business
    env = _FakeEnv(*keep, ({(0, 0): (0, 0)}, (1, 0)), keep, ({(15, -30): (0, 0)}, (2, 0)))
    got = shield(env, np.repeat(proposal, 4, axis=0))
    assert np.array_equal(got[[0, 2]], np.repeat(proposal, 2, axis=0))
    turned = np.degrees(env.turn_and_speed(got)[0])
    assert turned[1] == pytest.approx([0.0, 0.0], abs=1e-9) and turned[3] == pytest.approx([15.0, -30.0], abs=1e-9)
    # integer actions (a rounded policy output): the replacement is a float heading vector
    rounded = np.array([[[0, 1, 1], [1, 1, 0]]], np.int64)
    env = _FakeEnv({(15, -15): (0, 0), (0, 45): (1, 0)}, (1, 0))
    got = shield(env, rounded)
    assert got.dtype == np.float64
    r15 = math.radians(15)
    want = np.array([[math.sin(r15), math.cos(r15)], [-math.sin(r15), math.cos(r15)]])
    assert np.allclose(got[0, :, :2], want, rtol=0, atol=1e-12)


def test_the_induced_reference_is_the_no_action_traffic_at_the_end_of_the_decision():
    """S crosses A's eastbound track flying north, inside A's zone and leaving it 14 s from now if
    A flies on (relative speed 636 kt, CPA 3 NM): the no-action traffic is in conflict now but not at
    the end of the 15 s decision. A left turn that keeps A with S is an induced conflict (the
    reference is the no-action traffic at the end of the decision, not now), and the shield's
    prediction says so for each of A's turns."""
    along = 4.0 - 636.4 / 3600.0 * 14.0  # NM along the relative track before leaving the 5 NM circle
    qe, qn = (3.0 - along) / math.sqrt(2), (3.0 + along) / math.sqrt(2)  # S relative to A [NM]
    lat_s, lon_s = geo.destination(np.radians(50.0), np.radians(5.0), math.atan2(qe, qn), math.hypot(qe, qn) * NM)
    s_north = ("S", math.degrees(lat_s), math.degrees(lon_s), 0.0)
    scen = _enroute_scenario(("A", 50.0, 5.0, 90.0), ("B", 52.0, 5.0, 90.0), s_north)
    induced = []
    for deg in (-45, -30, -15, 0, 15, 30, 45):
        vec = EnroutePairVec(1, EnroutePairConfig(), scenarios=scen, auto_reset=False)
        vec.reset(0)
        assert vec.core.detect().los.any()  # A and S in LoS now
        a = np.array([[[math.sin(math.radians(deg)), math.cos(math.radians(deg)), 0.0], [0.0, 1.0, 0.0]]])
        predicted, _ = vec.predicted_induced(a)
        _, _, _, _, info = vec.step(a)
        assert np.array_equal(predicted, info["new_conflicts"]), deg
        induced.append(info["new_conflicts"][0, 0])
    assert induced[3] == 0 and max(induced) >= 1, induced


def test_reset_says_which_scenario_each_row_plays_and_whether_it_is_clear():
    """``reset(seed)``'s info: the pool index each row plays (the seed's draw: another seed draws
    others, None is seed 0) and whether the row starts without any conflict; the adjacency is
    float32 with self-loops."""
    scen = [_formation(), _apart(), _converging(), _formation(-30.0, 100.0)]
    vec = UavCompoundVec(4, UavCompoundConfig(agents=2), scenarios=scen, auto_reset=False, sequential=True)
    _, info = vec.reset(3)
    assert info["scenario"].tolist() == [0, 1, 2, 3] and info["clear"].tolist() == [False, True, True, False]
    assert info["adjacency"].dtype == np.float32 and (info["adjacency"][:, [0, 1], [0, 1]] == 1).all()
    assert info["adjacency"][0, 0, 1] == 1 and info["adjacency"][1, 0, 1] == 0
    hashed = UavCompoundVec(64, UavCompoundConfig(agents=2), scenarios=scen)
    draws = {seed: hashed.reset(seed)[1]["scenario"].tolist() for seed in (None, 0, 5)}
    assert draws[None] == draws[0] != draws[5]
    assert draws[5] == hashed.core.pool.pick(5, np.arange(64), np.zeros(64, np.int64)).tolist()


def test_the_flyout_steers_back_to_the_reference_track_and_may_be_short():
    """Head-on UAVs that turned right twice are clear of each other flying on, but not flown back
    to their reference tracks (measured: 62 s of LoS against none): the episode's end follows the
    fly-out back, at every decision after a clear streak. A 1 s fly-out is a fly-out: a LoS that
    begins 0.5 s after the time limit counts in the truncated episode."""
    from skysep.traffic.kinematics import Commands

    cfg = UavCompoundConfig(agents=2, flyout_s=120.0, clear_decisions=5)
    vec = UavCompoundVec(1, cfg, scenarios=[_converging()], auto_reset=False)
    vec.reset(0)
    clear, judged, differs = [], 0, False
    for k in range(cfg.max_decisions):
        _, _, term, trunc, info = vec.step(np.full((1, 2), 2 if k < 2 else 1))
        clear.append(bool(info["clear"][0]))
        if len(clear) >= 5 and all(clear[-5:]):
            back = vec.core.fly_on(np.array([0]), Commands(trk=vec.core.trk0[[0]]), cfg.flyout_s)
            straight = vec.core.fly_on(np.array([0]), Commands(), cfg.flyout_s)
            assert term[0] == (back.los_s.sum() == 0)
            judged += 1
            differs |= (back.los_s.sum() == 0) != (straight.los_s.sum() == 0)
        if term[0] or trunc[0]:
            break
    assert judged and differs
    flags, info = _play_uav(_converging(los_at_s=6.5), max_decisions=2, flyout_s=1.0)
    assert flags[-1][1:] == (False, True) and info["episode_los"][0].tolist() == [1.0, 1.0]


def test_enroute_neighbour_blocks_are_the_other_agent_and_the_nearest_surrounding_aircraft():
    """A flies east; the other agent B is 20 NM north, surrounding S 5 NM east: A's first
    neighbour block is B (20 NM to its left: right = -20 NM), the next is S (5 NM ahead), whichever
    is nearer; B's blocks are A (20 NM to its right) and then S."""
    lat_b, lon_b = geo.destination(np.radians(50.0), np.radians(5.0), 0.0, 20 * NM)
    lat_s, lon_s = geo.destination(np.radians(50.0), np.radians(5.0), math.radians(90.0), 5 * NM)
    scen = _enroute_scenario(
        ("A", 50.0, 5.0, 90.0),
        ("B", math.degrees(lat_b), math.degrees(lon_b), 90.0),
        ("S", math.degrees(lat_s), math.degrees(lon_s), 90.0),
    )
    cfg = EnroutePairConfig(k_nearest=2)
    vec = EnroutePairVec(1, cfg, scenarios=scen, auto_reset=False)
    obs, _ = vec.reset(0)
    rng = cfg.neighbour_range_nm
    other, near = obs[0, :, 9:19], obs[0, :, 19:].reshape(2, 2, 10)
    assert other[0, :2] == pytest.approx(np.clip([-20 / rng, 0.0], -1, 1), abs=2e-3) and other[0, -1] == 1
    assert other[1, :2] == pytest.approx(np.clip([20 / rng, 0.0], -1, 1), abs=2e-3) and other[1, -1] == 1
    assert near[0, 0, :2] == pytest.approx([0.0, min(5 / rng, 1.0)], abs=2e-3) and near[0, 0, -1] == 1
    assert not near[0, 1].any() and not near[1, 1].any()  # one surrounding aircraft: the rest is padding
    assert near[1, 0, -1] == 1 and near[1, 0, 1] > 0  # S is ahead of B too (and to its right)


def test_uav_actions_decode_to_turns_and_speeds_and_bad_ones_are_refused():
    """Discrete(3): 0 left, 1 keep, 2 right by ``turn_deg``; Discrete(9): turn ``a % 3`` and speed
    ``a // 3`` (-2, 0, +2 kt); integral floats are actions, 1.5 and anything outside [0, n) are not."""
    scen = [_apart()]
    vec = UavCompoundVec(1, UavCompoundConfig(agents=2), scenarios=scen, auto_reset=False)
    vec.reset(0)
    trk = vec.core.state.trk[0]
    c = vec.decode(np.array([[0, 2]]))
    assert np.degrees(c.trk[0] - trk) == pytest.approx([-15.0, 15.0]) and c.gs is None
    assert np.array_equal(vec.decode(np.array([[0.0, 2.0]])).trk, c.trk)
    for bad in ([[-1, 0]], [[3, 0]], [[1.5, 0]], [[np.nan, 0]], [["a", "b"]], [[None, 1]], [[0], [1, 2]]):
        with pytest.raises(ValueError, match=r"^actions must be integers in \[0, 3\), got"):
            vec.decode(np.array(bad, dtype=object) if bad == [[0], [1, 2]] else bad)
    with pytest.raises(ValueError) as e:  # a ragged list itself
        vec.decode([[0], [1, 2]])
    assert str(e.value) == "actions must be integers in [0, 3), got an array of object"
    for bad in ([[0, 1, 2]], [0], [[True]]):
        with pytest.raises(ValueError, match=r"^actions must have shape \(1, 2\), got \("):
            vec.decode(bad)
    wide = UavCompoundVec(2, UavCompoundConfig(agents=3), auto_reset=False)
    wide.reset(0)
    with pytest.raises(ValueError) as e:  # the first four values named
        wide.decode([[0.5, 1.0, 2.0], [1.5, 2.5, 0.0]])
    assert str(e.value) == "actions must be integers in [0, 3), got [0.5, 1.0, 2.0, 1.5]..."
    assert np.array_equal(vec.decode([[True, False]]).trk, vec.decode([[1, 0]]).trk)  # bools are 0 / 1
    fast = UavCompoundVec(1, UavCompoundConfig(agents=2, speed_actions=True), scenarios=scen, auto_reset=False)
    fast.reset(0)
    gs = fast.core.state.gs[0]
    c = fast.decode(np.array([[0, 8]]))  # left at -2 kt, right at +2 kt
    assert np.degrees(c.trk[0] - trk) == pytest.approx([-15.0, 15.0])
    assert (c.gs[0] - gs) / KT == pytest.approx([-2.0, 2.0])
    with pytest.raises(ValueError, match=r"\[0, 9\)"):
        fast.decode(np.array([[9, 0]]))
    edge = _scenario("edge", _uav(["E1", "E2"], [0, 0], [0, 400], [270, 90], kt=[14.5, 5.5]))
    fast = UavCompoundVec(1, UavCompoundConfig(agents=2, speed_actions=True), scenarios=[edge], auto_reset=False)
    fast.reset(0)
    assert fast.decode(np.array([[7, 1]])).gs[0] / KT == pytest.approx([15.0, 5.0])  # kept within 5-15 kt


def test_enroute_actions_that_are_not_a_numeric_box_are_refused_in_one_line():
    scen = [_pair_scenario("x", 2.0, 10.0)]
    vec = EnroutePairVec(1, EnroutePairConfig(), scenarios=scen, auto_reset=False)
    vec.reset(0)
    for bad in (np.zeros((1, 2, 2)), np.zeros((2, 2, 3)), [0.0]):
        with pytest.raises(ValueError) as e:
            vec.decode(bad)
        assert str(e.value) == f"actions must have shape (1, 2, 3), got {np.shape(bad)}"
    for bad in ([[[0.0, 1.0, np.inf], [0.0, 1.0, 0.0]]], [[["a", "b", "c"], ["d", "e", "f"]]], [[[None] * 3] * 2]):
        with pytest.raises(ValueError) as e:
            vec.decode(bad)
        assert str(e.value) == "actions must be finite numbers in [-1, 1]"
    # actions outside the box act as the box's edge: each component clipped before the turn's angle
    turn, frac = vec.turn_and_speed(
        np.array([[0.9, 3.0, 5.0], [-0.9, 1.0, -7.0], [0.3, 0.1, 1.0], [0.0, 1.0, -1.0], [-1.0, 0.2, 0.0]])
    )
    assert np.degrees(turn) == pytest.approx(
        [math.degrees(math.atan2(0.9, 1.0)), -math.degrees(math.atan2(0.9, 1.0)), 45.0, 0.0, -45.0]
    )
    assert frac == pytest.approx([0.03, -0.06, 0.03, -0.06, -0.015])
    ints = vec.decode(np.array([[[1, 1, 0], [0, 1, 1]]]))  # integers act as the same floats
    floats = vec.decode(np.array([[[1.0, 1.0, 0.0], [0.0, 1.0, 1.0]]]))
    assert np.array_equal(ints.trk, floats.trk, equal_nan=True) and np.array_equal(ints.gs, floats.gs)


def test_the_discrete_turn_nearest_a_wanted_track():
    """``actions_from_track``: right / left beyond the dead band (short way round, across north too),
    keep inside it, the speed-keeping offset with speed actions."""
    scen = _scenario("w", _uav(["W1", "W2"], [0, 0], [0, 400], [350, 90]))
    vec = UavCompoundVec(1, UavCompoundConfig(agents=2), scenarios=[scen], auto_reset=False)
    vec.reset(0)
    r = np.radians
    assert vec.actions_from_track(r(np.array([[5.0, 80.0]]))).tolist() == [[2, 0]]  # 350 -> 5: right
    assert vec.actions_from_track(r(np.array([[351.5, 97.5]])), deadband_deg=7.5).tolist() == [[1, 1]]
    assert vec.actions_from_track(r(np.array([[347.0, 92.5]]))).tolist() == [[0, 2]]
    assert vec.actions_from_track(r(np.array([[351.9, 88.1]]))).tolist() == [[1, 1]]  # within 2 deg
    assert vec.actions_from_track(r(np.array([[5.0, 80.0]]))).dtype == np.int64
    north = _scenario("n", _uav(["N1", "N2"], [0, 0], [0, 400], [5, 90]))
    vec = UavCompoundVec(1, UavCompoundConfig(agents=2), scenarios=[north], auto_reset=False)
    vec.reset(0)
    assert vec.actions_from_track(r(np.array([[350.0, 270.0 + 1e-3]]))).tolist()[0][0] == 0  # 5 -> 350: left
    fast = UavCompoundVec(1, UavCompoundConfig(agents=2, speed_actions=True), scenarios=[scen], auto_reset=False)
    fast.reset(0)
    assert fast.actions_from_track(r(np.array([[5.0, 90.0]]))).tolist() == [[5, 4]]


def test_enroute_search_picks_the_best_joint_macro_action_by_brute_force():
    """The search's pick against every joint macro-action flown here one at a time, each hold from
    the start (no batching, tiling or shared continuation): fewest LoS pair events, then no conflict
    left after the fly-out, then the least offset x hold, ties to the shorter hold and then the
    offsets' order by size (direct, then -30 before +30, the first agent's outer). Rows of generated
    conflicts with surrounding traffic, flown one decision at the slowest speed first (the search
    commands nominal speed itself; rows picked where that, and each hold's own length, change the
    pick), a pair in LoS already, and a symmetric head-on decided by the order of mirrored turns."""
    import itertools

    from skysep.envs.enroute_pair import SEARCH_HOLDS, SEARCH_OFFSETS_DEG, generated_scenarios
    from skysep.envs.flyout import flyout_conflicts
    from skysep.traffic.kinematics import Commands

    lat_b, lon_b = geo.destination(np.radians(50.0), np.radians(5.0), 0.0, 3 * NM)  # 3 NM abeam, converging
    close = _enroute_scenario(("A", 50.0, 5.0, 90.0), ("B", math.degrees(lat_b), math.degrees(lon_b), 100.0))
    lat_h, lon_h = geo.destination(np.radians(50.0), np.radians(5.0), math.radians(90.0), 40 * NM)
    head_on = _enroute_scenario(("A", 50.0, 5.0, 90.0), ("B", math.degrees(lat_h), math.degrees(lon_h), 270.0))
    cfg = EnroutePairConfig()
    pool = generated_scenarios(200, 11)  # rows where the speed commanded and each hold's length change the pick
    scen = [pool[4], pool[15], pool[39], pool[44], *close, *head_on]
    vec = EnroutePairVec(6, cfg, scenarios=scen, auto_reset=False, sequential=True)
    vec.reset(0)
    vec.step(np.tile([0.0, 1.0, -1.0], (6, 2, 1)))  # on track, slowest
    core = vec.core
    assert core.los_prev[:, 0, 1].tolist() == [False] * 4 + [True, False]
    got = vec.search_tracks()
    offsets = sorted(SEARCH_OFFSETS_DEG, key=abs)
    n_sub = core.config.n_substeps
    picks, mirror_ties = [], 0
    for b in range(6):
        s0 = core.state.select(np.array([b]))
        direct = geo.bearing(s0.lat[0, :2], s0.lon[0, :2], vec.exit_lat[b], vec.exit_lon[b])
        gs0 = core.gs0[b, :2]
        best, keys = None, {}
        for h, hold in enumerate(sorted(SEARCH_HOLDS)):
            for k, (o1, o2) in enumerate(itertools.product(offsets, offsets)):
                trk = np.full(s0.shape, np.nan)
                gs = np.full(s0.shape, np.nan)
                trk[0, :2] = direct + np.radians([o1, o2])
                gs[0, :2] = gs0
                prev = (core.los_prev[[b]].copy(), core.nmac_prev[[b]].copy())
                adv, s = core.simulate(s0, Commands(trk=trk, gs=gs), hold * n_sub, prev)
                left = flyout_conflicts(
                    s,
                    vec.exit_lat[[b]],
                    vec.exit_lon[[b]],
                    gs0[None],
                    cfg.minima,
                    core.config.limits,
                    cfg.decision_s,
                    cfg.flyout_max_s,
                )
                key = (float(adv.los_pairs[0]), bool(left[0]), (abs(o1) + abs(o2)) * hold, h, k)
                keys[h, o1, o2] = key[:4]
                if best is None or key < best[0]:
                    best = (key, trk[0, :2])
        picks.append(best[0])
        _, _, _, h, k = best[0]
        o1, o2 = list(itertools.product(offsets, offsets))[k]
        mirror_ties += (o1, o2) != (0.0, 0.0) and keys[h, -o1, -o2] == best[0][:4]
        assert np.allclose(np.mod(got[b] - best[1] + math.pi, 2 * math.pi) - math.pi, 0.0, atol=1e-9), (b, best[0])
    # the rows exercise the rule: some turn, some tie-break between mirrored turns decides
    assert any(p[2] > 0 for p in picks) and mirror_ties, picks


def _haversine_m(lat1, lon1, lat2, lon2):
    """Great-circle distance on the test's own sphere, from degrees (no skysep helper)."""
    p1, p2, dl = np.radians(lat1), np.radians(lat2), np.radians(lon2 - lon1)
    h = np.sin((p2 - p1) / 2) ** 2 + np.cos(p1) * np.cos(p2) * np.sin(dl / 2) ** 2
    return 2 * R_EARTH * np.arcsin(np.sqrt(h))


def test_enroute_a_pair_that_never_meets_ends_solved_at_once_and_reset_says_who_is_clear():
    """A pair 180 NM apart flying on ends after its first decision, terminated and solved (clear
    now, and its fly-out, already on the route, stays clear), with nothing to pay and a float32
    reward; a head-on pair 20 NM apart is not clear at reset and not terminated."""
    lat_h, lon_h = geo.destination(np.radians(50.0), np.radians(5.0), math.radians(90.0), 20 * NM)
    far = _enroute_scenario(("A", 50.0, 5.0, 90.0), ("B", 53.0, 5.0, 90.0))
    head_on = _enroute_scenario(("A", 50.0, 5.0, 90.0), ("B", math.degrees(lat_h), math.degrees(lon_h), 270.0))
    vec = EnroutePairVec(2, EnroutePairConfig(), scenarios=[*far, *head_on], auto_reset=False, sequential=True)
    _, info0 = vec.reset(0)
    assert info0["clear"].tolist() == [True, False]
    keep = np.broadcast_to([0.0, 1.0, EnroutePairConfig().a2_nominal], (2, 2, 3))
    _, rew, term, trunc, info = vec.step(keep)
    assert term.tolist() == [True, False] and trunc.tolist() == [False, False]
    assert info["solved"].tolist() == [True, False] and info["decisions"].tolist() == [1, 1]
    assert rew.dtype == np.float32 and rew[0] == pytest.approx([0.0, 0.0], abs=1e-9) and (rew[1] < 0).all()
    assert info["extra_track_m"][0] == pytest.approx([0.0, 0.0], abs=1.0)  # on the route: no extra track


def test_enroute_step_info_by_hand():
    """What a step reports, against the state it leaves: the decision count, the speed change
    (gs / gs0 - 1), the heading deviation from the route's course, the extra track (path flown
    plus the distance left to the exit point, minus the route's length) and, head-on at one level,
    the NMAC each agent has once, after its LoS."""
    lat_h, lon_h = geo.destination(np.radians(50.0), np.radians(5.0), math.radians(90.0), 20 * NM)
    head_on = _enroute_scenario(("A", 50.0, 5.0, 90.0), ("B", math.degrees(lat_h), math.degrees(lon_h), 270.0))
    far = _enroute_scenario(("A", 50.0, 5.0, 90.0), ("B", 53.0, 5.0, 90.0))
    cfg = EnroutePairConfig()
    vec = EnroutePairVec(2, cfg, scenarios=[*far, *head_on], auto_reset=False, sequential=True)
    vec.reset(0)
    s0 = vec.core.state
    gs0 = s0.gs[:, :2].copy()
    exit_lat, exit_lon = np.degrees(vec.exit_lat), np.degrees(vec.exit_lon)
    t = math.radians(30.0)
    a = np.tile([0.0, 1.0, cfg.a2_nominal], (2, 2, 1))  # flying on, but
    a[0, 0] = [math.sin(t), math.cos(t), 1.0]  # A of the far pair: 30 deg right, fastest
    path = np.zeros((2, 2))
    prev = np.degrees(s0.lat[:, :2]), np.degrees(s0.lon[:, :2])
    nmac_steps, los_first = [], None
    for k in range(1, 9):
        _, _, _, _, info = vec.step(a)
        a[0, 0, :2] = [0.0, 1.0]  # then holds that track, fastest
        s = vec.core.state
        lat, lon = np.degrees(s.lat[:, :2]), np.degrees(s.lon[:, :2])
        path += _haversine_m(prev[0], prev[1], lat, lon)
        prev = lat, lon
        assert info["decisions"].tolist() == [k, k]
        assert info["speed_change"] == pytest.approx(s.gs[:, :2] / gs0 - 1.0, abs=1e-12)
        want = path + _haversine_m(lat, lon, exit_lat, exit_lon) - gs0 * cfg.horizon_s
        assert info["extra_track_m"] == pytest.approx(want, abs=0.5)
        # the route's course where the nominal flight is now: the great circle east from the start
        p1, d = np.radians([50.0, 53.0]), gs0[0] * k * cfg.decision_s / R_EARTH  # row 0: A and B, both east
        p2 = np.arcsin(np.sin(p1) * np.cos(d) + np.cos(p1) * np.sin(d) * math.cos(math.pi / 2))
        dl = np.arctan2(np.sin(d) * np.cos(p1), np.cos(d) - np.sin(p1) * np.sin(p2))
        back = np.arctan2(np.sin(-dl) * np.cos(p1), np.cos(p2) * np.sin(p1) - np.sin(p2) * np.cos(p1) * np.cos(dl))
        course = back + math.pi
        dev = np.degrees(np.abs(np.mod(s.trk[0, :2] - course + math.pi, 2 * math.pi) - math.pi))
        assert info["heading_dev_deg"][0] == pytest.approx(dev, abs=1e-6)
        if info["los_events"][1].sum() and los_first is None:
            los_first = k
        if info["nmac_events"][1].any():
            nmac_steps.append((k, info["nmac_events"][1].tolist()))
        assert info["nmac_events"][0].tolist() == [0, 0]
    assert info["speed_change"][0, 0] > 0.02 and info["extra_track_m"][0, 0] > 1000.0
    assert info["heading_dev_deg"][0, 0] > 10.0 and info["heading_dev_deg"][0, 1] < 0.01
    assert los_first is not None and len(nmac_steps) == 1 and nmac_steps[0][1] == [1, 1]
    assert nmac_steps[0][0] >= los_first


def test_enroute_interdependency_strength_by_hand():
    """Each agent's strength is the sum of the report's edge weights (0.5 (w_h + w_v), an edge only
    where both ramps are positive) with every other active aircraft: here B 20 NM east level, S
    10 NM north 2,000 ft above, an inactive T on top of A, and far traffic with no edge."""
    lat_b, lon_b = geo.destination(np.radians(50.0), np.radians(5.0), math.radians(90.0), 20 * NM)
    lat_s, lon_s = geo.destination(np.radians(50.0), np.radians(5.0), 0.0, 10 * NM)
    st = TrafficState.from_aviation(
        ["A", "B", "S", "T", "F"],
        [50.0, math.degrees(lat_b), math.degrees(lat_s), 50.0, 54.0],
        [5.0, math.degrees(lon_b), math.degrees(lon_s), 5.0, 5.0],
        [35000.0, 35000.0, 37000.0, 35000.0, 35000.0],
        450.0,
        [90.0, 90.0, 90.0, 90.0, 90.0],
        0.0,
        "A320",
    )
    from dataclasses import replace

    st = replace(st, active=np.array([True, True, True, False, True]))
    vec = EnroutePairVec(
        1, EnroutePairConfig(), scenarios=[Scenario(id="w", state=st, generator="enroute-algorithm1")], auto_reset=False
    )
    vec.reset(0)
    _, _, _, _, info = vec.step(np.broadcast_to([0.0, 1.0, EnroutePairConfig().a2_nominal], (1, 2, 3)))
    s = vec.core.state
    lat, lon, alt = np.degrees(s.lat[0]), np.degrees(s.lon[0]), s.alt[0] / 0.3048

    def w(i, j):  # the report's ramps: 1 up to the minimum (5 NM, 1,000 ft), 0 from 30 NM, 3,000 ft
        dh = _haversine_m(lat[i], lon[i], lat[j], lon[j]) / 1852.0
        dv = abs(alt[i] - alt[j])
        wh, wv = np.clip((30.0 - dh) / 25.0, 0, 1), np.clip((3000.0 - dv) / 2000.0, 0, 1)
        return 0.5 * (wh + wv) if wh > 0 and wv > 0 else 0.0

    want = [w(0, 1) + w(0, 2), w(1, 0) + w(1, 2)]
    assert want[0] == pytest.approx(0.7 + 0.65, abs=0.01)  # the geometry is what the docstring says
    assert info["strength"][0] == pytest.approx(want, abs=1e-6)


def _wrap(x):
    return (x + math.pi) % (2 * math.pi) - math.pi


def _vo_brute(s, k, speed, pref, offsets, with_pref, reciprocal, r, h, horizon_s):
    """Velocity-obstacle tracks by brute force, written apart from the envs and from
    ``conflicts.resolution``, for observers ``0..k-1`` of the (B, N) state ``s``: observer i tries
    its track now + each of ``offsets`` [rad] (and, ``with_pref``, ``pref`` clipped into their
    span) at ``speed``; intruders are the active aircraft within ``h`` vertically at some time of
    the horizon (exactly ``h`` apart never); a candidate is blocked by one whose relative motion,
    straight, comes within ``r`` in the horizon (inside now: while closing), a ``reciprocal(j)``
    one taking half (own velocity 2v - v_now). Pick: the unblocked candidate nearest ``pref``, a
    right turn first within 1e-6 rad; all blocked, 10 rad on and 1e3 rad per radius of the deepest
    penetration at the closest point (less penetration first, then the nearest)."""
    lat, lon, alt = s.lat, s.lon, s.alt
    vx, vy = s.gs * np.sin(s.trk), s.gs * np.cos(s.trk)
    out = np.zeros((s.shape[0], k))
    for b in range(s.shape[0]):
        for i in range(k):
            cands = [s.trk[b, i] + o for o in offsets]
            if with_pref:
                cands.append(s.trk[b, i] + min(max(_wrap(pref[b, i] - s.trk[b, i]), min(offsets)), max(offsets)))
            scored = []
            for c in cands:
                v = speed[b, i] * np.array([math.sin(c), math.cos(c)])
                blocked, worst = False, 0.0
                for j in range(s.shape[1]):
                    if j == i or not s.active[b, j]:
                        continue
                    z0 = alt[b, j] - alt[b, i]
                    z1 = z0 + (s.vs[b, j] - s.vs[b, i]) * horizon_s
                    if (0.0 if z0 * z1 < 0 else min(abs(z0), abs(z1))) >= h - 1e-6:
                        continue
                    mlat = 0.5 * (lat[b, i] + lat[b, j])
                    p = np.array(
                        [R_EARTH * _wrap(lon[b, j] - lon[b, i]) * math.cos(mlat), R_EARTH * (lat[b, j] - lat[b, i])]
                    )
                    own = 2 * v - np.array([vx[b, i], vy[b, i]]) if reciprocal(j) else v
                    u = np.array([vx[b, j], vy[b, j]]) - own
                    tc = min(max(-(p @ u) / max(u @ u, 1e-12), 0.0), horizon_s)
                    d = math.sqrt((p + u * tc) @ (p + u * tc))
                    blocked |= (p @ u < 0) if p @ p < r * r else d < r
                    worst = max(worst, r - d)
                key = abs(_wrap(c - pref[b, i])) + 1e-6 * (_wrap(c - s.trk[b, i]) < 0)
                scored.append((key + (10.0 + 1e3 * max(worst, 0.0) / r if blocked else 0.0), c))
            out[b, i] = min(scored)[1]
    return out


def _vo_oracle(vec, horizon_s, factor, step_deg):
    """The en-route ``vo`` tracks: :func:`_vo_brute` for both agents at nominal speed, every
    ``step_deg`` within the turn limit and the exit bearing preferred, the other agent reciprocal."""
    cfg, s = vec.config, vec.core.state
    pref = geo.bearing(s.lat[:, :2], s.lon[:, :2], vec.exit_lat, vec.exit_lon)
    m = int(cfg.max_turn_deg // step_deg)
    offsets = [math.radians(step_deg * q) for q in range(-m, m + 1)]
    r, h = factor * cfg.rpz_nm * 1852.0, cfg.hpz_ft * 0.3048
    return _vo_brute(s, 2, vec.core.gs0, pref, offsets, True, lambda j: j < 2, r, h, horizon_s)


def test_enroute_vo_tracks_against_a_brute_force_velocity_obstacle():
    """The env's ``vo`` tracks equal the brute force for generated conflicts with surrounding
    traffic and for a pair whose third aircraft climbs into A's level (A descending): an intruder
    only through the vertical rates' difference."""
    from skysep.envs.enroute_pair import VO_FACTOR, VO_HORIZON_S, VO_STEP_DEG, generated_scenarios

    def pair(*aircraft):
        parts = [
            TrafficState.from_aviation([i], [la], [lo], [ft], [450.0], [t], fpm, "A320")
            for i, la, lo, ft, t, fpm in aircraft
        ]
        return Scenario(id=aircraft[-1][0], state=TrafficState.concat(parts), generator="enroute-algorithm1")

    def at(brg, nm):
        la, lo = geo.destination(np.radians(50.0), np.radians(5.0), math.radians(brg), nm * NM)
        return math.degrees(la), math.degrees(lo)

    # S climbs from FL150 head-on to A, who descends at FL350: within 1,000 ft 22 min on (900 ft/min
    # between them), never at the 300 ft/min of the rates' sum; L, level and converging with A, is
    # surrounding traffic that does not manoeuvre (not reciprocal); B and F far away
    climbing = pair(
        ("A", 50.0, 5.0, 35000.0, 90.0, -300.0),
        ("B", 52.0, 5.0, 35000.0, 90.0, 0.0),
        ("S", *at(90, 100), 15000.0, 270.0, 600.0),
    )
    level = pair(
        ("A", 50.0, 5.0, 35000.0, 90.0, 0.0),
        ("B", 52.0, 5.0, 35000.0, 90.0, 0.0),
        ("L", *at(92, 60), 35000.0, 275.0, 0.0),
    )
    far = pair(("A", 50.0, 5.0, 35000.0, 90.0, 0.0), ("F", 53.0, 5.0, 35000.0, 90.0, 0.0))
    cfg = EnroutePairConfig()
    scen = [*generated_scenarios(5, 7), climbing, level, far]
    vec = EnroutePairVec(8, cfg, scenarios=scen, auto_reset=False, sequential=True)
    vec.reset(0)
    left = np.tile([0.0, 1.0, cfg.a2_nominal], (8, 2, 1))
    left[7, 0, :2] = [-1.0, 0.0]  # the far pair's A: hard left for 3 decisions, beyond the turn limit off its exit
    for _ in range(3):
        vec.step(left)
    off = np.degrees(
        np.mod(
            geo.bearing(vec.core.state.lat[7, 0], vec.core.state.lon[7, 0], vec.exit_lat[7, 0], vec.exit_lon[7, 0])
            - vec.core.state.trk[7, 0]
            + math.pi,
            2 * math.pi,
        )
        - math.pi
    )
    assert off > 50.0
    for k in range(3):
        want = _vo_oracle(vec, VO_HORIZON_S, VO_FACTOR, VO_STEP_DEG)
        got = vec.vo_tracks()
        assert np.allclose(np.mod(got - want + math.pi, 2 * math.pi) - math.pi, 0.0, atol=1e-9), (k, got, want)
        if k == 0:  # the far pair's A turns back by the limit itself: nothing in the way
            assert np.degrees(got[7, 0] - vec.core.state.trk[7, 0]) == pytest.approx(cfg.max_turn_deg)
            assert (
                np.degrees(np.abs(np.mod(got[5, 0] - vec.core.state.trk[5, 0] + math.pi, 2 * math.pi) - math.pi)) > 1.0
            )
        vec.step(vec.actions_from_velocity(got, vec.core.gs0[:, :2]))


def _mvp_by_hand(s, rpz_m):
    """Eby's MVP (BlueSky's resolver) for the two aircraft of row 0 of ``s``, written out on the
    row's flat plane (origin: the first aircraft): each velocity moved by half the intrusion
    (1.05 ``rpz_m`` minus the miss) over the time to the closest point (at least 1 s), along the
    miss vector and away from the other. Returns (new velocities (2, 2) east/north [m/s], tcpa [s],
    miss [m])."""
    lat, lon, gs, trk = s.lat[0], s.lon[0], s.gs[0], s.trk[0]
    x = R_EARTH * _wrap(lon - lon[0]) * math.cos(lat[0])
    y = R_EARTH * (lat - lat[0])
    v = np.stack([gs * np.sin(trk), gs * np.cos(trk)], axis=1)
    d, u = np.array([x[1] - x[0], y[1] - y[0]]), v[1] - v[0]
    tcpa = -(d @ u) / (u @ u)
    m = d + u * tcpa
    miss = math.hypot(*m)
    k = 0.5 * (1.05 * rpz_m - miss) / max(tcpa, 1.0)
    return np.stack([v[0] - k * m / miss, v[1] + k * m / miss]), tcpa, miss


def test_enroute_mvp_actions_by_hand():
    """The ``mvp`` baseline for a pair closing at 60/240 deg with a 1 NM miss: each aircraft's
    velocity moved by half the intrusion (1.05 x 5 NM minus the miss) over the time to the closest
    point, along the miss vector and away from the other, as a track and speed (Eby's MVP, BlueSky's
    resolver), written out here on the row's own flat plane."""
    lat_b, lon_b = geo.destination(np.radians(50.0), np.radians(5.0), math.radians(60.0), 40 * NM)
    lat_b, lon_b = geo.destination(lat_b, lon_b, math.radians(330.0), 1 * NM)
    scen = _enroute_scenario(("A", 50.0, 5.0, 60.0), ("B", math.degrees(lat_b), math.degrees(lon_b), 240.0))
    vec = EnroutePairVec(1, EnroutePairConfig(), scenarios=scen, auto_reset=False)
    vec.reset(0)
    new, tcpa, miss = _mvp_by_hand(vec.core.state, 5 * NM)
    assert 0.5 * NM < miss < 1.5 * NM and tcpa > 60.0
    want = vec.actions_from_velocity(np.arctan2(new[:, 0], new[:, 1])[None], np.hypot(new[:, 0], new[:, 1])[None])
    assert vec.baseline_actions("mvp") == pytest.approx(want, abs=1e-9)


def test_an_induced_conflict_counts_only_inside_its_open_horizon():
    """A conflict whose LoS would start exactly ``new_conflict_horizon_s`` ahead is not induced
    (the horizon is open: t_in < horizon), one a float later inside it is -- set from the t_in that
    the env's own prediction gives for A's right turn towards S."""
    lat_s, lon_s = geo.destination(np.radians(50.0), np.radians(5.0), math.radians(135.0), 25 * NM)
    scen = _enroute_scenario(
        ("A", 50.0, 5.0, 90.0), ("B", 52.0, 5.0, 90.0), ("S", math.degrees(lat_s), math.degrees(lon_s), 315.0)
    )
    right = np.array([[[math.sin(math.radians(45)), math.cos(math.radians(45)), 0.0], [0.0, 1.0, 0.0]]])
    vec = EnroutePairVec(1, EnroutePairConfig(), scenarios=scen, auto_reset=False)
    vec.reset(0)
    vec.step(right)  # the second right turn meets S
    c = vec.core.predict(vec.core.state, vec.decode(right)).conflicts
    [t_in] = c.t_in[(c.i == 0) & (c.j == 2)]
    assert 20.0 < t_in < 300.0
    for horizon, want in ((t_in, 0.0), (np.nextafter(t_in, np.inf), 1.0), (np.nextafter(t_in, 0.0), 0.0)):
        other = EnroutePairVec(
            1, EnroutePairConfig(new_conflict_horizon_s=float(horizon)), scenarios=scen, auto_reset=False
        )
        other.reset(0)
        other.step(right)
        assert other.predicted_induced(right)[0][0, 0] == want, horizon
        assert other.step(right)[4]["new_conflicts"][0, 0] == want, horizon


def test_uav_vo_tracks_against_a_brute_force_velocity_obstacle():
    """The UAV ``vo`` tracks equal :func:`_vo_brute`: every UAV tries left, straight and right at
    its speed now, its reference track preferred, every other UAV within the vertical minimum a
    reciprocal intruder -- on generated compound conflicts at 2 to 4 UAVs, decision by decision."""
    from skysep.envs.uav_compound import VO_FACTOR, VO_HORIZON_S

    for agents, seed in ((2, 1), (3, 2), (4, 3)):
        cfg = UavCompoundConfig(agents=agents)
        vec = UavCompoundVec(6, cfg, scenarios=generate_uav(6, UavConfig(agents=agents), seed=seed), auto_reset=False)
        vec.reset(0)
        turn = math.radians(cfg.turn_deg)
        m = cfg.minima
        for k in range(4):
            s = vec.core.state
            want = _vo_brute(
                s, agents, s.gs, vec.core.trk0, (-turn, 0.0, turn), False, lambda j: True,
                VO_FACTOR * m.horizontal_m, m.vertical_m, VO_HORIZON_S,
            )  # fmt: skip
            got = vec.vo_tracks()
            assert np.allclose(_wrap(got - want), 0.0, atol=1e-9), (agents, k)
            vec.step(vec.baseline_actions("vo"))
    # head-on 600 m apart and 200 ft apart, one descending and one climbing at 100 ft/min: within
    # 100 ft inside the 120 s horizon only through the rates' difference -- intruders, so both turn
    lat = np.degrees(np.array([0.0, 0.0]) / R_EARTH)
    lon = np.degrees(np.array([0.0, 600.0]) / R_EARTH)
    st = TrafficState.from_aviation(["V1", "V2"], lat, lon, [400.0, 200.0], 10.0, [90.0, 270.0], [-100.0, 100.0])
    cfg = UavCompoundConfig(agents=2)
    vec = UavCompoundVec(1, cfg, scenarios=[_scenario("vertical", st)], auto_reset=False)
    vec.reset(0)
    s, turn = vec.core.state, math.radians(cfg.turn_deg)
    want = _vo_brute(
        s, 2, s.gs, vec.core.trk0, (-turn, 0.0, turn), False, lambda j: True,
        VO_FACTOR * cfg.minima.horizontal_m, cfg.minima.vertical_m, VO_HORIZON_S,
    )  # fmt: skip
    got = vec.vo_tracks()
    assert np.allclose(_wrap(got - want), 0.0, atol=1e-9) and (np.abs(_wrap(got - s.trk)) > 0.1).all()


def _uav_search_brute(vec, horizon, max_joint):
    """The UAV search's pick, every joint macro-action flown here one at a time on a copy of the
    row: ``horizon`` decisions turning by ``turn_deg`` every decision (left, straight, right), then
    the fly-out to the reference tracks, LoS carried in; fewest LoS pair events, then LoS seconds,
    then turning UAVs, ties to the candidate listed first (all straight first, then each UAV's
    straight / left / right with the first UAV outermost; beyond ``max_joint`` only straight, each
    UAV's two turns alone, all left, all right)."""
    import itertools

    from skysep.traffic.kinematics import Commands

    cfg, core, n = vec.config, vec.core, vec.n_agents
    if 3**n <= max_joint:
        cands = list(itertools.product((1, 0, 2), repeat=n))
    else:
        cands = [(1,) * n, *[tuple(m if q == k else 1 for q in range(n)) for k in range(n) for m in (0, 2)]]
        cands += [(0,) * n, (2,) * n]
    sub = cfg.decision_s / core.config.substep_s
    picks = []
    for b in range(vec.num_envs):
        best = None
        for order, macro in enumerate(cands):
            s = core.state.select(np.array([b]))
            prev = (core.los_prev[[b]].copy(), core.nmac_prev[[b]].copy())
            los = los_s = 0.0
            turn = (np.array(macro) - 1) * math.radians(cfg.turn_deg)
            for _ in range(horizon):
                adv, s = core.simulate(s, Commands(trk=s.trk + turn), sub, prev)
                los, los_s = los + adv.los_pairs[0], los_s + adv.los_s.sum()
            if cfg.flyout_s > 0:
                adv, _ = core.simulate(s, Commands(trk=core.trk0[[b]]), cfg.flyout_s / core.config.substep_s, prev)
                los, los_s = los + adv.los_pairs[0], los_s + adv.los_s.sum()
            key = (los, los_s, sum(q != 1 for q in macro), order)
            if best is None or key < best[0]:
                best = (key, macro)
        picks.append(best[1])
    return np.array(picks)


def test_uav_search_picks_the_best_joint_macro_action_by_brute_force():
    """The UAV search against every joint macro-action flown apart (no batching or tiling), on
    generated compound conflicts, over a few decisions of an episode, with every candidate (up to
    the cap itself) and with the capped candidate set."""
    from skysep.envs.uav_compound import SEARCH_HORIZON

    # rows of 40 generated sets where the candidates' order (2 UAVs), the capped set's candidates
    # (3 UAVs at 8), the LoS carried in and the cap's edge (3^3 = 27: every candidate) change the pick
    cases = (
        (2, 4, 243, [0, 1, 2], 120.0),
        (3, 6, 8, [2, 8], 120.0),
        (3, 6, 27, [0, 1], 120.0),
        (2, 4, 243, [0, 1], 1.0),
        (3, 6, 243, [26, 36], 120.0),  # LoS seconds decide, in the holds and in the fly-out
    )
    for agents, seed, max_joint, rows, flyout_s in cases:  # the last: a fly-out of one sub-step
        cfg = UavCompoundConfig(agents=agents, flyout_s=flyout_s)
        pool = generate_uav(40, UavConfig(agents=agents), seed=seed)
        vec = UavCompoundVec(len(rows), cfg, scenarios=[pool[i] for i in rows], auto_reset=False, sequential=True)
        vec.reset(0)
        turned = 0
        for _ in range(2):
            want = _uav_search_brute(vec, SEARCH_HORIZON, max_joint)
            got = vec.search_actions(max_joint=max_joint)
            assert got.tolist() == want.tolist(), (agents, max_joint)
            turned += int((got != 1).sum())
            vec.step(got)
        assert turned > 0  # the conflicts make the search turn


def test_uav_step_info_by_hand():
    """What a UAV step reports, against the state it leaves: the decision count, each UAV's heading
    deviation from its reference track (0 for a padded slot, whose reward terms are all 0 too),
    float32 rewards, and for an exact head-on the NMAC each UAV has once, not before its LoS."""
    head_on = _scenario("head-on", _uav(["H1", "H2"], [0, 0], [0, 400], [90, 270], kt=15.0))
    trio = _scenario("trio", _uav(["T1", "T2", "T3"], [0, 0, 3000], [0, 3000, 0], [0, 90, 180], lat0=30.0))
    cfg = UavCompoundConfig(agents=3)
    vec = UavCompoundVec(2, cfg, scenarios=[head_on, trio], auto_reset=False, sequential=True)
    vec.reset(0)
    trk0 = vec.core.trk0.copy()
    actions = np.array([[1, 1, 1], [2, 0, 1]])  # the head-on flies on; the trio: right, left, on
    nmac, los_first = [], None
    los_s, nmac_sum = np.zeros((2, 3)), np.zeros((2, 3))
    for k in range(1, 10):  # on past the NMAC: the episode totals keep it
        _, rew, term, trunc, info = vec.step(actions)
        s = vec.core.state
        assert rew.dtype == np.float32 and info["decisions"].tolist() == [k, k]
        los_s, nmac_sum = los_s + info["los_s"], nmac_sum + info["nmac_events"]
        assert np.array_equal(info["episode_los_s"], los_s) and np.array_equal(info["episode_nmac"], nmac_sum)
        c = vec.core.detect()  # the conflicts each UAV is in, from a detection of the state left
        count = np.zeros((2, 3))
        np.add.at(count, (c.batch, c.i), 1.0)
        np.add.at(count, (c.batch, c.j), 1.0)
        assert np.array_equal(info["n_conflicts"], count)
        dev = np.degrees(np.abs(_wrap(s.trk - trk0)))
        assert info["heading_dev_deg"][1] == pytest.approx(dev[1], abs=1e-9)
        assert info["heading_dev_deg"][0, :2] == pytest.approx(dev[0, :2], abs=1e-9)
        assert info["heading_dev_deg"][0, 2] == 0.0 and rew[0, 2] == 0.0
        assert all(t[0, 2] == 0.0 for t in info["reward_terms"].values())
        if los_first is None and info["los_events"][0].sum():
            los_first = k
        if info["nmac_events"][0].any():
            nmac.append((k, info["nmac_events"][0].tolist()))
        if term[0] or trunc[0]:
            break
    assert info["heading_dev_deg"][1, 0] > 10.0 and info["heading_dev_deg"][1, 1] > 10.0
    assert los_first is not None and len(nmac) == 1 and nmac[0][1] == [1, 1, 0] and nmac[0][0] >= los_first
    assert k > nmac[0][0] and info["episode_nmac"][0].tolist() == [1, 1, 0]
    # cut off as the LoS begins, and as the NMAC does: the last step keeps its own events (the
    # fly-out adds what it meets on top, nothing here: both are under way)
    for cut, key in ((los_first, "los"), (nmac[0][0], "nmac")):
        cut_vec = UavCompoundVec(
            1, UavCompoundConfig(agents=2, max_decisions=cut), scenarios=[head_on], auto_reset=False
        )
        cut_vec.reset(0)
        for _ in range(cut):
            _, _, term, trunc, info = cut_vec.step(np.array([[1, 1]]))
        assert trunc[0] and info[f"{key}_events"][0].tolist() == [1, 1] and info[f"{key}_pair_events"][0] == 1
        assert info[f"episode_{key}"][0].tolist() == [1, 1], key


def test_uav_mvp_actions_by_hand():
    """The UAV ``mvp`` baseline: each UAV's velocity moved by half the intrusion (1.05 x the
    horizontal minimum minus the miss) over the time to the closest point, along the miss vector
    and away from the other (written out here on the row's flat plane), then the discrete turn
    nearest that track (2 deg dead band) -- for a pair crossing at 60 deg, one heading 030 (where
    a velocity component off by a factor would turn it the other way)."""
    north, east = [0.0, -150.0], [0.0, 150.0]
    scen = _scenario("cross", _uav(["M1", "M2"], north, east, [30.0, 330.0], kt=20.0, lat0=40.0))
    cfg = UavCompoundConfig(agents=2)
    vec = UavCompoundVec(1, cfg, scenarios=[scen], auto_reset=False)
    vec.reset(0)
    new, tcpa, miss = _mvp_by_hand(vec.core.state, cfg.minima.horizontal_m)
    assert tcpa > 1.0 and miss < cfg.minima.horizontal_m
    turn = np.degrees(_wrap(np.arctan2(new[:, 0], new[:, 1]) - vec.core.state.trk[0]))
    want = np.where(turn > 2.0, 2, np.where(turn < -2.0, 0, 1))
    assert vec.baseline_actions("mvp")[0].tolist() == want.tolist()
    assert turn.tolist() == pytest.approx([-7.5, -13.5], abs=0.1)  # both left, by more than the dead band


def test_a_truncated_enroute_flyout_heads_on_along_the_route():
    """Cut off after two decisions, a head-on pair 150 NM apart (10 min to meet) has not met: its
    fly-out heads for the route's point a time limit on -- ahead, straight on -- and the settled
    traffic's conflict is a LoS to come, counted once for the pair and each agent. A fly-out aimed
    anywhere behind (the exit point of a shorter limit, the start) would turn round and miss it."""
    lat_h, lon_h = geo.destination(np.radians(50.0), np.radians(5.0), math.radians(90.0), 150 * NM)
    scen = _enroute_scenario(("A", 50.0, 5.0, 90.0), ("B", math.degrees(lat_h), math.degrees(lon_h), 270.0))
    cfg = EnroutePairConfig(max_decisions=2)
    vec = EnroutePairVec(1, cfg, scenarios=scen, auto_reset=False)
    vec.reset(0)
    keep = np.broadcast_to([0.0, 1.0, cfg.a2_nominal], (1, 2, 3))
    _, _, term, trunc, info = vec.step(keep)
    assert not term[0] and not trunc[0] and info["los_pair_events"][0] == 0
    _, _, term, trunc, info = vec.step(keep)
    assert trunc[0] and not term[0]
    assert info["episode_los_pairs"][0] == 1 and info["episode_los"][0].tolist() == [1, 1]
    assert info["min_dist_m"][0].min() > 100 * NM  # nothing met within the episode itself


def test_the_enroute_flyout_judges_with_the_configured_minima():
    """A overtakes B, 7 NM north of its route, within the look-ahead. Under 8 NM minima, once A has
    turned away far enough to be clear, flying back to the route meets B again: not terminated.
    Under the default 5 NM the same pair is clear at once and ends there."""
    lat_b, lon_b = geo.destination(np.radians(50.0), np.radians(5.0), math.radians(90.0), 10 * NM)
    lat_b, lon_b = geo.destination(lat_b, lon_b, 0.0, 7 * NM)
    parts = [
        TrafficState.from_aviation(["A"], [50.0], [5.0], [35000.0], [450.0], [90.0], 0.0, "A320"),
        TrafficState.from_aviation(
            ["B"], [math.degrees(lat_b)], [math.degrees(lon_b)], [35000.0], [420.0], [90.0], 0.0, "A320"
        ),
    ]
    scen = [Scenario(id="overtake", state=TrafficState.concat(parts), generator="enroute-algorithm1")]
    keep = np.broadcast_to([0.0, 1.0, EnroutePairConfig().a2_nominal], (1, 2, 3))
    five = EnroutePairVec(1, EnroutePairConfig(), scenarios=scen, auto_reset=False)
    five.reset(0)
    assert five.step(keep)[2][0]  # 7 NM abeam is clear of 5 NM: terminated at once
    vec = EnroutePairVec(1, EnroutePairConfig(rpz_nm=8.0), scenarios=scen, auto_reset=False)
    _, info = vec.reset(0)
    assert not info["clear"][0]
    right = np.array([[[math.sin(math.radians(45)), math.cos(math.radians(45)), 0.0], [0.0, 1.0, 0.0]]])
    for _ in range(6):
        _, _, term, trunc, info = vec.step(right)
        if info["clear"][0]:
            break
    assert info["clear"][0] and not term[0] and not trunc[0]


def test_uav_baseline_actions():
    """The UAV rule baselines: none, the constant turns, the seeded random draw over every action
    (0 included), the search's turns -- each with "keep speed" added under speed actions -- and
    an unknown name in one line."""
    scen = generate_uav(2, UavConfig(agents=3), seed=1)
    for speed in (False, True):
        cfg = UavCompoundConfig(agents=3, speed_actions=speed)
        vec = UavCompoundVec(2, cfg, scenarios=scen, auto_reset=False, sequential=True)
        vec.reset(0)
        keep = 3 if speed else 0
        for name, turn in (("none", 1), ("turn-right", 2), ("turn-left", 0)):
            a = vec.baseline_actions(name)
            assert a.dtype == np.int64 and a.tolist() == [[turn + keep] * 3] * 2, (name, speed)
        r = vec.baseline_actions("random", np.random.default_rng(5))
        assert np.array_equal(r, np.random.default_rng(5).integers(0, cfg.n_actions, (2, 3)))
        many = np.concatenate([vec.baseline_actions("random", np.random.default_rng(k)) for k in range(30)])
        assert set(many.ravel().tolist()) == set(range(cfg.n_actions))
        assert np.array_equal(vec.baseline_actions("search"), vec.search_actions() + keep)
        with pytest.raises(ValueError) as e:
            vec.baseline_actions("Turn-Right")
        assert (
            str(e.value)
            == "unknown baseline 'Turn-Right'; expected none, random, mvp, turn-right, turn-left, vo or search"
        )


def test_the_discrete_turn_keeps_a_track_exactly_at_the_dead_band():
    """A wanted track exactly ``deadband_deg`` off (90 deg from north, exact in floats) keeps the
    track; beyond it, the turn towards it."""
    scen = _scenario("north", _uav(["N1", "N2"], [0, 0], [0, 400], [0.0, 0.0]))
    vec = UavCompoundVec(1, UavCompoundConfig(agents=2), scenarios=[scen], auto_reset=False)
    vec.reset(0)
    assert vec.core.state.trk[0].tolist() == [0.0, 0.0]
    edge = np.array([[math.pi / 2, -math.pi / 2]])
    assert vec.actions_from_track(edge, deadband_deg=90.0).tolist() == [[1, 1]]
    assert vec.actions_from_track(edge, deadband_deg=np.nextafter(90.0, 0.0)).tolist() == [[2, 0]]


def test_a_uav_episode_cut_off_in_conflict_is_truncated_even_when_its_flyout_is_clean():
    """Two UAVs 320 m abeam turning towards each other: at the decision limit they are in conflict
    (no clear streak), so the episode is truncated -- not terminated, although flying back to their
    reference tracks keeps them apart (no LoS)."""
    scen = _scenario("abeam", _uav(["P1", "P2"], [0, 0], [0, 320], [0, 0], kt=10.0))
    vec = UavCompoundVec(1, UavCompoundConfig(agents=2, max_decisions=3), scenarios=[scen], auto_reset=False)
    vec.reset(0)
    for _ in range(3):
        _, _, term, trunc, info = vec.step(np.array([[2, 0]]))
    assert not info["clear"][0] and trunc[0] and not term[0]
    assert info["episode_los"][0].tolist() == [0.0, 0.0]


def test_a_uav_row_that_resets_itself_reports_its_final_adjacency():
    """At an episode's end an auto-reset row reports the finished episode's last adjacency (as a
    B = 1 env without auto-reset returns it) in ``final_adjacency``, and the new episode's in
    ``adjacency``."""
    scen = [_formation()]
    cfg = UavCompoundConfig(agents=2, max_decisions=4)
    auto = UavCompoundVec(1, cfg, scenarios=scen, sequential=True)
    plain = UavCompoundVec(1, cfg, scenarios=scen, auto_reset=False, sequential=True)
    _, first = auto.reset(0)
    plain.reset(0)
    for _ in range(4):
        _, _, term, trunc, info = auto.step(np.array([[1, 1]]))
        _, _, _, _, last = plain.step(np.array([[1, 1]]))
    assert trunc[0] and np.array_equal(info["final_adjacency"], last["adjacency"])
    assert np.array_equal(info["adjacency"], first["adjacency"])  # the formation again, from its start
    assert info["final_adjacency"][0].sum() == 4  # in LoS to the end: both self-loops and the pair
