"""Hostile and careless input: one clear error naming the file, line or field -- never a traceback,
never silent garbage -- and a fuzz suite over the scenario and BlueSky loaders and the snapshot
reader. ``SKYSEP_FUZZ_LONG=1`` runs the fuzz cases 20x longer."""

import json
import os
import warnings
from pathlib import Path
from unittest import mock

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from skysep.cli import main
from skysep.conflicts.detection import detect
from skysep.errors import InputError
from skysep.scenarios.io import read_scenarios, to_dict, write_scenarios
from skysep.scenarios.scn import from_scn, to_scn
from skysep.scenarios.uav import UavConfig, generate_uav

N_FUZZ = 60 * (20 if os.environ.get("SKYSEP_FUZZ_LONG") else 1)
FUZZ = settings(
    max_examples=N_FUZZ,
    deadline=2000,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


def _valid_record():
    return to_dict(generate_uav(1, UavConfig(agents=3), seed=1)[0])


@pytest.mark.parametrize(
    "patch, field",
    [
        (lambda d: d.update(conflicts=5), "conflicts"),
        (lambda d: d["aircraft"][0].update(gs_kt=10**400), "gs_kt"),
        (lambda d: d["aircraft"][0].update(gs_kt=1e200), "gs_kt"),
        (lambda d: d["aircraft"][1].update(alt_ft=-1e6), "alt_ft"),
        (lambda d: d["aircraft"][0].update(lat_deg=91), "lat_deg"),
        (lambda d: d["aircraft"][0].update(type=7), "type"),
        (lambda d: d.update(minima=[1, 2]), "minima"),
        (lambda d: d.update(minima={"rpz_nm": -1}), "rpz_nm"),
        (lambda d: d.update(minima={"radius": 5}), "radius"),
        (lambda d: d.update(seed=-3), "seed"),
        (lambda d: d.update(params="x"), "params"),
        (lambda d: d["conflicts"][0].update(intruder=d["conflicts"][0]["target"]), "own intruder"),
        (lambda d: d["conflicts"][0].update(target=["A"]), "target"),
        (lambda d: d["conflicts"].append(3), "conflicts[2]"),
        (lambda d: d["conflicts"][1].update(side=0), r"conflicts[1].side: expected 1"),
        (lambda d: d["conflicts"][0].update(side=True), "side"),
        (lambda d: d.update(version=True), "version"),  # True == 1 in Python: not a version
    ],
)
def test_bad_scenario_records_name_the_field(tmp_path, patch, field):
    d = _valid_record()
    patch(d)
    p = tmp_path / "s.json"
    p.write_text(json.dumps(d))
    with pytest.raises(InputError, match=field.replace("[", r"\[").replace("]", r"\]")):
        read_scenarios(p)


def test_the_cpa_side_round_trips_and_fixed_sets_do_not_record_it(tmp_path):
    mixed = generate_uav(30, UavConfig(agents=3, cpa_side="random"), seed=5)
    write_scenarios(mixed, tmp_path / "m.jsonl")
    back = read_scenarios(tmp_path / "m.jsonl")
    assert [c.side for s in back for c in s.conflicts] == [c.side for s in mixed for c in s.conflicts]
    assert {c.side for s in back for c in s.conflicts} == {-1, 1}
    assert all("side" not in c for c in _valid_record()["conflicts"])  # the report's sets: files as before


def test_jsonl_lines_may_hold_unicode_line_separators(tmp_path):
    s = generate_uav(2, UavConfig(agents=2), seed=2)
    s = [type(x)(**{**vars(x), "params": {"note": "a\u2028b\u0085c"}}) for x in s]
    write_scenarios(s, tmp_path / "s.jsonl")
    raw = (tmp_path / "s.jsonl").read_text(encoding="utf-8")
    raw = raw.replace("\\u2028", "\u2028")  # a raw U+2028 inside a JSON string, as other writers emit it
    (tmp_path / "s.jsonl").write_text(raw, encoding="utf-8")
    back = read_scenarios(tmp_path / "s.jsonl")
    assert [b.id for b in back] == [x.id for x in s] and back[0].params["note"].startswith("a\u2028b")


def test_non_utf8_bytes_are_one_error_with_the_line(tmp_path):
    (tmp_path / "a.jsonl").write_bytes(b'{"schema": 1}\n{"x": "\xff"}\n')
    with pytest.raises(InputError, match=r"a.jsonl: line 2, column 8: not UTF-8"):
        read_scenarios(tmp_path / "a.jsonl")
    (tmp_path / "a.scn").write_bytes(b"00:00:00>CRE A,A320,52,4,90,FL330,450\n\xfe\n")
    with pytest.raises(InputError, match=r"a.scn: line 2, column 1: not UTF-8"):
        from_scn(tmp_path / "a.scn")


@pytest.mark.parametrize(
    "lines, match",
    [
        ("CRE A,A320,91,4,90,FL330,450", "latitude"),
        ("CRE A,A320,52,1e300,90,FL330,450", "longitude"),
        ("CRE A,A320,52,4,90,nan,450", "altitude"),
        ("CRE A,A320,52,4,90,inf,450", "altitude"),
        ("CRE A,A320,52,4,90,FL330,1e300", "speed"),
        ("CRE A,A320,52,4,90,FL330,-250", "speed"),
        ("CRE A,A320,52,4,90,FL330,450\nZONER 0", "ZONER"),
        ("CRE A,A320,52,4,90,FL330,450\nZONEDH -1000", "ZONEDH"),
        ("CRE A,A320,52,4,90,FL330,450\nDTLOOK 0", "DTLOOK"),
        ("CRE A,A320,52,4,90,FL330,450\nCRECONFS B,A320,A,45,-1,120", "dcpa"),
        ("CRE A,A320,52,4,90,FL330,450\nCRECONFS B,A320,A,45,1,-120", "tlosh"),
        ("CRE A,A320,52,4,90,FL330,450\nCRECONFS A,A320,A,45,1,120", "own intruder"),
        ("CRE A,A320,52,4,90,FL330,450\nCRECONFS B,A320,A,0,1,120", "CRECONFS"),
        ("CRE A,A320,52,4,90,FL330,450\n" + "9" * 400 + ":00:00.00>ZONER 5", "time stamp"),  # was OverflowError
    ],
)
def test_bad_scn_lines_name_file_and_line(tmp_path, lines, match):
    p = tmp_path / "x.scn"
    p.write_text(lines + "\n")
    with pytest.raises(InputError, match=match) as e:
        from_scn(p)
    assert "x.scn: line" in str(e.value)


def test_parquet_with_the_flight_id_as_index(tmp_path):
    df = pd.DataFrame(
        {
            "flight_id": ["A", "B"],
            "lat": [52.0, 52.0],
            "lon": [4.0, 4.05],
            "alt_ft": [33000.0] * 2,
            "gs_kt": [450.0] * 2,
            "trk_deg": [90.0, 270.0],
        }
    )
    df.set_index("flight_id").to_parquet(tmp_path / "s.parquet")
    r = CliRunner().invoke(main, ["detect", str(tmp_path / "s.parquet"), "--out", str(tmp_path / "c.csv")])
    assert r.exit_code == 0, r.output
    c = pd.read_csv(tmp_path / "c.csv")
    assert c[["flight_id_1", "flight_id_2"]].values.tolist() == [["A", "B"]]


def test_absurd_speeds_are_refused_not_silently_wrong(tmp_path):
    p = tmp_path / "s.csv"
    p.write_text("flight_id,lat,lon,alt_ft,gs_kt,trk_deg\nA,52,4,33000,1e200,90\nB,52,4.1,33000,1e200,270\n")
    r = CliRunner().invoke(main, ["detect", str(p)])
    assert r.exit_code == 2 and "gs_kt" in r.output and "row 1" in r.output


def test_rich_markup_in_flight_ids_is_shown_verbatim(tmp_path):
    p = tmp_path / "m.csv"
    p.write_text("flight_id,lat,lon,alt_ft,gs_kt,trk_deg\n[/]A,52,4,33000,450,90\n[red]B,52,4.1,33000,450,270\n")
    r = CliRunner().invoke(main, ["detect", str(p)])
    assert r.exit_code == 0, r.output
    assert "[/]A" in r.output and "[red]B" in r.output


def test_out_of_range_time_and_bad_sector_files(tmp_path):
    t = tmp_path / "t.csv"
    t.write_text(
        "flight_id,time,lat,lon,alt_ft,gs_kt,trk_deg\nA,2024-01-01T00:00:00Z,52,4,33000,450,90\n"
        "A,2024-01-01T00:01:00Z,52,4.1,33000,450,90\n"
    )
    r = CliRunner().invoke(main, ["detect", str(t), "--time", "9999-12-31T23:59:59"])
    assert r.exit_code == 2 and "outside the times" in r.output
    (tmp_path / "s.geojson").write_text('{"type": "FeatureCollection"}')
    r = CliRunner().invoke(
        main, ["complexity", str(t), "--sector", str(tmp_path / "s.geojson"), "--out", str(tmp_path / "o")]
    )
    assert r.exit_code == 2 and "features" in r.output
    (tmp_path / "d.geojson").write_text("[" * 100_000)
    r = CliRunner().invoke(
        main, ["complexity", str(t), "--sector", str(tmp_path / "d.geojson"), "--out", str(tmp_path / "o")]
    )
    assert r.exit_code == 2 and "nested too deeply" in r.output


# -- fuzz: mutated valid inputs either load to something valid or fail with one InputError --------------
_JSON_VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**30), 10**30),
    st.floats(allow_nan=True),
    st.text(max_size=8),
    st.lists(st.integers(), max_size=3),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


