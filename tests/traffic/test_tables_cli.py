import json
import re
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from skysep import detect
from skysep.cli import main
from skysep.conflicts.table import COLUMNS, conflicts_frame
from skysep.errors import InputError
from skysep.scenarios.synthetic import random_box
from skysep.traffic.tables import read_snapshot, snapshot_frame
from skysep.units import EARTH_RADIUS_M, KT, NM


def head_on_frame():
    # A and B head-on 20 NM apart at FL300, 450 kt: LoS from 60 s; C far away
    return pd.DataFrame(
        {
            "flight_id": ["B", "A", "C"],
            "lat": [52.0, 52.0, 55.0],
            "lon": [4.0 + 20 / 60 / np.cos(np.radians(52)), 4.0, 4.0],
            "alt_ft": [30000, 30000, 30000],
            "gs_kt": [450, 450, 450],
            "trk_deg": [270, 90, 0],
        }
    )


def test_snapshot_round_trip_csv_and_parquet(tmp_path):
    s = random_box(50, 50, seed=1)
    for name in ("t.csv", "t.parquet"):
        p = tmp_path / name
        if name.endswith("csv"):
            snapshot_frame(s).to_csv(p, index=False)
        else:
            snapshot_frame(s).to_parquet(p, index=False)
        back = read_snapshot(p).state
        np.testing.assert_allclose(back.lat, s.lat, rtol=1e-12)
        np.testing.assert_allclose(back.trk, s.trk, rtol=1e-12, atol=1e-12)
        assert back.id.tolist() == s.id.tolist() and back.type.tolist() == s.type.tolist()
        a, b = detect(back), detect(s)
        assert np.array_equal(a.i, b.i) and np.array_equal(a.j, b.j)
        np.testing.assert_allclose(a.t_in, b.t_in, rtol=1e-9)


@pytest.mark.parametrize(
    "mutate,match",
    [
        (lambda d: d.drop(columns=["gs_kt"]), r"missing column\(s\) 'gs_kt'"),
        (
            lambda d: d.assign(alt_ft=["30000", "FL300", "1"]),
            r"row 2 \(line 3\), column 'alt_ft': 'FL300' is not a finite number",
        ),
        (lambda d: d.assign(lat=["52", "", "1"]), r"row 2 \(line 3\), column 'lat': an empty value"),
        (lambda d: d.assign(trk_deg=["90", "nan", "1"]), r"row 2 \(line 3\), column 'trk_deg'"),
        (lambda d: d.assign(flight_id=["A", "B", "A"]), r"rows 1 and 3: duplicate flight_id 'A'"),
        (lambda d: d.assign(lat=[52, 91, 0]), r"row 2 \(line 3\), column 'lat': 91 is outside \[-90, 90\]"),
        (lambda d: d.assign(lon=[4, 4, -181]), r"row 3 \(line 4\), column 'lon'"),
        (lambda d: d.assign(gs_kt=[4, -1, 1]), r"row 2 \(line 3\), column 'gs_kt'"),
    ],
)
def test_bad_snapshot_one_clear_error(tmp_path, mutate, match):
    p = tmp_path / "bad.csv"
    mutate(head_on_frame()).to_csv(p, index=False)
    with pytest.raises(InputError, match=match) as info:
        read_snapshot(p)
    assert str(p) in str(info.value)
    r = CliRunner().invoke(main, ["detect", str(p)])
    assert r.exit_code == 2 and r.output.count("\n") == 1 and r.output.startswith("error: ")
    assert "Traceback" not in r.output


def test_bad_files(tmp_path):
    r = CliRunner().invoke(main, ["detect", str(tmp_path / "none.csv")])
    assert r.exit_code == 2 and "no such file" in r.output
    (tmp_path / "x.txt").write_text("a")
    r = CliRunner().invoke(main, ["detect", str(tmp_path / "x.txt")])
    assert r.exit_code == 2 and "unsupported table extension" in r.output
    (tmp_path / "garbage.parquet").write_text("not parquet")
    r = CliRunner().invoke(main, ["detect", str(tmp_path / "garbage.parquet")])
    assert r.exit_code == 2 and "cannot read as PARQUET" in r.output
    ok = tmp_path / "ok.csv"
    head_on_frame().to_csv(ok, index=False)
    r = CliRunner().invoke(main, ["detect", str(ok), "--rpz-nm", "-1"])
    assert r.exit_code == 2 and "--rpz-nm must be > 0" in r.output


