"""Trajectory tables resampled onto a regular time grid: the input of complexity analysis.

Trajectory table (CSV or Parquet), one row per flight and sample:

==========  ========  ==============================================================
column      unit      notes
==========  ========  ==============================================================
flight_id   --        required
time        s or ISO  required: seconds, or ISO-8601 / Parquet timestamps (UTC)
lat, lon    deg       required
alt_ft      ft        required
gs_kt       kt        optional; derived from the positions when absent
trk_deg     deg       optional; derived from the positions when absent
vs_fpm      ft/min    optional; derived from the altitudes when absent
type        --        optional aircraft type
==========  ========  ==============================================================

:func:`resample` interpolates every flight linearly onto the grid ``k * step_s`` (longitude and
track the short way round) between its own first and last sample -- never beyond them. Derived
velocities are those of the great-circle segment between the two samples around each grid
time. Filters (:class:`Filters`): a flight-level band (default FL250 and up, as the report's
en-route analysis) and an optional sector polygon with floor and ceiling.

Tables in the traffic library's names (``timestamp``, ``latitude``, ``longitude``, ``altitude``,
``groundspeed``, ``track``, ``vertical_rate``, ``typecode``, flights told apart by ``flight_id``
or ``icao24`` and ``callsign``) are read as well: :func:`from_traffic_columns` maps them, drops
the rows without position, altitude or time (ADS-B has many; counted in ``Samples.dropped``) and
leaves out a velocity column with gaps, which is then derived from the positions.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np
import pandas as pd

from skysep import units
from skysep._jit import njit
from skysep.errors import InputError
from skysep.files import read_table, table_format
from skysep.traffic.state import TrafficState
from skysep.traffic.tables import (
    format_instant,
    from_traffic_columns,
    numeric_column,
    row_location,
    time_column,
    uses_traffic_columns,
)
from skysep.units import EARTH_RADIUS_M

REQUIRED = ("flight_id", "time", "lat", "lon", "alt_ft")
OPTIONAL = ("gs_kt", "trk_deg", "vs_fpm", "type")


@dataclass(frozen=True)
class Samples:
    """Validated raw samples, sorted by (flight, time). Angles in degrees as read; SI elsewhere."""

    flight_ids: np.ndarray
    """Distinct flight ids (sorted); ``flight`` indexes into it."""
    flight: np.ndarray
    time: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    alt: np.ndarray
    gs: np.ndarray | None
    trk: np.ndarray | None
    vs: np.ndarray | None
    types: np.ndarray
    """Aircraft type per flight."""
    time_kind: str
    """'seconds' or 'iso' (seconds since the Unix epoch)."""
    dropped: int = 0
    """Rows of a traffic-library table dropped for a missing position, altitude or time."""


def samples_from_frame(df: pd.DataFrame, source: str = "<table>", csv: bool = False) -> Samples:
    """Validate a trajectory DataFrame (see the module docstring); one InputError per problem.
    A table in the traffic library's names is mapped first (:func:`from_traffic_columns`)."""
    dropped = 0
    if uses_traffic_columns(df):  # its rows keep their labels: errors name the table's own rows
        df, dropped = from_traffic_columns(df, source)
    else:
        df = df.reset_index(drop=True)
    missing = [c for c in REQUIRED if c not in df.columns]
    if missing:
        raise InputError(
            f"{source}: missing column(s) {', '.join(repr(c) for c in missing)}; "
            f"required: {', '.join(REQUIRED)} (optional: {', '.join(OPTIONAL)})"
        )
    if len(df) == 0:
        raise InputError(f"{source}: the table has no rows")
    ids = df["flight_id"].astype(str).str.strip().to_numpy()
    if (ids == "").any() or df["flight_id"].isna().any():
        pos = int(np.flatnonzero((ids == "") | df["flight_id"].isna().to_numpy())[0])
        raise InputError(f"{row_location(source, df, pos, 'flight_id', csv)}: empty flight_id")
    t, kind = time_column(df, source, csv)
    cols = {
        c: numeric_column(df, c, source, csv)
        for c in ("lat", "lon", "alt_ft", "gs_kt", "trk_deg", "vs_fpm")
        if c in df.columns
    }
    for c, lo, hi in (("lat", -90.0, 90.0), ("lon", -180.0, 180.0), ("gs_kt", 0.0, np.inf)):
        if c in cols:
            bad = (cols[c] < lo) | (cols[c] > hi)
            if bad.any():
                pos = int(np.flatnonzero(bad)[0])
                raise InputError(
                    f"{row_location(source, df, pos, c, csv)}: {cols[c][pos]:.12g} is outside [{lo:g}, {hi:g}]"
                )
    flight_ids, flight = np.unique(ids, return_inverse=True)
    order = np.lexsort((t, flight))
    f, ts = flight[order], t[order]
    dup = (f[1:] == f[:-1]) & (ts[1:] == ts[:-1])
    if dup.any():
        k = int(np.flatnonzero(dup)[0])
        a, b = sorted((order[k], order[k + 1]))
        raise InputError(
            f"{source}: rows {a + 1} and {b + 1}: flight {flight_ids[f[k]]!r} has two samples at time {format_instant(ts[k], kind)}"
        )
    types_col = df["type"].astype(str).str.strip().to_numpy() if "type" in df.columns else np.full(len(df), "")
    types = np.full(flight_ids.size, "", dtype=object)
    types[flight[::-1]] = types_col[::-1]  # first sample's type per flight
    get = lambda c, factor: cols[c][order] * factor if c in cols else None  # noqa: E731
    return Samples(
        flight_ids,
        f,
        ts,
        cols["lat"][order],
        cols["lon"][order],
        cols["alt_ft"][order] * units.FT,
        get("gs_kt", units.KT),
        get("trk_deg", 1.0),
        get("vs_fpm", units.FPM),
        types.astype(str),
        kind,
        dropped,
    )