def _paths(d, prefix=()):
    if isinstance(d, dict):
        for k, v in d.items():
            yield prefix + (k,)
            yield from _paths(v, prefix + (k,))
    elif isinstance(d, list):
        for k, v in enumerate(d):
            yield prefix + (k,)
            yield from _paths(v, prefix + (k,))


def _set(d, path, value):
    for k in path[:-1]:
        try:
            d = d[k]
        except (KeyError, IndexError, TypeError):
            return  # an earlier mutation replaced a parent
    if isinstance(d, (dict, list)) and (isinstance(d, dict) or (isinstance(path[-1], int) and path[-1] < len(d))):
        d[path[-1]] = value


def _must_be_valid(scenarios):
    for s in scenarios:
        to_dict(s)
        detect(s.state)
        if all(c.dcpa_nm >= 0 for c in s.conflicts):
            to_scn(s)


@FUZZ
@given(data=st.data())
def test_fuzz_scenario_records(tmp_path, data):
    d = _valid_record()
    paths = list(_paths(d))
    for _ in range(data.draw(st.integers(1, 3))):
        _set(d, data.draw(st.sampled_from(paths)), data.draw(_JSON_VALUES))
    p = tmp_path / "f.json"
    p.write_text(json.dumps(d, allow_nan=True))
    try:
        scen = read_scenarios(p)
    except InputError as exc:
        assert "f.json" in str(exc) and "\n" not in str(exc)
        return
    _must_be_valid(scen)


_SCN_TOKENS = st.sampled_from(
    [
        "A",
        "B",
        "A320",
        "52",
        "4.5",
        "90",
        "FL330",
        "450",
        "-1",
        "0",
        "1e300",
        "nan",
        "inf",
        "",
        "X",
        "0.8",
        "1000",
        "-90",
        "91",
        "FL1e9",
        "1,2",
        "#",
    ]
)


@FUZZ
@given(data=st.data())
def test_fuzz_bluesky_files(tmp_path, data):
    lines = [
        "00:00:00>CRE A,A320,52,4,90,FL330,450",
        "00:00:00>CRE B,A320,52,4.5,270,FL330,450",
        "00:00:00>CRECONFS C,A320,A,45,2,300",
        "ZONER 5",
        "DTLOOK 300",
        "ALT A,FL350,1500",
        "HDG B,250",
    ]
    k = data.draw(st.integers(0, len(lines) - 1))
    parts = lines[k].replace(">", "> ").replace(",", " ").split()
    j = data.draw(st.integers(1, len(parts) - 1))
    parts[j] = data.draw(_SCN_TOKENS)
    lines[k] = parts[0] + " " + ",".join(parts[1:]) if parts[0].endswith(">") else " ".join(parts)
    p = tmp_path / "f.scn"
    p.write_text("\n".join(lines) + "\n")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # unsupported commands warn; that is allowed
            scen = [from_scn(p)]
    except InputError as exc:
        assert "f.scn" in str(exc) and "\n" not in str(exc)
        return
    _must_be_valid(scen)


_CELLS = st.sampled_from(
    [
        "",
        " ",
        "nan",
        "inf",
        "-inf",
        "1e309",
        "1e200",
        "-1",
        "0",
        "52",
        "4.1",
        "450",
        "90",
        "abc",
        "33000",
        "\u00e9",
        '"',
        "1,5",
    ]
)


@FUZZ
@given(data=st.data())
def test_fuzz_snapshot_tables(tmp_path, data):
    rows = [
        ["A", "52", "4", "33000", "450", "90"],
        ["B", "52", "4.1", "33000", "450", "270"],
        ["C", "52.1", "4", "34000", "430", "180"],
    ]
    for _ in range(data.draw(st.integers(1, 3))):
        rows[data.draw(st.integers(0, 2))][data.draw(st.integers(0, 5))] = data.draw(_CELLS)
    p = tmp_path / "s.csv"
    import csv

    with open(p, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["flight_id", "lat", "lon", "alt_ft", "gs_kt", "trk_deg"])
        w.writerows(rows)
    r = CliRunner().invoke(main, ["detect", str(p), "--out", str(tmp_path / "c.csv")])
    assert r.exit_code in (0, 2), r.output
    if r.exit_code == 2:
        err = [ln for ln in r.output.splitlines() if ln.startswith("error:")]
        assert len(err) == 1 and "s.csv" in err[0]
    else:
        c = pd.read_csv(tmp_path / "c.csv")
        assert np.isfinite(pd.to_numeric(c["tcpa_s"], errors="raise").to_numpy(float)).all()


