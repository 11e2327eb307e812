"""The BlueSky-free half of the plugin: :class:`skysep.interop.bluesky.controller.Controller`.

The oracle is skysep's own env: traffic that starts in conflict is flown by the env under a
policy, and at every decision the controller -- given only what a simulator gives it (ids, the
state in aviation-ish units, the predicted conflict pairs) -- must command exactly the tracks and
speeds that the env decodes from the same policy's actions. A wrong reference (episode start),
row, slot order, decision count or unit conversion changes the commands."""

import math
import os

import numpy as np
import pytest

from skysep.conflicts.minima import SeparationMinima
from skysep.envs.enroute_pair import EnroutePairVec, generated_scenarios
from skysep.envs.uav_compound import UavCompoundConfig, UavCompoundVec
from skysep.evaluation.baselines import resolve_policy
from skysep.interop.bluesky import PLUGIN_FILE, install_plugin
from skysep.interop.bluesky.controller import Controller
from skysep.scenarios.scenario import Scenario
from skysep.scenarios.uav import UavConfig, generate_uav
from skysep.units import NM


def _feed(ctrl, t, s, conf, can_act=None):
    """The controller's view of a (1, N) env state: degrees, metres, m/s, index pairs."""
    s = s.select(0)
    keep = conf.batch == 0
    return ctrl.decide(
        t,
        s.id,
        np.degrees(s.lat),
        np.degrees(s.lon),
        s.alt,
        s.gs,
        np.degrees(s.trk),
        s.vs,
        conf.i[keep],
        conf.j[keep],
        conf.t_in[keep],
        types=s.type,
        can_act=can_act,
    )


def _in_conflict_uav_scenario():
    """A 3-UAV Algorithm 2 scenario flown on until all three are in one conflict component."""
    for seed in range(20):
        scen = generate_uav(1, UavConfig(agents=3), seed=seed)
        env = UavCompoundVec(1, UavCompoundConfig(agents=3, obs="rich"), scenarios=scen, auto_reset=False)
        env.reset(0)
        for _ in range(3):  # 9 s: every LoS (at 15 s) is within the 8 s look-ahead
            _, _, _, _, info = env.step(np.ones((1, 3), np.int64))
        adj = info["adjacency"][0] > 0
        reach = adj.copy()
        for _ in range(3):
            reach = reach | (reach.astype(int) @ adj.astype(int) > 0)
        if reach.all():
            return Scenario("now", env.core.state.select(0), generator="uav-algorithm2")
    raise AssertionError("no connected compound conflict in 20 seeds")


@pytest.mark.parametrize("spec", ["dgn-uav-sides", "dgn-uav", "vo", "mvp"])
def test_uav_controller_commands_what_the_env_decodes(spec):
    """The controller (BlueSky's RESO SKYSEP) commands what the env decodes of the same policy's
    actions, step by step; ``dgn-uav`` with its sensed observation and graph."""
    scen = _in_conflict_uav_scenario()
    policy, meta = resolve_policy(spec)
    cfg = UavCompoundConfig(agents=3, obs="rich", cpa_side_feature=spec == "dgn-uav-sides")
    if spec == "dgn-uav":
        from skysep.envs.uav_compound import config_from_dict

        cfg = config_from_dict(meta["env"]["config"], agents=3)
        assert cfg.obs == "graph" and cfg.graph == "sensing"
    env = UavCompoundVec(1, cfg, scenarios=[scen], auto_reset=False)
    ctrl = Controller(spec, SeparationMinima.uav())
    assert ctrl.kind.name == "uav_compound" and ctrl.decision_s == 3.0
    obs, info = env.reset(0)
    compared = 0
    for k in range(12):
        actions = policy.act(obs, info["adjacency"], env=env)
        cmd = env.decode(actions)
        d = _feed(ctrl, 3.0 * k, env.core.state, env.core.detect())
        if not d.controlled.all():
            assert k > 0 and not d.controlled.any()  # released together, after their clear decisions
            break
        np.testing.assert_allclose(d.trk_deg, np.mod(np.degrees(cmd.trk[0]), 360.0), atol=1e-9)
        compared += 1
        obs, _, term, trunc, info = env.step(actions)
    assert compared >= 3


