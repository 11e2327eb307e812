"""Constants and unit conversions between aviation units and SI. Nothing else.

Every conversion factor is exact by international definition (ICAO Annex 5):
1 NM = 1852 m, 1 ft = 0.3048 m, 1 kt = 1 NM/h, 1 fpm = 1 ft/min, FL = 100 ft.
Functions accept scalars or numpy arrays and return the same shape.
"""

from __future__ import annotations

import math

import numpy as np

NM = 1852.0
"""One nautical mile in metres (exact)."""
FT = 0.3048
"""One foot in metres (exact)."""
KT = NM / 3600.0
"""One knot in m/s (exact: 1852/3600)."""
FPM = FT / 60.0
"""One foot per minute in m/s (exact: 0.3048/60)."""
FL = 100.0 * FT
"""One flight level (100 ft) in metres."""
G0 = 9.80665
"""Standard gravity, m/s^2 (exact, CGPM 1901)."""
EARTH_RADIUS_M = 6371008.8
"""Mean Earth radius R1 of IUGG/WGS-84, metres, used for the spherical Earth model."""

DEG = math.pi / 180.0
"""One degree in radians."""


def nm_to_m(x):
    """Nautical miles -> metres."""
    return np.multiply(x, NM)


def m_to_nm(x):
    """Metres -> nautical miles."""
    return np.divide(x, NM)


def ft_to_m(x):
    """Feet -> metres."""
    return np.multiply(x, FT)


def m_to_ft(x):
    """Metres -> feet."""
    return np.divide(x, FT)


def kt_to_ms(x):
    """Knots -> m/s."""
    return np.multiply(x, KT)


def ms_to_kt(x):
    """m/s -> knots."""
    return np.divide(x, KT)


def fpm_to_ms(x):
    """Feet per minute -> m/s."""
    return np.multiply(x, FPM)


def ms_to_fpm(x):
    """m/s -> feet per minute."""
    return np.divide(x, FPM)


def fl_to_m(x):
    """Flight level (hundreds of feet) -> metres."""
    return np.multiply(x, FL)


def m_to_fl(x):
    """Metres -> flight level (hundreds of feet)."""
    return np.divide(x, FL)


def deg_to_rad(x):
    """Degrees -> radians."""
    return np.radians(x)


def rad_to_deg(x):
    """Radians -> degrees."""
    return np.degrees(x)


def wrap_angle(x):
    """Wrap an angle in radians to [-pi, pi)."""
    return np.mod(np.add(x, math.pi), 2.0 * math.pi) - math.pi


def wrap_heading(x):
    """Wrap a heading/track in radians to [0, 2*pi)."""
    return np.mod(x, 2.0 * math.pi)
