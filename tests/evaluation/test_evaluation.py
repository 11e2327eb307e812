"""Episode tables and the report's metrics; shipped policies load by name and still resolve."""

import json

import numpy as np
import pandas as pd
import pytest

from skysep.agents.policy import SHIPPED, Policy, load_policy, shipped_path
from skysep.envs.registry import ENVS
from skysep.evaluation.baselines import BaselinePolicy, resolve_policy
from skysep.evaluation.episodes import episode_table, policy_env, summary
from skysep.evaluation.rollout import rollout_policy
from skysep.scenarios.enroute import EnrouteConfig, augment, synthetic_bases
from skysep.scenarios.uav import UavConfig, generate_uav


@pytest.fixture(scope="module")
def enroute_fresh():
    cfg = EnrouteConfig(count=60, n_base=10)
    rng = np.random.default_rng(777)
    return augment(synthetic_bases(cfg, seed=rng), cfg, seed=rng)


def test_episode_table_and_summary_are_consistent(enroute_fresh):
    rows = []
    for name in ("none", "mvp"):
        vec = ENVS["enroute_pair"].make(enroute_fresh)
        pol = BaselinePolicy(name)
        t = episode_table(vec, pol)
        assert len(t) == 2 * len(enroute_fresh) and set(t["agent"]) == {0, 1}
        assert list(t["scenario"][::2]) == [s.id for s in enroute_fresh]  # every scenario once, in order
        ep = rollout_policy(ENVS["enroute_pair"].make(enroute_fresh), pol)
        assert t[t.agent == 0]["los"].tolist() == ep["los"].tolist()
        rows.append(t)
    import pandas as pd

    s = summary(pd.concat(rows)).set_index("policy")
    bins = [c for c in s.columns if c.startswith("solved_in_") and not c.endswith(("_lo", "_hi"))]
    assert len(bins) == 5
    np.testing.assert_allclose(s[bins].sum(axis=1), s["solved_pct"])
    assert s.loc["none", "solved_pct"] == 0 and s.loc["none", "los_per_episode"] > 0.6
    assert s.loc["none", "episodes_with_new_conflicts_pct"] == 0  # no action creates no new conflict
    assert s.loc["mvp", "solved_pct"] > 20 and s.loc["mvp", "track_dist_within_1nm_pct"] <= 100


def test_baselines_and_learned_policies_share_one_protocol():
    for spec in ("none", "random", "mvp", *SHIPPED):
        pol, _ = resolve_policy(spec)
        assert isinstance(pol, Policy), spec
    with pytest.raises(ValueError, match="baseline"):
        BaselinePolicy("hover")


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_shipped_policy_files_are_package_data(name):
    path = shipped_path(name)
    assert path.is_file() and path.stat().st_size < 2_000_000
    pol, meta = load_policy(name)
    if meta.get("teacher"):  # DAgger (skysep distil): its last iteration's fresh scenarios, 2-12 UAVs
        final = meta["summary"]["final"]
        assert final["agreement"] > 0.6 and final["rollout_los"] < 6.0, final
        return
    # held-out LoS per episode at the end of training; dgn-uav-sides' held-out set has intruders on
    # either side (4 agents: MVP 2.5, a constant right turn 0.87)
    assert meta["summary"]["final_eval"]["eval_los"] < (0.4 if name == "dgn-uav-sides" else 0.3)


def test_shipped_dgn_uav_beats_vo_on_fresh_sets_and_its_shield_never_adds_a_los():
    """The DAgger ``dgn-uav`` on fresh either-side sets of 4 and 6 UAVs (seeds of no card family):
    fewer LoS per episode than the velocity obstacle, with only what each UAV senses; behind the
    UAV shield no more than alone (measured, 60 scenarios each: 1.12 / 4.17 alone, 0.87 / 3.52 behind
    the shield, vo 1.98 / 5.60)."""
    from skysep.evaluation.baselines import resolve_policy

    pol, meta = load_policy("dgn-uav")
    shielded, _ = resolve_policy("dgn-uav+shield")
    for n in (4, 6):
        scen = generate_uav(60, UavConfig(agents=n, cpa_side="random"), seed=9100 + n)
        los = {}
        for name, p in (("dgn", pol), ("shield", shielded), ("vo", BaselinePolicy("vo"))):
            vec = ENVS["uav_compound"].make(scen) if name == "vo" else policy_env(meta, scen)
            los[name] = summary(episode_table(vec, p)).iloc[0]["los_per_episode"]
        assert los["dgn"] < 0.85 * los["vo"] and los["shield"] <= los["dgn"], (n, los)


