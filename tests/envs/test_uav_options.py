"""The multi-UAV env's learning options (issue #25): offset actions, the sensed observation and
graph, the LoS term of the reward, the shield over the fly-out, and evaluation under the default
rules whatever a policy was trained with."""

import math

import numpy as np
import pytest

from skysep.envs.registry import ENVS
from skysep.envs.uav_compound import GRAPH_NEIGHBOUR_FEATURES, UavCompoundConfig, UavCompoundVec
from skysep.evaluation.rollout import rollout_episodes
from skysep.scenarios.scenario import Scenario
from skysep.scenarios.uav import UavConfig, generate_uav
from skysep.traffic.state import TrafficState
from skysep.units import EARTH_RADIUS_M, KT

SMALL = dict(pool_size=64)


def _wrap_deg(x):
    return (np.asarray(x) + 180.0) % 360.0 - 180.0


def _pair(gap_m: float, trk=(90.0, 270.0), kt=(15.0, 15.0), lat_off_m=0.0):
    """Two UAVs on the equator ``gap_m`` apart east-west (the second ``lat_off_m`` north), level at 150 ft."""
    dlon = math.degrees(gap_m / EARTH_RADIUS_M)
    dlat = math.degrees(lat_off_m / EARTH_RADIUS_M)
    s = TrafficState.from_aviation(["A", "B"], [0.0, dlat], [0.0, dlon], 150.0, list(kt), list(trk))
    return Scenario(id="pair", state=s, generator="uav-algorithm2")


def test_offset_actions_fly_the_reference_track_plus_the_offset():
    """Action k is a heading relative to the route: after one decision every UAV flies its
    episode-start track plus ``offsets_deg[k]`` (the UAVs turn faster than 30 deg/s), whatever it
    flew before; the middle action is the route itself."""
    cfg = UavCompoundConfig(agents=4, actions="offset", **SMALL)
    assert cfg.n_actions == 9 and cfg.offsets_deg[4] == 0.0
    vec = UavCompoundVec(3, cfg, auto_reset=False)
    vec.reset(seed=1)
    trk0 = np.degrees(vec.core.trk0)
    for a in ([[0, 8, 2, 6]] * 3, [[4, 4, 4, 4]] * 3, [[8, 0, 5, 3]] * 3):
        vec.step(np.array(a))
        got = _wrap_deg(np.degrees(vec.core.state.trk) - trk0)
        np.testing.assert_allclose(got, np.asarray(cfg.offsets_deg)[np.array(a)], atol=0.05)
    speed = UavCompoundVec(1, UavCompoundConfig(agents=2, actions="offset", speed_actions=True, **SMALL))
    assert speed.config.n_actions == 27
    speed.reset(seed=2)
    gs0 = speed.core.state.gs.copy()
    speed.step(np.array([[9 * 2 + 4, 4]]))  # route, +2 kt; route, -2 kt (speed index 0), within 5-15 kt
    want = np.clip(gs0 + np.array([[2.0, -2.0]]) * KT, 5.0 * KT, 15.0 * KT)
    np.testing.assert_allclose(speed.core.state.gs, want, atol=1e-9)


def test_baselines_in_an_offset_env_pick_the_nearest_offset():
    """A baseline's wanted track is mapped to the offset nearest its angle off the route: no action
    keeps the route (offset 0) and a right turn of 15 deg from the route is the +15 deg offset."""
    vec = UavCompoundVec(2, UavCompoundConfig(agents=3, actions="offset", **SMALL), auto_reset=False)
    vec.reset(seed=0)
    assert (vec.baseline_actions("none") == 4).all()
    assert (vec.baseline_actions("turn-right") == 5).all() and (vec.baseline_actions("turn-left") == 3).all()
    want = np.array([100.0, -170.0, 44.0, -44.0, 179.0])  # off the route [deg]
    got = vec.actions_from_track(vec.core.trk0[1][None] + np.radians(want)[:, None], rows=np.ones(5, np.int64))
    assert got.tolist() == [[k] * 3 for k in (8, 0, 6, 2, 8)]  # 90, -90, 30 (44 is nearer 30 than 60), -30, 90


