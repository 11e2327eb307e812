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


def test_wilson_is_exactly_one_at_n_successes_where_the_formula_rounds_below():
    # at n = 13 the formula's upper end is 0.9999999999999999, at n = 9 1.0000000000000002
    for n in (1, 9, 13, 15, 17, 19):
        lo, hi = wilson(n, n)
        assert hi == 1.0 and 0.0 < lo < 1.0, n
        lo, hi = wilson(0, n)
        assert lo == 0.0 and 0.0 < hi < 1.0, n


def test_wilson_of_one_trial_and_of_one_success_by_hand():
    z = 1.959963984540054
    for k, n in ((1, 1), (0, 1), (1, 10), (1, 2), (2, 3)):
        p = k / n
        centre = (p + z * z / (2 * n)) / (1 + z * z / n)
        half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
        want_lo = 0.0 if k == 0 else centre - half
        want_hi = 1.0 if k == n else centre + half
        got = wilson(k, n)
        assert got == pytest.approx((want_lo, want_hi), rel=1e-12, abs=1e-15), (k, n)
        assert (got[0] > 0) == (k > 0) and (got[1] < 1) == (k < n)
    assert all(math.isnan(v) for v in wilson(0, 0)) and all(math.isnan(v) for v in bootstrap_mean([]))


def test_bootstrap_defaults_are_seed_0_and_2000_resamples_in_float64():
    x = np.random.default_rng(3).exponential(0.7, 157)  # continuous: every resample count moves the percentiles
    assert bootstrap_mean(x) == bootstrap_mean(x, seed=0, n_boot=2000)
    assert bootstrap_mean(x) != bootstrap_mean(x, seed=1) and bootstrap_mean(x) != bootstrap_mean(x, n_boot=2001)
    # float32 input is averaged in float64: the same interval as the float64 copy, to the bit
    y = np.random.default_rng(4).random(301).astype(np.float32) * 1e4
    assert bootstrap_mean(y) == bootstrap_mean(y.astype(np.float64))


@pytest.mark.parametrize("n, n_boot", [(157, 2000), (100_003, 97)])  # one batch; three (39, 39, 19 rows)
def test_bootstrap_equals_one_resampling_by_hand(n, n_boot):
    """The chunks bound memory only: the interval is that of one (n_boot, n) draw of the seed's
    generator, means per row, 2.5 and 97.5 percentiles (numpy's default interpolation)."""
    x = np.random.default_rng(n).gamma(0.5, 2.0, n)
    for seed in (0, 7):
        idx = np.random.default_rng(seed).integers(0, n, (n_boot, n))
        means = x[idx].mean(axis=1)
        want = (float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5)))
        bootstrap_mean(np.zeros(n) + 5.0, seed=seed, n_boot=n_boot)  # a call before: no stale memory helps
        assert bootstrap_mean(x, seed=seed, n_boot=n_boot) == want