def test_shipped_maddpg_resolves_fresh_enroute_pairs(enroute_fresh):
    pol, meta = load_policy("maddpg-enroute")
    t = episode_table(policy_env(meta, enroute_fresh), pol)
    s = summary(t).iloc[0]
    mvp = summary(episode_table(ENVS["enroute_pair"].make(enroute_fresh), BaselinePolicy("mvp"))).iloc[0]
    assert s["solved_pct"] >= 93.0 and s["solved_pct"] > mvp["solved_pct"]
    assert s["nmac_per_episode"] == 0


def test_shipped_dgn_on_fresh_compound_conflicts_any_n():
    """``dgn-uav-v1`` (the report's reward; ``dgn-uav`` before issue #25) on fresh sets of 3, 4
    and 6 UAVs against no action: under the report's rule (an
    episode ends after 5 clear decisions, no fly-out) within the bounds it was shipped with; judged
    after the 120 s fly-out (issue 24) it loses separation more often (measured 0.18, 0.51 and 3.15
    LoS per episode where the report's rule gives 0.09, 0.08, 0.25), still far below no action."""
    from dataclasses import replace

    pol, meta = load_policy("dgn-uav-v1")
    for n, bound, share in ((3, 0.2, 0.1), (4, 0.3, 0.15), (6, 1.0, 0.4)):
        scen = generate_uav(150, UavConfig(agents=n), seed=4242 + n)
        for flyout_s in (0.0, 120.0):
            learned = policy_env(meta, scen)
            assert learned.config.flyout_s == 120.0  # a policy file without the field plays by the new rule
            vec = ENVS["uav_compound"].make(scen, replace(learned.config, flyout_s=flyout_s))
            s = summary(episode_table(vec, pol)).iloc[0]
            plain = replace(ENVS["uav_compound"].scenario_config(scen), flyout_s=flyout_s)
            none = summary(episode_table(ENVS["uav_compound"].make(scen, plain), BaselinePolicy("none"))).iloc[0]
            if flyout_s == 0.0:
                assert s["los_per_episode"] <= bound and s["los_per_episode"] < 0.2 * none["los_per_episode"], n
            else:
                assert s["los_per_episode"] < share * none["los_per_episode"], n
            assert pol.attention is not None and pol.attention[-1].shape[-1] == n


