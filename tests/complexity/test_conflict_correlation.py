"""Indicators and conflicts (issue 26, point 4): the engine's conflicts at every step of a
complexity run, and their correlation with occupancy and the four indicators."""

import math

import numpy as np
import oracle
import pandas as pd
import pytest
from click.testing import CliRunner
from scipy import stats

from skysep.cli import main
from skysep.complexity.graph import GraphThresholds
from skysep.complexity.timeseries import (
    complexity_timeseries,
    conflict_correlation,
    step_conflicts,
    stream_complexity,
    windowed_complexity,
)
from skysep.conflicts.minima import SeparationMinima
from skysep.scenarios.synthetic import crossing_routes
from skysep.traffic.trajectories import Filters, resample, samples_from_frame
from skysep.units import FT, NM

NM_M, FT_M = 1852.0, 0.3048  # written here, not imported


def _traffic(seed=21, duration_s=1500):
    df = crossing_routes(duration_s=duration_s, sample_s=20.0, radius_nm=50, flights_per_hour=300, seed=seed)
    return samples_from_frame(df)


def test_step_conflicts_are_the_oracles_pairs_and_new_ones_are_counted_where_they_begin():
    s = _traffic()
    grid = resample(s, 10.0, Filters())
    minima = SeparationMinima.enroute(horizontal_m=5 * NM, vertical_m=1000 * FT, lookahead_s=300.0)
    sc = step_conflicts(grid, minima)
    prev = set()
    steps = {k for k in range(grid.n_steps) if k % 6 in (0, 1)}  # pairs of steps: the oracle is a Python loop
    checked_new = 0
    for k in range(grid.n_steps):
        a, b = grid.offsets[k], grid.offsets[k + 1]
        ids = grid.flight_ids[grid.flight[a:b]]
        if k in steps:
            got = oracle.detect_geodetic(
                *(list(getattr(grid, c)[a:b]) for c in ("lat", "lon", "alt", "gs", "trk", "vs")),
                5 * NM_M, 1000 * FT_M, 300.0,
            )  # fmt: skip
            pairs = {tuple(sorted((ids[i], ids[j]))) for i, j in got}
            assert sc.conflicts[k] == len(pairs), k
            assert sc.los_pairs[k] == sum(1 for v in got.values() if v[-1]), k
            if k - 1 in steps or k == 0:
                assert sc.new_conflicts[k] == len(pairs - prev), k
                checked_new += 1
            prev = pairs
    assert sc.conflicts.sum() > 50 and sc.los_pairs.sum() > 0 and checked_new > 20
    assert 0 < sc.new_conflicts.sum() < sc.conflicts.sum()  # a conflict lasts: counted once where it begins
    assert sc.new_conflicts[0] == sc.conflicts[0]  # the first step: everything is new


@pytest.mark.parametrize("max_n, cells", [(1, 1 << 21), (40, 1 << 21), (256, 5_000)])
def test_batched_and_single_step_detection_agree(monkeypatch, max_n, cells):
    """Steps detected one at a time (the pruned sweep), in padded batches, or a mix of both
    (batches cut small): the same counts, onsets and edge keys."""
    import skysep.complexity.timeseries as ts

    grid = resample(_traffic(seed=8), 10.0, Filters())
    minima = SeparationMinima.enroute()
    want = step_conflicts(grid, minima)
    monkeypatch.setattr(ts, "BATCH_MAX_N", max_n)
    monkeypatch.setattr(ts, "BATCH_PAIR_CELLS", cells)
    got = step_conflicts(grid, minima)
    for kind in ("conflicts", "los", "nmac"):
        assert np.array_equal(got.counts[kind], want.counts[kind]) and np.array_equal(got.new[kind], want.new[kind])
        assert np.array_equal(got.first_keys[kind], want.first_keys[kind])
        assert np.array_equal(got.last_keys[kind], want.last_keys[kind])
    assert want.counts["conflicts"].sum() > 100 and np.diff(grid.offsets).max() > 40


@pytest.mark.parametrize("window", [1, 7, 1000])
def test_windows_join_their_conflicts_exactly(window):
    """Streamed or windowed, the conflict columns are the single run's: a conflict spanning a
    window edge is not counted again where the next window starts."""
    s = _traffic(seed=5)
    filters = Filters(fl_min=300.0)
    grid = resample(s, 10.0, filters, 600.0)
    minima = SeparationMinima.enroute()
    th = GraphThresholds()
    whole = complexity_timeseries(grid, th, minima).sector
    assert whole["new_conflicts"].sum() > 10
    got = stream_complexity(s, 10.0, filters, 600.0, th, window, minima=minima).sector
    pd.testing.assert_frame_equal(got, whole)
    res, _ = windowed_complexity(grid, th, window_steps=window, minima=minima)
    pd.testing.assert_frame_equal(res.sector, whole)
    assert "conflicts" not in stream_complexity(s, 10.0, filters, 600.0, th, window).sector