def _graph_oracle(vec, b: int, i: int):
    """The sensed features of UAV i in row b, one neighbour at a time (no helper of the env)."""
    cfg, s, core = vec.config, vec.core.state, vec.core
    lat, lon = s.lat[b], s.lon[b]
    rows = []
    for j in range(vec.n_agents):
        if j == i or not (s.active[b, i] and s.active[b, j]):
            continue
        dx = (
            EARTH_RADIUS_M * (((lon[j] - lon[i]) + math.pi) % (2 * math.pi) - math.pi) * math.cos((lat[i] + lat[j]) / 2)
        )
        dy = EARTH_RADIUS_M * (lat[j] - lat[i])
        d = math.hypot(dx, dy)
        if d > cfg.sensing_m:
            continue
        vxi, vyi = s.gs[b, i] * math.sin(s.trk[b, i]), s.gs[b, i] * math.cos(s.trk[b, i])
        vxj, vyj = s.gs[b, j] * math.sin(s.trk[b, j]), s.gs[b, j] * math.cos(s.trk[b, j])
        rvx, rvy = vxj - vxi, vyj - vyi
        th = s.trk[b, i]  # own frame: right = (cos, -sin), ahead = (sin, cos)
        right, ahead = dx * math.cos(th) - dy * math.sin(th), dx * math.sin(th) + dy * math.cos(th)
        vr, va = rvx * math.cos(th) - rvy * math.sin(th), rvx * math.sin(th) + rvy * math.cos(th)
        v2 = rvx**2 + rvy**2
        t = min(max(-(dx * rvx + dy * rvy) / v2, 0.0), cfg.cpa_horizon_s) if v2 > 0 else 0.0
        dcpa = math.hypot(dx + rvx * t, dy + rvy * t)
        conf = float(vec._adj[b, i, j])
        side = float(np.sign(dx * rvy - dy * rvx))
        off = ((s.trk[b, j] - core.trk0[b, j]) + math.pi) % (2 * math.pi) - math.pi
        vmax = 2 * 20.0 * KT
        f = [right / cfg.sensing_m, ahead / cfg.sensing_m, vr / vmax, va / vmax, t / cfg.cpa_horizon_s]
        f += [dcpa / cfg.sensing_m, conf, side, math.sin(off), math.cos(off), 1.0]
        rows.append((d, [min(max(x, -1.0), 1.0) for x in f]))
    rows.sort(key=lambda r: r[0])
    out = [f for _, f in rows[: cfg.k_nearest]]
    out += [[0.0] * len(GRAPH_NEIGHBOUR_FEATURES)] * (cfg.k_nearest - len(out))
    own_off = ((s.trk[b, i] - core.trk0[b, i]) + math.pi) % (2 * math.pi) - math.pi
    own = [math.sin(own_off), math.cos(own_off), own_off / math.pi, s.gs[b, i] / (20.0 * KT)]
    return np.array(own + [x for f in out for x in f]) * s.active[b, i]


def test_graph_observation_equals_a_neighbour_by_neighbour_oracle():
    """``obs="graph"`` on a mixed-N set (padding present), after some random offset actions so the
    UAVs are off their routes: every agent's vector equals the by-hand features (only UAVs within
    ``sensing_m``, nearest first, padded with zeros)."""
    scen = generate_uav(12, UavConfig(agents=2, agents_max=6, cpa_side="random"), seed=5)
    cfg = UavCompoundConfig(agents=6, obs="graph", actions="offset", k_nearest=3, sensing_m=400.0)
    vec = UavCompoundVec(12, cfg, scenarios=scen, auto_reset=False, sequential=True)
    obs, _ = vec.reset(seed=0)
    rng = np.random.default_rng(3)
    seen_partial = False
    for _ in range(4):
        for b in range(12):
            for i in range(6):
                np.testing.assert_allclose(obs[b, i], _graph_oracle(vec, b, i), atol=2e-6)
        mask = obs[:, :, 4 + 10 :: len(GRAPH_NEIGHBOUR_FEATURES)]
        seen_partial |= bool(((mask.sum(axis=2) > 0) & (mask.sum(axis=2) < 3)).any())
        obs, *_ = vec.step(rng.integers(0, cfg.n_actions, (12, 6)))
    assert seen_partial  # some agent sensed fewer than k neighbours: the range and the padding were exercised
    assert obs.shape[2] == cfg.obs_dim == 4 + 3 * len(GRAPH_NEIGHBOUR_FEATURES)