def test_enroute_controller_commands_what_maddpg_decodes():
    # MADDPG's commands at every decision, on traffic that the env flies with no action (so the
    # conflict stays and the pair stays controlled: the route state moves on with the decisions)
    scen = list(generated_scenarios(3, 5))[:1]
    policy, meta = resolve_policy("maddpg-enroute")
    env = EnroutePairVec(1, scenarios=scen, auto_reset=False, sequential=True)
    ctrl = Controller("maddpg-enroute", env.config.minima)
    assert ctrl.kind.name == "enroute_pair" and ctrl.decision_s == 15.0
    can_act = np.arange(env.core.n) < 2  # the surrounding traffic flies on
    obs, info = env.reset(0)
    keep = env.baseline_actions("none")
    for k in range(6):
        cmd = env.decode(policy.act(obs, None, env=env))
        d = _feed(ctrl, 15.0 * k, env.core.state, env.core.detect(), can_act)
        assert d.controlled[:2].all() and not d.controlled[2:].any()
        want = np.mod(np.degrees(cmd.trk[0, :2]), 360.0)
        assert np.isfinite(want).all()
        np.testing.assert_allclose(d.trk_deg[:2], want, atol=1e-9)
        np.testing.assert_allclose(d.gs_ms[:2], cmd.gs[0, :2], rtol=1e-12)
        obs, _, _, _, info = env.step(keep)
        assert not info["clear"][0]


def test_enroute_pair_released_at_its_first_clear_decision():
    scen = list(generated_scenarios(3, 5))[:1]
    policy, _ = resolve_policy("maddpg-enroute")
    env = EnroutePairVec(1, scenarios=scen, auto_reset=False, sequential=True)
    ctrl = Controller("maddpg-enroute", env.config.minima)
    can_act = np.arange(env.core.n) < 2
    obs, info = env.reset(0)
    for k in range(4):
        actions = policy.act(obs, None, env=env)
        d = _feed(ctrl, 15.0 * k, env.core.state, env.core.detect(), can_act)
        assert d.released[:2].all() == bool(info["clear"][0]) and d.controlled[:2].all() != bool(info["clear"][0])
        if info["clear"][0]:
            assert ctrl.refs == {}
            return
        obs, _, _, _, info = env.step(actions)
    raise AssertionError("MADDPG did not clear the pair in 3 decisions")


def _head_on(gap_m=2000.0, third=False):
    """UAVs 2 km apart head-on at 10 kt (a conflict within a 300 s look-ahead), plus a far one."""
    lat0 = 48.0
    dlon = math.degrees(gap_m / 2 / (6371000.0 * math.cos(math.radians(lat0))))
    ids = ["A", "B"] + (["C"] if third else [])
    lat = [lat0, lat0] + ([lat0 + 0.5] if third else [])
    lon = [8.0 - dlon, 8.0 + dlon] + ([8.0] if third else [])
    trk = [90.0, 270.0] + ([0.0] if third else [])
    return ids, lat, lon, trk


def test_controller_bookkeeping_resooff_deleted_and_release():
    ctrl = Controller("turn-right", SeparationMinima.uav(lookahead_s=300.0))
    ids, lat, lon, trk = _head_on(third=True)
    n = len(ids)
    z, gs = np.zeros(n), np.full(n, 10 * 1852 / 3600)
    # B may not act (RESOOFF): A turns right, B is traffic
    d = ctrl.decide(0.0, ids, lat, lon, z, gs, trk, z, [0], [1], [60.0], can_act=[True, False, True])
    assert d.controlled.tolist() == [True, False, False]
    assert d.trk_deg[0] == pytest.approx(105.0) and d.trk_deg[1] == 270.0
    # the conflict is gone: A is released after clear_decisions (5) clear decisions, not before
    for k in range(1, 6):
        d = ctrl.decide(3.0 * k, ids, lat, lon, z, gs, trk, z, [], [], [])
        assert d.released[0] == (k == 5) and d.controlled[0] == (k < 5)
    assert ctrl.refs == {}
    # an aircraft deleted mid-episode is forgotten
    ctrl.decide(20.0, ids, lat, lon, z, gs, trk, z, [0], [1], [60.0])
    assert set(ctrl.refs) == {"A", "B"}
    ctrl.decide(23.0, ids[1:], lat[1:], lon[1:], z[1:], gs[1:], trk[1:], z[1:], [], [], [])
    assert set(ctrl.refs) == {"B"}


