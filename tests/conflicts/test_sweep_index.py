"""The pruned sweep's compiled index: the bucket sort, the (row, u) order and the gathered arrays,
against numpy's sorts and plain gathers (no helper shared with skysep.conflicts.sweep)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from skysep.conflicts import sweep
from skysep.conflicts.detection import prepare_geodetic
from skysep.conflicts.minima import SeparationMinima
from skysep.scenarios.synthetic import random_box
from skysep.units import EARTH_RADIUS_M

FINITE = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


@settings(max_examples=300, deadline=None)
@given(
    st.one_of(
        arrays(np.float64, st.integers(0, 300), elements=FINITE),
        # crowded buckets and ties: few distinct values (a bucket of > 32 takes the other branch)
        arrays(np.float64, st.integers(0, 300), elements=st.sampled_from([-1.0, 0.0, 0.0, 1e-300, 2.5, 7.0])),
        # one far value leaves all the others in the first bucket
        st.builds(lambda k, x: np.r_[np.linspace(0.0, 1.0, k), [x]], st.integers(0, 100), st.just(1e12)),
    )
)
def test_bucket_argsort_is_a_permutation_that_sorts(u):
    order = sweep._argsort_u(u)
    assert order.dtype == np.int64 and order.shape == u.shape
    assert np.array_equal(np.sort(order), np.arange(u.size))
    assert np.array_equal(u[order], np.sort(u))


@pytest.mark.parametrize(
    "n, box, lat, lon, geodetic",
    [
        (3000, 200.0, 48.0, 5.0, True),
        (800, 600.0, 5.0, 179.9, True),
        (500, 50.0, 60.0, -20.0, False),
        (2, 1.0, 0, 0, True),
    ],
)
def test_index_orders_by_row_then_u_and_gathers_every_field(n, box, lat, lon, geodetic):
    s = random_box(n, box, center_lat_deg=lat, center_lon_deg=lon, seed=11)
    p = prepare_geodetic(s.lat, s.lon, s.alt, s.gs, s.trk, s.vs)
    if not geodetic:  # planar metres: x, y from the lat/lon spread
        p = p._replace(geodetic=False, px=p.px * 6.4e6, py=p.py * 6.4e6)
    m = SeparationMinima.enroute()
    tr, g = sweep.index(p, m)
    order = g.orig
    assert np.array_equal(np.sort(order), np.arange(n))  # a permutation of the caller's aircraft
    for name in ("px", "py", "ch", "sh", "vx", "vy", "h", "vz"):
        assert np.array_equal(getattr(tr, name), getattr(p, name)[order]), name
        assert getattr(tr, name).flags.c_contiguous
    half_t = 0.5 * m.lookahead_s
    if geodetic:
        w = p.py + p.vy * half_t / EARTH_RADIUS_M
        u = p.px + p.vx * half_t / (EARTH_RADIUS_M * np.cos(p.py))
        u = np.mod(u + math.pi, 2 * math.pi) - math.pi
    else:
        w, u = p.py + p.vy * half_t, p.px + p.vx * half_t
    np.testing.assert_allclose(g.key_w, w[order], rtol=0, atol=1e-9 * max(1.0, float(np.abs(w).max())))
    np.testing.assert_allclose(g.key_u, u[order], rtol=0, atol=1e-9 * max(1.0, float(np.abs(u).max())))
    row = np.floor((g.key_w - g.key_w.min()) / g.row_h).astype(np.int64)
    # layers: a level aircraft (|vz| T/2 <= H/8) in the band of its look-ahead mid altitude, bands
    # H + 2 H/8 + 2 m tall from the lowest level mid altitude; every other aircraft in the last layer
    H = m.vertical_m
    level = np.abs(tr.vz) * half_t <= H / 8
    mid = tr.h + tr.vz * half_t
    if g.n_bands > 1:
        assert g.band_h == H + 2 * (H / 8) + 2.0 and g.band_base == mid[level].min()
        band = np.clip(np.floor((mid - g.band_base) / g.band_h), 0, g.n_bands - 1)
        layer = np.where(level, band, g.n_bands).astype(np.int64)
        assert np.array_equal(np.unique(layer[level]), np.arange(g.n_bands))  # every band in use here
        assert g.n_bands == int((mid[level].max() - mid[level].min()) // g.band_h) + 1
    else:
        layer = np.zeros(n, np.int64)
    # layers where a sweep without them would visit >= 32 candidates per aircraft (uniform estimate)
    flat = 1.5 * n / g.n_rows * min(1.0, 2 * g.row_u_halfwidth.mean() / (g.key_u.max() - g.key_u.min()))
    assert (g.n_bands > 1) == (flat >= sweep.LAYER_MIN_CANDIDATES)
    assert (g.n_bands > 1) == (n in (3000, 500))  # the dense cases only
    assert np.array_equal(g.row_of, layer * g.n_rows + row)
    assert np.all(np.diff(g.row_of) >= 0)  # layers and rows ascending, u ascending within each row
    for r in range(len(g.row_start) - 1):
        a, b = g.row_start[r], g.row_start[r + 1]
        assert np.all(g.row_of[a:b] == r)
        assert np.all(np.diff(g.key_u[a:b]) >= 0)
    assert g.row_start[0] == 0 and g.row_start[-1] == n and len(g.row_u_halfwidth) == g.n_rows
    assert len(g.row_start) - 1 == (g.n_rows if g.n_bands == 1 else (g.n_bands + 1) * g.n_rows)  # no empty layer


def test_index_with_more_rows_than_aircraft_sorts_in_one_chunk():
    """Traffic spread so thin that the rows outnumber the aircraft (the per-chunk row counts would
    cost chunks x rows): the same order and fields as the plain sorts."""
    n = 50
    lat = np.linspace(-1.2, 1.2, n)[::-1].copy()  # radians, 50 aircraft 800 km apart north-south
    z = np.zeros(n)
    p = prepare_geodetic(lat, z, z + 10000.0, z + 200.0, z, z)
    tr, g = sweep.index(p, SeparationMinima.enroute())
    assert len(g.row_start) - 1 > n
    assert np.array_equal(g.orig, np.arange(n)[::-1])
    assert np.array_equal(tr.py, lat[::-1])
