"""Traffic tables -> :class:`TrafficState`: the file contract of ``skysep detect``.

Snapshot table (CSV or Parquet), one row per aircraft:

==========  ========  =====================================================
column      unit      notes
==========  ========  =====================================================
flight_id   --        required, unique at the instant
lat         deg       required, [-90, 90]
lon         deg       required, [-180, 180]
alt_ft      ft        required
gs_kt       kt        required, >= 0
trk_deg     deg       required, clockwise from true north (any finite value, wrapped)
vs_fpm      ft/min    optional (0 when absent)
type        --        optional aircraft type (ICAO designator)
time        s or ISO  optional; a table with several instants is a trajectory table
==========  ========  =====================================================

A trajectory table (several ``time`` values) needs an instant (``time=``): each flight whose
samples bracket it is linearly interpolated there (track the short way round); flights not
airborne at that instant are left out. Every problem is one :class:`~skysep.errors.InputError`
that names the file, the row (1-based data row; CSV line = row + 1) and the column.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from skysep.errors import InputError
from skysep.files import read_table, table_format
from skysep.traffic.state import PHYSICAL_LIMITS, TrafficState

REQUIRED = ("flight_id", "lat", "lon", "alt_ft", "gs_kt", "trk_deg")
NUMERIC = ("lat", "lon", "alt_ft", "gs_kt", "trk_deg", "vs_fpm")
OPTIONAL = ("vs_fpm", "type", "time")


@dataclass(frozen=True)
class Snapshot:
    """A snapshot read from a table: the state and where it came from."""

    state: TrafficState
    source: str
    time: float | None
    """The instant [s, or s since the Unix epoch for ISO times]; None for a table without time."""
    n_rows: int
    """Rows in the file."""
    n_excluded: int
    """Flights of a trajectory table not airborne at ``time``."""
    time_kind: str = "seconds"
    """``seconds`` or ``iso`` (the table's time column; :func:`format_instant` shows it)."""


TRAFFIC_COLUMNS = {
    "timestamp": "time",
    "latitude": "lat",
    "longitude": "lon",
    "altitude": "alt_ft",
    "groundspeed": "gs_kt",
    "track": "trk_deg",
    "vertical_rate": "vs_fpm",
    "typecode": "type",
}
"""The traffic library's column names (and units: ft, kt, deg, ft/min) -> skysep's."""


def uses_traffic_columns(df: pd.DataFrame) -> bool:
    """True when a table names its columns as the traffic library does, not as skysep does."""
    return "lat" not in df.columns and {"latitude", "longitude"} <= set(df.columns)


def from_traffic_columns(
    df: pd.DataFrame, source: str = "traffic data", trajectories: bool = True
) -> tuple[pd.DataFrame, int]:
    """(skysep table, rows dropped for missing values) from a table in the traffic library's
    names. Flights are told apart by ``flight_id``, else ``icao24`` (with ``callsign`` when both
    are there), else ``callsign``. ``trajectories``: a time series (``timestamp`` required; rows
    without time, position or altitude dropped, velocity columns with gaps left out whole, to be
    derived from the positions); otherwise a snapshot, whose velocities are required as they are
    (a gap is an error naming its row)."""
    need = (
        ("timestamp", "latitude", "longitude", "altitude")
        if trajectories
        else ("latitude", "longitude", "altitude", "groundspeed", "track")
    )
    missing = [c for c in need if c not in df.columns]
    if missing:
        raise InputError(f"{source}: missing column(s) {', '.join(missing)} (the traffic library's names)")
    if "flight_id" in df.columns:
        fid = df["flight_id"].astype(str)
    elif "icao24" in df.columns and "callsign" in df.columns:
        fid = df["icao24"].astype(str) + "-" + df["callsign"].astype(str).str.strip()
    elif "icao24" in df.columns:
        fid = df["icao24"].astype(str)
    elif "callsign" in df.columns:
        fid = df["callsign"].astype(str).str.strip()
    else:
        raise InputError(f"{source}: needs flight_id, icao24 or callsign to tell flights apart")
    # the table's own row labels are kept, so an error still names the row of the file
    out = pd.DataFrame({"flight_id": fid}, index=df.index)
    for src, dst in TRAFFIC_COLUMNS.items():
        if src in df.columns:
            out[dst] = df[src]
    if "type" in out.columns:
        out["type"] = out["type"].astype(str)
    n0 = len(out)
    empty = lambda c: out[c].isna() | (out[c].astype(str).str.strip() == "")  # noqa: E731 -- a CSV's gaps are ""
    if trajectories or "time" in out.columns:  # a time series: a sample without time or position is dropped
        out = out[~(empty("time") | empty("lat") | empty("lon") | empty("alt_ft"))]
    if trajectories:
        out = out.drop_duplicates(subset=["flight_id", "time"])
        # velocities with gaps are left out whole: skysep derives them from the positions instead
        out = out.drop(columns=[c for c in ("gs_kt", "trk_deg", "vs_fpm") if c in out.columns and empty(c).any()])
    return out, n0 - len(out)


def csv_record_line(path: str, record: int) -> int | None:
    """The file line on which data record ``record`` (0-based, after the header; blank lines
    skipped as pandas does) starts: counted by Python's csv reader, so quoted fields spanning lines
    and blank lines are accounted for. Only called to report an error."""
    import csv as _csv

    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            r = _csv.reader(f)
            next(r, None)
            start, k = r.line_num + 1, 0
            for rec in r:
                if rec:
                    if k == record:
                        return start
                    k += 1
                start = r.line_num + 1
    except (OSError, UnicodeDecodeError, _csv.Error):
        return None
    return None


def row_location(source: str, df: pd.DataFrame, pos: int, column: str, csv: bool) -> str:
    label = df.index[pos]
    record = int(label) if isinstance(label, (int, np.integer)) else pos
    row = record + 1
    line = None
    if csv:  # the file's own line (blank lines, quoted newlines); a frame not read from a file: header + row
        line = csv_record_line(source, record) or row + 1
    at = f" (line {line})" if line is not None else ""
    return f"{source}: row {row}{at}, column {column!r}"


def numeric_column(df: pd.DataFrame, column: str, source: str, csv: bool) -> np.ndarray:
    raw = df[column]
    if pd.api.types.is_bool_dtype(raw):
        raise InputError(f"{source}: column {column!r} is boolean; expected numbers")
    values = pd.to_numeric(raw, errors="coerce").to_numpy(dtype=np.float64, na_value=np.nan)
    bad = ~np.isfinite(values)
    if bad.any():
        pos = int(np.flatnonzero(bad)[0])
        shown = raw.iloc[pos]
        what = (
            "an empty value"
            if (
                shown is None
                or (isinstance(shown, str) and not shown.strip())
                or (isinstance(shown, float) and np.isnan(shown))
            )
            else f"{shown!r}"
        )
        raise InputError(f"{row_location(source, df, pos, column, csv)}: {what} is not a finite number")
    return values


def time_column(df: pd.DataFrame, source: str, csv: bool) -> tuple[np.ndarray, str]:
    raw = df["time"]
    if isinstance(raw.dtype, pd.ArrowDtype) and raw.dtype.kind in "Mm":  # pyarrow timestamps (the traffic library's)
        raw = raw.astype(raw.dtype.numpy_dtype if raw.dtype.kind == "m" else pd.DatetimeTZDtype(tz="UTC"))
    if pd.api.types.is_datetime64_any_dtype(raw):  # Parquet timestamps: not numbers of seconds
        ts = raw.dt.tz_localize("UTC") if raw.dt.tz is None else raw.dt.tz_convert("UTC")
        if ts.isna().any():
            pos = int(np.flatnonzero(ts.isna().to_numpy())[0])
            raise InputError(f"{row_location(source, df, pos, 'time', csv)}: missing time")
        return (ts - pd.Timestamp(0, tz="UTC")).dt.total_seconds().to_numpy(np.float64), "iso"
    if pd.api.types.is_timedelta64_dtype(raw):  # durations (Parquet timedelta): seconds, whatever the unit
        if raw.isna().any():
            pos = int(np.flatnonzero(raw.isna().to_numpy())[0])
            raise InputError(f"{row_location(source, df, pos, 'time', csv)}: missing time")
        return raw.dt.total_seconds().to_numpy(np.float64), "seconds"
    num = pd.to_numeric(raw, errors="coerce")
    if num.notna().all():
        seconds = num.to_numpy(np.float64)
        inf = ~np.isfinite(seconds)
        if inf.any():  # "inf" parses as a number: a time it is not
            pos = int(np.flatnonzero(inf)[0])
            raise InputError(f"{row_location(source, df, pos, 'time', csv)}: {raw.iloc[pos]!r} is not a finite time")
        return seconds, "seconds"
    parsed = pd.to_datetime(raw, errors="coerce", utc=True, format="ISO8601")
    # the first value that is neither kind; else the first seconds value among ISO times
    neither = (parsed.isna() & num.isna()).to_numpy()
    if neither.any():
        pos = int(np.flatnonzero(neither)[0])
        raise InputError(
            f"{row_location(source, df, pos, 'time', csv)}: {raw.iloc[pos]!r} is neither seconds nor an ISO-8601 time"
        )
    bad = parsed.isna().to_numpy()
    if bad.any():
        pos = int(np.flatnonzero(bad)[0])
        raise InputError(
            f"{row_location(source, df, pos, 'time', csv)}: {raw.iloc[pos]!r} is seconds, but other times of "
            "the table are ISO-8601 (one kind per table)"
        )
    return (parsed - pd.Timestamp(0, tz="UTC")).dt.total_seconds().to_numpy(np.float64), "iso"


def format_instant(t: float, kind: str) -> str:
    """An instant for a message: seconds as they are (%g), ISO times as ISO-8601 UTC (seconds since the
    epoch in %g would read 1.70407e+09)."""
    if kind == "iso":
        return pd.Timestamp(float(t), unit="s", tz="UTC").isoformat().replace("+00:00", "Z")
    return f"{t:g}"


def parse_instant(value: str | float, kind: str) -> float:
    """An instant given by a user (seconds, or ISO-8601 when the table's times are ISO)."""
    try:
        return float(value)
    except (TypeError, ValueError):
        pass
    try:
        ts = pd.Timestamp(value)
    except (TypeError, ValueError):
        raise InputError(f"--time {value!r}: expected seconds or an ISO-8601 time") from None
    if kind == "seconds":
        raise InputError(f"--time {value!r}: the table's times are seconds; give seconds")
    try:
        if ts.tzinfo is None:
            ts = ts.tz_localize("UTC")
        return (ts - pd.Timestamp(0, tz="UTC")).total_seconds()
    except (OverflowError, ValueError, pd.errors.OutOfBoundsDatetime):
        raise InputError(
            f"--time {value!r}: outside the times a table can hold (1677-09-22 .. 2262-04-11 UTC)"
        ) from None


def frame_to_snapshot(
    df: pd.DataFrame, source: str = "<table>", time: str | float | None = None, csv: bool = False
) -> Snapshot:
    """Validate a snapshot/trajectory DataFrame and build the state (see the module docstring);
    a table in the traffic library's names is mapped first (:func:`from_traffic_columns`)."""
    mapped = uses_traffic_columns(df)
    if mapped:  # its rows keep their labels: errors name the table's own rows
        df, _ = from_traffic_columns(df, source, trajectories=False)
    missing = [c for c in REQUIRED if c not in df.columns]
    if missing:
        raise InputError(
            f"{source}: missing column(s) {', '.join(repr(c) for c in missing)}; "
            f"required: {', '.join(REQUIRED)} (optional: {', '.join(OPTIONAL)})"
        )
    if not mapped:
        df = df.reset_index(drop=True)
    n_rows = len(df)
    if n_rows == 0:
        raise InputError(f"{source}: the table has no rows")
    ids = df["flight_id"].astype(str).str.strip().to_numpy()
    empty = ids == ""
    if empty.any() or df["flight_id"].isna().any():
        pos = int(np.flatnonzero(empty | df["flight_id"].isna().to_numpy())[0])
        raise InputError(f"{row_location(source, df, pos, 'flight_id', csv)}: empty flight_id")
    cols = {c: numeric_column(df, c, source, csv) for c in NUMERIC if c in df.columns}
    cols.setdefault("vs_fpm", np.zeros(n_rows))
    for c in cols:
        lo, hi = PHYSICAL_LIMITS[c]
        bad = (cols[c] < lo) | (cols[c] > hi)
        if bad.any():
            pos = int(np.flatnonzero(bad)[0])
            raise InputError(
                f"{row_location(source, df, pos, c, csv)}: {cols[c][pos]:.12g} is outside [{lo:g}, {hi:g}]"
            )
    types = df["type"].astype(str).str.strip().to_numpy() if "type" in df.columns else np.full(n_rows, "")

    instant = None
    n_excluded = 0
    kind = "seconds"
    if "time" in df.columns:
        t, kind = time_column(df, source, csv)
        distinct = np.unique(t)
        if time is None and distinct.size > 1:
            raise InputError(
                f"{source}: a trajectory table with {distinct.size} instants "
                f"({format_instant(distinct[0], kind)} .. {format_instant(distinct[-1], kind)}); pick one with --time"
            )
        instant = float(distinct[0]) if time is None else parse_instant(time, kind)
        order = np.lexsort((t, ids))
        sid, st = ids[order], t[order]
        dup = (sid[1:] == sid[:-1]) & (st[1:] == st[:-1])
        if dup.any():
            k = int(np.flatnonzero(dup)[0])
            a, b = sorted((order[k], order[k + 1]))
            raise InputError(
                f"{source}: rows {a + 1} and {b + 1}: flight {sid[k]!r} has two samples at time {format_instant(st[k], kind)}"
            )
        # segment k -> k+1 of the same flight brackets the instant; single exact samples count too
        same = np.r_[sid[1:] == sid[:-1], False]
        nxt = np.minimum(np.arange(n_rows) + 1, n_rows - 1)
        seg = same & (st <= instant) & (st[nxt] >= instant)
        exact = st == instant
        pick = seg | exact
        first = np.r_[True, sid[1:] != sid[:-1]]
        group = np.cumsum(first) - 1
        chosen = np.full(group[-1] + 1, -1)
        idx = np.flatnonzero(pick)
        # first qualifying row per flight (idx is sorted, so reversed assignment keeps the first)
        chosen[group[idx[::-1]]] = idx[::-1]
        a_pos = chosen[chosen >= 0]
        n_excluded = int((chosen < 0).sum())
        if a_pos.size == 0:
            raise InputError(
                f"{source}: no flight is airborne at time {format_instant(instant, kind)} "
                f"(the table spans {format_instant(st.min(), kind)} .. {format_instant(st.max(), kind)})"
            )
        b_pos = np.where(same[a_pos] & (st[a_pos] < instant), nxt[a_pos], a_pos)
        ta, tb = st[a_pos], st[b_pos]
        w = np.where(tb > ta, (instant - ta) / np.where(tb > ta, tb - ta, 1.0), 0.0)
        ra, rb = order[a_pos], order[b_pos]
        lerp = lambda c: cols[c][ra] + w * (cols[c][rb] - cols[c][ra])  # noqa: E731
        dtrk = np.mod(cols["trk_deg"][rb] - cols["trk_deg"][ra] + 180.0, 360.0) - 180.0
        dlon = np.mod(cols["lon"][rb] - cols["lon"][ra] + 180.0, 360.0) - 180.0
        values = {c: lerp(c) for c in ("lat", "alt_ft", "gs_kt", "vs_fpm")}
        values["trk_deg"] = cols["trk_deg"][ra] + w * dtrk
        values["lon"] = np.mod(cols["lon"][ra] + w * dlon + 180.0, 360.0) - 180.0
        cols, ids, types = values, ids[ra], types[ra]
    else:
        srt = np.argsort(ids, kind="stable")
        dup = np.flatnonzero(ids[srt][1:] == ids[srt][:-1])
        if dup.size:
            a, b = sorted((srt[dup[0]], srt[dup[0] + 1]))
            raise InputError(f"{source}: rows {a + 1} and {b + 1}: duplicate flight_id {ids[a]!r}")
    state = TrafficState.from_aviation(
        ids, cols["lat"], cols["lon"], cols["alt_ft"], cols["gs_kt"], cols["trk_deg"], cols["vs_fpm"], types
    )
    return Snapshot(state, source, instant, n_rows, n_excluded, kind)


def read_snapshot(path: str | Path, time: str | float | None = None) -> Snapshot:
    """Read a snapshot (or a trajectory table at ``time``) from CSV or Parquet."""
    df = read_table(path)
    return frame_to_snapshot(df, str(path), time, csv=table_format(path) == "csv")


def snapshot_frame(state: TrafficState, time: float | None = None) -> pd.DataFrame:
    """The snapshot table of an unbatched state (inverse of :func:`frame_to_snapshot`)."""
    if state.batched:
        raise ValueError("snapshot_frame takes an unbatched state")
    cols = state.to_aviation()
    df = pd.DataFrame({k: cols[k] for k in ("flight_id", "lat", "lon", "alt_ft", "gs_kt", "trk_deg", "vs_fpm", "type")})
    if time is not None:
        df.insert(1, "time", time)
    return df