def test_enroute_pairs_by_urgency_and_a_third_aircraft_gets_its_own_row():
    ctrl = Controller("mvp", SeparationMinima.enroute())
    ids = ["A", "B", "C"]
    lat, lon = [52.0, 52.0, 52.3], [4.0, 4.6, 4.3]
    trk, gs, z = [90.0, 270.0, 180.0], np.full(3, 230.0), np.zeros(3)
    alt = np.full(3, 10000.0)
    # A-C is the more urgent conflict: A and C pair; B's partner (A) is taken, so B gets a row with A
    d = ctrl.decide(0.0, ids, lat, lon, alt, gs, trk, z, [0, 0], [1, 2], [200.0, 100.0])
    assert ctrl.refs["A"].partner == "C" and ctrl.refs["C"].partner == "A" and ctrl.refs["B"].partner == "A"
    assert d.controlled.all() and d.rows == 2


def test_zone_note_and_kind_by_zone():
    assert Controller("mvp", SeparationMinima.uav()).kind.name == "uav_compound"
    assert Controller("mvp", SeparationMinima.enroute()).kind.name == "enroute_pair"
    assert Controller("dgn-uav-sides", SeparationMinima.uav()).zone_note == ""
    note = Controller("dgn-uav-sides", SeparationMinima.uav(lookahead_s=300.0)).zone_note
    assert "look-ahead 8 s" in note and "300 s" in note
    assert Controller("maddpg-enroute", SeparationMinima.enroute(horizontal_m=3 * NM)).zone_note.count("NM") == 2


def test_install_writes_the_plugin_file(tmp_path):
    path = install_plugin(tmp_path / "bs")
    assert path == tmp_path / "bs" / "plugins" / PLUGIN_FILE
    assert "def init_plugin" in path.read_text() and "plugin_name" in path.read_text()
    assert oct(path.stat().st_mode & 0o777) == oct(0o666 & ~_umask())


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def test_cli_bluesky_install_and_evaluate_errors(tmp_path, monkeypatch):
    import sys

    from click.testing import CliRunner

    from skysep.cli import main
    from skysep.scenarios.io import write_scenarios

    r = CliRunner().invoke(main, ["bluesky", "install", "--workdir", str(tmp_path / "bs")])
    assert r.exit_code == 0 and "PLUGIN LOAD SKYSEP" in r.output
    assert (tmp_path / "bs" / "plugins" / PLUGIN_FILE).is_file()
    write_scenarios(generate_uav(2, UavConfig(agents=3), seed=0), tmp_path / "set" / "scenarios.jsonl")
    base = ["bluesky", "evaluate", "--scenarios", str(tmp_path / "set"), "--out", str(tmp_path / "o")]
    monkeypatch.delenv("SKYSEP_BLUESKY_PYTHON", raising=False)
    cases = [
        (["mvp"], "no BlueSky Python: pass --bluesky-python"),
        (["mvp", "--bluesky-python", sys.executable], "cannot import BlueSky and skysep there"),
        (["mvp", "--bluesky-python", str(tmp_path / "nope")], "cannot run it"),
        (["no-such-method", "--bluesky-python", sys.executable], "no-such-method"),
        (["maddpg-enroute", "--bluesky-python", sys.executable], "trained on enroute_pair scenarios, these are uav"),
    ]
    for args, msg in cases:
        r = CliRunner().invoke(main, base + args)
        assert r.exit_code == 2 and msg in r.output, (args, r.output)
        assert r.output.count("\n") <= 2 and "Traceback" not in r.output
    assert not (tmp_path / "o").exists()  # nothing written when refused