def test_trajectory_table_time_pick_and_interpolation(tmp_path):
    # A flies east, two samples 60 s apart; B only exists at t=0..30
    df = pd.DataFrame(
        {
            "flight_id": ["A", "A", "B", "B", "C"],
            "time": [0, 60, 0, 30, 60],
            "lat": [52, 52, 53, 53.1, 50],
            "lon": [4.0, 4.2, 5, 5, 6],
            "alt_ft": [30000, 31000, 20000, 20000, 1000],
            "gs_kt": [450, 450, 300, 300, 100],
            "trk_deg": [350, 10, 0, 0, 0],
        }
    )
    p = tmp_path / "traj.csv"
    df.to_csv(p, index=False)
    with pytest.raises(InputError, match="trajectory table with 3 instants.*--time"):
        read_snapshot(p)
    snap = read_snapshot(p, time="15")
    st = snap.state
    assert st.id.tolist() == ["A", "B"] and snap.n_excluded == 1
    a = st.to_aviation()
    assert a["lon"][0] == pytest.approx(4.05) and a["alt_ft"][0] == pytest.approx(30250)
    assert a["trk_deg"][0] == pytest.approx(355.0)  # the short way round 350 -> 10
    assert a["lat"][1] == pytest.approx(53.05)
    assert read_snapshot(p, time=60).state.id.tolist() == ["A", "C"]
    with pytest.raises(InputError, match="no flight is airborne at time 100"):
        read_snapshot(p, time=100)
    dup = pd.concat([df, df.iloc[[0]]])
    dup.to_csv(p, index=False)
    with pytest.raises(InputError, match="flight 'A' has two samples at time 0"):
        read_snapshot(p, time=0)


def test_iso_times(tmp_path):
    df = head_on_frame().assign(time="2019-02-12T10:00:00Z")
    df2 = head_on_frame().assign(time="2019-02-12T10:01:00Z", lon=df.lon + 0.1)
    p = tmp_path / "iso.parquet"
    pd.concat([df, df2]).to_parquet(p)
    snap = read_snapshot(p, time="2019-02-12T10:00:30")
    assert snap.state.n == 3 and snap.time == pytest.approx(pd.Timestamp("2019-02-12T10:00:30Z").timestamp())


def test_cli_detect_to_file_and_terminal(tmp_path):
    p = tmp_path / "snap.csv"
    head_on_frame().to_csv(p, index=False)
    out = tmp_path / "conf.parquet"
    r = CliRunner().invoke(main, ["detect", str(p), "--out", str(out)])
    assert r.exit_code == 0, r.output
    df = pd.read_parquet(out)
    assert list(df.columns) == list(COLUMNS)
    assert df.flight_id_1.tolist() == ["A"] and df.flight_id_2.tolist() == ["B"]
    # 20 arc-minutes of longitude at 52 N on the mean sphere: R_E * rad(20/60) * cos 52 / cos 52
    gap = EARTH_RADIUS_M * np.radians(20 / 60)
    # (closing speed along the joining line is 900 kt * cos(g), g = dlon/2 sin 52 = 0.0037 rad: the
    # two tracks are great circles that are not parallel in the pair's frame; 7e-6 relative)
    assert df.t_in_s[0] == pytest.approx((gap - 5 * NM) / (900 * KT), rel=1e-5) and df.dcpa_nm[0] < 1e-9
    r = CliRunner().invoke(main, ["detect", str(p)])
    assert r.exit_code == 0 and "3 aircraft: 1 conflict," in r.output and "A" in r.output
    # smaller zone and look-ahead: no conflict within 50 s
    r = CliRunner().invoke(main, ["detect", str(p), "--lookahead-s", "50", "--out", str(tmp_path / "c.csv")])
    assert r.exit_code == 0 and len(pd.read_csv(tmp_path / "c.csv")) == 0
    r = CliRunner().invoke(main, ["detect", str(p), "--preset", "uav", "--out", str(tmp_path / "u.csv")])
    assert r.exit_code == 0 and len(pd.read_csv(tmp_path / "u.csv")) == 0


def test_conflicts_frame_orders_ids():
    s = random_box(300, 40, seed=2)
    s = s.replace(id=s.id[::-1].copy())  # ids descending with index
    df = conflicts_frame(detect(s), s)
    assert len(df) and (df.flight_id_1 < df.flight_id_2).all()


def test_demo_small(tmp_path):
    r = CliRunner().invoke(main, ["demo", "detect", "--out", str(tmp_path), "--aircraft", "400", "--fly-s", "10"])
    assert r.exit_code == 0, r.output
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["paths_identical"] is True and summary["n_aircraft"] == 400
    assert summary["flown_within_one_step"] >= 0.95 * summary["predicted_los_sampled"]
    for name in ("snapshot.csv", "conflicts.csv", "flight_check.csv", "config.json"):
        assert (tmp_path / name).is_file()


@pytest.mark.mutation_slow  # subprocesses or whole runs: too slow per mutant, other tests cover the code
def test_console_script_runs():
    r = subprocess.run([sys.executable, "-m", "skysep.cli", "--version"], capture_output=True, text=True)
    assert r.returncode == 0 and "skysep" in r.stdout