@pytest.mark.mutation_slow  # subprocesses or whole runs: too slow per mutant, other tests cover the code
def test_output_paths_are_checked_before_the_work(tmp_path):
    snap = tmp_path / "snap.csv"
    snap.write_text("flight_id,lat,lon,alt_ft,gs_kt,trk_deg\nA,52,4,33000,450,90\nB,52,4.1,33000,450,270\n")
    before = snap.read_text()
    r = CliRunner().invoke(main, ["detect", str(snap), "--out", str(snap)])
    assert r.exit_code == 2 and "is the input table" in r.output and snap.read_text() == before
    (tmp_path / "f").write_text("x")
    r = CliRunner().invoke(main, ["generate", "uav", "--count", "5", "--out", str(tmp_path / "f" / "sub")])
    assert r.exit_code == 2 and "is a file, not a folder" in r.output
    r = CliRunner().invoke(main, ["detect", str(snap), "--out", str(tmp_path / "f" / "c.csv")])
    assert r.exit_code == 2 and "is a file" in r.output
    import shutil
    import subprocess
    import sys
    import tempfile

    base = Path(tempfile.mkdtemp(prefix="skro", dir="/tmp"))  # a folder "nobody" can reach
    base.chmod(0o755)
    ro = base / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    as_other = (lambda: os.setuid(65534)) if os.geteuid() == 0 else None  # root writes anywhere: be "nobody"
    r = subprocess.run(
        [sys.executable, "-m", "skysep.cli", "complexity", "--out", str(ro / "c")],
        capture_output=True,
        text=True,
        preexec_fn=as_other,
        cwd="/",
        env={**os.environ, "HOME": str(base)},
        timeout=300,
    )
    shutil.rmtree(base, ignore_errors=True)
    assert r.returncode == 2 and "not writable" in r.stderr and r.stderr.count("error:") == 1, r.stderr[-500:]


def test_csv_error_lines_count_blank_lines_and_quoted_newlines(tmp_path):
    p = tmp_path / "ml.csv"
    p.write_text(
        'flight_id,lat,lon,alt_ft,gs_kt,trk_deg\nA,52,4,33000,450,90\n\n"B\nX",52,4.1,33000,450,270\n\n'
        "C,52,abc,33000,450,90\n"
    )
    r = CliRunner().invoke(main, ["detect", str(p)])
    assert r.exit_code == 2 and "row 3 (line 7), column 'lon'" in r.output, r.output


@pytest.mark.parametrize(
    "args, match",
    [
        (["--count", "1000000000000"], "--count must be in"),
        (["--agents", "1000"], "--agents must be in"),
        (["--count", "0"], "--count"),
    ],
)
def test_generate_refuses_unbounded_work_at_once(tmp_path, args, match):
    import time

    t0 = time.perf_counter()
    r = CliRunner().invoke(main, ["generate", "uav", *args, "--out", str(tmp_path / "g")])
    assert r.exit_code == 2 and match in r.output and time.perf_counter() - t0 < 5


@pytest.mark.parametrize(
    "rows, args",
    [
        ("A,0,52,4,33000\nA,60,52,4.1,33000\nB,1000000000,52,4,33000\nB,1000000060,52,4.1,33000\n", []),  # a far sample
        ("A,0,52,4,33000\nA,3600,52,5,33000\n", ["--step-s", "1e-9"]),  # a step far too fine
    ],
)
def test_complexity_refuses_unbounded_work_before_allocating(tmp_path, rows, args):
    import time

    p = tmp_path / "t.csv"
    p.write_text("flight_id,time,lat,lon,alt_ft\n" + rows)
    t0 = time.perf_counter()
    r = CliRunner().invoke(main, ["complexity", str(p), "--out", str(tmp_path / "o"), *args])
    assert r.exit_code == 2 and "exceed the limits" in r.output and "--step-s" in r.output, r.output
    assert time.perf_counter() - t0 < 10


def test_interpolation_across_the_antimeridian():
    # a flight from 179.9 E to 179.9 W: half way it is at 180, not at 0 (both wraps of the readers)
    from skysep.traffic.tables import frame_to_snapshot
    from skysep.traffic.trajectories import Filters, resample, samples_from_frame

    df = pd.DataFrame(
        {
            "flight_id": ["A", "A"],
            "time": [0.0, 60.0],
            "lat": [10.0, 10.0],
            "lon": [179.9, -179.9],
            "alt_ft": [33000.0, 33000.0],
            "gs_kt": [450.0, 450.0],
            "trk_deg": [90.0, 90.0],
        }
    )
    snap = frame_to_snapshot(df, "t.csv", time=30.0)
    assert abs(abs(np.degrees(snap.state.lon[0])) - 180.0) < 1e-6
    grid = resample(samples_from_frame(df, "t.csv"), 30.0, Filters(fl_min=None))
    lon = np.degrees(grid.lon)
    assert len(lon) == 3 and abs(abs(lon[1]) - 180.0) < 1e-6 and lon[0] == pytest.approx(179.9)


@pytest.mark.mutation_slow  # subprocesses or whole runs: too slow per mutant, other tests cover the code
@pytest.mark.parametrize("method", ["pruned", "brute"])
def test_absurdly_dense_traffic_is_one_error_not_memory_exhaustion(method):
    import resource

    from skysep import TrafficState
    from skysep.conflicts.detection import MAX_CONFLICTS

    n = 7000  # all at one point: 24.5 million pairs in LoS, above MAX_CONFLICTS
    assert n * (n - 1) // 2 > MAX_CONFLICTS
    s = TrafficState.from_aviation(
        [f"A{k}" for k in range(n)],
        np.full(n, 52.0),
        np.full(n, 4.0),
        np.full(n, 33000.0),
        np.full(n, 450.0),
        np.linspace(0, 360, n),
    )
    with pytest.raises(ValueError, match="more than 20,000,000 conflict pairs"):
        detect(s, method=method)
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss < 6 * 1024 * 1024  # KiB: well under the machine