def test_controller_with_no_or_one_aircraft_commands_nothing():
    ctrl = Controller("dgn-uav-sides", SeparationMinima.uav())
    e = np.zeros(0)
    d = ctrl.decide(0.0, [], e, e, e, e, e, e, [], [], [])
    assert d.controlled.size == 0 and d.rows == 0
    one = np.ones(1)
    d = ctrl.decide(3.0, ["A"], one * 48, one * 8, one * 45, one * 5, one * 90, 0 * one, [], [], [])
    assert not d.controlled.any() and d.trk_deg[0] == 90.0 and ctrl.refs == {}


def test_conflict_database_per_aircraft_zones_against_one_pair_at_a_time():
    from skysep.conflicts.detection import detect
    from skysep.interop.bluesky.database import bluesky_state, conflict_database

    rng = np.random.default_rng(5)
    n = 24
    ids = [f"U{k}" for k in range(n)]
    lat, lon = 48 + rng.uniform(-0.004, 0.004, n), 8 + rng.uniform(-0.006, 0.006, n)
    alt = rng.choice([30.0, 45.0, 60.0], n)
    gs, trk, vs = rng.uniform(3, 8, n), rng.uniform(0, 360, n), rng.choice([0.0, 0.0, 1.0, -1.0], n)
    rpz, hpz, look = rng.choice([200.0, 240.0, 300.0], n), rng.choice([15.24, 30.48], n), rng.choice([8.0, 20.0], n)
    conf, los, inconf, tcpamax, qdr, dist, dcpa, tcpa, tlos = conflict_database(
        ids, lat, lon, alt, gs, trk, vs, rpz, hpz, look
    )
    s = bluesky_state(ids, lat, lon, alt, gs, trk, vs)
    want = {}
    for i in range(n):  # the oracle: each directed pair alone, with its own zones
        for j in range(n):
            if i != j:
                m = SeparationMinima(
                    horizontal_m=max(rpz[i], rpz[j]), vertical_m=max(hpz[i], hpz[j]), lookahead_s=look[i]
                )
                c = detect(s.select(np.array([i, j])), m)
                if c.i.size:
                    want[(ids[i], ids[j])] = (c.tcpa[0], c.dcpa[0], c.t_in[0], bool(c.los[0]))
    got = {p: (tcpa[k], dcpa[k], tlos[k], p in set(los)) for k, p in enumerate(conf)}
    assert len(want) >= 20 and set(got) == set(want)
    for p, v in want.items():
        np.testing.assert_allclose(got[p][:3], v[:3], rtol=1e-9, atol=1e-9)
        assert got[p][3] == v[3]
    assert len(conf) == len(set(conf))  # each directed pair once
    assert inconf.tolist() == [any(a == x for a, _ in conf) for x in ids]
    for k, x in enumerate(ids):
        assert tcpamax[k] == max([v[0] for p, v in want.items() if p[0] == x] + [0.0])
    assert ((qdr > -180) & (qdr <= 180)).all() and (dist > 0).all()
    k = conf.index(next(iter(want)))
    a, b = ids.index(conf[k][0]), ids.index(conf[k][1])
    back = conf.index((conf[k][1], conf[k][0]))
    assert abs((qdr[k] - qdr[back]) % 360 - 180) < 0.01  # i->j and j->i are opposite
    assert dist[k] == pytest.approx(dist[back]) and (a, b) != (b, a)


def test_surrounding_traffic_is_the_nearest_by_great_circle():
    from skysep.geo import distance
    from skysep.interop.bluesky.controller import _nearest
    from skysep.traffic.state import TrafficState

    rng = np.random.default_rng(2)
    n = 120
    s = TrafficState.from_aviation(
        [f"A{k}" for k in range(n)], 52 + rng.uniform(-2, 2, n), rng.uniform(-2, 2, n), 3e4, 450, 0
    )
    pairs = np.array([[0, 1], [5, 3], [119, 7]])
    got = _nearest(s, pairs, 30)
    for row, (a, b) in zip(got, pairs):
        d = distance(s.lat[a], s.lon[a], s.lat, s.lon)
        d[[a, b]] = np.inf
        assert row.tolist() == np.argsort(d, kind="stable")[:30].tolist()
    few = _nearest(s.select(np.arange(10)), pairs[:1], 30)[0]
    assert sorted(few[:8].tolist()) == list(range(2, 10)) and (few[8:] == -1).all()
