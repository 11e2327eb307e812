"""The env table (``skysep.envs.registry``): ``EnvKind.make`` plays a set as evaluation needs it
-- every scenario once, in order, no auto-reset, the config's split of a generated folder -- and
passes the caller's choices through; ``spaces`` is what the learner is built from."""

from __future__ import annotations

import json

import numpy as np
import pytest

from skysep.envs.enroute_pair import EnroutePairConfig
from skysep.envs.registry import ENVS, env_kind, scenario_kind
from skysep.jobs.generate import generate_set
from skysep.scenarios.io import read_scenarios


@pytest.fixture(scope="module")
def sets(tmp_path_factory):
    base = tmp_path_factory.mktemp("registry")
    generate_set("uav", base / "uav", count=10, agents=3, seed=5)
    generate_set("enroute", base / "enr", count=50, agents=2, seed=5)  # 40 train, 10 test
    return base


def test_make_plays_every_scenario_once_in_order_without_auto_reset(sets):
    scen = read_scenarios(sets / "uav" / "scenarios.jsonl")
    vec = ENVS["uav_compound"].make(sets / "uav")  # a folder, no config: the whole set (a UAV config has no split)
    assert vec.num_envs == len(scen) == 10 and vec.auto_reset is False and vec.core.sequential is True
    vec.reset(0)
    assert [str(vec.core.pool.ids[k]) for k in vec.core.scenario] == [s.id for s in scen]  # row k plays scenario k
    assert ENVS["uav_compound"].make(scen).num_envs == 10  # a list as well as a folder


def test_make_passes_the_callers_choices_through(sets):
    vec = ENVS["uav_compound"].make(sets / "uav", num_envs=3, sequential=False, auto_reset=True)
    assert vec.num_envs == 3 and vec.auto_reset is True and vec.core.sequential is False


def test_make_plays_the_split_the_config_names(sets):
    man = json.loads((sets / "enr" / "manifest.json").read_text())
    for split in ("test", "train", "all"):
        vec = ENVS["enroute_pair"].make(sets / "enr", EnroutePairConfig(split=split))
        ids = [str(vec.core.pool.ids[k]) for k in range(vec.num_envs)]
        want = (
            sorted(man["split"][split])
            if split != "all"
            else sorted(s.id for s in read_scenarios(sets / "enr" / "scenarios.jsonl"))
        )
        assert vec.num_envs == len(want) and sorted(ids) == want, split


def test_spaces_are_the_configs_and_a_copy(sets):
    for kind, cfg in (("uav_compound", ENVS["uav_compound"].config(agents=4)), ("enroute_pair", EnroutePairConfig())):
        got = ENVS[kind].spaces(cfg)
        assert got == dict(cfg.spaces) and got["n_agents"] == (4 if kind == "uav_compound" else 2)
        assert ("n_actions" in got) == (kind == "uav_compound") and ("act_dim" in got) == (kind == "enroute_pair")
        got["n_agents"] = 99
        assert cfg.spaces["n_agents"] != 99  # the caller's dict, not the config's


def test_an_unknown_kind_and_a_mixed_set_are_one_line(sets):
    with pytest.raises(Exception, match=r"unknown env kind 'atc'; expected one of enroute_pair, uav_compound"):
        env_kind("atc")
    mixed = read_scenarios(sets / "uav" / "scenarios.jsonl")[:1] + read_scenarios(sets / "enr" / "scenarios.jsonl")[:1]
    with pytest.raises(Exception, match=r"here: expected en-route \(Algorithm 1\) or UAV"):
        scenario_kind(mixed, "here")
    assert scenario_kind(read_scenarios(sets / "enr" / "scenarios.jsonl"), "x") == "enroute_pair"
    import dataclasses

    alien = [
        dataclasses.replace(s, generator="bluesky-random") for s in read_scenarios(sets / "uav" / "scenarios.jsonl")
    ]
    with pytest.raises(Exception, match=r"there: expected .* of one kind, got generators \['bluesky-random'\]"):
        scenario_kind(alien, "there")  # a set of one kind no env plays
    assert np.all([ENVS[k].name == k for k in ENVS])
