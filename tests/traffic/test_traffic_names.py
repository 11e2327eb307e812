"""Tables in the traffic library's column names (``timestamp``, ``latitude``, ``longitude``,
``altitude``, ``groundspeed``, ``track``, ``callsign``/``icao24``) are read by every command as
tables in skysep's names (issue #28): detection on a snapshot and on a trajectory table at an
instant gives the same conflicts; a flight named only by its callsign is one flight; a gap in a
snapshot's velocity is one error naming the file's row."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from skysep.cli import main
from skysep.errors import InputError
from skysep.traffic.tables import read_snapshot
from skysep.traffic.trajectories import read_trajectories

NAMES = {"lat": "latitude", "lon": "longitude", "alt_ft": "altitude", "gs_kt": "groundspeed", "trk_deg": "track"}
T0 = pd.Timestamp("2026-06-01T12:00:00Z")


def _traffic(n=12, seed=0) -> pd.DataFrame:
    """``n`` flights converging on one point over 10 minutes, in skysep's names, time in seconds."""
    rng = np.random.default_rng(seed)
    rows = []
    for f in range(n):
        trk = 360 * f / n + rng.uniform(-5, 5)
        t = np.arange(0, 601, 20.0)
        d = 450 * 1852 / 3600 * (t - 600)  # at the centre at t = 600
        lat = 50 + d * np.cos(np.radians(trk)) / 111_195
        lon = 8 + d * np.sin(np.radians(trk)) / (111_195 * np.cos(np.radians(50)))
        rows.append(
            pd.DataFrame(
                {
                    "flight_id": f"F{f:02d}",
                    "time": t,
                    "lat": lat,
                    "lon": lon,
                    "alt_ft": 35000 + 1000 * (f % 2),
                    "gs_kt": 450.0,
                    "trk_deg": trk,
                }
            )
        )
    return pd.concat(rows, ignore_index=True)


def _as_traffic(df: pd.DataFrame, ids: str) -> pd.DataFrame:
    out = df.rename(columns=NAMES)
    out["timestamp"] = T0 + pd.to_timedelta(out.pop("time"), unit="s")
    fid = out.pop("flight_id")
    if ids in ("callsign", "both"):
        out["callsign"] = "AB" + fid.str[1:]
    if ids in ("icao24", "both"):
        out["icao24"] = "4b" + fid.str[1:] + "aa"
    return out


@pytest.mark.parametrize("ids", ["callsign", "icao24", "both"])
def test_detect_on_traffic_names_equals_skysep_names(tmp_path, ids):
    ours = _traffic()
    ours.to_csv(tmp_path / "ours.csv", index=False)
    _as_traffic(ours, ids).to_csv(tmp_path / "theirs.csv", index=False)
    a = read_snapshot(tmp_path / "ours.csv", 480)
    b = read_snapshot(tmp_path / "theirs.csv", "2026-06-01T12:08:00Z")
    assert b.time_kind == "iso" and b.state.n == a.state.n == 12
    for k in ("lat", "lon", "alt", "gs", "trk"):
        np.testing.assert_allclose(getattr(b.state, k), getattr(a.state, k), rtol=0, atol=1e-9)
    res_a = CliRunner().invoke(main, ["detect", str(tmp_path / "ours.csv"), "--time", "480"])
    res_b = CliRunner().invoke(main, ["detect", str(tmp_path / "theirs.csv"), "--time", "2026-06-01T12:08:00Z"])
    assert res_a.exit_code == res_b.exit_code == 0, res_b.output
    count = lambda out: next(ln for ln in out.splitlines() if "aircraft at t=" in ln).split(": ", 1)[1]  # noqa: E731
    assert count(res_a.output).split(";")[0] == count(res_b.output).split(";")[0]
    assert "at t=2026-06-01T12:08:00Z" in res_b.output  # the instant as the table gives it, not epoch seconds
    # a one-instant snapshot in the traffic library's names, no --time needed
    snap = _as_traffic(ours[ours.time == 480], ids)
    snap.to_csv(tmp_path / "snap.csv", index=False)
    assert read_snapshot(tmp_path / "snap.csv").state.n == 12


def test_callsign_alone_tells_flights_apart_in_trajectories(tmp_path):
    _as_traffic(_traffic(), "callsign").to_csv(tmp_path / "t.csv", index=False)
    s = read_trajectories(tmp_path / "t.csv")
    assert sorted(s.flight_ids.tolist()) == [f"AB{f:02d}" for f in range(12)]


def test_a_gap_in_a_traffic_snapshots_velocity_names_its_row(tmp_path):
    snap = _as_traffic(_traffic()[lambda d: d.time == 480], "callsign").reset_index(drop=True)
    snap.loc[5, "groundspeed"] = np.nan
    snap.to_csv(tmp_path / "snap.csv", index=False)
    with pytest.raises(InputError, match=r"snap\.csv: row 6 \(line 7\), column 'gs_kt': an empty value"):
        read_snapshot(tmp_path / "snap.csv")
    with pytest.raises(InputError, match="needs flight_id, icao24 or callsign"):
        snap.drop(columns=["callsign"]).pipe(lambda d: d.to_csv(tmp_path / "anon.csv", index=False))
        read_snapshot(tmp_path / "anon.csv")
