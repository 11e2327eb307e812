"""Algorithm 1 from recorded traffic (issue 26): base scenarios found in a trajectory table, a
time-of-day split, and ``skysep generate enroute --traffic | --sample``."""

import json
import math

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from skysep import SeparationMinima, detect
from skysep.cli import main
from skysep.scenarios.enroute import EnrouteConfig, bases_from_traffic, split_by_time
from skysep.scenarios.io import read_scenarios
from skysep.scenarios.scenario import Scenario
from skysep.scenarios.synthetic import crossing_routes
from skysep.traffic import performance
from skysep.traffic.trajectories import Filters, samples_from_frame

EARTH_NM = 3440.065  # mean earth radius in NM (written here, not imported)
T0 = pd.Timestamp("2026-12-18T06:00:00Z")


def straight(fid, lat0, lon0, east_kt, north_kt, fl, t_s):
    """A flight flying a constant east/north speed on the flat-earth plane of (lat0, lon0), sampled at t_s."""
    t = np.asarray(t_s, float)
    north_nm, east_nm = north_kt * t / 3600.0, east_kt * t / 3600.0
    lat = lat0 + np.degrees(north_nm / EARTH_NM)
    lon = lon0 + np.degrees(east_nm / (EARTH_NM * math.cos(math.radians(lat0))))
    return pd.DataFrame({"flight_id": fid, "time": t, "lat": lat, "lon": lon, "alt_ft": fl * 100.0})


def crossing_pair(t_cross, fl=300, lat=47.0, lon=8.0, speed=450.0, span=(0.0, 3600.0)):
    """Two flights at ``speed`` kt, one east-bound and one north-bound, over (lat, lon) at ``t_cross`` s."""
    t = np.arange(span[0], span[1] + 1, 10.0)
    d = speed * (t_cross - 0.0) / 3600.0  # NM flown before the crossing
    a = straight("EAST1", lat, lon - np.degrees(d / (EARTH_NM * math.cos(math.radians(lat)))), speed, 0.0, fl, t)
    b = straight("NORTH1", lat - np.degrees(d / EARTH_NM), lon, 0.0, speed, fl, t)
    return pd.concat([a, b], ignore_index=True)


def test_a_crossing_pair_is_one_base_at_the_first_snapshot_that_sees_it():
    # LoS starts when the distance sqrt(2) x 450 kt x (1800 - t) is 5 NM: t = 1771.7 s; with a
    # 300 s look-ahead the first 60 s snapshot that predicts it is 1500 s (1440 s: t_in 331.7 s)
    df = crossing_pair(1800.0)
    bases = bases_from_traffic(samples_from_frame(df), snapshot_s=60.0)
    assert len(bases) == 1  # the pair is in conflict at 25 snapshots: taken once
    b = bases[0]
    assert b.params["pair"] == ["EAST1", "NORTH1"] and b.params["time_s"] == 1500.0
    assert b.state.n == 2 and list(b.state.id) == ["EAST1", "NORTH1"]
    # the state is the traffic then: 1500 s x 450 kt = 187.5 NM flown, 37.5 NM (300 s) before the crossing
    assert np.degrees(b.state.lat[0]) == pytest.approx(47.0, abs=1e-3)
    c = detect(b.state, SeparationMinima.enroute(lookahead_s=300.0))
    assert len(c) == 1 and c.t_in[0] == pytest.approx(271.7, abs=1.0)
    # a 30 s snapshot sees it at 1500 s as well (1470 s: 301.7 s), a 120 s one only at 1560 s
    assert [x.params["time_s"] for x in bases_from_traffic(samples_from_frame(df), snapshot_s=30.0)] == [1500.0]
    assert [x.params["time_s"] for x in bases_from_traffic(samples_from_frame(df), snapshot_s=120.0)] == [1560.0]


def test_bases_follow_the_flight_level_filter_and_keep_only_clean_pairs():
    df = crossing_pair(1800.0, fl=240)  # below FL250: not en-route traffic
    assert bases_from_traffic(samples_from_frame(df)) == []
    assert len(bases_from_traffic(samples_from_frame(df), filters=Filters(fl_min=None))) == 1
    # a third aircraft converging on the same point: the pair is in another conflict, no clean base
    t = np.arange(0.0, 3601.0, 10.0)
    d = 450.0 * 1800.0 / 3600.0
    third = straight("WEST1", 47.0, 8.0 + np.degrees(d / (EARTH_NM * math.cos(math.radians(47.0)))), -450.0, 0, 300, t)
    assert bases_from_traffic(samples_from_frame(pd.concat([df, third], ignore_index=True))) == []