def test_parquet_binary_ids_and_timedelta_times(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    t = pa.table(
        {
            "flight_id": pa.array([b"\xff\xfeA", b"B"], type=pa.binary()),
            "lat": [52.0, 52.0],
            "lon": [4.0, 4.1],
            "alt_ft": [33000.0] * 2,
            "gs_kt": [450.0] * 2,
            "trk_deg": [90.0, 270.0],
        }
    )
    pq.write_table(t, tmp_path / "bin.parquet")
    r = CliRunner().invoke(main, ["detect", str(tmp_path / "bin.parquet")])
    assert r.exit_code == 2 and "bin.parquet: row 1, column 'flight_id': not UTF-8 text" in r.output
    ok = t.set_column(0, "flight_id", pa.array([b"A", b"B"], type=pa.binary()))
    pq.write_table(ok, tmp_path / "ok.parquet")
    r = CliRunner().invoke(main, ["detect", str(tmp_path / "ok.parquet"), "--out", str(tmp_path / "c.csv")])
    assert r.exit_code == 0 and pd.read_csv(tmp_path / "c.csv")["flight_id_1"].tolist() == ["A"]
    # a timedelta time column is seconds whatever its unit (it was read as nanoseconds / 1000)
    from skysep.traffic.trajectories import samples_from_frame

    df = pd.DataFrame(
        {
            "flight_id": ["A", "A"],
            "time": pd.to_timedelta([0, 60], unit="s"),
            "lat": [52.0, 52.0],
            "lon": [4.0, 4.1],
            "alt_ft": [33000.0, 33000.0],
        }
    )
    df.to_parquet(tmp_path / "td.parquet")
    from skysep.files import read_table

    s = samples_from_frame(read_table(tmp_path / "td.parquet"), "td.parquet")
    np.testing.assert_allclose(s.time, [0.0, 60.0])


def test_hopeless_algorithm2_fails_fast():
    import time

    t0 = time.perf_counter()
    # a look-ahead beyond t_los = 15 s: every proposal conflicts with its own target -> never accepted
    with pytest.raises(ValueError, match="no proposal accepted in 2000 consecutive rounds"):
        generate_uav(50, UavConfig(agents=3, lookahead_s=100.0), seed=1)
    assert time.perf_counter() - t0 < 20


@pytest.mark.parametrize("method", ["pruned", "brute"])
def test_detect_refuses_unbounded_work_before_doing_it(method):
    """50,000 aircraft at one point: 1.25e9 pairs to evaluate, beyond MAX_PAIR_WORK -- refused by
    the estimate in about a second (the sweep itself would run for a minute, brute for many)."""
    import resource
    import time

    from skysep import TrafficState
    from skysep.conflicts.detection import MAX_PAIR_WORK

    n = 50_000
    assert n * (n - 1) // 2 > MAX_PAIR_WORK
    s = TrafficState.from_aviation(
        [f"A{k}" for k in range(n)],
        np.full(n, 52.0),
        np.full(n, 4.0),
        np.full(n, 33000.0),
        np.full(n, 450.0),
        np.linspace(0, 360, n),
    )
    t0 = time.perf_counter()
    with pytest.raises(
        ValueError,
        match=r"about 1,249,975,000 (candidate|aircraft) pairs to evaluate, more than "
        r"1,000,000,000 in one call",
    ):
        detect(s, method=method)
    assert time.perf_counter() - t0 < 10.0
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss < 6 * 1024 * 1024


def test_the_candidate_count_is_the_sweep_windows_antimeridian_included(monkeypatch):
    """The pruned path's work count (checked against the limit before any pair is evaluated) against
    a plain loop over the sweep's rule -- own layer and row: later aircraft within the half-width;
    own layer, next row: any within it; a level band's aircraft also any of the next band's rows
    r-1..r+1, a climbing aircraft any of those rows of each band its look-ahead can reach, within
    the half-width of the lower row; a longitude window also through its image across +-pi; a window
    of pi or more the whole row -- on sorted traffic in mid-latitudes, across the antimeridian and at
    89 N; and the chunks the sweep runs in split that work evenly."""
    from skysep.conflicts import detection, sweep
    from skysep.scenarios.synthetic import random_box

    seen = {}
    real, real_bounds = sweep.row_work, sweep.chunk_bounds

    def spy(tr, grid):
        seen["tr"], seen["grid"] = tr, grid
        seen["count"] = int(real(tr, grid).sum())
        return real(tr, grid)

    def spy_bounds(grid, per_row, n_chunks):
        seen["bounds"] = real_bounds(grid, per_row, n_chunks)
        return seen["bounds"]

    monkeypatch.setattr(sweep, "row_work", spy)
    monkeypatch.setattr(sweep, "chunk_bounds", spy_bounds)
    cases = ((400, 60, 48.0, 5.0), (900, 300, 48.0, -70.0), (2, 1, 48.0, -3.0), (600, 400, 10.0, 180.0))
    cases += ((300, 200, 88.0, 180.0), (1500, 150, 52.0, 4.0))
    wraps, crossed, whole_crossed, layered = 0, 0, 0, 0
    # each case as the sweep picks its layers, then with layers forced (sparse traffic: rows and
    # bands left empty, windows of the whole row near the pole)
    for (n, box, lat, lon), force in [(case, force) for force in (False, True) for case in cases]:
        s = random_box(n, box, center_lat_deg=lat, center_lon_deg=lon, seed=3)
        m = detection.SeparationMinima.enroute()
        with mock.patch.object(sweep, "LAYER_MIN_CANDIDATES", 0.0 if force else sweep.LAYER_MIN_CANDIDATES):
            c = detect(s, m, method="pruned")
        g, tr = seen["grid"], seen["tr"]
        u, hw, start, nr, nb = g.key_u, g.row_u_halfwidth, g.row_start, g.n_rows, g.n_bands
        layer, row = g.row_of // nr, g.row_of % nr
        assert np.all(np.diff(g.row_of) >= 0) and all(
            np.all(np.diff(u[start[r] : start[r + 1]]) >= 0) for r in range(len(start) - 1)
        )
        half_t, H = 0.5 * m.lookahead_s, m.vertical_m
        mid, ext = tr.h + tr.vz * half_t, np.abs(tr.vz) * half_t
        expect = 0
        q = np.arange(n)
        for k in range(n):  # test-only loop over aircraft, each against all others at once
            own = (layer == layer[k]) & (((row == row[k]) & (q > k)) | (row == row[k] + 1))
            if layer[k] < nb:
                reach = (layer == layer[k] + 1) & (layer < nb)  # the next band, not the climbing layer
            else:  # the bands within H + both extents (+2 m) of its mid altitude, H/8 a level one's
                lo = np.floor((mid[k] - ext[k] - (H + H / 8 + 2) - g.band_base) / g.band_h)
                hi = np.floor((mid[k] + ext[k] + (H + H / 8 + 2) - g.band_base) / g.band_h)
                reach = (layer < nb) & (layer >= min(max(lo, 0), nb - 1)) & (layer <= min(max(hi, 0), nb - 1))
            cross = reach & (np.abs(row - row[k]) <= 1)
            w = hw[np.minimum(row, row[k])]
            du = np.abs(u - u[k])
            image = (2 * np.pi - du <= w) & ((u[k] - w < -np.pi) | (u[k] + w >= np.pi))
            hit = (own | cross) & ((w >= np.pi) | (du <= w) | image)
            wraps += int((hit & (du > w)).sum())
            crossed += int((hit & cross).sum())
            whole_crossed += int((hit & cross & (w >= np.pi)).sum())
            expect += int(hit.sum())
        layered += nb > 1
        assert seen["count"] == expect
        assert c.i.size <= expect <= n * (n - 1) // 2
        # chunks: contiguous, covering every aircraft, each within one heavy aircraft of an even share
        b = seen["bounds"]
        assert b[0] == 0 and b[-1] == n and np.all(np.diff(b) >= 0)
        per_row = real(tr, g)
        each = np.repeat(per_row / np.maximum(np.diff(start), 1), np.diff(start)) + 1.0
        work = np.add.reduceat(np.r_[each, 0.0], b[:-1]) * (np.diff(b) > 0)
        assert work.max() <= each.sum() / (len(b) - 1) + each.max() + 1e-6
    assert wraps > 0 and crossed > 0 and whole_crossed > 0  # images across +-pi, other layers, whole rows
    assert layered >= len(cases) + 1  # forced: every case of more than two aircraft; and one dense case unforced


def test_environment_and_replay_memory_are_estimated_before_allocating(monkeypatch):
    """A batch or buffer too large for the machine is one error naming what to reduce (the machine
    is made 1 GiB small here), not an out-of-memory kill minutes into training."""
    import skysep.resources as res
    from skysep.agents.buffers import ReplayBuffer
    from skysep.envs.uav_compound import UavCompoundConfig, UavCompoundVec

    monkeypatch.setattr(res, "physical_memory_bytes", lambda: 1 << 30)
    cfg = UavCompoundConfig(agents=4, pool_size=20)
    UavCompoundVec(1024, cfg)  # 1024 x 4 x 4 cells: about 14 MB, accepted
    with pytest.raises(
        ValueError,
        match=r"1,000,000 scenarios at once of 4 aircraft slots needs about [\d.]+ GiB, "
        r"more than 75% of this machine's 1.0 GiB of memory: fewer scenarios",
    ):
        UavCompoundVec(1_000_000, cfg)
    ReplayBuffer(1000, {"obs": ((4, 36), "float32")})
    with pytest.raises(
        ValueError, match=r"a replay buffer of 2,000,000 transitions \(576 B each\) needs about 1.1 GiB"
    ):
        ReplayBuffer(2_000_000, {"obs": ((4, 36), "float32")})


def test_the_memory_budget_is_the_processes_limit_not_the_machines(tmp_path):
    """Under ``ulimit -v`` (RLIMIT_AS) a train run whose replay would not fit is refused in seconds,
    naming the limit, before the scenario pool is generated (it died in numpy after 2 min, at the
    buffer, while the check compared the estimate with the 24 GiB of the machine)."""
    import resource
    import subprocess
    import sys
    import time

    def limit():
        used = 0
        for line in open("/proc/self/status"):
            if line.startswith("VmSize:"):
                used = int(line.split()[1]) * 1024
        resource.setrlimit(resource.RLIMIT_AS, (used + (3 << 30), resource.RLIM_INFINITY))

    out = tmp_path / "run"
    code = "import sys; from skysep.cli import main; sys.exit(main())"
    args = ["train", "dgn", "--out", str(out), "--agents", "64", "--steps", "200", "--pool-size", "50", "--no-progress"]
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, preexec_fn=limit)
    assert r.returncode == 2, r.stderr[-2000:]
    assert time.monotonic() - t0 < 120
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr[-2000:]
    assert "a replay buffer of 200,000 transitions" in lines[0]
    assert "this process may still allocate under its address-space limit (ulimit -v)" in lines[0]
    assert not out.exists()


