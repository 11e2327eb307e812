"""skysep whatif (issue 26, point 3): recorded traffic flown again with a resolution policy."""

import json
import math

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from skysep.cli import main
from skysep.complexity.timeseries import step_conflicts
from skysep.errors import InputError
from skysep.evaluation.whatif import WhatIfConfig, run_whatif
from skysep.traffic.trajectories import samples_from_frame

EARTH_NM = 3440.065
T = np.arange(0.0, 3601.0, 10.0)


def meridian(fid, lat0, lon, north_kt, fl, t=T):
    """Along a meridian (a great circle) at a constant speed: what the env flies straight, exactly."""
    return pd.DataFrame(
        {"flight_id": fid, "time": t, "lat": lat0 + np.degrees(north_kt * t / 3600.0 / EARTH_NM), "lon": lon,
         "alt_ft": fl * 100.0}
    )  # fmt: skip


def head_on(t_meet=1800.0, speed=450.0):
    """NORTH1 and SOUTH1 meet head-on over 47 N 8 E at ``t_meet`` at FL330; FAR1 flies alone far north."""
    d = np.degrees(speed * t_meet / 3600.0 / EARTH_NM)
    return pd.concat(
        [
            meridian("NORTH1", 47.0 - d, 8.0, speed, 330),
            meridian("SOUTH1", 47.0 + d, 8.0, -speed, 330),
            meridian("FAR1", 52.0, 12.0, 420.0, 350),
        ],
        ignore_index=True,
    )


def _rows(grid, fid):
    f = int(np.flatnonzero(grid.flight_ids == fid)[0])
    sel = grid.flight == f
    return grid.times[grid.step[sel]], {c: getattr(grid, c)[sel] for c in ("lat", "lon", "alt", "gs", "trk")}


def test_no_action_flies_the_record_and_a_resolution_clears_the_loss_of_separation():
    s = samples_from_frame(head_on())
    # a head-on closure of 900 kt: LoS 20 s before the meeting, at 1780 s; the first 15 s decision
    # that predicts it with a 300 s look-ahead is 1485 s (1470 s: t_in 310 s)
    none = run_whatif(s, WhatIfConfig(policy="none"))
    res = none.resolutions
    assert sorted(res.flight_id) == ["NORTH1", "SOUTH1"] and (res.time == 1485.0).all()
    assert (res.episode_los > 0).all() and not res.solved.any()  # doing nothing loses separation
    # no action: the flown traffic is the record (the env flies great circles, as these are)
    t0, r0 = _rows(none.before, "NORTH1")
    t1, r1 = _rows(none.after, "NORTH1")
    assert np.array_equal(t0, t1)
    assert np.abs(r1["lat"] - r0["lat"]).max() * 6.371e6 < 1.0  # metres
    assert (
        np.abs(res.extra_nm).max() < 1e-3 and np.abs(res.delay_s).max() < 0.1 and np.abs(res.extra_fuel_kg).max() < 0.1
    )
    minima = WhatIfConfig().minima
    before = step_conflicts(none.before, minima)
    assert before.new["los"].sum() == 1 and step_conflicts(none.after, minima).new["los"].sum() == 1

    mvp = run_whatif(s, WhatIfConfig(policy="mvp"))
    assert sorted(mvp.resolutions.flight_id) == ["NORTH1", "SOUTH1"] and mvp.resolutions.solved.all()
    after = step_conflicts(mvp.after, minima)
    assert after.new["los"].sum() == 0 and after.new["nmac"].sum() == 0
    r = mvp.resolutions.set_index("flight_id")
    assert (r.extra_nm > 0.05).all() and (r.delay_s > 0).all() and (r.extra_fuel_kg > 0).all() and r.rejoined.all()
    # the aircraft nobody handed over flies exactly its record
    ta, ra = _rows(mvp.after, "FAR1")
    tb, rb = _rows(mvp.before, "FAR1")
    assert np.array_equal(ta, tb) and all(np.array_equal(ra[c], rb[c]) for c in ra)
    # back on its route: long after the rejoin it is where the record was `delay` earlier
    t, rr = _rows(mvp.after, "NORTH1")
    late = t > 1485.0 + 15.0 * r.loc["NORTH1", "decisions"] + 300.0 + 120.0
    tb, rb = _rows(mvp.before, "NORTH1")
    shifted = np.interp(t[late] - r.loc["NORTH1", "delay_s"], tb, rb["lat"])
    assert late.sum() > 10 and np.abs(rr["lat"][late] - shifted).max() * 6.371e6 < 1.0
    assert np.abs(rr["lon"][late] - math.radians(8.0)).max() < 1e-9  # on the meridian again


