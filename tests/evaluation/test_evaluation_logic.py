"""Evaluation's own accounting against oracles written here (issue 30's classes of surviving
mutants; ``tools/mutation/named.py`` writes each one out): a row that finished stops counting while
the batch plays on, summaries count episodes (not agent rows), and every chunk of a set or of an
evaluation draws from its own stream."""

import math

import numpy as np
import pandas as pd
import pytest

from skysep.envs.uav_compound import UavCompoundConfig, UavCompoundVec
from skysep.evaluation.episodes import summary
from skysep.evaluation.rollout import rollout_episodes
from skysep.scenarios.scenario import Scenario
from skysep.traffic.state import TrafficState

R_EARTH = 6371008.8


def _pair(sid, east_m, trk, kt=15.0):
    lon = np.degrees(np.asarray(east_m, float) / R_EARTH)
    s = TrafficState.from_aviation([f"{sid}1", f"{sid}2"], [0.0, 0.0], lon, 150.0, kt, trk)
    return Scenario(id=sid, state=s, generator="uav-algorithm2")


def test_a_finished_row_stops_counting_while_the_batch_plays_on():
    """Row 0 (head-on, LoS due at 30 s, the fly-out off) terminates at decision 5 and then meets its
    LoS while row 1 (two UAVs in formation, in LoS throughout) plays to the time limit: every
    per-episode number of row 0 -- LoS, return, decisions, terminated, solved, its final info --
    equals the B = 1 rollout of that scenario alone."""
    v = 15.0 * 1852.0 / 3600.0
    converging = _pair("conv", [0.0, 240.0 + 2 * v * 30.0], [90.0, 270.0])
    formation = _pair("form", [0.0, 100.0], [0.0, 0.0])
    cfg = UavCompoundConfig(agents=2, flyout_s=0.0, max_decisions=20)

    def play(scen):
        vec = UavCompoundVec(len(scen), cfg, scenarios=scen, auto_reset=False, sequential=True)
        return rollout_episodes(vec, lambda obs, info: np.ones((len(scen), 2), np.int64), seed=0)

    both, alone = play([converging, formation]), play([converging])
    assert alone["decisions"][0] == 5 and alone["los"][0] == 0 and alone["solved"][0]
    assert both["decisions"][1] == 20 and both["los"][1] == 1 and not both["terminated"][1]
    for k in ("los", "nmac", "los_s", "return", "decisions", "terminated", "solved", "decisions_to_resolve"):
        assert np.array_equal(both[k][:1], alone[k], equal_nan=True), k
    for k, v in alone["final"].items():
        assert np.array_equal(both["final"][k][:1], v, equal_nan=True), k


def _table(rows):
    cols = "policy scenario agent solved decisions_to_resolve los nmac los_s return new_conflicts"
    return pd.DataFrame(rows, columns=cols.split())


def test_summaries_count_episodes_not_agent_rows():
    """Three episodes of 3, 2 and 2 agents (a mixed-N set): shares and per-episode means over the
    three episodes; the induced-conflict share counts an episode once whichever agent induced."""
    t = _table(
        [
            ("p", "a", 0, True, 1.0, 0.0, 0.0, 0.0, -1.0, 0.0),
            ("p", "a", 1, True, 1.0, 0.0, 0.0, 0.0, -1.0, 1.0),
            ("p", "a", 2, True, 1.0, 0.0, 0.0, 0.0, -1.0, 1.0),
            ("p", "b", 0, False, math.nan, 2.0, 1.0, 8.0, -9.0, 0.0),
            ("p", "b", 1, False, math.nan, 2.0, 1.0, 8.0, -9.0, 0.0),
            ("p", "c", 0, False, math.nan, 1.0, 0.0, 3.0, -4.0, 0.0),
            ("p", "c", 1, False, math.nan, 1.0, 0.0, 3.0, -4.0, 0.0),
        ]
    )
    row = summary(t).iloc[0]
    assert row["episodes"] == 3
    assert row["solved_pct"] == pytest.approx(100 / 3)
    assert row["los_per_episode"] == pytest.approx(1.0) and row["nmac_per_episode"] == pytest.approx(1 / 3)
    assert row["los_s_per_episode"] == pytest.approx(11 / 3) and row["return"] == pytest.approx(-14 / 3)
    assert row["episodes_with_new_conflicts_pct"] == pytest.approx(100 / 3)
    assert row["solved_in_1_pct"] == pytest.approx(100 / 3)


def test_every_chunk_of_a_generated_set_draws_from_its_own_stream():
    """Chunks 0 and 1 of one seed differ (a shared stream would repeat the same scenarios every
    CHUNK ids); the same chunk again is the same."""
    from skysep.jobs.generate import generate_chunk

    a, b = generate_chunk("uav", 0, 3, 3, seed=5), generate_chunk("uav", 1, 3, 3, seed=5)
    again = generate_chunk("uav", 0, 3, 3, seed=5)
    pos = lambda sc: np.concatenate([np.r_[s.state.lat, s.state.lon, s.state.trk] for s in sc])  # noqa: E731
    assert np.array_equal(pos(a), pos(again)) and not np.allclose(pos(a)[: pos(b).size], pos(b))
    e0, e1 = generate_chunk("enroute", 0, 4, 2, seed=5), generate_chunk("enroute", 1, 4, 2, seed=5)
    assert not np.allclose(e0[0].state.lat, e1[0].state.lat)


def test_every_chunk_of_an_evaluation_seeds_its_random_baseline_apart():
    """The same scenarios as chunk 0 and as chunk 1 of an evaluation: the random baseline's actions
    (here its action counts) differ between the chunks and repeat for the same chunk."""
    from skysep.jobs.evaluate import table_chunk
    from skysep.scenarios.uav import UavConfig, generate_uav

    scen = generate_uav(6, UavConfig(agents=3), seed=2)
    t0 = table_chunk("uav_compound", scen, "random", 7, 0)
    t1 = table_chunk("uav_compound", scen, "random", 7, 1)
    again = table_chunk("uav_compound", scen, "random", 7, 0)
    cols = ["action_left", "action_keep", "action_right"]
    assert t0[cols].equals(again[cols]) and not t0[cols].equals(t1[cols])
