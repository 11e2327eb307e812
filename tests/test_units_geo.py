import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from skysep import geo, units

finite = st.floats(-1e7, 1e7, allow_nan=False)


def test_exact_definitions():
    assert units.NM == 1852.0 and units.FT == 0.3048
    assert units.KT == pytest.approx(0.514444444, rel=1e-9)
    assert units.FPM == pytest.approx(0.00508, rel=1e-12)
    assert units.fl_to_m(350) == pytest.approx(10668.0, rel=1e-15)
    assert units.kt_to_ms(3600) == pytest.approx(1852.0)


@given(finite)
def test_round_trips(x):
    for to, back in [
        (units.nm_to_m, units.m_to_nm),
        (units.ft_to_m, units.m_to_ft),
        (units.kt_to_ms, units.ms_to_kt),
        (units.fpm_to_ms, units.ms_to_fpm),
        (units.fl_to_m, units.m_to_fl),
        (units.deg_to_rad, units.rad_to_deg),
    ]:
        assert back(to(x)) == pytest.approx(x, rel=1e-14, abs=1e-300)


@given(st.floats(-100, 100))
def test_wrap(a):
    w = units.wrap_angle(a)
    assert -math.pi <= w < math.pi and math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)
    h = units.wrap_heading(a)
    assert 0 <= h < 2 * math.pi + 1e-12


def test_geo_known_values():
    # one degree of latitude on the mean sphere = R pi / 180
    assert geo.distance(0.0, 0.0, math.radians(1), 0.0) == pytest.approx(
        units.EARTH_RADIUS_M * math.pi / 180, rel=1e-12
    )
    assert math.degrees(geo.bearing(0.0, 0.0, 0.0, math.radians(1))) == pytest.approx(90.0)
    assert math.degrees(geo.bearing(0.0, 0.0, math.radians(1), 0.0)) == pytest.approx(0.0)
    # quarter of the equator
    assert geo.distance(0, 0, 0, math.pi / 2) == pytest.approx(units.EARTH_RADIUS_M * math.pi / 2)


lat_s = st.floats(-math.radians(85), math.radians(85))
lon_s = st.floats(-math.pi, math.pi, exclude_max=True)


@given(lat_s, lon_s, st.floats(0, 2 * math.pi), st.floats(1.0, 2e6))
def test_destination_bearing_distance_round_trip(lat, lon, brg, dist):
    lat2, lon2 = geo.destination(lat, lon, brg, dist)
    assert geo.distance(lat, lon, lat2, lon2) == pytest.approx(dist, rel=1e-7, abs=1e-6)
    back = geo.bearing(lat, lon, lat2, lon2)
    assert abs(units.wrap_angle(back - brg)) < 1e-6


@given(lat_s, lon_s, st.floats(-3e5, 3e5), st.floats(-3e5, 3e5))
def test_enu_round_trip(lat0, lon0, e, n):
    lat, lon = geo.enu_inverse(e, n, lat0, lon0)
    e2, n2 = geo.enu(lat, lon, lat0, lon0)
    assert e2 == pytest.approx(e, abs=1e-4) and n2 == pytest.approx(n, abs=1e-4)


def test_enu_distance_exact_from_reference():
    lat, lon = geo.enu_inverse(np.array([1e5, -2e5]), np.array([3e5, 5e4]), 0.9, 0.1)
    d = geo.distance(0.9, 0.1, lat, lon)
    np.testing.assert_allclose(d, np.hypot([1e5, -2e5], [3e5, 5e4]), rtol=1e-12)
