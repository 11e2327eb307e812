"""Geodesy on a spherical Earth (radius :data:`skysep.units.EARTH_RADIUS_M`).

All angles in radians, distances in metres; scalars or broadcastable numpy arrays.
Bearings/tracks are measured clockwise from true north.

- :func:`distance`: great-circle distance (haversine form, accurate at all ranges).
- :func:`bearing`: initial great-circle bearing from point 1 to point 2.
- :func:`destination`: point reached from a start point on an initial bearing after a distance.
- :func:`enu`/:func:`enu_inverse`: local flat-earth east/north coordinates about a reference
  point (azimuthal equidistant: distance and bearing from the reference are exact).

Formulas: Sinnott (1984) haversine; Vincenty/"Aviation Formulary" (Williams) for bearing
and destination on the sphere.
"""

from __future__ import annotations

import numpy as np

from skysep.units import EARTH_RADIUS_M


def distance(lat1, lon1, lat2, lon2, radius: float = EARTH_RADIUS_M):
    r"""Great-circle distance [m].

    .. math:: d = 2R\arcsin\sqrt{\sin^2\frac{\Delta\phi}{2} + \cos\phi_1\cos\phi_2\sin^2\frac{\Delta\lambda}{2}}
    """
    dlat = np.subtract(lat2, lat1)
    dlon = np.subtract(lon2, lon1)
    a = np.sin(dlat / 2.0) ** 2 + np.cos(lat1) * np.cos(lat2) * np.sin(dlon / 2.0) ** 2
    return 2.0 * radius * np.arcsin(np.sqrt(np.clip(a, 0.0, 1.0)))


def bearing(lat1, lon1, lat2, lon2):
    r"""Initial great-circle bearing from point 1 to point 2 [rad, in [0, 2pi)].

    .. math:: \theta = \operatorname{atan2}(\sin\Delta\lambda\cos\phi_2,\ \cos\phi_1\sin\phi_2 - \sin\phi_1\cos\phi_2\cos\Delta\lambda)
    """
    dlon = np.subtract(lon2, lon1)
    y = np.sin(dlon) * np.cos(lat2)
    x = np.cos(lat1) * np.sin(lat2) - np.sin(lat1) * np.cos(lat2) * np.cos(dlon)
    return np.mod(np.arctan2(y, x), 2.0 * np.pi)


def destination(lat, lon, bearing_rad, dist_m, radius: float = EARTH_RADIUS_M):
    r"""Point reached from (lat, lon) on an initial great-circle bearing after dist_m.

    .. math:: \phi_2 = \arcsin(\sin\phi_1\cos\delta + \cos\phi_1\sin\delta\cos\theta),\quad
              \lambda_2 = \lambda_1 + \operatorname{atan2}(\sin\theta\sin\delta\cos\phi_1,\ \cos\delta - \sin\phi_1\sin\phi_2)

    Returns (lat2, lon2) in radians, lon2 wrapped to [-pi, pi).
    """
    delta = np.divide(dist_m, radius)
    sin_lat1, cos_lat1 = np.sin(lat), np.cos(lat)
    sin_d, cos_d = np.sin(delta), np.cos(delta)
    sin_lat2 = np.clip(sin_lat1 * cos_d + cos_lat1 * sin_d * np.cos(bearing_rad), -1.0, 1.0)
    lat2 = np.arcsin(sin_lat2)
    lon2 = np.add(lon, np.arctan2(np.sin(bearing_rad) * sin_d * cos_lat1, cos_d - sin_lat1 * sin_lat2))
    return lat2, np.mod(lon2 + np.pi, 2.0 * np.pi) - np.pi


def enu(lat, lon, lat0, lon0, radius: float = EARTH_RADIUS_M):
    """Local flat-earth (east, north) coordinates [m] of points about a reference (lat0, lon0).

    Azimuthal equidistant projection: the distance and bearing of every point from the
    reference are the exact great-circle ones; distances between two other points are
    distorted by O((d/R)^2), under 0.1 % within 150 km of the reference.
    """
    d = distance(lat0, lon0, lat, lon, radius)
    b = bearing(lat0, lon0, lat, lon)
    return d * np.sin(b), d * np.cos(b)


def enu_inverse(east, north, lat0, lon0, radius: float = EARTH_RADIUS_M):
    """Inverse of :func:`enu`: (lat, lon) [rad] of local (east, north) [m] about (lat0, lon0)."""
    d = np.hypot(east, north)
    b = np.arctan2(east, north)
    return destination(lat0, lon0, b, d, radius)


def cross_track(lat1, lon1, bearing_rad, lat, lon, radius: float = EARTH_RADIUS_M):
    r"""Signed distance [m] of (lat, lon) from the great circle through (lat1, lon1) on initial
    bearing ``bearing_rad``: positive to the right of the course ("Aviation Formulary").

    .. math:: d_{xt} = R \arcsin\left(\sin\frac{d_{13}}{R}\,\sin(\theta_{13} - \theta_{12})\right)
    """
    d13 = distance(lat1, lon1, lat, lon, radius) / radius
    t13 = bearing(lat1, lon1, lat, lon)
    return radius * np.arcsin(np.clip(np.sin(d13) * np.sin(t13 - bearing_rad), -1.0, 1.0))