def test_conflict_correlation_is_scipys_per_step_and_per_window():
    rng = np.random.default_rng(3)
    n = 95  # 9 full windows of 10 steps and one of 5
    conf = rng.poisson(3.0, n)
    new = rng.poisson(1.0, n)
    sector = pd.DataFrame(
        {
            "time": np.arange(n) * 60.0,
            "n_aircraft": conf * 2 + rng.integers(0, 5, n),
            "edge_density": rng.random(n),
            "strength": np.where(np.arange(n) % 11 == 0, np.nan, rng.random(n)),  # a few undefined steps
            "clustering": np.full(n, 0.5),  # constant: no correlation defined
            "nnd": -conf + rng.random(n),
            "conflicts": conf,
            "new_conflicts": new,
        }
    )
    out = conflict_correlation(sector, 60.0, 600.0)
    assert list(out.index) == ["n_aircraft", "edge_density", "strength", "clustering", "nnd"]
    for col in ("n_aircraft", "edge_density", "nnd"):
        assert out.loc[col, "per_step_pearson"] == pytest.approx(stats.pearsonr(sector[col], conf)[0], abs=1e-12)
        assert out.loc[col, "per_step_spearman"] == pytest.approx(stats.spearmanr(sector[col], conf)[0], abs=1e-12)
        w = np.arange(n) // 10
        means = np.array([sector[col][w == k].mean() for k in range(10)])
        sums = np.array([new[w == k].sum() for k in range(10)])
        assert out.loc[col, "per_window_pearson"] == pytest.approx(stats.pearsonr(means, sums)[0], abs=1e-12)
        assert out.loc[col, "per_window_spearman"] == pytest.approx(stats.spearmanr(means, sums)[0], abs=1e-12)
    ok = sector["strength"].notna()
    assert out.loc["strength", "per_step_pearson"] == pytest.approx(
        stats.pearsonr(sector["strength"][ok], conf[ok])[0], abs=1e-12
    )
    assert out.loc["n_aircraft", "per_step_pearson"] > 0.5 and out.loc["nnd", "per_step_spearman"] < -0.5
    assert out.loc["clustering"].isna().all()
    assert out.attrs["n_windows"] == 10 and out.attrs["n_steps"] == n
    with pytest.raises(ValueError, match="no conflict columns"):
        conflict_correlation(sector.drop(columns=["conflicts"]), 60.0)
    with pytest.raises(ValueError, match="window_s >= step_s"):
        conflict_correlation(sector, 60.0, 30.0)
    # a window a whole number of steps: 90 s at 60 s steps rounds to 2 steps a window
    assert conflict_correlation(sector, 60.0, 90.0).attrs["n_windows"] == math.ceil(n / 2)


def test_complexity_command_writes_the_correlation_and_its_section(tmp_path):
    df = crossing_routes(duration_s=1800, sample_s=20.0, radius_nm=50, flights_per_hour=300, seed=2)
    df.to_csv(tmp_path / "t.csv", index=False)
    out = tmp_path / "cx"
    args = ["complexity", str(tmp_path / "t.csv"), "--communities-every-s", "0", "--correlation-window-s", "300"]
    r = CliRunner().invoke(main, [*args, "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "conflicts began over the period" in r.output and "Occupancy" in r.output
    corr = pd.read_csv(out / "correlation.csv")
    assert list(corr.columns) == [
        "indicator", "per_step_pearson", "per_step_spearman", "per_window_pearson", "per_window_spearman"
    ]  # fmt: skip
    sector = pd.read_csv(out / "sector.csv")
    assert {"conflicts", "los_pairs", "new_conflicts"} <= set(sector.columns) and sector["conflicts"].sum() > 0
    page = (out / "index.html").read_text(encoding="utf-8")
    assert "Indicators and conflicts" in page and f"{int(sector['new_conflicts'].sum())} conflicts began" in page
    # a larger radius sees more conflicts; --no-conflicts writes none of it
    r = CliRunner().invoke(main, [*args, "--rpz-nm", "10", "--out", str(tmp_path / "cx10")])
    assert r.exit_code == 0, r.output
    assert pd.read_csv(tmp_path / "cx10" / "sector.csv")["conflicts"].sum() > sector["conflicts"].sum()
    r = CliRunner().invoke(main, [*args, "--no-conflicts", "--out", str(tmp_path / "none")])
    assert r.exit_code == 0, r.output
    assert not (tmp_path / "none" / "correlation.csv").exists()
    assert "conflicts" not in pd.read_csv(tmp_path / "none" / "sector.csv").columns
    assert "Indicators and conflicts" not in (tmp_path / "none" / "index.html").read_text(encoding="utf-8")
    for bad, msg in (
        (["--lookahead-s", "0"], "--lookahead-s must be > 0"),
        (["--correlation-window-s", "5"], ">= --step-s"),
    ):
        r = CliRunner().invoke(main, [*args, *bad, "--out", str(tmp_path / "bad")])
        assert r.exit_code == 2 and msg in r.output, r.output
