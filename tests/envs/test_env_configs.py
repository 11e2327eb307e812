"""The environments' configs: every validated field refused just outside its range with one message
that names the config and the field, accepted at and just inside its edges; the training and
saved-policy configs built as documented.

The ranges are written out here (not read from the code under test), so a field dropped from a
check, a bound moved by one or an edge made exclusive fails a test."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest

from skysep.conflicts.minima import SeparationMinima
from skysep.envs import enroute_pair, uav_compound
from skysep.envs.core import CoreConfig
from skysep.envs.enroute_pair import EnroutePairConfig
from skysep.envs.uav_compound import UavCompoundConfig

ENROUTE_POSITIVE = {  # field -> a small value that must be accepted (others at their defaults)
    "rpz_nm": 1e-3,
    "hpz_ft": 1e-3,
    "lookahead_s": 1e-3,
    "xtrack_norm_nm": 1e-3,
    "obs_range_nm": 1e-3,
    "neighbour_range_nm": 1e-3,
    "alt_range_ft": 1e-3,
    "speed_norm_kt": 1e-3,
    "mass_fraction": 1e-3,
    "flyout_max_s": 1e-3,
    "new_conflict_horizon_s": 1e-3,
}
ENROUTE_NONNEGATIVE = (
    "w_conflicts",
    "w_severity",
    "w_urgency",
    "w_los",
    "w_track",
    "w_heading",
    "w_speed",
    "w_fuel",
    "w_new_conflicts",
    "w_complexity",
    "heavy_penalty",
)
ENROUTE_COUNTS = ("k_nearest", "max_decisions", "pool_size")
UAV_POSITIVE = {"turn_deg": 1e-3, "speed_step_kt": 1e-3, "obs_range_m": 1e-3, "decision_s": 1e-3}
UAV_NONNEGATIVE = ("w_conflicts", "w_heading", "w_severity", "heavy_penalty", "flyout_s")
UAV_COUNTS = ("k_nearest", "max_decisions", "clear_decisions", "pool_size")
CASES = [
    (EnroutePairConfig, ENROUTE_POSITIVE, ENROUTE_NONNEGATIVE, ENROUTE_COUNTS),
    (UavCompoundConfig, UAV_POSITIVE, UAV_NONNEGATIVE, UAV_COUNTS),
]


def refused(cls, field: str, **kw):
    """The ValueError of ``cls(**kw)``, which must name ``cls.field`` (case and all)."""
    with pytest.raises(ValueError) as e:
        cls(**kw)
    text = str(e.value)
    assert f"{cls.__name__}.{field}" in text or (cls.__name__ in text and field in text), text
    assert "\n" not in text
    return text


@pytest.mark.parametrize(("cls", "positive", "nonnegative", "counts"), CASES, ids=["enroute", "uav"])
def test_every_numeric_field_is_checked_at_its_edge(cls, positive, nonnegative, counts):
    for f, small in positive.items():
        for bad in (0, 0.0, -small, math.nan, math.inf, "1"):
            text = refused(cls, f, **{f: bad})
            assert "> 0" in text, text
        assert getattr(cls(**{f: small}), f) == small
    for f in nonnegative:
        for bad in (-1e-9, math.nan, -math.inf, None):
            text = refused(cls, f, **{f: bad})
            assert ">= 0" in text, text
        assert getattr(cls(**{f: 0.0}), f) == 0.0
    for f in counts:
        for bad in (0, -1, 1.0, 2.5, True, "3"):
            text = refused(cls, f, **{f: bad})
            assert "integer >= 1" in text, text
        assert getattr(cls(**{f: 1}), f) == 1
    # every field named above exists with a default that passes (a typo in this table fails here)
    fields = {f.name for f in dataclasses.fields(cls)}
    assert set(positive) | set(nonnegative) | set(counts) <= fields
    cls()


@pytest.mark.parametrize("cls", [EnroutePairConfig, UavCompoundConfig], ids=["enroute", "uav"])
def test_the_observation_choice(cls):
    choices = ("report", "rich", "graph") if cls is UavCompoundConfig else ("report", "rich")
    for ok in choices:
        assert cls(obs=ok).obs == ok
    for bad in ("REPORT", "Rich", "", "xxrichxx", None, *(("graph",) if cls is not UavCompoundConfig else ())):
        text = refused(cls, "obs", obs=bad)
        want = "'report', 'rich' or 'graph'" if cls is UavCompoundConfig else "'report' or 'rich'"
        assert want in text and repr(bad) in text, text


def test_enroute_split_turn_and_speed_ranges():
    for ok in ("train", "test", "all"):
        assert EnroutePairConfig(split=ok).split == ok
    for bad in ("TRAIN", "Test", "", "xxtestxx"):
        text = refused(EnroutePairConfig, "split", split=bad)
        assert "'train', 'test' or 'all'" in text and repr(bad) in text, text
    # the largest turn: (0, 180]
    for ok in (1e-9, 0.5, 1.0, 45.0, 180.0):
        assert EnroutePairConfig(max_turn_deg=ok).max_turn_deg == ok
    for bad in (0.0, -1.0, 180.0 + 1e-9, 180.5, 181.0):
        assert "(0, 180]" in refused(EnroutePairConfig, "max_turn_deg", max_turn_deg=bad)
    # the speed range: -1 < min <= 0 <= max < 1, not both 0
    for lo, hi in ((-0.999, 0.03), (0.0, 0.03), (-0.06, 0.0), (-0.06, 0.999), (-1 + 1e-9, 1 - 1e-9)):
        c = EnroutePairConfig(speed_min_frac=lo, speed_max_frac=hi)
        assert (c.speed_min_frac, c.speed_max_frac) == (lo, hi)
    for lo, hi in ((-1.0, 0.03), (-1.5, 0.03), (0.01, 0.03), (-0.06, -0.01), (-0.06, 1.0), (-0.06, 1.5), (0.0, 0.0)):
        text = refused(EnroutePairConfig, "speed_min_frac", speed_min_frac=lo, speed_max_frac=hi)
        assert text.startswith("EnroutePairConfig: need -1 < speed_min_frac <= 0 <= speed_max_frac < 1"), text
        assert repr(lo) in text and repr(hi) in text
    # the decision interval is a whole number of sub-steps, checked with the env's own sub-step
    assert EnroutePairConfig(decision_s=20.0, substep_s=4.0).decision_s == 20.0
    for d, s in ((15.0, 4.0), (10.0, 3.0)):
        with pytest.raises(
            ValueError, match=re.escape(f"CoreConfig.decision_s ({d}) must be a multiple of substep_s ({s})")
        ):
            EnroutePairConfig(decision_s=d, substep_s=s)


def test_uav_agents_and_cpa_side():
    assert UavCompoundConfig(agents=2).agents == 2
    for bad in (1, 0, -3, 2.0, 3.5, "3", None):
        assert "an integer >= 2" in refused(UavCompoundConfig, "agents", agents=bad)
    for ok in ("fixed", "random"):
        assert UavCompoundConfig(cpa_side=ok).cpa_side == ok
    for bad in ("FIXED", "Random", "", "either"):
        text = refused(UavCompoundConfig, "cpa_side", cpa_side=bad)
        assert "'fixed' or 'random'" in text and repr(bad) in text, text


def test_core_config_checks_its_timing():
    assert CoreConfig(decision_s=3.0, substep_s=1.0).n_substeps == 3
    assert CoreConfig(decision_s=15.0, substep_s=5.0).n_substeps == 3
    for d, s in ((0.0, 1.0), (3.0, 0.0), (-3.0, 1.0), (3.0, -1.0)):
        with pytest.raises(ValueError, match=r"^CoreConfig: decision_s and substep_s must be > 0"):
            CoreConfig(decision_s=d, substep_s=s)
    for d, s in ((3.0, 2.0), (1.0, 3.0), (3.0 + 1e-6, 1.0)):
        with pytest.raises(ValueError, match=r"must be a multiple of substep_s"):
            CoreConfig(decision_s=d, substep_s=s)
    assert CoreConfig(decision_s=0.3, substep_s=0.1).n_substeps == 3  # float steps within 1e-9
    for field in ("max_decisions", "clear_decisions"):
        assert getattr(CoreConfig(**{field: 1}), field) == 1
        with pytest.raises(ValueError, match=r"^CoreConfig: max_decisions and clear_decisions must be >= 1$"):
            CoreConfig(**{field: 0})


def test_training_configs_are_rich_by_default_and_take_overrides():
    e = enroute_pair.training_config()
    assert e == EnroutePairConfig(obs="rich")
    assert enroute_pair.training_config("report").obs == "report"
    assert enroute_pair.training_config("", overrides={"obs": "report", "k_nearest": 2}) == EnroutePairConfig(
        obs="report", k_nearest=2
    )
    u = uav_compound.training_config()
    assert u == UavCompoundConfig(agents=3, obs="rich", cpa_side="fixed", cpa_side_feature=False)
    assert uav_compound.training_config("report", agents=5).obs == "report"
    assert uav_compound.training_config(agents=5).agents == 5
    r = uav_compound.training_config(cpa_side="random")
    assert (r.cpa_side, r.cpa_side_feature, r.obs) == ("random", True, "rich")
    off = uav_compound.training_config(cpa_side="random", overrides={"cpa_side_feature": False, "turn_deg": 10.0})
    assert (off.cpa_side, off.cpa_side_feature, off.turn_deg) == ("random", False, 10.0)


def test_a_saved_config_comes_back_whole():
    e = EnroutePairConfig(obs="report", w_los=3.0, split="test", rpz_nm=4.0)
    back = enroute_pair.config_from_dict(json_round_trip(dataclasses.asdict(e)))
    assert back == dataclasses.replace(e, split="all")  # a policy plays every scenario it is given
    u = UavCompoundConfig(agents=4, obs="rich", minima=SeparationMinima.uav(horizontal_m=200.0), turn_deg=10.0)
    assert uav_compound.config_from_dict(json_round_trip(dataclasses.asdict(u))) == u
    assert uav_compound.config_from_dict(json_round_trip(dataclasses.asdict(u)), agents=7) == dataclasses.replace(
        u, agents=7
    )
    assert uav_compound.config_from_dict(json_round_trip(dataclasses.asdict(u)), agents=None).agents == 4


def json_round_trip(d: dict) -> dict:
    import json

    return json.loads(json.dumps(d))


def test_training_scenarios_follow_the_config_and_the_seed():
    cfg = EnroutePairConfig(rpz_nm=4.0, hpz_ft=900.0)
    a = enroute_pair.training_scenarios(cfg, 12, 3)
    assert isinstance(a, list) and len(a) == 12
    assert all(s.generator == "enroute-algorithm1" for s in a)
    assert all((s.minima["rpz_nm"], s.minima["hpz_ft"]) == (4.0, 900.0) for s in a)
    assert [s.params["count"] for s in a[:1]] == [12]
    assert [s.id for s in a] == [s.id for s in enroute_pair.training_scenarios(cfg, 12, 3)]
    assert all(
        (x.state.lat == y.state.lat).all() for x, y in zip(a, enroute_pair.training_scenarios(cfg, 12, 3), strict=True)
    )
    other = enroute_pair.training_scenarios(cfg, 12, 4)
    assert any((x.state.lat != y.state.lat).any() for x, y in zip(a, other, strict=True))

    ucfg = UavCompoundConfig(
        agents=4, cpa_side="random", minima=SeparationMinima.uav(horizontal_m=200.0, lookahead_s=10.0)
    )
    u = uav_compound.training_scenarios(ucfg, 5, 2)
    assert len(u) == 5 and all(s.generator == "uav-algorithm2" and s.state.n == 4 for s in u)
    p = u[0].params
    assert (p["agents"], p["rpz_m"], p["lookahead_s"], p["cpa_side"]) == (4, 200.0, 10.0, "random")
    again = uav_compound.training_scenarios(ucfg, 5, 2)
    assert all((x.state.lat == y.state.lat).all() for x, y in zip(u, again, strict=True))
    assert any(
        (x.state.lat != y.state.lat).any() for x, y in zip(u, uav_compound.training_scenarios(ucfg, 5, 3), strict=True)
    )


def test_the_generated_enroute_pool_is_algorithm1_under_the_configs_minima():
    from skysep.envs.core import ScenarioPool
    from skysep.envs.enroute_pair import enroute_pool, generated_scenarios

    cfg = EnroutePairConfig(pool_size=20, pool_seed=5, hpz_ft=2000.0)
    pool = enroute_pool(cfg)
    ref = ScenarioPool.from_scenarios(list(generated_scenarios(20, 5, 5.0, 2000.0)), 2)
    assert pool.ids == ref.ids and pool.n_agents == 2
    for f in ("lat", "lon", "alt", "gs", "trk"):
        assert (getattr(pool.state, f) == getattr(ref.state, f)).all(), f
    # the vertical minimum shapes the surrounding traffic (cleaned of conflicts among itself)
    thousand = ScenarioPool.from_scenarios(list(generated_scenarios(20, 5, 5.0, 1000.0)), 2)
    assert pool.state.alt.shape != thousand.state.alt.shape or (pool.state.alt != thousand.state.alt).any()


def test_the_enroute_pool_reads_a_set_by_split_and_names_what_it_refuses(tmp_path):
    from skysep.envs.enroute_pair import enroute_pool
    from skysep.jobs.generate import generate_set
    from skysep.scenarios.io import read_scenarios, write_scenarios
    from skysep.scenarios.uav import UavConfig, generate_uav

    man = generate_set("enroute", tmp_path / "set", count=20, agents=2, seed=1, test_fraction=0.5)
    train, test = man["split"]["train"], man["split"]["test"]
    assert train and test
    for split, ids in (("train", train), ("test", test), ("all", train + test)):
        assert sorted(enroute_pool(EnroutePairConfig(split=split), tmp_path / "set").ids) == sorted(ids)
    enroute = read_scenarios(tmp_path / "set" / "scenarios.jsonl")
    uav = generate_uav(2, UavConfig(agents=2), seed=0)
    mixed = write_scenarios(enroute[:3] + uav, tmp_path / "mixed.jsonl")
    with pytest.raises(ValueError) as e:
        enroute_pool(EnroutePairConfig(), mixed)
    assert str(e.value) == (
        f"{mixed}: scenario {uav[0].id!r} is not an en-route scenario (generator 'uav-algorithm2'); "
        "expected enroute-algorithm1"
    )
    # a conflict aircraft whose type OpenAP does not know (the fuel term needs it), named
    bad = enroute[4]
    types = bad.state.type.copy()
    types[1] = "ZZ99"
    odd = write_scenarios(
        [*enroute[:4], dataclasses.replace(bad, state=dataclasses.replace(bad.state, type=types))],
        tmp_path / "odd.jsonl",
    )
    with pytest.raises(ValueError) as e:
        enroute_pool(EnroutePairConfig(), odd)
    assert str(e.value) == (
        f"{odd}: scenario {bad.id!r}: aircraft type 'ZZ99' of a conflict aircraft is not in OpenAP "
        "(needed for the fuel term)"
    )
    # surrounding traffic of an unknown type is fine (no fuel is computed for it)
    types = bad.state.type.copy()
    types[5] = "ZZ99"
    fine = write_scenarios(
        [dataclasses.replace(bad, state=dataclasses.replace(bad.state, type=types))], tmp_path / "f.jsonl"
    )
    assert enroute_pool(EnroutePairConfig(), fine).ids == (bad.id,)


def test_the_enroute_env_is_built_as_its_config_says():
    from skysep.envs.enroute_pair import EnroutePairVec, generated_scenarios

    scen = list(generated_scenarios(12, 0))
    env = EnroutePairVec(scenarios=scen)
    assert env.num_envs == 1
    obs, info = env.reset(seed=0)
    assert obs.shape == (1, 2, env.config.obs_dim) and info["scenario"].shape == (1,)
    # the batched core runs the env's timing and minima, agent pairs only, terminated on 1 clear decision
    cfg = EnroutePairConfig(decision_s=20.0, substep_s=4.0, max_decisions=3, rpz_nm=4.0, hpz_ft=900.0)
    core = EnroutePairVec(num_envs=2, config=cfg, scenarios=scen).core.config
    assert (core.decision_s, core.substep_s, core.n_substeps, core.max_decisions) == (20.0, 4.0, 5, 3)
    assert (core.clear_decisions, core.agent_pairs_only) == (1, True)
    assert core.minima == cfg.minima
    # in order when sequential (evaluation), by the seeded hash otherwise
    seq = EnroutePairVec(num_envs=4, scenarios=scen, sequential=True)
    assert seq.reset(seed=5)[1]["scenario"].tolist() == [0, 1, 2, 3]
    hashed = EnroutePairVec(num_envs=4, scenarios=scen)
    picks = hashed.reset(seed=5)[1]["scenario"]
    assert picks.tolist() == hashed.pool.pick(5, np.arange(4), np.zeros(4, np.int64)).tolist() != [0, 1, 2, 3]
    # truncated at max_decisions under no action (the pairs stay in conflict that long)
    env = EnroutePairVec(num_envs=2, config=EnroutePairConfig(max_decisions=3), scenarios=scen, sequential=True)
    env.reset(seed=0)
    keep = np.zeros((2, 2, 3))
    keep[..., 2] = env.config.a2_nominal
    ends = [env.step(keep)[3] for _ in range(3)]
    assert [bool(t.any()) for t in ends[:2]] == [False, False] and ends[2].all()


def test_the_enroute_pool_names_the_first_scenario_it_refuses():
    from skysep.envs.enroute_pair import enroute_pool, generated_scenarios
    from skysep.scenarios.uav import UavConfig, generate_uav

    scen = list(generated_scenarios(3, 0))
    uav = generate_uav(2, UavConfig(agents=2), seed=0)
    given = [*scen, uav[0], dataclasses.replace(uav[1], generator="creconf")]
    with pytest.raises(ValueError) as e:
        enroute_pool(EnroutePairConfig(), given)
    assert str(e.value) == (
        f"scenarios: scenario {uav[0].id!r} is not an en-route scenario (generator 'uav-algorithm2'); "
        "expected enroute-algorithm1"
    )
    lone = dataclasses.replace(
        scen[1], state=type(scen[1].state)(**{f: getattr(scen[1].state, f)[:1] for f in vars(scen[1].state)})
    )
    with pytest.raises(ValueError, match=r"^scenarios: scenario 'enr-00002' has fewer than 2 aircraft$"):
        enroute_pool(EnroutePairConfig(), [scen[0], lone])


def test_a_scenario_file_with_too_few_aircraft_is_named(tmp_path):
    from skysep.envs.enroute_pair import enroute_pool, generated_scenarios
    from skysep.scenarios.io import write_scenarios

    scen = list(generated_scenarios(3, 0))
    lone = dataclasses.replace(
        scen[1],
        state=type(scen[1].state)(**{f: getattr(scen[1].state, f)[:1] for f in vars(scen[1].state)}),
        conflicts=(),
    )
    path = write_scenarios([scen[0], lone], tmp_path / "lone.jsonl")
    with pytest.raises(ValueError) as e:
        enroute_pool(EnroutePairConfig(), path)
    assert str(e.value) == f"{path}: scenario 'enr-00002' has fewer than 2 aircraft"


def test_an_env_used_before_reset_says_so():
    from skysep.envs.enroute_pair import EnroutePairVec, generated_scenarios
    from skysep.envs.uav_compound import UavCompoundVec

    e = EnroutePairVec(scenarios=list(generated_scenarios(3, 0)))
    u = UavCompoundVec()
    calls = [
        lambda: e.step(np.zeros((1, 2, 3))),
        lambda: e.baseline_actions("mvp"),
        lambda: e.shield(np.zeros((1, 2, 3))),
        lambda: e.vo_tracks(),
        lambda: u.step(np.zeros((1, 3), int)),
        lambda: u.baseline_actions("mvp"),
        lambda: u.adjacency(),
        lambda: u.vo_tracks(),
    ]
    for call in calls:
        with pytest.raises(RuntimeError, match=r"^the environment has not been reset: call reset\(\) before step\(\)"):
            call()


def test_the_uav_env_is_built_as_its_config_says():
    """The batched core runs the UAV env's timing (1 s sub-steps), decision limit and clear
    streak; a set's default config has as many agents as its largest scenario (3 for none)."""
    from skysep.envs.uav_compound import UavCompoundVec, scenario_config
    from skysep.scenarios.uav import UavConfig, generate_uav

    cfg = UavCompoundConfig(agents=3, decision_s=4.0, max_decisions=7, clear_decisions=2)
    core = UavCompoundVec(2, cfg).core.config
    assert (core.decision_s, core.substep_s, core.n_substeps, core.max_decisions) == (4.0, 1.0, 4, 7)
    assert core.clear_decisions == 2 and core.minima == cfg.minima
    mixed = [*generate_uav(2, UavConfig(agents=2), seed=0), *generate_uav(1, UavConfig(agents=4), seed=1)]
    assert scenario_config(mixed).agents == 4 and scenario_config([]).agents == 3