def read_trajectories(path: str | Path) -> Samples:
    """Read and validate a trajectory table (CSV or Parquet)."""
    df = read_table(path)
    return samples_from_frame(df, str(path), csv=table_format(path) == "csv")


@dataclass(frozen=True)
class Sector:
    """A sector: a lon/lat polygon (shapely geometry) with floor and ceiling [m]."""

    polygon: object
    floor_m: float = -math.inf
    ceiling_m: float = math.inf
    name: str = "sector"

    @classmethod
    def from_geojson(cls, path: str | Path, floor_ft: float | None = None, ceiling_ft: float | None = None) -> Sector:
        """Read a GeoJSON Polygon/MultiPolygon (a geometry, Feature or FeatureCollection: the union)."""
        import shapely
        from shapely.geometry import shape

        from skysep.files import read_text

        path = Path(path)
        try:
            doc = json.loads(read_text(path))
        except json.JSONDecodeError as exc:
            raise InputError(f"{path}: not valid GeoJSON ({exc})") from None
        except RecursionError:
            raise InputError(f"{path}: not valid GeoJSON (nested too deeply)") from None
        feats = doc.get("features") if isinstance(doc, dict) and doc.get("type") == "FeatureCollection" else [doc]
        if not isinstance(feats, list) or not feats:
            raise InputError(f"{path}: a FeatureCollection needs a non-empty 'features' list")
        geoms = []
        for k, feat in enumerate(feats):
            g = feat.get("geometry", feat) if isinstance(feat, dict) else None
            if not isinstance(g, dict) or g.get("type") not in ("Polygon", "MultiPolygon"):
                raise InputError(f"{path}: feature {k}: expected a Polygon or MultiPolygon geometry")
            try:
                geoms.append(shape(g))
            except Exception as exc:  # shapely raises several types for bad coordinates
                raise InputError(f"{path}: feature {k}: invalid polygon ({exc})") from None
        poly = shapely.union_all(geoms)
        return cls(
            poly,
            -math.inf if floor_ft is None else floor_ft * units.FT,
            math.inf if ceiling_ft is None else ceiling_ft * units.FT,
            path.stem,
        )

    def contains(self, lat_rad, lon_rad, alt_m) -> np.ndarray:
        import shapely

        inside = shapely.contains_xy(self.polygon, np.degrees(lon_rad), np.degrees(lat_rad))
        return inside & units.at_least(alt_m, self.floor_m) & units.at_most(alt_m, self.ceiling_m)


@dataclass(frozen=True)
class Filters:
    """Which resampled points count as traffic of the airspace analysed."""

    fl_min: float | None = 250.0
    """Lowest flight level kept (report: FL250 for en-route); None for no floor."""
    fl_max: float | None = None
    """Highest flight level kept; None for no ceiling."""
    sector: Sector | None = None
    """Optional sector polygon with floor/ceiling."""