def test_cli_evaluate_and_replay(tmp_path):
    from click.testing import CliRunner

    from skysep.cli import main
    from skysep.jobs.generate import generate_set

    generate_set("uav", tmp_path / "u", count=12, agents=3, seed=9)
    out = tmp_path / "ev"
    r = CliRunner().invoke(
        main, ["evaluate", "none", "mvp", "dgn-uav", "--scenarios", str(tmp_path / "u"), "--out", str(out)]
    )
    assert r.exit_code == 0, r.output
    for name in (
        "index.html",
        "summary.csv",
        "episodes.csv",
        "scenarios.jsonl",
        "config.json",
        "fig07_decisions_to_solve.png",
        "fig12_los.png",
        "fig13_14_actions.png",
        "fig11_training_return.png",
    ):
        assert (out / name).is_file(), name
    index = (out / "index.html").read_text(encoding="utf-8")
    assert "Solved (%) [95 % CI]" in index and "_ci95_lo</th>" not in index  # one cell per rate and interval
    r = CliRunner().invoke(main, ["replay", str(out), "--episode", "3", "--policy", "mvp"])
    assert r.exit_code == 0, r.output
    page = next(out.glob("replay-mvp-uav-03.html")).read_text()  # one numbering: episode 3 is uav-03
    data = page.split('type="application/json">')[1].split("</script>")[0]
    assert '"policy":"mvp"' in data and "</" not in data  # the embedded JSON cannot close its script tag
    assert '"scenario":"uav-03"' in data
    r = CliRunner().invoke(main, ["replay", str(out), "--episode", "uav-12", "--policy", "mvp"])
    assert r.exit_code == 0 and (out / "replay-mvp-uav-12.html").is_file(), r.output
    for bad in ("99", "0", "uav-13", "-1"):
        r = CliRunner().invoke(main, ["replay", str(out), "--episode", bad])
        assert r.exit_code == 2 and "uav-01 .. uav-12" in r.output and "[1, 12]" in r.output, (bad, r.output)
    r = CliRunner().invoke(
        main, ["evaluate", "maddpg-enroute", "--scenarios", str(tmp_path / "u"), "--out", str(tmp_path / "x")]
    )
    assert r.exit_code == 2 and "trained on enroute_pair scenarios" in r.output
    assert not (tmp_path / "x").exists()  # nothing half-written
    r = CliRunner().invoke(
        main, ["evaluate", "nosuch", "--scenarios", str(tmp_path / "u"), "--out", str(tmp_path / "x")]
    )
    assert r.exit_code == 2 and "not a baseline" in r.output
    # the held-out split only: exactly the manifest's test ids, in the episode table and config
    test_ids = json.loads((tmp_path / "u" / "manifest.json").read_text())["split"]["test"]
    r = CliRunner().invoke(
        main, ["evaluate", "none", "--split", "test", "--scenarios", str(tmp_path / "u"), "--out", str(tmp_path / "t")]
    )
    assert r.exit_code == 0, r.output
    played = pd.read_csv(tmp_path / "t" / "episodes.csv")["scenario"]
    assert sorted(played.unique()) == sorted(test_ids) and 0 < len(test_ids) < 12
    assert json.loads((tmp_path / "t" / "config.json").read_text())["split"] == "test"
    assert "(the test split)" in (tmp_path / "t" / "index.html").read_text(encoding="utf-8")
    r = CliRunner().invoke(
        main, ["evaluate", "none", "--split", "test", "--scenarios", str(tmp_path / "u" / "scenarios.jsonl"),
               "--out", str(tmp_path / "t2")],
    )  # fmt: skip
    assert r.exit_code == 0, r.output  # the manifest beside the file
    (tmp_path / "lone").mkdir()
    (tmp_path / "lone" / "scenarios.jsonl").write_bytes((tmp_path / "u" / "scenarios.jsonl").read_bytes())
    r = CliRunner().invoke(
        main,
        ["evaluate", "none", "--split", "test", "--scenarios", str(tmp_path / "lone"), "--out", str(tmp_path / "t3")],
    )
    assert r.exit_code == 2 and "needs the manifest.json" in r.output and "Traceback" not in r.output


def test_shipped_dgn_sides_resolves_intruders_on_either_side():
    """On sets whose intruders pass on either side no one-sided rule works: dgn-uav-v1 (trained on
    the report's one-sided sets, close to a constant right turn there) loses separation far more
    often than dgn-uav-sides, which reads each neighbour's CPA side -- under the report's rule (no
    fly-out), which it was trained for. Judged after the 120 s fly-out (issue 24) it is no longer
    better: 1.65 / 2.11 LoS per episode at 3 / 4 agents (10.7 / 8.7 % solved) against dgn-uav's
    1.02 / 2.06 and no action's 2.75 / 4.89 -- its resolutions come undone once it steers back."""
    from dataclasses import replace

    pol, meta = load_policy("dgn-uav-sides")
    one_sided, m1 = load_policy("dgn-uav-v1")
    assert meta["env"]["config"]["cpa_side_feature"] is True
    for n in (3, 4):
        scen = generate_uav(150, UavConfig(agents=n, cpa_side="random"), seed=777 + n)
        report_rule = [
            ENVS["uav_compound"].make(scen, replace(policy_env(m, scen).config, flyout_s=0.0)) for m in (meta, m1)
        ]
        s = summary(episode_table(report_rule[0], pol)).iloc[0]
        r = summary(episode_table(report_rule[1], one_sided)).iloc[0]
        assert s["los_per_episode"] < 0.7 * r["los_per_episode"] and s["los_per_episode"] < 0.45, (n, s, r)


