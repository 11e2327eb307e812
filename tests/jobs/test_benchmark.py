"""``skysep benchmark``: the card's shape, its determinism and its files (a tiny size)."""

import numpy as np
import pandas as pd
import pytest

from skysep.jobs import benchmark as bench


@pytest.fixture(scope="module")
def card_run(tmp_path_factory):
    """One card of 4 scenarios per family (the default suite), shared by the tests."""
    mp = pytest.MonkeyPatch()
    mp.setitem(bench.SIZES, "small", 4)
    out = tmp_path_factory.mktemp("bench") / "card"
    try:
        return out, bench.run_benchmark(out, size="small")["card"]
    finally:
        mp.undo()


def test_the_card_has_every_family_and_policy_with_intervals_and_compute(card_run):
    out, card = card_run
    want = [(f.name, p) for f in bench.SUITES["default"] for p in bench.POLICIES[f.kind]]
    assert list(zip(card["family"], card["policy"])) == want
    assert (card["episodes"] == 4).all() and (card["ms_per_decision"] > 0).all()
    for col in ("solved_pct", "los_per_episode", "nmac_per_episode"):
        assert (card[col + "_ci95_lo"] <= card[col] + 1e-12).all() and (
            card[col] <= card[col + "_ci95_hi"] + 1e-12
        ).all()
    assert {p.name for p in out.iterdir()} >= {"card.csv", "card.png", "index.html", "config.json"} | {
        f"family-{f.name}.csv" for f in bench.SUITES["default"]
    }
    fam = pd.read_csv(out / "family-uav-3-either-side.csv")
    mine = card[card["family"] == "uav-3-either-side"].reset_index(drop=True)
    np.testing.assert_allclose(fam["los_per_episode"], mine["los_per_episode"])
    page = (out / "index.html").read_text(encoding="utf-8")
    assert all(f.name in page for f in bench.SUITES["default"]) and "Solved (%)" in page and "[95 % CI]" in page
    none = card[(card["family"] == "uav-3-one-side") & (card["policy"] == "none")].iloc[0]
    assert none["solved_pct"] == 0 and none["los_per_episode"] > 1  # Algorithm 2's conflicts, unmitigated


def test_the_same_card_twice_and_bad_options(tmp_path, card_run, monkeypatch):
    """The card's seeds are fixed: a second run of one UAV and the en-route family gives the same rows."""
    monkeypatch.setitem(bench.SIZES, "small", 4)
    fams = {f.name: f for f in bench.SUITES["default"]}
    monkeypatch.setitem(bench.SUITES, "default", (fams["uav-3-either-side"], fams["enroute-pairs"]))
    again = bench.run_benchmark(tmp_path / "a", size="small")["card"].drop(columns="ms_per_decision")
    first = card_run[1][card_run[1]["family"].isin(["uav-3-either-side", "enroute-pairs"])]
    pd.testing.assert_frame_equal(again, first.drop(columns="ms_per_decision").reset_index(drop=True))
    from skysep.errors import InputError

    with pytest.raises(InputError, match="--size must be one of"):
        bench.run_benchmark(tmp_path / "c", size="huge")
    with pytest.raises(InputError, match="--suite must be one of"):
        bench.run_benchmark(tmp_path / "c", suite="nope")


def test_the_mixed_and_dense_families_and_the_by_agents_table(card_run):
    """The mixed-N family holds several agent counts in one set and its by-agents table splits the
    same episodes (counts add up); the dense family's scenarios hold four compound conflicts."""
    out, card = card_run
    fams = {f.name: f for f in bench.SUITES["default"]}
    mixed = fams["uav-mixed-2-12"].scenarios(40)
    assert len({s.state.n for s in mixed}) >= 5 and min(s.state.n for s in mixed) >= 2
    assert max(s.state.n for s in mixed) <= 12
    dense = fams["uav-dense-4x3"].scenarios(3)
    assert all(s.state.n == 12 and len(s.conflicts) == 8 for s in dense)
    by = pd.read_csv(out / "family-uav-mixed-2-12-by-agents.csv")
    total = card[card["family"] == "uav-mixed-2-12"].set_index("policy")["episodes"]
    assert (by.groupby("policy")["episodes"].sum().reindex(total.index) == total).all()
    assert "los_severity_mean" in card and card["los_severity_mean"].between(0, 1).all()