def _empty_grid(s: Samples, step_s: float, span: tuple[int, int] | None) -> TrajectoryGrid:
    """No kept point: no step at all, or the span's steps, every one empty."""
    n = 0 if span is None else max(int(span[1]) - int(span[0]), 0)
    times = np.arange(n) * float(step_s) + (0.0 if span is None else span[0] * float(step_s))
    z = np.zeros(0)
    return TrajectoryGrid(
        times, np.zeros(n + 1, np.int64), np.zeros(0, np.int64), s.flight_ids, s.types, *(z,) * 6, s.time_kind
    )


@dataclass(frozen=True, eq=False)
class TrajectoryGrid:
    """Traffic on a regular time grid, long format sorted by (step, flight): ``offsets[k]:offsets[k+1]``
    are the aircraft present at ``times[k]``. SI units, angles in radians."""

    times: np.ndarray
    offsets: np.ndarray
    flight: np.ndarray
    flight_ids: np.ndarray
    types: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    alt: np.ndarray
    gs: np.ndarray
    trk: np.ndarray
    vs: np.ndarray
    time_kind: str = "seconds"

    @property
    def n_steps(self) -> int:
        return int(self.times.size)

    def time_values(self, t):
        """Times for tables: seconds as they are, or UTC timestamps when the input's were ISO."""
        if self.time_kind == "iso":
            return pd.to_datetime(np.asarray(t), unit="s", utc=True)
        return t

    @property
    def step(self) -> np.ndarray:
        """Step index of each row."""
        return np.repeat(np.arange(self.n_steps), np.diff(self.offsets))

    def state_at(self, k: int) -> TrafficState:
        """The traffic at step k as a TrafficState."""
        a, b = self.offsets[k], self.offsets[k + 1]
        f = self.flight[a:b]
        return TrafficState(
            id=self.flight_ids[f],
            lat=self.lat[a:b],
            lon=self.lon[a:b],
            alt=self.alt[a:b],
            gs=self.gs[a:b],
            trk=self.trk[a:b],
            vs=self.vs[a:b],
            type=self.types[f],
            active=np.ones(b - a, bool),
        )


MAX_GRID_POINTS = 20_000_000
"""Largest number of resampled (flight, step) points of one analysis (~120 B each while resampling)."""
MAX_STEPS = 5_000_000
"""Largest number of time steps of one analysis (one sector-table row each; 1.6 years at 10 s)."""


def _flight_bounds(s: Samples, step_s: float):
    """(first sample row, last sample row, first instant k0, last instant k1) of every flight."""
    first = np.r_[0, np.flatnonzero(s.flight[1:] != s.flight[:-1]) + 1]
    last = np.r_[first[1:] - 1, s.flight.size - 1]
    k0 = np.ceil(s.time[first] / step_s - 1e-9).astype(np.int64)
    k1 = np.floor(s.time[last] / step_s + 1e-9).astype(np.int64)
    return first, last, k0, k1


MAX_PERIOD_POINTS = 200_000_000
"""Largest number of resampled points of one streamed analysis (:func:`check_period`): a week of
continental traffic at 10 s; the work, not the memory (a window at a time), is the bound."""


def _check_work(s: Samples, step_s: float, count, k0, k1, max_points: int) -> None:
    """One InputError when the points or steps to make exceed the limits."""
    n_points = int(count.sum())
    n_steps = int(k1.max() - k0.min() + 1) if k0.size else 0
    if n_points > max_points or n_steps > MAX_STEPS:
        t0, t1 = float(s.time.min()), float(s.time.max())
        raise InputError(
            f"the trajectories: {n_points:,} resampled points over {n_steps:,} steps of {step_s:g} s "
            f"({t0:g} .. {t1:g} s) exceed the limits ({max_points:,} points, {MAX_STEPS:,} steps); "
            "use a coarser --step-s, or a file with a shorter period or fewer flights"
        )


def check_period(s: Samples, step_s: float) -> None:
    """Refuse, before any work, a streamed analysis of more than :data:`MAX_PERIOD_POINTS` points
    or :data:`MAX_STEPS` steps (one far sample or a step far too fine)."""
    if not step_s > 0:
        raise InputError(f"--step-s must be > 0, got {step_s:g}")
    _, _, k0, k1 = _flight_bounds(s, step_s)
    _check_work(s, step_s, np.maximum(k1 - k0 + 1, 0), k0, k1, MAX_PERIOD_POINTS)