def test_the_generated_uav_pool_follows_the_configs_cpa_side():
    """The generated pool is Algorithm 2 under the config's CPA side: ``random`` places each
    intruder on either side (scenarios unlike the one-sided default's)."""
    from skysep.envs.uav_compound import uav_pool
    from skysep.scenarios.uav import UavConfig, generate_uav

    for side in ("fixed", "random"):
        pool = uav_pool(UavCompoundConfig(agents=3, pool_size=12, pool_seed=4, cpa_side=side)).state
        cfg = UavCompoundConfig(agents=3)
        want = generate_uav(
            12,
            UavConfig(agents=3, rpz_m=cfg.minima.horizontal_m, lookahead_s=cfg.minima.lookahead_s, cpa_side=side),
            seed=4,
        )
        assert np.array_equal(pool.lat, np.stack([s.state.lat for s in want])), side
        assert np.array_equal(pool.trk, np.stack([s.state.trk for s in want])), side


def test_the_uav_pool_names_the_first_scenario_it_refuses(tmp_path):
    from skysep.envs.enroute_pair import generated_scenarios
    from skysep.envs.uav_compound import uav_pool
    from skysep.scenarios.uav import UavConfig, generate_uav

    uav = generate_uav(2, UavConfig(agents=2), seed=0)
    enr = list(generated_scenarios(2, 0))
    other = dataclasses.replace(enr[1], generator="creconf")
    with pytest.raises(ValueError) as e:
        uav_pool(UavCompoundConfig(agents=2), [uav[0], enr[0], other])
    assert str(e.value) == (
        f"scenarios: scenario {enr[0].id!r} is not a UAV scenario (generator 'enroute-algorithm1'); "
        "expected uav-algorithm2"
    )
    big = [*generate_uav(1, UavConfig(agents=4), seed=2), *generate_uav(1, UavConfig(agents=5), seed=3)]
    big = [dataclasses.replace(s, id=f"big{k}") for k, s in enumerate(big)]
    with pytest.raises(ValueError) as e:
        uav_pool(UavCompoundConfig(agents=3), [uav[0], *big])
    assert str(e.value) == "scenarios: scenario 'big0' has more UAVs (4) than agents=3"
    empty = tmp_path / "empty.jsonl"
    empty.write_text("")
    with pytest.raises(ValueError) as e:
        uav_pool(UavCompoundConfig(agents=2), empty)
    assert str(e.value) == f"{empty}: no scenarios"