@pytest.mark.parametrize(
    "args",
    [
        ["detect", "X.csv", "--rpz-nm", "inf"],
        ["detect", "X.csv", "--rpz-nm", "nan"],
        ["detect", "X.csv", "--rpz-nm", "1e308"],
        ["detect", "X.csv", "--limit", "-1"],
        ["generate", "uav", "--count", "2", "--seed", "-1", "--out", "O"],
        ["complexity", "--seed", "-1", "--out", "O"],
        ["complexity", "--communities-every-s", "inf", "--out", "O"],
        ["complexity", "--thresh-v-ft", "inf", "--out", "O"],
    ],
)
def test_option_values_validated_at_the_edge(tmp_path, args):
    args = [str(tmp_path / a) if a in ("X.csv", "O") else a for a in args]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 2 and "Invalid value for" in r.output, r.output
    assert "Traceback" not in r.output and not (tmp_path / "O").exists()


@pytest.mark.mutation_slow  # subprocesses or whole runs: too slow per mutant, other tests cover the code
def test_full_demo_small(tmp_path):
    from skysep.jobs.demo import FullDemoConfig, run_full_demo

    out = tmp_path / "demo"
    r = run_full_demo(FullDemoConfig(out=out, enroute=20, uav=20, detect_aircraft=300))
    for name in (
        "index.html",
        "complexity/index.html",
        "enroute/index.html",
        "uav3/index.html",
        "uav4/index.html",
        "detect/summary.json",
        "scenarios/enroute/scenarios.jsonl",
        "config.json",
    ):
        assert (out / name).is_file(), name
    assert len(list((out / "enroute").glob("replay-*.html"))) >= 1
    s = r["sections"]["uav3"].set_index("policy")
    assert s.loc["dgn-uav", "los_per_episode"] < s.loc["none", "los_per_episode"]
    page = (out / "index.html").read_text()
    assert "maddpg-enroute" in page and "dgn-uav" in page
    assert not list(tmp_path.glob(".demo.*"))  # no temporary folder left behind


def test_conflicts_frame_rows_by_hand():
    # three aircraft, ids out of index order; two conflicts built by hand: every column checked
    from skysep.conflicts.detection import Conflicts
    from skysep.traffic.state import TrafficState

    s = TrafficState.from_aviation(["KLM9", "AFR1", "DLH5"], [50, 50, 50], [4, 4.1, 4.2], 30000, 400, 90)
    c = Conflicts(
        np.zeros(2, np.int64),
        np.array([0, 1]),
        np.array([1, 2]),
        np.array([30.0, -2.0]),
        np.array([2 * 1852.0, 926.0]),
        np.array([-1.0, 10.0]),
        np.array([60.0, 70.0]),
        np.array([True, False]),
        np.array([False, True]),
    )
    df = conflicts_frame(c, s)
    assert list(df.columns) == list(COLUMNS)
    rows = [tuple(r) for r in df.itertuples(index=False)]
    # (KLM9, AFR1) is swapped to (AFR1, KLM9), which sorts after (AFR1, DLH5); dcpa in NM
    assert rows == [
        ("AFR1", "DLH5", -2.0, 0.5, 10.0, 70.0, False, True),
        ("AFR1", "KLM9", 30.0, 2.0, -1.0, 60.0, True, False),
    ]
    assert df.los.dtype == bool and df.nmac.dtype == bool
    assert conflicts_frame(Conflicts(*(getattr(c, f)[:0] for f in c.__dataclass_fields__)), s).empty
    with pytest.raises(ValueError, match=r"^conflicts_frame takes an unbatched state$"):
        conflicts_frame(c, TrafficState.stack([s, s]))


