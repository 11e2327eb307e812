"""Synthetic traffic made by skysep itself (no data download needed).

:func:`random_box` fills a box with en-route traffic: positions uniform on the local plane of
the box centre (azimuthal equidistant), tracks uniform, most aircraft level on flight levels
(whole thousands of feet, so adjacent-level pairs are common) and the rest climbing or
descending between them.
"""

from __future__ import annotations

import numpy as np

from skysep import geo, units
from skysep.traffic.state import TrafficState


def random_box(
    n: int,
    width_nm: float = 230.0,
    height_nm: float | None = None,
    center_lat_deg: float = 52.0,
    center_lon_deg: float = 5.0,
    fl_min: float = 250.0,
    fl_max: float = 400.0,
    gs_kt: tuple[float, float] = (380.0, 500.0),
    climbing_fraction: float = 0.2,
    vs_fpm: tuple[float, float] = (500.0, 2500.0),
    aircraft_type: str = "A320",
    seed: int | np.random.Generator | None = None,
) -> TrafficState:
    """``n`` aircraft in a ``width_nm`` x ``height_nm`` box between ``fl_min`` and ``fl_max``.

    A fraction ``1 - climbing_fraction`` flies level on whole flight levels (FL250, FL260, ...);
    the rest climb or descend at ``vs_fpm`` (uniform magnitude, random sign) from an altitude
    uniform in the band. Ground speeds uniform in ``gs_kt``. Ids are ``AC00001``...
    """
    if n < 0:
        raise ValueError(f"random_box: n must be >= 0, got {n}")
    rng = np.random.default_rng(seed)
    height_nm = width_nm if height_nm is None else height_nm
    east = rng.uniform(-0.5, 0.5, n) * width_nm * units.NM
    north = rng.uniform(-0.5, 0.5, n) * height_nm * units.NM
    lat, lon = geo.enu_inverse(east, north, np.radians(center_lat_deg), np.radians(center_lon_deg))
    levels = np.arange(np.ceil(fl_min / 10.0) * 10.0, fl_max + 1e-9, 10.0)
    climbing = rng.random(n) < climbing_fraction
    alt_ft = np.where(climbing, rng.uniform(fl_min, fl_max, n) * 100.0, rng.choice(levels, n) * 100.0)
    vs = np.where(climbing, rng.uniform(*vs_fpm, n) * rng.choice([-1.0, 1.0], n), 0.0)
    width = max(len(str(n)), 5)
    ids = np.char.add("AC", np.char.zfill(np.arange(1, n + 1).astype(str), width))
    return TrafficState.from_aviation(
        ids,
        np.degrees(lat),
        np.degrees(lon),
        alt_ft,
        rng.uniform(*gs_kt, n),
        rng.uniform(0.0, 360.0, n),
        vs,
        aircraft_type,
    )


def crossing_routes(
    duration_s: float = 3600.0,
    sample_s: float = 10.0,
    center_lat_deg: float = 47.0,
    center_lon_deg: float = 8.0,
    radius_nm: float = 100.0,
    n_routes: int = 6,
    flights_per_hour: float = 120.0,
    fl_range: tuple[float, float] = (250.0, 390.0),
    gs_kt: tuple[float, float] = (420.0, 480.0),
    climbing_fraction: float = 0.15,
    seed: int | np.random.Generator | None = None,
):
    """Synthetic sector traffic for an hour: flights on ``n_routes`` crossing straight routes.

    Routes are great circles through the neighbourhood of the centre (random orientation, lateral
    offset up to radius/4); flights arrive on them as a Poisson stream (``flights_per_hour`` in
    total), fly a circle of ``radius_nm`` across at a constant speed, level on a flight level or
    (``climbing_fraction``) climbing/descending 1000-2000 ft/min and levelling off at the
    band's edge. Returns a trajectory table
    (DataFrame: flight_id, time, lat, lon, alt_ft, type) sampled every ``sample_s`` seconds
    within [0, duration_s], for :mod:`skysep.traffic.trajectories`.
    """
    import pandas as pd

    rng = np.random.default_rng(seed)
    lat0, lon0 = np.radians(center_lat_deg), np.radians(center_lon_deg)
    r = radius_nm * units.NM
    route_brg = rng.uniform(0, np.pi, n_routes)
    route_off = rng.uniform(-0.25, 0.25, n_routes) * r
    gs_mean = 0.5 * (gs_kt[0] + gs_kt[1]) * units.KT
    transit = 2.0 * r / gs_mean
    n = rng.poisson(flights_per_hour * (duration_s + transit) / 3600.0)
    route = rng.integers(0, n_routes, n)
    direction = rng.choice([0.0, np.pi], n)
    brg = route_brg[route] + direction
    gs = rng.uniform(*gs_kt, n) * units.KT
    t_entry = rng.uniform(-transit, duration_s, n)
    # entry point: the route's closest point to the centre, moved back by r along the route
    lat_c, lon_c = geo.destination(lat0, lon0, route_brg[route] + np.pi / 2, route_off[route])
    lat_e, lon_e = geo.destination(lat_c, lon_c, brg + np.pi, r)
    levels = np.arange(fl_range[0], fl_range[1] + 1e-9, 10.0)
    climbing = rng.random(n) < climbing_fraction
    alt0 = np.where(climbing, rng.uniform(*fl_range, n), rng.choice(levels, n)) * 100.0 * units.FT
    vs = np.where(climbing, rng.uniform(1000, 2000, n) * rng.choice([-1.0, 1.0], n) * units.FPM, 0.0)
    t_exit = t_entry + 2.0 * r / gs
    k0 = np.ceil(np.maximum(t_entry, 0.0) / sample_s).astype(np.int64)
    k1 = np.floor(np.minimum(t_exit, duration_s) / sample_s).astype(np.int64)
    count = np.maximum(k1 - k0 + 1, 0)
    f = np.repeat(np.arange(n), count)
    k = np.repeat(k0, count) + (np.arange(f.size) - np.repeat(np.cumsum(count) - count, count))
    t = k * float(sample_s)
    dt = t - t_entry[f]
    lat, lon = geo.destination(lat_e[f], lon_e[f], brg[f], gs[f] * dt)
    # climbing/descending flights level off at the band's edge
    alt = np.clip(alt0[f] + vs[f] * dt, fl_range[0] * 100.0 * units.FT, fl_range[1] * 100.0 * units.FT)
    width = max(len(str(n)), 4)
    ids = np.char.add("SY", np.char.zfill(np.arange(1, n + 1).astype(str), width))
    return pd.DataFrame(
        {
            "flight_id": ids[f],
            "time": t,
            "lat": np.degrees(lat),
            "lon": np.degrees(lon),
            "alt_ft": alt / units.FT,
            "type": "A320",
        }
    )
