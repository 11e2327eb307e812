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
        ids, np.degrees(lat), np.degrees(lon), alt_ft, rng.uniform(*gs_kt, n), rng.uniform(0.0, 360.0, n), vs,
        aircraft_type,
    )