def test_state_rows_scenarios_and_repr():
    from skysep.traffic.state import TrafficState

    a = TrafficState.from_aviation(["A", "B"], [1, 2], [3, 4], 1000, 100, 0)
    b = TrafficState.from_aviation(["C"], [5], [6], 2000, 200, 90)
    assert a.type.tolist() == ["", ""] and a.active.all()  # from_aviation's defaults: no type, active
    batch1, batch2 = TrafficState.stack([a, b]), TrafficState.stack([b, a])
    rows = TrafficState.concat_rows([batch1, batch2])
    assert rows.shape == (4, 2)
    assert rows.id.tolist() == [["A", "B"], ["C", ""], ["C", ""], ["A", "B"]]
    assert rows.active.tolist() == [[True, True], [True, False], [True, False], [True, True]]
    np.testing.assert_array_equal(rows.alt[:, 0] / 0.3048, [1000, 2000, 2000, 1000])
    # padding: empty id and type, zeros, inactive
    pad = {k: getattr(batch1, k)[1, 1] for k in ("id", "type", "lat", "lon", "alt", "gs", "trk", "vs", "active")}
    assert pad == {
        "id": "",
        "type": "",
        "lat": 0.0,
        "lon": 0.0,
        "alt": 0.0,
        "gs": 0.0,
        "trk": 0.0,
        "vs": 0.0,
        "active": False,
    }
    assert batch1.id.dtype.kind == batch1.type.dtype.kind == "U" and batch1.alt.dtype == np.float64
    for bad, msg in (([], r"needs at least one state"), ([a, batch1], r"takes unbatched \(N,\) states")):
        with pytest.raises(ValueError, match=rf"^TrafficState\.stack {msg}$"):
            TrafficState.stack(bad)
    three = rows.scenario(3)  # scenario 3 is a, its two aircraft
    assert three.id.tolist() == ["A", "B"] and not three.batched
    np.testing.assert_array_equal(three.lat, a.lat)
    one = rows.scenario(1)  # the padding slot is dropped
    assert one.id.tolist() == ["C"] and one.n == 1
    for bad in ([], [a, a], [batch1, TrafficState.stack([TrafficState.concat([a, b])])]):
        with pytest.raises(ValueError, match=r"^TrafficState\.concat_rows takes batched \(B, N\) states of one N$"):
            TrafficState.concat_rows(bad)
    for bad in ([], [a, batch1]):
        with pytest.raises(ValueError, match=r"^TrafficState\.concat takes one or more unbatched \(N,\) states$"):
            TrafficState.concat(bad)
    assert TrafficState.concat([a, b]).id.tolist() == ["A", "B", "C"]
    with pytest.raises(ValueError, match=r"^scenario\(\) needs a batched state$"):
        a.scenario(0)
    assert repr(batch1) == "TrafficState(shape=(2, 2), active=3)" and repr(a) == "TrafficState(shape=(2,), active=2)"
    z = np.zeros((1, 1, 2))
    with pytest.raises(ValueError, match=r"^TrafficState arrays must be \(N,\) or \(B, N\), got shape \(1, 1, 2\)$"):
        TrafficState(id=z, lat=z, lon=z, alt=z, gs=z, trk=z, vs=z, type=z, active=z)
    with pytest.raises(ValueError, match=r"^TrafficState\.alt has shape \(3,\), expected \(2,\) \(the shape of lat\)$"):
        a.replace(alt=np.zeros(3))


def test_csv_record_line_counts_the_files_own_lines(tmp_path):
    from skysep.traffic.tables import csv_record_line

    p = tmp_path / "t.csv"
    # header on line 1; record 0 on line 2; a blank line 3; record 1 on line 4 with a quoted field
    # over two lines (4-5); record 2 on line 6; BOM and CRLF line ends
    p.write_bytes('\ufeffflight_id,type\r\nA,x\r\n\r\nB,"two\r\nlines"\r\nC,y\r\n'.encode("utf-8"))
    assert [csv_record_line(str(p), k) for k in range(4)] == [2, 4, 6, None]
    empty = tmp_path / "e.csv"
    empty.write_text("")
    assert csv_record_line(str(empty), 0) is None and csv_record_line(str(tmp_path / "missing.csv"), 0) is None


def test_table_errors_name_row_line_and_column(tmp_path):
    from skysep.errors import InputError
    from skysep.traffic.tables import frame_to_snapshot

    df = pd.DataFrame(
        {
            "flight_id": ["A", "B", "C"],
            "lat": [50.0, 51.0, 52.0],
            "lon": [4.0, 4.0, 4.0],
            "alt_ft": [30000, 30000, 30000],
            "gs_kt": [400, 400, 400],
            "trk_deg": [0, 0, 0],
        }
    )
    bad = df.assign(lat=[50.0, 51.0, 95.0])
    with pytest.raises(InputError, match=r"^<table>: row 3, column 'lat': 95 is outside \[-90, 90\]$"):
        frame_to_snapshot(bad)  # a frame: row only (no file line)
    p = tmp_path / "t.csv"
    p.write_text(bad.to_csv(index=False).replace("\nB,", "\n\nB,"))  # a blank line before row 2
    with pytest.raises(
        InputError, match="^" + re.escape(f"{p}: row 3 (line 5), column 'lat': 95 is outside [-90, 90]") + "$"
    ):
        read_snapshot(p)
    with pytest.raises(
        InputError,
        match=r"^src: missing column\(s\) 'lat', 'gs_kt'; required: flight_id, lat, lon, alt_ft, "
        r"gs_kt, trk_deg \(optional: vs_fpm, type, time\)$",
    ):
        frame_to_snapshot(df.drop(columns=["lat", "gs_kt"]), "src")


