"""The ``traffic`` library (Olive et al.) as a trajectory source: ``pip install 'skysep[traffic]'``.

:func:`frame_from_traffic` maps a ``Traffic``/``Flight`` object, or its DataFrame, onto skysep's
trajectory-table contract (:mod:`skysep.traffic.trajectories`):

===================================  =====================
traffic column                       skysep column
===================================  =====================
flight_id, else icao24 + callsign    flight_id
timestamp                            time (UTC)
latitude, longitude                  lat, lon
altitude [ft]                        alt_ft
groundspeed [kt], track [deg]        gs_kt, trk_deg
vertical_rate [ft/min]               vs_fpm
typecode                             type
===================================  =====================

Rows without position, altitude or time (common in ADS-B data) are dropped and counted; a
velocity column with gaps is left out, and skysep derives velocities from the positions.
:func:`load_sample` gives the library's bundled samples (``quickstart``, ``switzerland``), so
real data can be analysed with no download. The traffic package needs pandas < 3.
"""

from __future__ import annotations

import pandas as pd

from skysep.errors import InputError

SAMPLES = ("quickstart", "switzerland")


def frame_from_traffic(obj) -> tuple[pd.DataFrame, int]:
    """(trajectory table, rows dropped for missing values) from a Traffic/Flight or its DataFrame."""
    df = getattr(obj, "data", obj)
    if not isinstance(df, pd.DataFrame):
        raise InputError(f"expected a traffic Traffic/Flight object or a DataFrame, got {type(obj).__name__}")
    need = ("timestamp", "latitude", "longitude", "altitude")
    missing = [c for c in need if c not in df.columns]
    if missing:
        raise InputError(f"traffic data: missing column(s) {', '.join(missing)}")
    if "flight_id" in df.columns:
        fid = df["flight_id"].astype(str)
    elif "icao24" in df.columns and "callsign" in df.columns:
        fid = df["icao24"].astype(str) + "-" + df["callsign"].astype(str).str.strip()
    elif "icao24" in df.columns:
        fid = df["icao24"].astype(str)
    else:
        raise InputError("traffic data: needs flight_id, or icao24 (and callsign), to tell flights apart")
    out = pd.DataFrame(
        {
            "flight_id": fid.to_numpy(),
            "time": pd.to_datetime(df["timestamp"], utc=True).to_numpy(),
            "lat": df["latitude"].to_numpy(),
            "lon": df["longitude"].to_numpy(),
            "alt_ft": df["altitude"].to_numpy(),
        }
    )
    out["time"] = pd.to_datetime(out["time"], utc=True)
    for src, dst in (("groundspeed", "gs_kt"), ("track", "trk_deg"), ("vertical_rate", "vs_fpm")):
        if src in df.columns:
            out[dst] = df[src].to_numpy()
    if "typecode" in df.columns:
        out["type"] = df["typecode"].astype(str).to_numpy()
    n0 = len(out)
    out = out.dropna(subset=["time", "lat", "lon", "alt_ft"]).drop_duplicates(subset=["flight_id", "time"])
    # velocities with gaps are left out whole: skysep derives them from the positions instead
    out = out.drop(columns=[c for c in ("gs_kt", "trk_deg", "vs_fpm") if c in out.columns and out[c].isna().any()])
    return out.reset_index(drop=True), n0 - len(out)


def load_sample(name: str) -> tuple[pd.DataFrame, int]:
    """A sample bundled with the traffic library, as a trajectory table."""
    if name not in SAMPLES:
        raise InputError(f"--sample {name!r}: expected one of {', '.join(SAMPLES)}")
    try:
        from traffic.data import samples
    except ImportError:
        raise InputError(
            "--sample needs the traffic library: pip install 'skysep[traffic]' (it needs pandas < 3)"
        ) from None
    return frame_from_traffic(getattr(samples, name))