def test_a_memory_cgroup_bounds_the_budget(tmp_path):
    """The tightest of a cgroup's and its ancestors' limits less their usage, v2 ("max": none) and
    v1, and a namespaced mount where the process's cgroup is the mount's root."""
    from skysep.resources import cgroup_headroom

    proc, sysfs = tmp_path / "proc", tmp_path / "cg"
    (proc / "self").mkdir(parents=True)

    def write(folder, **files):
        folder.mkdir(parents=True, exist_ok=True)
        for k, v in files.items():
            (folder / k.replace("_", ".", 1)).write_text(v)

    # v2: the job's cgroup unlimited, its parent 8 GiB with 6 GiB used
    (proc / "self" / "cgroup").write_text("0::/batch/job7\n")
    write(sysfs, memory_max="max", memory_current="1")
    write(sysfs / "batch", memory_max=str(8 << 30), memory_current=str(6 << 30))
    write(sysfs / "batch" / "job7", memory_max="max", memory_current=str(1 << 30))
    room, what = cgroup_headroom(proc, sysfs)
    assert room == 2 << 30 and "batch/memory.max" in what
    (sysfs / "batch" / "job7" / "memory.max").write_text(str(1 << 31))  # the job's own: 2 GiB - 1 GiB
    assert cgroup_headroom(proc, sysfs)[0] == 1 << 30
    # v1, namespaced: /proc/self/cgroup names a path the mount does not hold; its root is the limit
    sysfs2 = tmp_path / "cg1"
    (proc / "self" / "cgroup").write_text("5:cpu,cpuacct:/x\n4:memory:/process_api/abc\n0::/\n")
    write(sysfs2 / "memory", memory_limit_in_bytes=str(3 << 30), memory_usage_in_bytes=str(1 << 30))
    assert cgroup_headroom(proc, sysfs2)[0] == 2 << 30
    (sysfs2 / "memory" / "memory.limit_in_bytes").write_text("9223372036854771712")  # v1's "no limit"
    assert cgroup_headroom(proc, sysfs2) is None
    (proc / "self" / "cgroup").write_text("garbage\n")
    assert cgroup_headroom(proc, sysfs2) is None


@pytest.mark.parametrize("n", ["100000000", "44722"])
def test_demo_detect_refuses_more_aircraft_than_its_brute_check_takes_before_any_work(tmp_path, n):
    """The demo compares the pruned path with the brute one: past detection's pair limit
    (44,721 aircraft: 999,961,560 pairs; 44,722: 1,000,006,281) it is refused before the box is made
    (10^8 aircraft ran 212 s, writing the snapshot, before detection refused)."""
    out = tmp_path / "d"
    r = CliRunner().invoke(main, ["demo", "detect", "--aircraft", n, "--out", str(out)])
    assert r.exit_code == 2, r.output
    assert f"--aircraft {int(n):,}: " in r.output and "(at most 44,721 aircraft)" in r.output
    assert len(r.output.strip().splitlines()) == 1 and not out.exists()