def instant_span(s: Samples, step_s: float) -> tuple[int, int]:
    """(k_first, k_last + 1): the instants ``k * step_s`` inside some flight's time span -- what a
    windowed analysis cuts into windows (:func:`resample` with ``span``)."""
    _, _, k0, k1 = _flight_bounds(s, step_s)
    return (int(k0.min()), int(k1.max()) + 1) if k0.size else (0, 0)


def window_samples(s: Samples, step_s: float, span: tuple[int, int]) -> Samples:
    """The samples that :func:`resample` reads for the instants of ``span`` (k_lo <= k < k_hi): each
    flight's segments that overlap them, both ends (a window's work item carries these, not the day)."""
    t_lo, t_hi = (span[0] - 1e-9) * step_s, (span[1] - 1 + 1e-9) * step_s
    same = s.flight[1:] == s.flight[:-1]
    seg = same & (s.time[:-1] <= t_hi) & (s.time[1:] >= t_lo)  # segment i -> i+1 overlaps the window
    keep = (s.time >= t_lo) & (s.time <= t_hi)
    keep[:-1] |= seg
    keep[1:] |= seg
    pick = lambda a: None if a is None else a[keep]  # noqa: E731
    return Samples(
        s.flight_ids, s.flight[keep], s.time[keep], s.lat[keep], s.lon[keep], s.alt[keep],
        pick(s.gs), pick(s.trk), pick(s.vs), s.types, s.time_kind,
    )  # fmt: skip


def resample(
    s: Samples,
    step_s: float = 10.0,
    filters: Filters | None = None,
    max_gap_s: float | None = 600.0,
    span: tuple[int, int] | None = None,
) -> TrajectoryGrid:
    """Resample onto ``k * step_s`` inside each flight's own time span, then filter (module doc).

    No point is made inside a gap of more than ``max_gap_s`` between two samples (a receiver
    outage or two flights under one id): the flight is absent there rather than invented.
    ``span`` (k_lo, k_hi): only the instants k_lo <= k < k_hi, and the grid has exactly those steps
    (empty ones included), so windows of a long period resample one at a time and line up; each
    point is the one the whole-period grid has (tested).
    """
    if not step_s > 0:
        raise InputError(f"--step-s must be > 0, got {step_s:g}")
    filters = filters or Filters()
    if s.flight.size == 0:  # a window no flight reaches
        return _empty_grid(s, step_s, span)
    first, last, k0, k1 = _flight_bounds(s, step_s)
    if span is not None:
        k0, k1 = np.maximum(k0, span[0]), np.minimum(k1, span[1] - 1)
    count = np.maximum(k1 - k0 + 1, 0)
    _check_work(s, step_s, count, k0, k1, MAX_GRID_POINTS)  # before anything is allocated
    run = np.repeat(np.arange(first.size), count)  # each point's flight, as its run of sample rows
    fl = s.flight[first][run]
    k = np.repeat(k0, count) + (np.arange(fl.size) - np.repeat(np.cumsum(count) - count, count))
    tg = k * step_s
    # segment a -> a+1 of the same flight containing tg: search on (flight, time) made monotonic
    t_span = float(s.time.max() - s.time.min()) + 10.0 * step_s + 1.0
    key = (s.time - s.time.min()) + s.flight * t_span
    a = np.searchsorted(key, (tg - s.time.min()) + fl * t_span, side="right") - 1
    a = np.clip(a, first[run], np.maximum(last[run] - 1, first[run]))
    b = np.minimum(a + 1, last[run])
    dt = s.time[b] - s.time[a]
    none = np.zeros(0)
    lat, lon, alt, gs, trk, vs = _interpolate(
        s.time, s.lat, s.lon, s.alt, *(none if c is None else c for c in (s.gs, s.trk, s.vs)), a, b, tg
    )
    keep = np.ones(fl.size, bool)
    if max_gap_s is not None:  # points on a sample itself are data, whatever the gap around them
        keep &= (dt <= max_gap_s) | (tg == s.time[a]) | (tg == s.time[b])
    if filters.fl_min is not None:
        keep &= units.at_least(alt, filters.fl_min * units.FL)
    if filters.fl_max is not None:
        keep &= units.at_most(alt, filters.fl_max * units.FL)
    if filters.sector is not None:
        keep &= filters.sector.contains(lat, lon, alt)
    if not keep.any():
        return _empty_grid(s, step_s, span)
    fl, k = fl[keep], k[keep]
    cols = [c[keep] for c in (lat, lon, alt, gs, trk, vs)]
    # the grid spans first to last kept instant (or the span); steps with nobody stay (occupancy 0)
    kmin, kmax = (int(k.min()), int(k.max())) if span is None else (int(span[0]), int(span[1]) - 1)
    order = np.lexsort((fl, k))
    k, fl = k[order], fl[order]
    cols = [c[order] for c in cols]
    offsets = np.searchsorted(k, np.arange(kmin, kmax + 2)).astype(np.int64)
    times = np.arange(kmin, kmax + 1) * float(step_s)
    return TrajectoryGrid(times, offsets, fl, s.flight_ids, s.types, *cols, s.time_kind)