def test_whatif_command_writes_its_folder_and_refuses_in_one_line(tmp_path):
    head_on().to_csv(tmp_path / "day.csv", index=False)
    out = tmp_path / "wi"
    r = CliRunner().invoke(main, ["whatif", str(tmp_path / "day.csv"), "--policy", "mvp", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "losses of separation: 1 as recorded -> 0 resolved" in r.output
    for name in ("comparison.csv", "resolutions.csv", "sector_before.csv", "sector_after.csv", "flown.parquet",
                 "series.png", "map.png", "index.html", "config.json"):  # fmt: skip
        assert (out / name).is_file(), name
    comp = pd.read_csv(out / "comparison.csv").set_index("measure")
    assert comp.loc["los", "before"] == 1 and comp.loc["los", "after"] == 0 and comp.loc["los", "change"] == -1
    page = (out / "index.html").read_text(encoding="utf-8")
    assert "Before and after" in page and "<b>mvp</b>" in page and "Losses of separation (pairs)" in page
    assert json.loads((out / "config.json").read_text())["policy"] == "mvp"
    # the flown traffic is a trajectory table: complexity reads it
    r = CliRunner().invoke(main, ["complexity", str(out / "flown.parquet"), "--out", str(tmp_path / "cx")])
    assert r.exit_code == 0, r.output
    # a period: only its decisions are flown
    r = CliRunner().invoke(
        main,
        ["whatif", str(tmp_path / "day.csv"), "--policy", "mvp", "--period", "0", "1200", "--out", str(tmp_path / "p")],
    )
    assert r.exit_code == 0, r.output
    assert pd.read_csv(tmp_path / "p" / "sector_before.csv")["time"].max() <= 1200
    assert len(pd.read_csv(tmp_path / "p" / "resolutions.csv")) == 0  # the conflict comes later
    for args, msg in (
        ([], "give TRAJECTORIES or --sample"),
        ([str(tmp_path / "day.csv"), "--sample", "switzerland"], "give TRAJECTORIES or --sample"),
        ([str(tmp_path / "day.csv"), "--policy", "dgn-uav"], "resolves uav_compound conflicts, not en-route pairs"),
        ([str(tmp_path / "day.csv"), "--period", "900", "100"], "START must be before END"),
        ([str(tmp_path / "day.csv"), "--rejoin-s", "0"], "rejoin_s must be a finite number > 0"),
    ):
        r = CliRunner().invoke(main, ["whatif", *args, "--out", str(tmp_path / "bad")])
        lines = [line for line in r.output.splitlines() if line.startswith("error:")]
        assert r.exit_code == 2 and len(lines) == 1 and msg in lines[0] and "Traceback" not in r.output, r.output
        assert not (tmp_path / "bad").exists()
    with pytest.raises(InputError, match="radius_nm must be a finite number > 0"):
        WhatIfConfig(radius_nm=float("nan"))


def test_hand_overs_in_small_batches_and_few_neighbours_fly_the_same(monkeypatch):
    """Two pairs handed over at the same decision: played as one batch or one at a time (the
    episodes padded to different lengths), the same resolutions and the same flown traffic."""
    import skysep.evaluation.whatif as wi

    two = head_on()
    other = head_on()
    other = other[other.flight_id != "FAR1"].assign(
        flight_id=lambda d: d.flight_id.str.replace("1", "2"), lon=lambda d: d.lon + 3.0
    )
    s = samples_from_frame(pd.concat([two, other], ignore_index=True))
    whole = run_whatif(s, WhatIfConfig(policy="mvp"))
    assert sorted(whole.resolutions.flight_id) == ["NORTH1", "NORTH2", "SOUTH1", "SOUTH2"]
    assert whole.resolutions.time.nunique() == 1  # both pairs at one decision: one batch
    monkeypatch.setattr(wi, "BATCH_PAIRS", 1)
    single = run_whatif(s, WhatIfConfig(policy="mvp"))
    pd.testing.assert_frame_equal(single.resolutions, whole.resolutions)
    assert np.array_equal(single.after.lat, whole.after.lat) and np.array_equal(
        single.after.offsets, whole.after.offsets
    )
    monkeypatch.setattr(wi, "MAX_SURROUNDING", 0)  # the pair alone in its episode: still resolved
    alone = run_whatif(s, WhatIfConfig(policy="mvp"))
    assert step_conflicts(alone.after, WhatIfConfig().minima).new["los"].sum() == 0