_MEASURE = """
import sys, tracemalloc, numpy as np
from skysep.envs.core import estimated_bytes
kind, B = sys.argv[1], int(sys.argv[2])
if kind == "uav":
    from skysep.envs.uav_compound import UavCompoundConfig, UavCompoundVec
    from skysep.envs.uav_compound import _generated_pool
    cfg = UavCompoundConfig(agents=8, pool_size=100)
    _generated_pool(8, 100, 0, cfg.minima.horizontal_m, cfg.minima.lookahead_s)
    tracemalloc.start()
    env = UavCompoundVec(B, cfg)
    env.reset(seed=0)
    act = lambda: np.zeros((B, 8), np.int64)
else:
    from skysep.envs.enroute_pair import EnroutePairConfig, EnroutePairVec, generated_scenarios
    generated_scenarios(100, 0)
    tracemalloc.start()
    env = EnroutePairVec(B, EnroutePairConfig(pool_size=100))
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    act = lambda: rng.uniform(-1, 1, (B, 2, 3))
for _ in range(4):
    env.step(act())
grown = tracemalloc.get_traced_memory()[1]  # peak of Python and numpy allocations since the pool was made
print(grown, estimated_bytes(B, env.core.n))
"""


@pytest.mark.mutation_slow  # subprocesses or whole runs: too slow per mutant, other tests cover the code
@pytest.mark.parametrize("kind,B", [("uav", 2048), ("enroute", 512)])
def test_the_environment_memory_estimate_bounds_what_a_step_uses(kind, B):
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _MEASURE, kind, str(B)], capture_output=True, text=True, check=True)
    grown, estimate = map(int, out.stdout.split())
    assert 0 < grown <= estimate, (grown, estimate)
    assert estimate < 8 * grown, (grown, estimate)  # an estimate, not a refusal of everything


def test_generate_and_train_take_the_cpa_side_only_where_it_exists(tmp_path):
    import skysep.cli
    from skysep.scenarios.uav import CPA_SIDES

    assert skysep.cli.CPA_SIDES == CPA_SIDES
    r = CliRunner().invoke(
        main, ["generate", "enroute", "--count", "30", "--cpa-side", "random", "--out", str(tmp_path / "e")]
    )
    assert r.exit_code == 0, r.output  # Algorithm 1 pairs on either side (issue 24)
    scen = read_scenarios(tmp_path / "e" / "scenarios.jsonl")
    assert {c.side for s in scen for c in s.conflicts} == {-1, 1} and scen[0].params["cpa_side"] == "random"
    r = CliRunner().invoke(
        main, ["generate", "uav", "--count", "40", "--cpa-side", "random", "--out", str(tmp_path / "u")]
    )
    assert r.exit_code == 0, r.output
    scen = read_scenarios(tmp_path / "u" / "scenarios.jsonl")
    assert {c.side for s in scen for c in s.conflicts} == {-1, 1} and scen[0].params["cpa_side"] == "random"
    r = CliRunner().invoke(
        main, ["train", "maddpg", "--cpa-side", "random", "--steps", "10", "--out", str(tmp_path / "t")]
    )
    assert r.exit_code == 2 and "random: dgn only" in r.output


@pytest.mark.parametrize(
    "option, match",
    [
        ("bogus=1", "'bogus' is not an option of dgn"),
        ("lr=-1", "DgnConfig.lr must be a finite number > 0"),
        ("lr", "expected KEY=VALUE"),
        ("eps_start=0.001", "eps_end <= eps_start"),
        ("encoder=[1.5]", "DgnConfig.encoder must be layer sizes"),
        ("encoder=[1000000000]", "DgnConfig.encoder must be layer sizes"),
        ("heads=100000000", "heads x head_dim must be at most 65,536"),
    ],
)
def test_train_agent_options_are_checked_before_any_work(tmp_path, option, match):
    r = CliRunner().invoke(main, ["train", "dgn", "--agent-option", option, "--out", str(tmp_path / "t")])
    assert r.exit_code == 2 and match in r.output, r.output
    assert not (tmp_path / "t").exists()


@pytest.mark.parametrize(
    "content, match",
    [
        ("[1, 2]", "not a skysep train run's config"),
        ("null", "not a skysep train run's config"),
        ('{"train": 5}', "not a skysep train run's config"),
        ('{"train": {"algo": "dgn", "bogus": 1}}', "unknown option(s) ['bogus']"),
        ('{"train": {"algo": "dgn", "steps": "many"}}', "cannot resume"),
        ("{not json", "cannot resume (JSONDecodeError"),
    ],
)
def test_resume_on_a_config_that_is_not_a_run_is_one_line(tmp_path, content, match):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(content)
    (run / "checkpoint.pt").write_bytes(b"x")
    r = CliRunner().invoke(main, ["train", "dgn", "--resume", "--out", str(run)])
    assert r.exit_code == 2 and match in r.output and "Traceback" not in r.output, r.output


def test_train_refuses_a_folder_of_someone_elses_files_without_force(tmp_path):
    """A new run in a folder holding someone's config.json and metrics.csv: refused, the files kept;
    with --force the folder is emptied first (checked before any training: a bad option still
    refuses and leaves them)."""
    out = tmp_path / "theirs"
    out.mkdir()
    (out / "config.json").write_text('{"mine": 1}')
    (out / "metrics.csv").write_text("a,b\n1,2\n")
    r = CliRunner().invoke(main, ["train", "dgn", "--steps", "48", "--out", str(out)])
    assert r.exit_code == 2 and "holds no run" in r.output and "--force" in r.output, r.output
    assert (out / "config.json").read_text() == '{"mine": 1}' and (out / "metrics.csv").is_file()
    from skysep.jobs.train import check_new_run_folder

    check_new_run_folder(out, resume=False, force=True)
    assert not any(out.iterdir())


def test_evaluate_never_writes_over_its_own_scenario_set(tmp_path):
    """--out equal to --scenarios (or a folder above it) would replace the set, manifest and
    geometry included: refused before any work, the set intact."""
    from skysep.jobs.generate import generate_set

    generate_set("uav", tmp_path / "set", count=4, agents=3, seed=1)
    before = sorted(p.name for p in (tmp_path / "set").iterdir())
    for out, why in (
        (tmp_path / "set", "would replace it"),
        (tmp_path, "would replace it"),
        (tmp_path / "set" / "scenarios.jsonl", "is a file"),
    ):
        for src in (tmp_path / "set", tmp_path / "set" / "scenarios.jsonl"):
            r = CliRunner().invoke(main, ["evaluate", "none", "--scenarios", str(src), "--out", str(out)])
            assert r.exit_code == 2 and why in r.output, (out, r.output)
    assert sorted(p.name for p in (tmp_path / "set").iterdir()) == before


@pytest.mark.parametrize(
    "config, match",
    [
        ({"train": {"algo": "dgn"}}, "it looks like a train run"),
        ([1, 2], "a JSON list"),
        ({"scenarios": "scenarios.jsonl", "policies": [], "kind": "uav_compound"}, "non-empty list"),
        ({"scenarios": "scenarios.jsonl", "policies": ["none"], "kind": "uav"}, "unknown env kind"),
        ({"scenarios": "scenarios.jsonl", "policies": ["none"], "kind": "uav_compound", "seed": -1}, "'seed'"),
        ({"scenarios": "../x.jsonl", "policies": ["none"], "kind": "uav_compound"}, "inside the run folder"),
        ({"scenarios": 5, "policies": ["none"], "kind": "uav_compound"}, "no valid scenarios"),
    ],
)
def test_replay_on_a_folder_that_is_not_an_evaluate_run_is_one_line(tmp_path, config, match):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps(config))
    r = CliRunner().invoke(main, ["replay", str(run), "--episode", "0"])
    assert r.exit_code == 2 and match in r.output and "Traceback" not in r.output, r.output