def test_surrounding_traffic_in_conflict_over_the_episode_is_dropped():
    # the pair crosses at 1800 s (base at 1500 s). Two more aircraft at 250 kt, FL320, cross 47.3 N 8 E
    # at 2700 s: at 1500 s they are 83 NM out, 49 and 75 NM from EAST1, their LoS 1,149 s ahead --
    # beyond the 300 s look-ahead, inside the 22 min episode: both dropped. A fifth one, 5,000 ft
    # above EAST1 on its track, is in conflict with nobody: it stays.
    df = crossing_pair(1800.0)
    late = crossing_pair(2700.0, fl=320, lat=47.3, speed=250.0)
    late["flight_id"] = late["flight_id"].str.replace("1", "2")
    above = crossing_pair(1800.0, fl=350).query("flight_id == 'EAST1'").assign(flight_id="ABOVE")
    bases = bases_from_traffic(samples_from_frame(pd.concat([df, late, above], ignore_index=True)))
    first = [b for b in bases if b.params["pair"] == ["EAST1", "NORTH1"]]
    assert len(first) == 1 and list(first[0].state.id[2:]) == ["ABOVE"]
    # with a 15 min clean horizon the late pair is not in view (LoS 1,149 s ahead): both kept
    cfg = EnrouteConfig(clean_horizon_s=900.0)
    first = [
        b
        for b in bases_from_traffic(samples_from_frame(pd.concat([df, late, above])), cfg)
        if b.params["pair"][0] == "EAST1"
    ]
    assert sorted(first[0].state.id[2:]) == ["ABOVE", "EAST2", "NORTH2"]


def test_unknown_types_fly_as_the_fleet_type_of_their_level():
    t = performance.enroute_types(
        ["A320", "", "C56X", "B738", "zz"], np.array([330, 380, 300, 390, 200]) * 100 * 0.3048
    )
    assert list(t) == ["A320", "A333", "A320", "B738", "A320"]  # B738 is in OpenAP; FL200 clamps to FL250


def _scen(i, base):
    return Scenario(id=f"s{i}", state=None, base=base)


def test_the_time_of_day_split_never_shares_a_block():
    rng = np.random.default_rng(0)
    hours = rng.integers(0, 24, 60)
    days = rng.integers(0, 3, 60)  # the same hour on another day is the same block of the day
    times = {
        f"b{k}": float(T0.normalize().timestamp() + d * 86400 + h * 3600 + 1800)
        for k, (h, d) in enumerate(zip(hours, days))
    }
    scen = [_scen(i, f"b{i % 60}") for i in range(300)]
    train, test, blocks = split_by_time(scen, times, 0.2, 3600.0, "iso", seed=1)
    assert set(train).isdisjoint(test) and len(train) + len(test) == 300
    hour = {s.id: int(hours[int(s.base[1:])]) for s in scen}
    assert {hour[i] for i in train}.isdisjoint({hour[i] for i in test}) and sorted({hour[i] for i in test}) == blocks
    assert 0.2 <= len(test) / 300 < 0.2 + (np.bincount(hours).max() * 5) / 300  # stops at the first block past 20 %
    assert split_by_time(scen, times, 0.2, 3600.0, "iso", seed=1) == (train, test, blocks)
    assert split_by_time(scen, times, 0.2, 3600.0, "iso", seed=2) != (train, test, blocks)
    # tables in seconds: the block of the time itself (no day wrap)
    sec = {"a": 100.0, "b": 86400.0 + 100.0}
    tr, te, bl = split_by_time([_scen(0, "a"), _scen(1, "b")], sec, 0.5, 3600.0, "seconds", seed=0)
    assert len(tr) == len(te) == 1 and bl in ([0], [24])
    with pytest.raises(ValueError, match="one time block"):
        split_by_time([_scen(0, "a"), _scen(1, "b")], sec, 0.5, 3600.0, "iso", seed=0)  # both at 00:01 UTC
    assert split_by_time([_scen(0, "a")], sec, 0.0, 3600.0, "iso") == (["s0"], [], [])


def _traffic_csv(path, hours=3.0, seed=1):
    """Crossing-route traffic in the traffic library's column names, ISO times, two gap rows."""
    df = crossing_routes(duration_s=hours * 3600, sample_s=30, flights_per_hour=150, seed=seed)
    out = pd.DataFrame(
        {
            "timestamp": (T0 + pd.to_timedelta(df.time, unit="s")).dt.strftime("%Y-%m-%dT%H:%M:%SZ"),
            "icao24": df.flight_id.str.lower(),
            "callsign": "CS" + df.flight_id.str[2:],
            "latitude": df.lat,
            "longitude": df.lon,
            "altitude": df.alt_ft,
        }
    )
    out.loc[[5, 17], "latitude"] = np.nan  # ADS-B rows without position: dropped and counted
    out.to_csv(path, index=False)
    return path