def test_the_sensing_graph_joins_active_uavs_within_range_and_the_reward_still_counts_conflicts():
    """``graph="sensing"``: an edge iff both UAVs are active and at most ``sensing_m`` apart
    (self-loops kept); the conflict count of the reward is that of the conflict graph."""
    scen = generate_uav(10, UavConfig(agents=2, agents_max=5, cpa_side="random"), seed=8)
    base = dict(agents=5, sensing_m=300.0)
    vs = UavCompoundVec(
        10, UavCompoundConfig(graph="sensing", **base), scenarios=scen, auto_reset=False, sequential=True
    )
    vc = UavCompoundVec(10, UavCompoundConfig(**base), scenarios=scen, auto_reset=False, sequential=True)
    _, info_s = vs.reset(0)
    _, info_c = vc.reset(0)
    for _ in range(3):
        s = vs.core.state
        for b in range(10):
            for i in range(5):
                for j in range(5):
                    dx = EARTH_RADIUS_M * (s.lon[b, j] - s.lon[b, i]) * math.cos((s.lat[b, i] + s.lat[b, j]) / 2)
                    dy = EARTH_RADIUS_M * (s.lat[b, j] - s.lat[b, i])
                    want = i == j or (s.active[b, i] and s.active[b, j] and math.hypot(dx, dy) <= 300.0)
                    assert info_s["adjacency"][b, i, j] == float(want)
        a = np.ones((10, 5), np.int64)
        _, r_s, *_, info_s = vs.step(a)
        _, r_c, *_, info_c = vc.step(a)
        np.testing.assert_array_equal(r_s, r_c)
        np.testing.assert_array_equal(info_s["n_conflicts"], info_c["n_conflicts"])
    assert not np.array_equal(info_s["adjacency"], info_c["adjacency"])


def test_the_los_term_charges_each_los_an_agent_enters_fly_out_included():
    """Head-on, nobody turns: the pair's LoS costs each UAV ``w_los`` in the step it begins, and
    nothing else changes; at w_los = 0 (the report's reward) there is no such term."""
    v = 15.0 * 1852.0 / 3600.0
    scen = _pair(240.0 + 2 * v * 10.0)  # LoS at 10 s: inside the fourth decision
    got = {}
    for w in (0.0, 4.0):
        vec = UavCompoundVec(
            1, UavCompoundConfig(agents=2, w_los=w), scenarios=[scen], auto_reset=False, sequential=True
        )
        vec.reset(0)
        steps = [vec.step(np.array([[1, 1]])) for _ in range(5)]
        got[w] = steps
    for (_, r0, *_, i0), (_, r4, *_, i4) in zip(got[0.0], got[4.0]):
        assert "los" not in i0["reward_terms"]
        np.testing.assert_allclose(i4["reward_terms"]["los"], -4.0 * i4["los_events"])
        np.testing.assert_allclose(r4 - r0, -4.0 * i4["los_events"], atol=1e-5)
    assert sum(i["los_events"].sum() for *_, i in got[4.0]) == 2  # one LoS, both UAVs
    # the fly-out's LoS of an episode that ends counts too: diverging tracks that the fly-out turns back
    scen = _pair(600.0, trk=(90.0, 270.0))
    vec = UavCompoundVec(
        1,
        UavCompoundConfig(agents=2, w_los=3.0, actions="offset", max_decisions=2, **SMALL),
        scenarios=[scen],
        auto_reset=False,
        sequential=True,
    )
    vec.reset(0)
    vec.step(np.array([[0, 0]]))  # both 90 deg left: no LoS while flying apart sideways
    *_, term, trunc, info = vec.step(np.array([[0, 0]]))
    assert trunc[0] and info["los_events"].sum() == 2  # the fly-out meets head-on again
    np.testing.assert_allclose(info["reward_terms"]["los"], [[-3.0, -3.0]])