def test_policy_metadata_of_the_wrong_shape_is_one_line_before_any_allocation(tmp_path):
    """A consistent (digest-checked) policy file whose metadata lies: no env, a network config that
    is not an object, an unknown network option, a float layer size, an observation size of 10^10
    (a 5 TB network), an env config with an unknown field. Each is one line naming the file (or the
    policy's env config) -- never a KeyError, a TypeError or an attempted allocation."""
    import torch

    from skysep.agents import checkpoint
    from skysep.agents.policy import load_policy, shipped_path
    from skysep.evaluation.episodes import policy_env

    tensors, meta = checkpoint.load(shipped_path("dgn-uav"))

    def write(name, change):
        m = json.loads(json.dumps(meta))
        change(m)
        checkpoint.save(tmp_path / name, tensors, m)
        return tmp_path / name

    cases = [
        ("noenv.pt", lambda m: m.pop("env"), "no env kind and config"),
        ("cfg.pt", lambda m: m.__setitem__("config", [1]), "no network config"),
        ("bogus.pt", lambda m: m["config"].__setitem__("bogus", 1), "does not describe a dgn network"),
        ("float.pt", lambda m: m["config"].__setitem__("encoder", [1.5]), "encoder must be layer sizes"),
        ("huge.pt", lambda m: m.__setitem__("obs_dim", 10**10), "obs_dim must be an integer in [1, 100,000]"),
    ]
    for name, change, why in cases:
        with pytest.raises(ValueError) as err:
            load_policy(write(name, change))
        assert str(tmp_path / name) in str(err.value) and why in str(err.value), (name, str(err.value))
    pol, m = load_policy(write("envcfg.pt", lambda m: m["env"]["config"].__setitem__("bogus", 1)))
    scen = generate_uav(2, UavConfig(agents=3), seed=1)
    with pytest.raises(InputError, match="cannot be played"):
        policy_env(m, scen)
    assert torch.is_tensor(next(iter(tensors.values())))


def test_a_5000_digit_number_or_an_unreadable_scenario_file_is_one_line(tmp_path):
    good = to_dict(generate_uav(1, UavConfig(agents=2), seed=1)[0])
    line = json.dumps(good).replace('"alt_ft": 150.0', '"alt_ft": ' + "9" * 5000, 1)
    assert "9" * 5000 in line
    (tmp_path / "big.jsonl").write_text(line + "\n")
    with pytest.raises(InputError, match=r"big.jsonl: line 1: not valid JSON \(Exceeds the limit"):
        read_scenarios(tmp_path / "big.jsonl")
    (tmp_path / "big.json").write_text(line)
    with pytest.raises(InputError, match=r"big.json: not valid JSON"):
        read_scenarios(tmp_path / "big.json")


def test_an_unreadable_scenario_file_is_one_line(tmp_path, monkeypatch):
    """What a file without read permission gives (simulated: the suite may run as root, who reads
    anything)."""
    locked = tmp_path / "locked.jsonl"
    locked.write_text("{}\n")

    def denied(self):
        raise PermissionError(13, "Permission denied", str(self))

    monkeypatch.setattr(Path, "read_bytes", denied)
    with pytest.raises(InputError, match=r"locked.jsonl: cannot be read \(permission denied\)"):
        read_scenarios(locked)


def test_a_scenario_stating_only_some_minima_exports_those_to_bluesky(tmp_path):
    """A scenario file's minima keys are each optional: one with only the radius loads and its .scn
    sets ZONER alone (BlueSky keeps its own ZONEDH and DTLOOK), instead of a KeyError."""
    d = to_dict(generate_uav(1, UavConfig(agents=2), seed=1)[0])
    d["minima"] = {"rpz_nm": 0.2}
    (tmp_path / "s.json").write_text(json.dumps(d))
    (s,) = read_scenarios(tmp_path / "s.json")
    text = to_scn(s)
    assert "ZONER 0.200000000" in text and "ZONEDH" not in text and "DTLOOK" not in text


@pytest.mark.parametrize("cell", ["inf", "-inf", "1e400"])
def test_an_infinite_time_cell_is_one_error_not_a_dropped_flight(tmp_path, cell):
    """'inf' parses as a number: complexity used to drop its flight with a numpy warning and report
    NaN indicators; now the row is named."""
    rows = ["flight_id,time,lat,lon,alt_ft", "A,0,52,4,33000", "A,10,52,4.01,33000", f"A,{cell},52,4.02,33000"]
    rows += ["B,0,52.1,4,33000", "B,10,52.1,4.01,33000", "B,20,52.1,4.02,33000"]
    (tmp_path / "t.csv").write_text("\n".join(rows) + "\n")
    r = CliRunner().invoke(main, ["complexity", str(tmp_path / "t.csv"), "--out", str(tmp_path / "cx")])
    assert r.exit_code == 2 and "row 3 (line 4), column 'time'" in r.output and "not a finite time" in r.output
    assert not (tmp_path / "cx").exists()


def test_a_pool_too_small_for_a_held_out_split_is_refused_before_training(tmp_path):
    """Ten en-route pairs come from one base scenario: the split by base leaves nothing held out.
    Refused before the first step (was: 'scenarios: no scenarios' from deep inside), no folder."""
    r = CliRunner().invoke(
        main, ["train", "maddpg", "--pool-size", "10", "--steps", "96", "--no-progress", "--out", str(tmp_path / "t")]
    )
    assert r.exit_code == 2 and "--pool-size 10: its 1 base scenario(s) leave no held-out scenarios" in r.output
    assert not (tmp_path / "t").exists()


# -- a fuzz suite over the learning half's commands ----------------------------------------------------
N_CLI_FUZZ = 25 * (20 if os.environ.get("SKYSEP_FUZZ_LONG") else 1)