def test_parse_instant_seconds_iso_and_errors():
    from skysep.errors import InputError
    from skysep.traffic.tables import parse_instant

    assert parse_instant("12.5", "seconds") == 12.5 and parse_instant(7, "iso") == 7.0
    assert parse_instant("1970-01-01T00:00:00Z", "iso") == 0.0  # the epoch exactly
    assert parse_instant("1970-01-01T00:00:01", "iso") == 1.0  # no zone: UTC
    assert (
        parse_instant("2024-03-01T12:00:00+02:00", "iso")
        == parse_instant("2024-03-01T10:00:00Z", "iso")
        == 1709287200.0
    )
    for value, kind, msg in (
        ("noon", "iso", "expected seconds or an ISO-8601 time"),
        ("2024-03-01T10:00:00", "seconds", "the table's times are seconds; give seconds"),
        ("2300-01-01T00:00:00", "iso", "outside the times a table can hold (1677-09-22 .. 2262-04-11 UTC)"),
    ):
        with pytest.raises(InputError, match="^" + re.escape(f"--time {value!r}: {msg}") + "$"):
            parse_instant(value, kind)


def test_snapshot_frame_columns_time_and_round_trip():
    from skysep.traffic.state import TrafficState
    from skysep.traffic.tables import frame_to_snapshot

    s = TrafficState.from_aviation(
        ["A", "B"], [50, 51], [4, 5], [30000, 31000], [400, 410], [90, 180], [0, -500], ["A320", "B738"]
    )
    df = snapshot_frame(s)
    assert list(df.columns) == ["flight_id", "lat", "lon", "alt_ft", "gs_kt", "trk_deg", "vs_fpm", "type"]
    timed = snapshot_frame(s, time=120.0)
    assert list(timed.columns) == ["flight_id", "time", "lat", "lon", "alt_ft", "gs_kt", "trk_deg", "vs_fpm", "type"]
    assert timed.time.tolist() == [120.0, 120.0]
    back = frame_to_snapshot(timed).state
    for k in ("lat", "lon", "alt", "gs", "trk", "vs"):
        np.testing.assert_allclose(getattr(back, k), getattr(s, k), rtol=1e-12, atol=1e-12)
    assert back.type.tolist() == ["A320", "B738"] and frame_to_snapshot(timed).time == 120.0
    with pytest.raises(ValueError, match=r"^snapshot_frame takes an unbatched state$"):
        snapshot_frame(TrafficState.stack([s, s]))


def _traj_frame():
    # A: samples at 0, 10, 20 (track 350 -> 10 across north, lon 179 -> -179 across the antimeridian);
    # B: 5 and 15; C: only 30 (after the instant 12); D: one sample exactly at 12; rows shuffled
    rows = [
        ("A", 20, 51.0, -179.0, 31000, 420, 10, 100),
        ("B", 5, 40.0, 10.0, 20000, 300, 90, 0),
        ("A", 0, 50.0, 178.0, 30000, 400, 340, -100),
        ("C", 30, 45.0, 5.0, 25000, 350, 180, 0),
        ("B", 15, 40.5, 11.0, 21000, 320, 100, 600),
        ("A", 10, 50.5, 179.0, 30500, 410, 350, 0),
        ("D", 12, 60.0, 0.0, 35000, 450, 270, 0),
    ]
    return pd.DataFrame(rows, columns=["flight_id", "time", "lat", "lon", "alt_ft", "gs_kt", "trk_deg", "vs_fpm"])