@pytest.mark.parametrize(
    "bad, match",
    [
        (dict(actions="heading"), "actions must be 'turn' or 'offset'"),
        (dict(offsets_deg=()), "offsets_deg"),
        (dict(offsets_deg=(0.0, 200.0)), r"offsets_deg.*\[-180, 180\]"),
        (dict(offsets_deg=("a",)), "offsets_deg"),
        (dict(graph="full"), "graph must be 'conflict' or 'sensing'"),
        (dict(obs="graphs"), "'report', 'rich' or 'graph'"),
        (dict(w_los=-1.0), "w_los"),
        (dict(sensing_m=0.0), "sensing_m"),
        (dict(cpa_horizon_s=float("nan")), "cpa_horizon_s"),
    ],
)
def test_bad_learning_options_name_the_field(bad, match):
    with pytest.raises(ValueError, match=match):
        UavCompoundConfig(**bad)


def test_a_policy_is_judged_by_the_default_rules_whatever_it_was_trained_with():
    """A policy file whose env had no fly-out, a late end and small minima is played with the
    defaults of the judged fields (the card cannot be gamed by the training config); its own
    observation and actions stay."""
    from skysep.conflicts.minima import SeparationMinima
    from skysep.evaluation.episodes import policy_env

    kind = ENVS["uav_compound"]
    saved = UavCompoundConfig(
        agents=3,
        obs="graph",
        actions="offset",
        flyout_s=0.0,
        clear_decisions=1,
        max_decisions=99,
        minima=SeparationMinima(horizontal_m=10.0, vertical_m=5.0, lookahead_s=1.0),
    )
    from dataclasses import asdict

    meta = {"env": {"kind": "uav_compound", "config": asdict(saved)}}
    scen = generate_uav(4, UavConfig(agents=3), seed=0)
    vec = policy_env(meta, scen)
    default = UavCompoundConfig()
    for f in kind.judged:
        assert getattr(vec.config, f) == getattr(default, f), f
    assert vec.config.obs == "graph" and vec.config.actions == "offset"
    en = ENVS["enroute_pair"]
    cfg = en.judged_config(en.config(flyout_max_s=15.0, lookahead_s=60.0, rpz_nm=1.0, w_los=0.0))
    assert (cfg.flyout_max_s, cfg.lookahead_s, cfg.rpz_nm, cfg.w_los) == (240.0, 1320.0, 5.0, 0.0)


def test_the_shield_keeps_safe_proposals_and_replaces_those_the_fly_out_condemns():
    """Head-on with LoS due at 30 s: going straight loses separation (flown on and out), so the
    shield replaces it by the search's turn and the episode is solved; two UAVs far apart keep
    any proposal; a shielded policy never scores more LoS than itself on a card-like set."""
    v = 15.0 * 1852.0 / 3600.0
    vec = UavCompoundVec(
        1, UavCompoundConfig(agents=2), scenarios=[_pair(240.0 + 2 * v * 30.0)], auto_reset=False, sequential=True
    )
    vec.reset(0)
    shielded = vec.shield(np.array([[1, 1]]))
    assert (shielded != 1).any()
    ep = rollout_episodes(vec, lambda obs, info: vec.shield(np.ones((1, 2), np.int64)), seed=0)
    assert ep["solved"][0] and ep["los"][0] == 0
    far = UavCompoundVec(
        1, UavCompoundConfig(agents=2), scenarios=[_pair(5000.0, trk=(0.0, 0.0))], auto_reset=False, sequential=True
    )
    far.reset(0)
    for a in ([[0, 2]], [[1, 1]], [[2, 0]]):
        assert far.shield(np.array(a)).tolist() == a
    off = UavCompoundVec(
        1,
        UavCompoundConfig(agents=2, actions="offset"),
        scenarios=[_pair(240.0 + 2 * v * 30.0)],
        auto_reset=False,
        sequential=True,
    )
    off.reset(0)
    assert (off.shield(np.array([[4, 4]])) != 4).any()  # the route held meets head-on
    scen = generate_uav(24, UavConfig(agents=3, cpa_side="random"), seed=11)
    los = {}
    for name in ("none", "turn-left"):
        for shield in (False, True):
            e = ENVS["uav_compound"].make(scen)
            los[name, shield] = rollout_episodes(e, _baseline_act(e, name, shield), seed=0)["los"].sum()
        assert los[name, True] < los[name, False]


