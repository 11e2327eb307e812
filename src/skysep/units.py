"""Constants and unit conversions between aviation units and SI, and the one convention for
comparing a converted distance against a converted threshold.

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


# -- thresholds ---------------------------------------------------------------------------
LENGTH_TOL_M = 1e-6
"""Tolerance [m] of every comparison of a distance against a threshold given in aviation units.

Two altitudes of 37,000 ft and 34,000 ft converted to metres differ by one ulp less than
3000 ft converted to metres; compared exactly, "3000 ft apart" would be "closer than 3000 ft"
for some level pairs and not for others. skysep therefore treats a distance within 1 um of a
threshold as *equal* to it, everywhere (detection, complexity ramps, flight-level and sector
filters, scenario checks, environments): 1 um is far above the rounding of any conversion of
values below 1e6 m (ulp ~ 1e-10 m) and far below anything measurable.
Use :func:`below`, :func:`at_most` and :func:`snap` rather than ``<``/``<=`` on converted values.
"""


def below(d, limit):
    """``d < limit`` where ``d`` within :data:`LENGTH_TOL_M` of ``limit`` counts as equal (not below)."""
    return np.less(d, np.subtract(limit, LENGTH_TOL_M))


def at_most(d, limit):
    """``d <= limit`` where ``d`` within :data:`LENGTH_TOL_M` of ``limit`` counts as equal."""
    return np.less_equal(d, np.add(limit, LENGTH_TOL_M))


def at_least(d, limit):
    """``d >= limit`` where ``d`` within :data:`LENGTH_TOL_M` of ``limit`` counts as equal."""
    return np.greater_equal(d, np.subtract(limit, LENGTH_TOL_M))


def snap(d, *limits):
    """``d`` with every value within :data:`LENGTH_TOL_M` of one of ``limits`` replaced by that
    limit exactly, so that a formula evaluated at a threshold gives its exact threshold value."""
    out = np.asarray(d, dtype=np.float64)
    for lim in limits:
        out = np.where(np.abs(out - lim) <= LENGTH_TOL_M, lim, out)
    return out