@pytest.mark.parametrize("name, sign", [("turn-right", 1.0), ("turn-left", -1.0)])
def test_the_constant_turn_baselines_turn_every_agent_every_decision(name, sign, enroute_fresh):
    """``turn-right`` / ``turn-left`` as policies of ``skysep evaluate``: every UAV's track moves by
    exactly 15 deg a decision (it turns at >= 34 deg/s at 15 kt or less, so each turn completes), every en-route
    agent's by 10 deg at nominal speed, and the surrounding traffic holds its course."""
    pol, meta = resolve_policy(name)
    assert meta is None and pol.name == name
    uav = ENVS["uav_compound"].make(generate_uav(4, UavConfig(agents=3), seed=2))
    obs, info = uav.reset(0)
    for _ in range(3):
        trk0 = uav.core.state.trk.copy()
        uav.step(pol.act(obs, info.get("adjacency"), env=uav))
        turned = np.degrees(np.mod(uav.core.state.trk - trk0 + np.pi, 2 * np.pi) - np.pi)
        np.testing.assert_allclose(turned, sign * 15.0, atol=1e-3)  # + the great circle's drift, ~3e-5 deg
    er = ENVS["enroute_pair"].make(enroute_fresh[:8])
    obs, info = er.reset(0)
    trk0, gs0 = er.core.state.trk.copy(), er.core.state.gs.copy()
    er.step(pol.act(obs, None, env=er))
    turned = np.degrees(np.mod(er.core.state.trk - trk0 + np.pi, 2 * np.pi) - np.pi)
    active = er.core.state.active
    np.testing.assert_allclose(turned[:, :2], sign * 10.0, atol=0.05)  # + the great circle's own drift
    assert np.abs(turned[:, 2:][active[:, 2:]]).max() < 0.05
    np.testing.assert_allclose(er.core.state.gs[:, :2], gs0[:, :2], rtol=1e-12)


def test_a_mixed_n_set_from_the_cli_is_evaluated_without_its_padding(tmp_path):
    """`generate uav --agents 2-5` makes one set of 2 to 5 UAVs; evaluating it (a baseline and the
    shipped DGN, any N) plays every scenario with 5 slots but writes one row per real UAV, with the
    episode's agent count; a bad range or a range with --clusters is one clear line."""
    from click.testing import CliRunner

    from skysep.cli import main
    from skysep.jobs.evaluate import evaluate

    run = lambda *a: CliRunner().invoke(main, ["generate", "uav", *a])  # noqa: E731
    r = run("--count", "16", "--agents", "2-5", "--seed", "2", "--out", str(tmp_path / "mix"))
    assert r.exit_code == 0, r.output
    scen = [json.loads(line) for line in (tmp_path / "mix" / "scenarios.jsonl").read_text().splitlines()]
    sizes = [len(s["aircraft"]) for s in scen]
    assert len(set(sizes)) >= 3 and max(sizes) <= 5
    res = evaluate(["vo", "dgn-uav"], tmp_path / "mix", tmp_path / "ev", replays=0)
    ep = pd.read_csv(tmp_path / "ev" / "episodes.csv")
    for name in ("vo", "dgn-uav"):
        mine = ep[ep["policy"] == name]
        assert len(mine) == sum(sizes)
        assert (mine.groupby("scenario")["agents"].first().to_numpy() == np.array(sizes)).all()
    assert set(res["summary"]["policy"]) == {"vo", "dgn-uav"}
    for bad, msg in (
        (("--agents", "5-2"), "HI must be >= LO"),
        (("--agents", "2-4", "--clusters", "3"), "one --agents"),
    ):
        r = run("--count", "4", *bad, "--out", str(tmp_path / "bad"))
        assert r.exit_code != 0 and msg in r.output and "Traceback" not in r.output