@pytest.fixture(scope="module")
def learning_files(tmp_path_factory):
    """What a hostile user hands the learning commands: a small UAV set, an evaluate run of it, a
    tiny train run, a policy file and a corrupted copy, garbage, a folder, a path that is not there."""
    import shutil

    from skysep.agents.policy import shipped_path

    d = tmp_path_factory.mktemp("learning")
    write_scenarios(generate_uav(6, UavConfig(agents=3), seed=4), d / "set" / "scenarios.jsonl")
    r = CliRunner().invoke(main, ["evaluate", "none", "dgn-uav", "--scenarios", str(d / "set"), "--out", str(d / "ev")])
    assert r.exit_code == 0, r.output
    policy = d / "p.pt"
    shutil.copyfile(shipped_path("dgn-uav"), policy)
    bad = d / "bad.pt"
    data = bytearray(policy.read_bytes())
    data[len(data) // 2 : len(data) // 2 + 64] = bytes(64)
    bad.write_bytes(bytes(data))
    (d / "garbage.txt").write_text("not a file of any kind\n")
    (d / "empty").mkdir()
    (d / "config.json").write_text('{"train": {"algo": "dgn"}}')
    return {
        "set": str(d / "set"),
        "jsonl": str(d / "set" / "scenarios.jsonl"),
        "ev": str(d / "ev"),
        "policy": str(policy),
        "bad": str(bad),
        "garbage": str(d / "garbage.txt"),
        "empty": str(d / "empty"),
        "missing": str(d / "missing"),
        "fakerun": str(d),
    }


_HOSTILE_INTS = st.sampled_from(["0", "1", "2", "-1", "7", "4294967296", "1e3", "nan", "x", "", "99999999999999999999"])


def _cli_ok(r):
    """Exit 0, or 2 with one error line (ours: ``error: ...``; click's usage errors: three lines
    ending in ``Error: ...``) -- never a traceback."""
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    assert "Traceback" not in r.output
    assert r.exit_code in (0, 2), r.output[-800:]
    if r.exit_code == 2:
        lines = [ln for ln in r.output.strip().splitlines() if ln.strip()]
        assert lines and (lines[-1].startswith("Error:") or (len(lines) == 1 and lines[0].startswith("error:"))), lines


@settings(max_examples=N_CLI_FUZZ, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzz_evaluate_and_replay(learning_files, tmp_path_factory, data):
    """evaluate and replay under hostile paths, policies and numbers: each a result or one line."""
    f = learning_files
    paths = st.sampled_from([f["set"], f["jsonl"], f["garbage"], f["empty"], f["missing"], f["policy"], f["ev"]])
    out = str(tmp_path_factory.mktemp("out") / "o")
    if data.draw(st.booleans(), "evaluate"):
        pol = data.draw(
            st.lists(
                st.sampled_from(
                    [
                        "none",
                        "random",
                        "mvp",
                        "turn-right",
                        "vo",
                        "dgn-uav",
                        "maddpg-enroute",
                        "bogus",
                        "+shield",
                        "dgn-uav+shield",
                        "mvp+shield",
                        f["policy"],
                        f["bad"],
                        f["garbage"],
                        f["empty"],
                        f["missing"],
                        f["fakerun"],
                        "",
                    ]
                ),
                min_size=0,
                max_size=3,
            ),
            "policies",
        )
        args = [
            "evaluate",
            *pol,
            "--scenarios",
            data.draw(paths, "scenarios"),
            "--out",
            data.draw(st.sampled_from([out, f["set"], f["garbage"]]), "out"),
        ]
        for opt in ("--seed", "--replays", "--workers"):
            if data.draw(st.booleans(), opt):
                args += [opt, data.draw(_HOSTILE_INTS, opt + " value")]
        if data.draw(st.booleans(), "engine"):
            args += ["--engine", data.draw(st.sampled_from(["local", "process", "bogus"]), "engine value")]
    else:
        args = [
            "replay",
            data.draw(paths, "run"),
            "--out",
            data.draw(st.sampled_from([out + ".html", f["empty"], f["missing"] + "/x/p.html"]), "out"),
        ]
        if data.draw(st.booleans(), "episode"):
            args += ["--episode", data.draw(_HOSTILE_INTS, "episode value")]
        if data.draw(st.booleans(), "policy"):
            args += ["--policy", data.draw(st.sampled_from(["none", "dgn-uav", "bogus", "", "random"]), "policy value")]
    _cli_ok(CliRunner().invoke(main, args))


@settings(max_examples=N_CLI_FUZZ, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzz_train_and_demo_detect(learning_files, tmp_path_factory, data):
    """train (tiny: steps, pool and logging always bounded) and demo detect under hostile options."""
    f = learning_files
    out = str(tmp_path_factory.mktemp("run") / "r")
    if data.draw(st.booleans(), "train"):
        args = ["train", data.draw(st.sampled_from(["dgn", "maddpg", "ppo"]), "algo"), "--no-progress"]
        args += ["--out", data.draw(st.sampled_from([out, f["garbage"], f["ev"], f["fakerun"]]), "out")]
        args += ["--steps", data.draw(st.sampled_from(["4", "8", "0", "-3", "x", "1e2"]), "steps")]
        args += ["--pool-size", data.draw(st.sampled_from(["10", "20", "9", "x"]), "pool")]
        args += ["--log-every", data.draw(st.sampled_from(["4", "8", "0", "3"]), "log")]
        args += ["--eval-every", data.draw(st.sampled_from(["8", "16", "5"]), "eval")]
        args += ["--checkpoint-every", data.draw(st.sampled_from(["8", "16", "7"]), "ckpt")]
        args += ["--num-envs", data.draw(st.sampled_from(["2", "4", "0", "3", "5000"]), "envs")]
        for opt in ("--agents", "--seed", "--rollout-workers", "--threads"):
            if data.draw(st.booleans(), opt):
                args += [opt, data.draw(_HOSTILE_INTS, opt + " value")]
        for _ in range(data.draw(st.integers(0, 2), "agent options")):
            args += [
                "--agent-option",
                data.draw(
                    st.sampled_from(
                        [
                            "lr=1e-3",
                            "lr=nan",
                            "lr=-1",
                            "encoder=[8]",
                            "encoder=[0]",
                            "encoder=8",
                            "heads=0",
                            "bogus=1",
                            "buffer_size=10",
                            "batch_size=4",
                            "lr",
                            "=3",
                            "gamma=1.5",
                            "hidden=[1e9]",
                        ]
                    ),
                    "agent option",
                ),
            ]
        if data.draw(st.booleans(), "init"):
            args += [
                "--init-from",
                data.draw(st.sampled_from([f["policy"], f["bad"], f["garbage"], f["missing"], f["ev"]]), "init"),
            ]
        if data.draw(st.booleans(), "resume"):
            args += ["--resume"]
        if data.draw(st.booleans(), "cpa"):
            args += ["--cpa-side", data.draw(st.sampled_from(["random", "fixed", "left"]), "cpa value")]
    else:
        args = ["demo", "detect", "--out", data.draw(st.sampled_from([out, f["garbage"], f["set"]]), "out")]
        args += ["--aircraft", data.draw(st.sampled_from(["2", "50", "1", "0", "-4", "44722", "x", "1e9"]), "aircraft")]
        if data.draw(st.booleans(), "fly"):
            args += ["--fly-s", data.draw(st.sampled_from(["5", "0", "-1", "nan", "inf", "1e400", "x"]), "fly value")]
        if data.draw(st.booleans(), "seed"):
            args += ["--seed", data.draw(_HOSTILE_INTS, "seed value")]
    _cli_ok(CliRunner().invoke(main, args))