# Compiled rather than numpy: the same formulas took ~40 array passes over every resampled point
# (0.37 s for the million points of an hour of a continental day, a tenth of its analysis); here
# each point is interpolated once, points in parallel. ``geo.distance`` and ``geo.bearing`` are
# written out below as they are there (haversine; initial great-circle bearing).
@njit(nogil=True, parallel=True)
def _interpolate(time, lat_d, lon_d, alt_m, gs_s, trk_d, vs_s, a, b, tg):
    """Point k between samples a[k] and b[k] at time tg[k]: (lat, lon [rad], alt, gs, trk [rad], vs):
    latitude, longitude (the short way round) and altitude linear in time; gs, trk (the short way
    round) and vs linear where the table has them, else from the segment (great-circle distance and
    initial bearing, climb over time; 0 on a zero-length segment)."""
    n = a.size
    rad = math.pi / 180.0
    lat, lon, alt = np.empty(n), np.empty(n), np.empty(n)
    gs, trk, vs = np.empty(n), np.empty(n), np.empty(n)
    has_gs, has_trk, has_vs = gs_s.size > 0, trk_d.size > 0, vs_s.size > 0
    for k in numba.prange(n):
        i, j = a[k], b[k]
        dt = time[j] - time[i]
        w = (tg[k] - time[i]) / dt if dt > 0 else 0.0
        lat1, lat2 = lat_d[i] * rad, lat_d[j] * rad
        dlon_d = (lon_d[j] - lon_d[i] + 180.0) % 360.0 - 180.0
        lat[k] = lat1 + w * (lat2 - lat1)
        lon[k] = ((lon_d[i] + w * dlon_d + 180.0) % 360.0 - 180.0) * rad
        alt[k] = alt_m[i] + w * (alt_m[j] - alt_m[i])
        lon1, lon2 = lon_d[i] * rad, lon_d[j] * rad
        if has_gs:
            gs[k] = gs_s[i] + w * (gs_s[j] - gs_s[i])
        elif dt > 0:
            h = (
                math.sin((lat2 - lat1) / 2.0) ** 2
                + math.cos(lat1) * math.cos(lat2) * math.sin((lon2 - lon1) / 2.0) ** 2
            )
            gs[k] = 2.0 * EARTH_RADIUS_M * math.asin(math.sqrt(min(max(h, 0.0), 1.0))) / dt
        else:
            gs[k] = 0.0
        if has_trk:
            dtrk = (trk_d[j] - trk_d[i] + 180.0) % 360.0 - 180.0
            trk[k] = ((trk_d[i] + w * dtrk) % 360.0) * rad
        elif dt > 0:
            dl = lon2 - lon1
            y = math.sin(dl) * math.cos(lat2)
            x = math.cos(lat1) * math.sin(lat2) - math.sin(lat1) * math.cos(lat2) * math.cos(dl)
            trk[k] = math.atan2(y, x) % (2.0 * math.pi)
        else:
            trk[k] = 0.0
        if has_vs:
            vs[k] = vs_s[i] + w * (vs_s[j] - vs_s[i])
        else:
            vs[k] = (alt_m[j] - alt_m[i]) / dt if dt > 0 else 0.0
    return lat, lon, alt, gs, trk, vs