def test_generate_enroute_from_a_traffic_table(tmp_path):
    src = _traffic_csv(tmp_path / "day.csv")
    args = ["generate", "enroute", "--traffic", str(src), "--count", "80", "--seed", "3"]
    r = CliRunner().invoke(main, [*args, "--out", str(tmp_path / "g")])
    assert r.exit_code == 0, r.output
    m = json.loads((tmp_path / "g" / "manifest.json").read_text())
    tr = m["traffic"]
    assert tr["rows_dropped_for_missing_values"] == 2 and tr["flights_typed_by_level"] == tr["flights"]
    assert m["count"] == 80 and m["generator"] == "enroute-algorithm1"
    scen = {s.id: s for s in read_scenarios(tmp_path / "g" / "scenarios.jsonl")}
    base_hour = {b["base"]: pd.Timestamp(b["time"]).hour for b in tr["bases"]}
    hours = {part: {base_hour[scen[i].base] for i in m["split"][part]} for part in ("train", "test")}
    assert hours["train"] and hours["test"] and hours["train"].isdisjoint(hours["test"])
    assert sorted(hours["test"]) == tr["test_blocks"]
    # each scenario: exactly its intended conflict over the episode, the target a real flight
    minima = SeparationMinima.enroute(lookahead_s=1320.0)
    for s in list(scen.values())[:20]:
        c = detect(s.state, minima)
        assert len(c) == 1 and (c.i[0], c.j[0]) == (0, 1)
        assert s.conflicts[0].target in {p for b in tr["bases"] for p in b["pair"]}
    # the same seed, the same files; the set plays in the en-route env
    r = CliRunner().invoke(main, [*args, "--out", str(tmp_path / "g2")])
    assert (tmp_path / "g2" / "scenarios.jsonl").read_bytes() == (tmp_path / "g" / "scenarios.jsonl").read_bytes()
    from skysep.envs.enroute_pair import EnroutePairConfig, EnroutePairVec

    env = EnroutePairVec(2, EnroutePairConfig(split="test"), scenarios=tmp_path / "g")
    obs, _ = env.reset(seed=0)
    assert obs.shape[:2] == (2, 2) and np.isfinite(obs).all()


def one_error(output: str) -> str:
    """The one error line of a refused command (progress lines may come first on a slow machine)."""
    lines = [line for line in output.splitlines() if line.startswith("error:")]
    assert len(lines) == 1 and "Traceback" not in output, output
    return lines[0]


def test_generate_from_traffic_refuses_with_one_line(tmp_path):
    quiet = pd.concat([straight("A", 47.0, 8.0, 450.0, 0.0, 300, np.arange(0, 3601, 30.0)),
                       straight("B", 48.0, 8.0, 450.0, 0.0, 300, np.arange(0, 3601, 30.0))])  # fmt: skip
    quiet.to_csv(tmp_path / "quiet.csv", index=False)
    r = CliRunner().invoke(
        main, ["generate", "enroute", "--traffic", str(tmp_path / "quiet.csv"), "--out", str(tmp_path / "o")]
    )
    assert (
        r.exit_code == 2 and "no conflict pair in the traffic" in r.output and len(r.output.strip().splitlines()) == 1
    )
    one_hour = crossing_pair(1800.0)
    one_hour["time"] = (T0 + pd.to_timedelta(one_hour.time, unit="s")).astype(str)
    one_hour.to_csv(tmp_path / "hour.csv", index=False)
    r = CliRunner().invoke(
        main, ["generate", "enroute", "--traffic", str(tmp_path / "hour.csv"), "--out", str(tmp_path / "o")]
    )
    assert r.exit_code == 2 and "time-of-day split needs two" in one_error(r.output)
    r = CliRunner().invoke(
        main,
        [
            "generate",
            "enroute",
            "--traffic",
            str(tmp_path / "hour.csv"),
            "--test-fraction",
            "0",
            "--count",
            "5",
            "--out",
            str(tmp_path / "o"),
        ],
    )
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "o" / "manifest.json").read_text())["split"]["test"] == []
    r = CliRunner().invoke(
        main, ["generate", "uav", "--traffic", str(tmp_path / "hour.csv"), "--out", str(tmp_path / "u")]
    )
    assert r.exit_code == 2 and "use 'generate enroute'" in r.output
    assert not (tmp_path / "u").exists()


def test_traffic_library_names_in_a_file_name_the_files_own_row(tmp_path):
    df = pd.DataFrame(
        {
            "timestamp": [
                "2026-12-18T06:00:00Z",
                "2026-12-18T06:00:10Z",
                "2026-12-18T06:00:20Z",
                "2026-12-18T06:00:30Z",
            ],
            "icao24": ["abc123"] * 4,
            "latitude": [47.0, np.nan, 47.02, 47.03],
            "longitude": [8.0, 8.0, 8.0, 800.0],
            "altitude": [30000.0] * 4,
        }
    )
    from skysep.errors import InputError

    with pytest.raises(InputError, match=r"row 4, column 'lon': 800 is outside"):
        samples_from_frame(df, "t.csv")
    s = samples_from_frame(df.iloc[:3], "t.csv")
    assert s.dropped == 1 and s.time_kind == "iso" and list(s.flight_ids) == ["abc123"]


def test_pyarrow_timestamps_are_read_as_utc_times():
    pa = pytest.importorskip("pyarrow")
    df = crossing_pair(1800.0)
    df["time"] = (T0 + pd.to_timedelta(df.time, unit="s")).astype(pd.ArrowDtype(pa.timestamp("ns", tz="UTC")))
    s = samples_from_frame(df)
    assert s.time_kind == "iso" and s.time.min() == T0.timestamp()
    b = bases_from_traffic(s, cfg=EnrouteConfig())
    assert [x.params["time"] for x in b] == ["2026-12-18T06:25:00Z"]