def _baseline_act(env, name: str, shield: bool):
    """A baseline's act function, behind the env's shield or not."""
    if shield:
        return lambda obs, info: env.shield(env.baseline_actions(name))
    return lambda obs, info: env.baseline_actions(name)


def test_the_nearest_offset_is_the_nearest_on_the_circle_at_every_angle():
    """Property: for any wanted angle off the route (the wrap at ±180 deg and the midpoints between
    offsets included) the chosen offset is at the smallest angular distance; a tie goes to the
    first listed."""
    from hypothesis import given, settings
    from hypothesis import strategies as st

    vec = UavCompoundVec(1, UavCompoundConfig(agents=2, actions="offset", **SMALL), auto_reset=False)
    vec.reset(seed=0)
    offsets = np.asarray(vec.config.offsets_deg)
    edges = [float(x) for x in (-180.0, 180.0, 135.0, -135.0, 45.0, -45.0, 22.5, 7.5, -7.5)]

    @settings(max_examples=300, deadline=None)
    @given(st.one_of(st.sampled_from(edges), st.floats(-540.0, 540.0, allow_nan=False)))
    def check(off_deg):
        trk = vec.core.trk0[0] + math.radians(off_deg)
        got = int(vec.actions_from_track(trk[None], rows=np.zeros(1, np.int64))[0, 0])
        gap = np.abs(((off_deg - offsets) + 180.0) % 360.0 - 180.0)
        assert gap[got] <= gap.min() + 1e-6

    check()
    ties = vec.actions_from_track(vec.core.trk0[0] + np.radians([[45.0], [-45.0]]), rows=np.zeros(2, np.int64))
    assert ties[:, 0].tolist() == [6, 1]  # 45: 30 before 60; -45: -60 before -30 (the first listed)


def _held_los(vec, turn: int) -> np.ndarray:
    """(B,) LoS pair events of every row's copy flown 5 decisions turning ``turn`` (0, 1, 2) by
    15 deg each decision, then 120 s back on its reference track: the core's simulation, called
    here decision by decision (not the shield's own loop)."""
    from skysep.traffic.kinematics import Commands

    core, B = vec.core, vec.num_envs
    s = core.state.select(np.arange(B))
    prev = (core.los_prev.copy(), core.nmac_prev.copy())
    los = np.zeros(B)
    for _ in range(5):
        adv, s = core.simulate(s, Commands(trk=s.trk + math.radians(15.0 * (turn - 1))), 3, prev)
        los += adv.los_pairs
    adv, _ = core.simulate(s, Commands(trk=core.trk0.copy()), 120, prev)
    return los + adv.los_pairs


def test_the_shield_keeps_what_stays_separated_and_else_takes_the_searchs_choice():
    """On 3-UAV either-side conflicts, at the start and two decisions in: a proposal that, held and
    flown out, stays separated passes unchanged; an all-straight proposal that does not gets
    exactly the search's choice (the shield's tie-break, fewest agents changed, is then the search's,
    fewest turning); a held right turn is judged as held (a turn every decision), not as one turn."""
    scen = generate_uav(40, UavConfig(agents=3, cpa_side="random"), seed=21)
    vec = UavCompoundVec(40, UavCompoundConfig(agents=3), scenarios=scen, auto_reset=False, sequential=True)
    vec.reset(0)
    seen = {"kept": 0, "replaced": 0}
    for _ in range(2):
        for turn in (1, 2, 0):
            prop = np.full((40, 3), turn, np.int64)
            out = vec.shield(prop)
            held = _held_los(vec, turn)
            np.testing.assert_array_equal(out[held == 0], prop[held == 0])  # separated: kept
            seen["kept"] += int((held == 0).sum())
            if turn == 1:
                search = vec.search_actions()
                changed = (out != prop).any(axis=1)
                np.testing.assert_array_equal(out[changed], search[changed])
                assert (changed <= (held > 0)).all()
                seen["replaced"] += int(changed.sum())
        vec.step(np.ones((40, 3), np.int64))
    assert seen["kept"] >= 3 and seen["replaced"] > 20, seen  # measured 4 and 80