def test_trajectory_table_at_an_instant_by_hand():
    from skysep.traffic.tables import frame_to_snapshot

    snap = frame_to_snapshot(_traj_frame(), "traj", time=12)
    assert (snap.source, snap.time, snap.n_rows, snap.n_excluded) == ("traj", 12.0, 7, 1)  # C is not airborne at 12
    # user columns named "index" and "level_0" and an index that is not 0..n-1 change nothing
    odd = _traj_frame().assign(index=range(7), level_0=0).set_axis(range(70, 0, -10))  # (pandas' reset_index names)
    assert frame_to_snapshot(odd, "traj", time=12).state.id.tolist() == ["A", "B", "D"]
    plain = frame_to_snapshot(_traj_frame().drop(columns="time").iloc[[0, 1]], "snap")
    assert (plain.time, plain.n_rows, plain.n_excluded) == (None, 2, 0)  # a snapshot: nothing left out
    a = snap.state.to_aviation()
    assert snap.state.id.tolist() == ["A", "B", "D"]
    # A between 10 and 20 s, w = 0.2: lon 179 -> 181 (= -179) gives 179.4; track 350 -> 370 gives 354
    # B between 5 and 15 s, w = 0.7; D exactly at its sample
    np.testing.assert_allclose(a["lat"], [50.5 + 0.2 * 0.5, 40.0 + 0.7 * 0.5, 60.0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(a["lon"], [179.4, 10.7, 0.0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(a["trk_deg"] % 360, [354.0, 97.0, 270.0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(a["alt_ft"], [30600.0, 20700.0, 35000.0], rtol=0, atol=1e-6)
    np.testing.assert_allclose(a["gs_kt"], [412.0, 314.0, 450.0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(a["vs_fpm"], [20.0, 420.0, 0.0], rtol=0, atol=1e-9)
    # at a sample time exactly: that sample (A at 10); at the first and last times: the end samples
    at10 = frame_to_snapshot(_traj_frame(), time=10).state.to_aviation()
    assert at10["flight_id"].tolist() == ["A", "B"] and at10["lon"][0] == pytest.approx(179.0)
    at0 = frame_to_snapshot(_traj_frame(), time="0").state
    assert at0.id.tolist() == ["A"] and np.degrees(at0.lon[0]) == pytest.approx(178.0)
    at30 = frame_to_snapshot(_traj_frame(), time=30)
    assert at30.state.id.tolist() == ["C"] and at30.n_excluded == 3
    # the antimeridian the other way: 179.4 -> at w = 0.9, past it: -179.2
    at19 = frame_to_snapshot(_traj_frame(), time=19).state.to_aviation()
    assert at19["lon"][0] == pytest.approx(-179.2, abs=1e-9) and at19["trk_deg"][0] % 360 == pytest.approx(8.0)


def test_trajectory_table_errors_by_hand():
    from skysep.errors import InputError
    from skysep.traffic.tables import frame_to_snapshot

    df = _traj_frame()
    with pytest.raises(
        InputError, match=r"^traj: a trajectory table with 7 instants \(0 \.\. 30\); pick one with --time$"
    ):
        frame_to_snapshot(df, "traj")
    two = df[df.time.isin([5, 15])]
    with pytest.raises(
        InputError, match=r"^traj: a trajectory table with 2 instants \(5 \.\. 15\); pick one with --time$"
    ):
        frame_to_snapshot(two, "traj")
    one = df[df.time == 12]  # a single instant needs no --time
    assert frame_to_snapshot(one, "traj").time == 12.0
    dup = pd.concat([df, df.iloc[[4]]], ignore_index=True)  # B at 15 twice: rows 5 and 8
    with pytest.raises(InputError, match=r"^traj: rows 5 and 8: flight 'B' has two samples at time 15$"):
        frame_to_snapshot(dup, "traj", time=12)
    with pytest.raises(InputError, match=r"^traj: no flight is airborne at time 40 \(the table spans 0 \.\. 30\)$"):
        frame_to_snapshot(df, "traj", time=40)
    with pytest.raises(InputError, match=r"^traj: the table has no rows$"):
        frame_to_snapshot(df.iloc[:0], "traj")
    snap = df[df.time == 12].drop(columns="time")
    twice = pd.concat([snap, df[df.time == 5].drop(columns="time"), snap], ignore_index=True)
    with pytest.raises(InputError, match=r"^traj: rows 1 and 3: duplicate flight_id 'D'$"):
        frame_to_snapshot(twice, "traj")
    blank = snap.assign(flight_id=[" "])
    with pytest.raises(InputError, match=r"^traj: row 1, column 'flight_id': empty flight_id$"):
        frame_to_snapshot(blank, "traj")
    nan_id = pd.concat([snap, snap.assign(flight_id=[None])], ignore_index=True)
    with pytest.raises(InputError, match=r"^traj: row 2, column 'flight_id': empty flight_id$"):
        frame_to_snapshot(nan_id, "traj")
    # every limit is inclusive: exactly on it is accepted, a hair beyond is not
    edge = snap.assign(lat=[90.0], lon=[-180.0], alt_ft=[100000.0], gs_kt=[0.0], trk_deg=[-360.0], vs_fpm=[30000.0])
    s = frame_to_snapshot(edge).state
    assert s.n == 1 and s.type.tolist() == [""] and frame_to_snapshot(edge).time is None
    for col, v in (("lat", -90.0000001), ("gs_kt", 2000.0000001), ("vs_fpm", -30000.1)):
        with pytest.raises(InputError, match=rf"^<table>: row 1, column '{col}': "):
            frame_to_snapshot(snap.assign(**{col: [v]}))
    idx = snap.set_index(pd.Index([7]))  # an index of the caller's: rows are counted from the table's start
    with pytest.raises(InputError, match=r"^<table>: row 1, column 'lat': 95 is outside \[-90, 90\]$"):
        frame_to_snapshot(idx.assign(lat=[95.0]))


def test_a_value_just_beyond_a_limit_is_shown_as_given():
    # 100000.5 ft must not read "100000 is outside [-2000, 100000]" (%g's six digits)
    from skysep.errors import InputError
    from skysep.traffic.tables import frame_to_snapshot

    df = pd.DataFrame(
        {"flight_id": ["A"], "lat": [50.0], "lon": [4.0], "alt_ft": [100000.5], "gs_kt": [400.0], "trk_deg": [0.0]}
    )
    with pytest.raises(InputError, match=r"^<table>: row 1, column 'alt_ft': 100000\.5 is outside \[-2000, 100000\]$"):
        frame_to_snapshot(df)
    with pytest.raises(InputError, match=r"^<table>: row 1, column 'lat': 90\.0000001 is outside \[-90, 90\]$"):
        frame_to_snapshot(df.assign(alt_ft=[0.0], lat=[90.0000001]))


def test_table_reader_errors_from_a_csv_name_its_line(tmp_path):
    from skysep.errors import InputError
    from skysep.traffic.tables import frame_to_snapshot

    df = _traj_frame()
    p = tmp_path / "t.csv"
    df.assign(flight_id=["A", "B", "A", "C", "", "A", "D"]).to_csv(p, index=False)
    with pytest.raises(
        InputError, match="^" + re.escape(f"{p}: row 5 (line 6), column 'flight_id': empty flight_id") + "$"
    ):
        read_snapshot(p, time=12)
    df.assign(time=["0", "5", "soon", "30", "15", "10", "12"]).to_csv(p, index=False)
    with pytest.raises(
        InputError,
        match="^"
        + re.escape(f"{p}: row 3 (line 4), column 'time': 'soon' is neither seconds nor an ISO-8601 time")
        + "$",
    ):
        read_snapshot(p, time=12)
    df.assign(
        time=[
            "2024-01-01T00:00:00",
            "2024-01-01T00:00:05",
            "20",
            "2024-01-01T00:00:30",
            "2024-01-01T00:00:15",
            "2024-01-01T00:00:10",
            "2024-01-01T00:00:12",
        ]
    ).to_csv(p, index=False)
    with pytest.raises(
        InputError,
        match="^"
        + re.escape(
            f"{p}: row 3 (line 4), column 'time': '20' is seconds, but other "
            "times of the table are ISO-8601 (one kind per table)"
        )
        + "$",
    ):
        read_snapshot(p, time="2024-01-01T00:00:12")
    with pytest.raises(
        InputError, match=r"^--time '2024-01-01T00:00:00': the table's times are seconds; give seconds$"
    ):
        frame_to_snapshot(df, time="2024-01-01T00:00:00")
    # a longer step across the antimeridian: 178 -> -178 at w = 0.9 is -178.4 (not 1 degree off)
    two = pd.DataFrame(
        {
            "flight_id": ["A", "A"],
            "time": [0, 10],
            "lat": [0.0, 0.0],
            "lon": [178.0, -178.0],
            "alt_ft": [30000, 30000],
            "gs_kt": [400, 400],
            "trk_deg": [90, 90],
        }
    )
    lon = frame_to_snapshot(two, time=9).state.to_aviation()["lon"][0]
    assert lon == pytest.approx(-178.4, abs=1e-9)


def test_table_times_of_every_kind_and_numeric_errors(tmp_path):
    from skysep.errors import InputError
    from skysep.traffic.tables import frame_to_snapshot

    base = pd.DataFrame(
        {
            "flight_id": ["A", "A"],
            "lat": [50.0, 51.0],
            "lon": [4.0, 4.0],
            "alt_ft": [30000.0, 30000.0],
            "gs_kt": [400.0, 400.0],
            "trk_deg": [0.0, 0.0],
        }
    )
    t0 = pd.Timestamp("2024-01-01T00:00:00")
    kinds = {
        "naive datetimes (UTC)": pd.Series([t0, t0 + pd.Timedelta(seconds=10)]),
        "aware datetimes": pd.Series([t0, t0 + pd.Timedelta(seconds=10)]).dt.tz_localize("Europe/Paris"),
        "ISO strings": pd.Series(["2024-01-01T00:00:00Z", "2024-01-01T00:00:10Z"]),
        "durations": pd.Series([pd.Timedelta(minutes=1), pd.Timedelta(minutes=1, seconds=10)]),
        "seconds": pd.Series([60.0, 70.0]),
    }
    at = {"durations": 65, "seconds": 65, "aware datetimes": "2023-12-31T23:00:05Z"}
    got = {}
    for name, times in kinds.items():
        snap = frame_to_snapshot(base.assign(time=times), time=at.get(name, "2024-01-01T00:00:05Z"))
        got[name] = (snap.time, np.degrees(snap.state.lat[0]))
    epoch = 1704067200.0
    assert got["naive datetimes (UTC)"] == (epoch + 5, pytest.approx(50.5))
    assert got["ISO strings"] == (epoch + 5, pytest.approx(50.5))
    assert got["aware datetimes"][0] == epoch + 5 - 3600  # 00:00 in Paris is 23:00 UTC
    assert got["durations"] == (65.0, pytest.approx(50.5)) and got["seconds"] == (65.0, pytest.approx(50.5))
    for times, what in (
        (pd.Series([t0, pd.NaT]), "missing time"),
        (pd.Series([pd.Timedelta(seconds=1), pd.NaT]), "missing time"),
    ):
        with pytest.raises(InputError, match=rf"^<table>: row 2, column 'time': {what}$"):
            frame_to_snapshot(base.assign(time=times), time=1)
    iso = base.assign(time=["2024-01-01T00:00:00Z", "2024-01-01T00:00:10Z"])
    with pytest.raises(
        InputError,
        match=r"^<table>: no flight is airborne at time 2024-01-01T00:01:00Z \(the table "
        r"spans 2024-01-01T00:00:00Z \.\. 2024-01-01T00:00:10Z\)$",
    ):
        frame_to_snapshot(iso, time="2024-01-01T00:01:00Z")
    with pytest.raises(
        InputError,
        match=r"^<table>: a trajectory table with 2 instants \(2024-01-01T00:00:00Z \.\. "
        r"2024-01-01T00:00:10Z\); pick one with --time$",
    ):
        frame_to_snapshot(iso)
    with pytest.raises(
        InputError, match=r"^<table>: rows 1 and 2: flight 'A' has two samples at time 2024-01-01T00:00:00Z$"
    ):
        frame_to_snapshot(iso.assign(time=["2024-01-01T00:00:00Z"] * 2), time="2024-01-01T00:00:00Z")
    with pytest.raises(InputError, match=r"^<table>: column 'lat' is boolean; expected numbers$"):
        frame_to_snapshot(base.assign(lat=[True, False]).drop(columns=[]).iloc[:1])
    for value, shown in (
        (None, "an empty value"),
        ("  ", "an empty value"),
        (float("nan"), "an empty value"),
        ("fifty", "'fifty'"),
        (float("inf"), "inf"),
    ):
        bad = base.iloc[:1].astype({"lat": object})
        bad.loc[0, "lat"] = value
        with pytest.raises(
            InputError, match="^" + re.escape(f"<table>: row 1, column 'lat': {shown} is not a finite number") + "$"
        ):
            frame_to_snapshot(bad)


def test_a_flight_id_three_times_in_a_long_snapshot_names_its_first_two_rows():
    """40 rows, flight 'DUP' in rows 4, 21 and 39: the error names rows 4 and 21 (the sort that finds
    duplicates keeps row order among equal ids; numpy's default sort does not, beyond 16 elements)."""
    from skysep.traffic.tables import frame_to_snapshot

    n = 40
    ids = [f"F{k:04d}" for k in np.random.default_rng(2).permutation(n)]
    for row in (3, 20, 38):
        ids[row] = "DUP"
    df = pd.DataFrame(
        {"flight_id": ids, "lat": 52.0, "lon": np.linspace(0, 4, n), "alt_ft": 33000.0, "gs_kt": 450.0, "trk_deg": 90.0}
    )
    with pytest.raises(InputError, match=r"^snap: rows 4 and 21: duplicate flight_id 'DUP'$"):
        frame_to_snapshot(df, "snap")


def test_timestamp_and_duration_time_columns_exactly():
    """A datetime64 time column (Parquet timestamps) is seconds since the epoch exactly: the state at
    the last sample's own ISO instant is that sample (not 1 ns past the table); a timedelta64 column
    (durations) is seconds, so an ISO --time is refused."""
    from skysep.traffic.tables import frame_to_snapshot

    base = {"flight_id": ["A", "A"], "lat": [52.0, 52.1], "lon": 4.0, "alt_ft": 33000.0, "gs_kt": 450.0, "trk_deg": 0.0}
    stamps = pd.DataFrame(base | {"time": pd.to_datetime(["2024-01-01T00:00:00", "2024-01-01T00:00:10"])})
    snap = frame_to_snapshot(stamps, "traj", time="2024-01-01T00:00:10Z")
    assert snap.state.lat[0] == np.radians(52.1)
    durations = pd.DataFrame(base | {"time": pd.to_timedelta([0, 10], unit="s")})
    assert frame_to_snapshot(durations, "traj", time=10).state.lat[0] == np.radians(52.1)
    with pytest.raises(
        InputError, match=r"^--time '2024-01-01T00:00:10Z': the table's times are seconds; give seconds$"
    ):
        frame_to_snapshot(durations, "traj", time="2024-01-01T00:00:10Z")
