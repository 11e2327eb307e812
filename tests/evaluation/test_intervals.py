"""The benchmark's 95 % intervals against hand computations and their defining properties."""

import math

import numpy as np
import pandas as pd
import pytest

from skysep.evaluation.episodes import summary
from skysep.evaluation.intervals import bootstrap_mean, wilson


def test_wilson_against_a_hand_computation():
    """3 of 10 at z = 1.96: centre (0.3 + 0.19208) / 1.38415 = 0.35552, half-width
    1.41602 sqrt(0.021 + 0.0096036) = 0.24772 -> (0.1078, 0.6032) (Wilson 1927; Newcombe 1998 table I
    gives 0.1078-0.6032 for 3/10). 0 of 10 keeps a non-zero upper end, 10 of 10 a lower one < 1."""
    lo, hi = wilson(3, 10)
    assert lo == pytest.approx(0.10779, abs=5e-5) and hi == pytest.approx(0.60322, abs=5e-5)
    lo0, hi0 = wilson(0, 10)
    assert lo0 == 0.0 and hi0 == pytest.approx(0.27753, abs=5e-5)
    lo1, hi1 = wilson(10, 10)
    assert hi1 == 1.0 and lo1 == pytest.approx(1 - 0.27753, abs=5e-5)
    assert all(math.isnan(v) for v in wilson(0, 0))


def test_wilson_narrows_like_one_over_root_n_and_contains_the_share():
    for p in (0.05, 0.5, 0.9):
        widths = []
        for n in (10_000, 1_000_000):
            lo, hi = wilson(p * n, n)
            assert lo < p < hi
            widths.append(hi - lo)
        assert widths[0] / widths[1] == pytest.approx(10.0, rel=0.01)  # the normal limit, 2 z sqrt(p (1 - p) / n)
        assert widths[0] == pytest.approx(2 * 1.959964 * math.sqrt(p * (1 - p) / 10_000), rel=0.01)
        assert wilson(p * 100, 100)[1] - wilson(p * 100, 100)[0] > 9.5 * widths[0]


def test_bootstrap_mean_is_seeded_and_matches_the_normal_interval_on_a_large_sample():
    rng = np.random.default_rng(5)
    x = (rng.random(4000) < 0.3).astype(float)
    a, b = bootstrap_mean(x, seed=1), bootstrap_mean(x, seed=1)
    assert a == b and a != bootstrap_mean(x, seed=2)
    half = 1.959964 * x.std() / math.sqrt(x.size)
    assert a[0] == pytest.approx(x.mean() - half, abs=0.15 * half) and a[1] == pytest.approx(
        x.mean() + half, abs=0.15 * half
    )
    assert bootstrap_mean(np.full(50, 2.5)) == (2.5, 2.5)
    assert all(math.isnan(v) for v in bootstrap_mean([]))


def test_the_summary_carries_the_intervals_of_its_rates():
    """Two policies, 10 episodes of 2 agents each: the solved share's interval is Wilson's of the
    episodes (not of the agent rows), the LoS mean's a bootstrap of the episodes."""
    rows = []
    for pol, solved in (("a", 3), ("b", 10)):
        for e in range(10):
            for agent in range(2):
                rows.append(
                    {
                        "policy": pol,
                        "scenario": f"s{e}",
                        "agent": agent,
                        "solved": e < solved,
                        "decisions_to_clear": 1.0,
                        "decisions_to_resolve": 1.0,
                        "los": float(e >= solved),
                        "nmac": 0.0,
                        "los_s": 0.0,
                        "return": 0.0,
                    }
                )
    s = summary(pd.DataFrame(rows)).set_index("policy")
    assert s.loc["a", "solved_pct"] == pytest.approx(30.0)
    assert s.loc["a", "solved_pct_ci95_lo"] == pytest.approx(10.779, abs=5e-3)
    assert s.loc["a", "solved_pct_ci95_hi"] == pytest.approx(60.322, abs=5e-3)
    assert s.loc["b", "los_per_episode_ci95_lo"] == s.loc["b", "los_per_episode_ci95_hi"] == 0.0
    assert 0.0 < s.loc["a", "los_per_episode_ci95_lo"] < 0.7 < s.loc["a", "los_per_episode_ci95_hi"] <= 1.0


def test_pages_fold_each_rate_and_its_interval_into_one_cell():
    import pandas as pd

    from skysep.report.evaluation import fold_intervals

    f = pd.DataFrame(
        {
            "policy": ["a", "b"],
            "solved_pct": [50.0, float("nan")],
            "solved_pct_ci95_lo": [23.66, float("nan")],
            "solved_pct_ci95_hi": [76.34, float("nan")],
            "return": [-1.5, -2.0],
        }
    )
    shown = fold_intervals(f, digits=3)
    assert list(shown.columns) == ["policy", "solved_pct [95 % CI]", "return"]
    assert shown["solved_pct [95 % CI]"].tolist() == ["50 [23.7, 76.3]", "–"]
    assert shown["return"].tolist() == [-1.5, -2.0]
