import math
from unittest import mock

import numpy as np
import oracle
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from skysep import SeparationMinima, TrafficState, detect
from skysep.conflicts import sweep
from skysep.conflicts.detection import Conflicts, detect_enu
from skysep.scenarios.synthetic import random_box
from skysep.units import FPM, FT, KT, NM

EN = SeparationMinima.enroute()
R, H, T = EN.horizontal_m, EN.vertical_m, EN.lookahead_s


def planar(x, y, alt, vx, vy, vs, method="auto", minima=EN, **kw):
    return detect_enu(
        np.asarray(x, float),
        np.asarray(y, float),
        np.asarray(alt, float),
        np.asarray(vx, float),
        np.asarray(vy, float),
        np.asarray(vs, float),
        minima,
        method,
        **kw,
    )


def random_planar(n, side_m, seed, climb=0.3, levels=True):
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(0, side_m, (2, n))
    if levels:
        alt = np.where(rng.random(n) < climb, rng.uniform(7600, 12200, n), rng.integers(25, 41, n) * 1000 * FT)
    else:
        alt = rng.uniform(7600, 12200, n)
    spd = rng.uniform(180, 260, n)
    hdg = rng.uniform(0, 2 * math.pi, n)
    vs = np.where(rng.random(n) < climb, rng.uniform(-12, 12, n), 0.0)
    return x, y, alt, spd * np.sin(hdg), spd * np.cos(hdg), vs


# -- golden values, written out --------------------------------------------------------------
def test_head_on_golden():
    # 20 NM apart on the x axis, closing at 2 x 450 kt = 900 kt, same level:
    # tcpa = 20/900 h = 80 s, dcpa = 0, LoS from (20-5)/900 h = 60 s to (20+5)/900 h = 100 s.
    v = 450 * KT
    c = planar([0, 20 * NM], [0, 0], [10000, 10000], [v, -v], [0, 0], [0, 0])
    assert len(c) == 1 and (c.i[0], c.j[0]) == (0, 1)
    assert c.tcpa[0] == pytest.approx(80.0, rel=1e-12)
    assert c.dcpa[0] == pytest.approx(0.0, abs=1e-9)
    assert c.t_in[0] == pytest.approx(60.0, rel=1e-12)
    assert c.t_out[0] == pytest.approx(100.0, rel=1e-12)
    assert not c.los[0] and not c.nmac[0]


def test_crossing_golden_offset():
    # A flies north at 400 kt from (0, -10 NM); B flies west at 400 kt from (10 NM, 3 NM).
    # Relative motion: d = (10, 13) NM, v_r = (-400, -400) kt -> tcpa = 23/800 h = 103.5 s,
    # dcpa = |10*(-400) - 13*(-400)| / (400 sqrt 2) NM = 3/sqrt(2) NM = 2.1213 NM.
    v = 400 * KT
    c = planar([0, 10 * NM], [-10 * NM, 3 * NM], [9000, 9000], [0, -v], [v, 0], [0, 0])
    assert len(c) == 1
    assert c.tcpa[0] == pytest.approx(23 / 800 * 3600, rel=1e-12)
    assert c.dcpa[0] / NM == pytest.approx(3 / math.sqrt(2), rel=1e-12)
    half = math.sqrt(25 - 4.5) / (400 * math.sqrt(2)) * 3600
    assert c.t_in[0] == pytest.approx(103.5 - half, rel=1e-12)


def test_beyond_lookahead_is_no_conflict():
    v = 450 * KT
    far = 900 * 310 / 3600 + 5  # NM: LoS would start at 310 s > 300 s
    c = planar([0, (far) * NM], [0, 0], [10000, 10000], [v, -v], [0, 0], [0, 0])
    assert len(c) == 0


def test_diverging_pair_not_in_conflict():
    v = 450 * KT
    c = planar([0, 6 * NM], [0, 0], [10000, 10000], [-v, v], [0, 0], [0, 0])
    assert len(c) == 0


def test_los_now_diverging_is_reported_with_los():
    v = 450 * KT
    c = planar([0, 3 * NM], [0, 0], [10000, 10000], [-v, v], [0, 0], [0, 0])
    assert len(c) == 1 and c.los[0] and c.t_in[0] < 0 < c.t_out[0]


def test_adjacent_flight_levels_level_are_separated():
    # FL330 and FL340 converted through feet: |dh| may round to just below 304.8 m.
    alts = np.array([33000.0, 34000.0]) * FT
    v = 450 * KT
    for a, b in [(alts[0], alts[1]), (10058.4, 10363.2), (FT * 33000, FT * 34000)]:
        c = planar([0, 20 * NM], [0, 0], [a, b], [v, -v], [0, 0], [0, 0])
        assert len(c) == 0, (a, b, b - a)
    s = TrafficState.from_aviation(["A", "B"], [52, 52], [4, 4.3], [33000, 34000], [450, 450], [90, 270])
    assert len(detect(s)) == 0
    # ...and 999 ft apart they are in conflict
    s = TrafficState.from_aviation(["A", "B"], [52, 52], [4, 4.3], [33000, 33999], [450, 450], [90, 270])
    assert len(detect(s)) == 1


def test_co_altitude_level_parallel_same_speed():
    # zero relative velocity: inside R now -> LoS forever, window unbounded
    v = 450 * KT
    c = planar([0, 3 * NM], [0, 0], [10000, 10000], [v, v], [0, 0], [0, 0])
    assert len(c) == 1 and c.los[0] and c.t_in[0] == -np.inf and c.t_out[0] == np.inf and c.tcpa[0] == 0
    c = planar([0, 6 * NM], [0, 0], [10000, 10000], [v, v], [0, 0], [0, 0])
    assert len(c) == 0


def test_vertical_only_conflict():
    # same position and velocity, 3000 ft apart, closing vertically at 3000 ft/min:
    # vertical window [(3000-1000)/3000, (3000+1000)/3000] min = [40 s, 80 s]
    c = planar([0, 0], [0, 100], [3000 * FT, 0], [200, 200], [0, 0], [-1500 * FPM, 1500 * FPM])
    assert len(c) == 1
    # (to within VERTICAL_TOL_M / dvz = 1e-6 m / 15.24 m/s)
    assert c.t_in[0] == pytest.approx(40.0, abs=1e-6) and c.t_out[0] == pytest.approx(80.0, abs=1e-6)
    # diverging vertically: no conflict
    c = planar([0, 0], [0, 100], [3000 * FT, 0], [200, 200], [0, 0], [1500 * FPM, -1500 * FPM])
    assert len(c) == 0


def test_vertical_window_cuts_horizontal_window():
    # head-on (LoS 60..100 s horizontally) but B climbs through A's level only 90..(later)
    v = 450 * KT
    dvz = 10.0
    dh0 = -(H + 90 * dvz)  # B below by H + 900 m, climbing at 10 m/s: vertically inside from 90 s
    c = planar([0, 20 * NM], [0, 0], [10000, 10000 + dh0], [v, -v], [0, 0], [0, dvz])
    assert len(c) == 1
    assert c.t_in[0] == pytest.approx(90.0, rel=1e-6) and c.t_out[0] == pytest.approx(100.0, rel=1e-9)


def test_nmac_flag():
    c = planar([0, 400 * FT], [0, 0], [10000, 10000 + 50 * FT], [100, -100], [0, 0], [0, 0])
    assert c.los[0] and c.nmac[0]
    c = planar([0, 600 * FT], [0, 0], [10000, 10000 + 50 * FT], [100, -100], [0, 0], [0, 0])
    assert c.los[0] and not c.nmac[0]


# -- oracle: pairwise Python loop -------------------------------------------------------------
def assert_matches_oracle(c: Conflicts, ref: dict, rtol=1e-7, atol=1e-5):
    got = {(int(a), int(b)): k for k, (a, b) in enumerate(zip(c.i, c.j))}
    assert set(got) == set(ref)
    for key, k in got.items():
        tcpa, dcpa, t_in, t_out, los = ref[key]
        assert c.los[k] == los
        np.testing.assert_allclose([c.tcpa[k], c.t_in[k], c.t_out[k]], [tcpa, t_in, t_out], rtol=rtol, atol=atol)
        assert c.dcpa[k] == pytest.approx(dcpa, rel=1e-6, abs=0.05)  # oracle's sqrt(d^2 - ...) cancels at range


@pytest.mark.parametrize("method", ["brute", "pruned"])
@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("levels", [False, True])
def test_planar_against_python_loop(method, seed, levels):
    x, y, alt, vx, vy, vs = random_planar(400, 150 * NM, seed, levels=levels)
    ref = oracle.detect_planar(x, y, alt, vx, vy, vs, R, H, T)
    assert len(ref) > 20
    assert_matches_oracle(planar(x, y, alt, vx, vy, vs, method), ref)


@pytest.mark.parametrize("method", ["brute", "pruned"])
@pytest.mark.parametrize("center", [(52.0, 5.0), (-33.0, 151.0), (0.5, 179.9), (70.0, -20.0)])
@pytest.mark.parametrize("climbing", [1.0, 0.2])
def test_geodetic_against_python_loop(method, center, climbing):
    # climbing 0.2: the project's default traffic -- most aircraft level on flight levels, where
    # adjacent levels (exactly H apart, whatever their rounding in metres) must stay separated
    s = random_box(400, 200, center_lat_deg=center[0], center_lon_deg=center[1], climbing_fraction=climbing, seed=3)
    ref = oracle.detect_geodetic(list(s.lat), list(s.lon), list(s.alt), list(s.gs), list(s.trk), list(s.vs), R, H, T)
    assert len(ref) > 5
    assert_matches_oracle(detect(s, method=method), ref)


def test_default_traffic_matches_the_oracle_pair_for_pair():
    # the case: random_box(400, 120) on flight levels; before the tolerance the oracle found
    # 257 pairs (adjacent levels at 304.7999999999993 m) and the detector 168
    s = random_box(400, 120, seed=0)
    ref = oracle.detect_geodetic(list(s.lat), list(s.lon), list(s.alt), list(s.gs), list(s.trk), list(s.vs), R, H, T)
    c = detect(s)
    assert_matches_oracle(c, ref)
    level = np.abs(s.vs) == 0
    adjacent = [
        (i, j)
        for i, j in zip(c.i, c.j)
        if level[i] and level[j] and abs(round(abs(s.alt[i] - s.alt[j]) / FT) - 1000) == 0
    ]
    assert adjacent == []  # level aircraft on adjacent flight levels are never in conflict


# -- brute vs pruned: identical, bit for bit ---------------------------------------------------
@pytest.mark.parametrize("n,side_nm,seed", [(3000, 230, 0), (2000, 800, 1), (5000, 1000, 2), (300, 20, 3)])
def test_pruned_identical_to_brute_planar(n, side_nm, seed):
    args = random_planar(n, side_nm * NM, seed)
    a, b = planar(*args, method="brute"), planar(*args, method="pruned")
    assert len(a) > 0 and a == b


@pytest.mark.parametrize(
    "kw",
    [
        dict(n=4000, width_nm=230, center_lat_deg=52, center_lon_deg=5),
        dict(n=4000, width_nm=1000, center_lat_deg=45, center_lon_deg=10),
        dict(n=3000, width_nm=600, center_lat_deg=10, center_lon_deg=180),  # across the antimeridian
        dict(n=2000, width_nm=300, center_lat_deg=76, center_lon_deg=-40),  # high latitude
        dict(n=1500, width_nm=120, center_lat_deg=-60, center_lon_deg=-179.5),
    ],
)
def test_pruned_identical_to_brute_geodetic(kw):
    s = random_box(seed=7, **kw)
    a, b = detect(s, method="brute"), detect(s, method="pruned")
    assert len(a) > 0 and a == b


def test_chunked_brute_identical_whatever_the_chunk():
    args = random_planar(700, 100 * NM, 5)
    ref = planar(*args, method="brute")
    for chunk in (1, 1000, 77_777):
        assert planar(*args, method="brute", chunk_pairs=chunk) == ref


coord = st.floats(-60_000, 60_000, allow_nan=False)
speed = st.floats(-300, 300, allow_nan=False)
alt_s = st.sampled_from([9000.0, 9000.0 + H, 9000.0 + 0.5 * H, 9100.0, 9000.0 + 2 * H]) | st.floats(8000, 11000)
vz = st.sampled_from([0.0, 0.0, 5.0, -7.5]) | st.floats(-20, 20)
aircraft = st.tuples(coord, coord, alt_s, speed, speed, vz)


@given(st.lists(aircraft, min_size=2, max_size=60))
def test_property_pruned_equals_brute(acs):
    x, y, alt, vx, vy, vs = map(np.array, zip(*acs))
    for minima in (EN, SeparationMinima.uav()):
        assert planar(x, y, alt, vx, vy, vs, "pruned", minima) == planar(x, y, alt, vx, vy, vs, "brute", minima)


# The sweep's layers (conflicts/sweep.py): an aircraft is level while |vs| T/2 <= H/8 -- 50 ft/min at
# 1000 ft and 300 s -- and level aircraft are banded by look-ahead mid altitude in bands of
# H + 2 H/8 + 2 m (1256.56 ft) from the lowest one. Aircraft on those edges, in aviation units.
BAND_FT = (1000.0 + 250.0) + 2.0 / FT
layer_alt_ft = st.builds(
    lambda base, j, off: base + j * BAND_FT + off,
    st.sampled_from([33000.0, 33000.0 + 1000.0, 33000.0 - 250.0]),
    st.integers(-1, 4),
    st.sampled_from([0.0, 0.0, 1e-6, -1e-6, 0.01, -0.01, 125.0, -125.0, 1000.0, -1000.0]),
) | st.floats(30000.0, 40000.0)
layer_vs_fpm = st.sampled_from(
    [0.0, 0.0, 0.0, 50.0, -50.0, 50.0 * (1 + 1e-12), -50.0 * (1 - 1e-12), 49.0, 51.0, 400.0, -1500.0, 3000.0]
) | st.floats(-4000.0, 4000.0)
layer_aircraft = st.tuples(
    st.floats(-12.0, 12.0), st.floats(-12.0, 12.0), layer_alt_ft, st.floats(250.0, 500.0),
    st.floats(0.0, 360.0), layer_vs_fpm,
)  # fmt: skip


@given(st.lists(layer_aircraft, min_size=2, max_size=40), st.booleans(), st.sampled_from([1.0, 1.0, 8.0]))
def test_property_pruned_equals_brute_at_the_layer_edges(acs, north, spread):
    """Level and climbing traffic close together (24 NM box, or 24 x 192 NM: several sweep rows) with
    altitudes on and beside the band edges and vertical speeds on and beside the level limit: the
    layered sweep keeps exactly the brute path's pairs, whichever of its bands, layers, rows and
    ranges they fall in."""
    e, nn, alt, gs, trk, vs = map(np.array, zip(*acs))
    nn = nn * spread
    lat = 52.0 + (nn if north else e) * NM / 111_195.0
    lon = 4.0 + (e if north else nn) * NM / (111_195.0 * math.cos(math.radians(52.0)))
    s = TrafficState.from_aviation([f"A{k}" for k in range(len(acs))], lat, lon, alt, gs, trk, vs)
    with mock.patch.object(sweep, "LAYER_MIN_CANDIDATES", 0.0):  # layers for any number of aircraft
        assert detect(s, method="pruned") == detect(s, method="brute")


def test_pruned_finds_level_aircraft_whose_mid_altitudes_are_more_than_h_apart():
    """Two level aircraft for the sweep (50 ft/min: |vs| T/2 = H/8) closing vertically at 100 ft/min,
    1490 ft apart (mid altitudes 1240 ft), head-on 75 NM apart: they lose 1000 ft at 294 s, within
    5 NM from 280 s -- a conflict. A third aircraft far away sets the lowest band 1006 ft below the
    first one: bands of H + 2 m alone would put the pair two bands apart and never compare them."""
    lat = np.array([52.0, 52.0, 50.0])
    lon = np.array([4.0, 4.0 + 75.0 * NM / (111_195.0 * math.cos(math.radians(52.0))), 4.0])
    alt = np.array([30881.0, 32371.0, 30000.0])
    s = TrafficState.from_aviation(["A", "B", "C"], lat, lon, alt, 450.0, [90.0, 270.0, 0.0], [50.0, -50.0, 0.0])
    b = detect(s, method="brute")
    assert [(int(i), int(j)) for i, j in zip(b.i, b.j)] == [(0, 1)] and 293.0 < b.t_in[0] < 295.0
    with mock.patch.object(sweep, "LAYER_MIN_CANDIDATES", 0.0):  # layers for three aircraft
        assert detect(s, method="pruned") == b


def test_pruned_finds_a_climber_and_a_level_aircraft_whose_extents_close_the_gap():
    """A climber (1000 ft/min from FL300: mid altitude 32,500 ft, 2,500 ft each way) and a level
    aircraft for the sweep descending at 50 ft/min from 36,187.5 ft (mid 36,062.5 ft): their mid
    altitudes are H + 2,562.5 ft apart, yet they lose 1000 ft at 296 s, head-on 75 NM apart. A third
    aircraft far away puts a band edge at 36,030 ft: the climber's bands must reach H plus both
    extents above it, the level one's included."""
    lat = np.array([52.0, 52.0, 50.0])
    lon = np.array([4.0, 4.0 + 75.0 * NM / (111_195.0 * math.cos(math.radians(52.0))), 4.0])
    alt = np.array([30000.0, 36187.5, 36030.0 - 5 * BAND_FT])
    s = TrafficState.from_aviation(["C", "L", "F"], lat, lon, alt, 450.0, [90.0, 270.0, 0.0], [1000.0, -50.0, 0.0])
    b = detect(s, method="brute")
    assert [(int(i), int(j)) for i, j in zip(b.i, b.j)] == [(0, 1)] and 295.0 < b.t_in[0] < 297.0
    with mock.patch.object(sweep, "LAYER_MIN_CANDIDATES", 0.0):  # layers for three aircraft
        assert detect(s, method="pruned") == b


# -- geometry properties -----------------------------------------------------------------------
def near_boundary(c_vals, m=EN):
    tcpa, dcpa, t_in, t_out = c_vals
    eps = 1e-5
    return (
        abs(dcpa - m.horizontal_m) < eps * m.horizontal_m
        or abs(t_out) < eps
        or abs(t_in - m.lookahead_s) < eps
        or abs(t_in - t_out) < eps
    )


pair_s = st.tuples(coord, coord, speed, speed, speed, speed, st.floats(-2000, 2000), vz, vz)


def _one_pair(p):
    x1, y1, vx1, vy1, vx2, vy2, dh, vz1, vz2 = p
    return (
        np.array([0.0, x1]),
        np.array([0.0, y1]),
        np.array([9000.0, 9000.0 + dh]),
        np.array([vx2, vx1]),
        np.array([vy2, vy1]),
        np.array([vz1, vz2]),
    )


def _summary(c):
    if len(c) == 0:
        return None
    return (c.tcpa[0], c.dcpa[0], c.t_in[0], c.t_out[0], bool(c.los[0]))


def _oracle_vals(x, y, alt, vx, vy, vs):
    conflict, los, tcpa, dcpa, t_in, t_out = oracle.pair(
        x[1] - x[0], y[1] - y[0], vx[1] - vx[0], vy[1] - vy[0], alt[1] - alt[0], vs[1] - vs[0], R, H, T
    )
    return conflict, (tcpa, dcpa, t_in, t_out)


def _vertical_edge(alt, vs):
    dh = abs(alt[1] - alt[0])
    return abs(dh - H) < 1e-3 or (vs[1] != vs[0] and abs(vs[1] - vs[0]) < 1e-9)


@given(pair_s, st.floats(-1e6, 1e6), st.floats(-1e6, 1e6), st.floats(0, 2 * math.pi))
def test_property_translation_rotation_invariance(p, tx, ty, ang):
    x, y, alt, vx, vy, vs = _one_pair(p)
    conflict, vals = _oracle_vals(x, y, alt, vx, vy, vs)
    assume(not near_boundary(vals) and not _vertical_edge(alt, vs))
    # t_cpa = -(d.v_r)/|v_r|^2 amplifies the rounding of a rotation (~1e-16 |p|) by 1/|v_r|:
    # invariance to 1e-4 s holds only for relative speeds that are zero or not vanishingly small
    vr = math.hypot(vx[1] - vx[0], vy[1] - vy[0])
    assume(vr == 0.0 or vr > 1e-3)
    base = _summary(planar(x, y, alt, vx, vy, vs))
    c, s_ = math.cos(ang), math.sin(ang)
    rx, ry = c * x - s_ * y + tx, s_ * x + c * y + ty
    rvx, rvy = c * vx - s_ * vy, s_ * vx + c * vy
    moved = _summary(planar(rx, ry, alt, rvx, rvy, vs))
    assert (base is None) == (moved is None)
    if base is not None:
        np.testing.assert_allclose(base[:4], moved[:4], rtol=1e-6, atol=1e-4)
        assert base[4] == moved[4]


@given(pair_s)
def test_property_pair_symmetry(p):
    x, y, alt, vx, vy, vs = _one_pair(p)
    a = planar(x, y, alt, vx, vy, vs)
    b = planar(x[::-1], y[::-1], alt[::-1], vx[::-1], vy[::-1], vs[::-1])
    # swapping the two aircraft negates d and v_r: every reported quantity is bit-identical
    assert _summary(a) == _summary(b)


@given(pair_s)
def test_property_matches_oracle_pair(p):
    x, y, alt, vx, vy, vs = _one_pair(p)
    conflict, vals = _oracle_vals(x, y, alt, vx, vy, vs)
    assume(not near_boundary(vals) and not _vertical_edge(alt, vs))
    got = _summary(planar(x, y, alt, vx, vy, vs))
    los = math.hypot(x[1] - x[0], y[1] - y[0]) < R and abs(alt[1] - alt[0]) < H
    assert (got is not None) == (conflict or los)


@given(st.floats(0, 2 * math.pi), st.floats(1, 300), st.floats(6 * NM, 80 * NM), st.floats(-500, 500))
def test_property_diverging_never_in_conflict(direction, rel_speed, dist, dh):
    # j moves straight away from i: d . v_r > 0 and |d| > R
    dx, dy = dist * math.sin(direction), dist * math.cos(direction)
    c = planar(
        [0, dx],
        [0, dy],
        [9000, 9000 + dh],
        [0, rel_speed * math.sin(direction)],
        [0, rel_speed * math.cos(direction)],
        [0, 0],
    )
    assert len(c) == 0


# -- batches, masks, API -----------------------------------------------------------------------
def test_batch_equals_each_scenario():
    states = [random_box(n, 60, seed=k) for k, n in enumerate([30, 45, 12, 2, 40])]
    batch = TrafficState.stack(states)
    c = detect(batch)
    for b, s in enumerate(states):
        one = detect(s, method="brute")
        sel = c.batch == b
        assert np.array_equal(c.i[sel], one.i) and np.array_equal(c.j[sel], one.j)
        np.testing.assert_array_equal(c.tcpa[sel], one.tcpa)
        np.testing.assert_array_equal(c.t_in[sel], one.t_in)
    adj = c.adjacency(batch.n, len(states))
    assert adj.shape == (5, 45, 45) and (adj == adj.transpose(0, 2, 1)).all()


def test_inactive_aircraft_ignored():
    s = random_box(600, 100, seed=4)
    mask = np.random.default_rng(0).random(600) < 0.7
    full = detect(s.select(mask), method="brute")
    masked = detect(s.replace(active=mask), method="pruned")
    idx = np.flatnonzero(mask)
    assert np.array_equal(idx[full.i], masked.i) and np.array_equal(idx[full.j], masked.j)
    np.testing.assert_array_equal(full.t_in, masked.t_in)


def test_bad_inputs():
    s = random_box(5, 10, seed=0)
    with pytest.raises(ValueError, match="method"):
        detect(s, method="fast")
    with pytest.raises(ValueError, match="non-finite"):
        detect(s.replace(alt=np.r_[s.alt[:4], np.nan]))
    with pytest.raises(ValueError, match="pruned"):
        detect(TrafficState.stack([s, s]), method="pruned")
    with pytest.raises(ValueError, match="horizontal_m"):
        SeparationMinima(horizontal_m=-1)
    assert len(detect(s.select(np.array([0])))) == 0


def test_auto_picks_pruned_and_agrees():
    s = random_box(2500, 230, seed=11)
    assert detect(s) == detect(s, method="brute")


def test_uav_preset_short_lookahead():
    m = SeparationMinima.uav()
    # two UAVs 400 m apart closing at 20 m/s: LoS (240 m) starts at (400-240)/20 = 8 s = lookahead -> none
    c = planar([0, 400], [0, 0], [45, 45], [10, -10], [0, 0], [0, 0], minima=m)
    assert len(c) == 0
    c = planar([0, 390], [0, 0], [45, 45], [10, -10], [0, 0], [0, 0], minima=m)
    assert len(c) == 1 and c.t_in[0] == pytest.approx(7.5)


# -- the API's edges (found by `dev.py mutate`: each of these survived a mutant) ---------------
def test_every_field_is_checked_finite_and_named():
    s = random_box(6, 10, seed=0)
    for name in ("lat", "lon", "alt", "gs", "trk", "vs"):
        v = getattr(s, name).copy()
        v[4] = np.inf if name != "lat" else np.nan
        with pytest.raises(ValueError, match=rf"^detect: field '{name}' has a non-finite value at aircraft index 4$"):
            detect(s.replace(**{name: v}))
    args = [a.copy() for a in random_planar(6, 50_000, 0)]
    for k, name in enumerate(("x", "y", "alt", "vx", "vy", "vs")):
        bad = [a.copy() for a in args]
        bad[k][2] = np.nan
        with pytest.raises(ValueError, match=rf"^detect: field '{name}' has a non-finite value at aircraft index 2$"):
            detect_enu(*bad)


def test_detect_enu_shapes_and_messages():
    x, y, alt, vx, vy, vs = random_planar(8, 40_000, 1)
    with pytest.raises(
        ValueError,
        match=r"^detect_enu: x, y, alt, vx, vy, vs must share one shape \(N,\) or \(B, N\); "
        r"got \[\(8,\), \(7,\), \(8,\), \(8,\), \(8,\), \(8,\)\]$",
    ):
        detect_enu(x, y[:7], alt, vx, vy, vs)
    with pytest.raises(ValueError, match=r"must share one shape"):  # 3-D, equal shapes: still refused
        detect_enu(*(a.reshape(2, 2, 2) for a in (x, y, alt, vx, vy, vs)))
    with pytest.raises(ValueError, match=r"^separation takes a batched \(B, N\) state$"):
        from skysep.conflicts.detection import separation

        separation(random_box(4, 10, seed=0))


def test_detect_enu_batched_is_each_scenario_alone_and_masks_apply():
    """(B, N) planar arrays are B scenarios: no pair across them, each as detected alone; an
    ``active`` mask (full or broadcast) removes exactly the masked aircraft's pairs."""
    rows = [random_planar(40, 30_000, seed) for seed in range(3)]
    batch = [np.stack([r[k] for r in rows]) for k in range(6)]
    c = planar(*batch)
    assert c.batch.max() == 2 and (c.i < 40).all() and (c.j < 40).all()
    for b, r in enumerate(rows):
        alone = planar(*r)
        sel = c.batch == b
        assert np.array_equal(c.i[sel], alone.i) and np.array_equal(c.j[sel], alone.j)
        np.testing.assert_array_equal(c.tcpa[sel], alone.tcpa)
    x = rows[0]
    full = planar(*x)
    dead = int(full.i[0])  # an aircraft with a conflict
    mask = np.ones(40, bool)
    mask[dead] = False
    masked = planar(*x, active=mask)
    keep = (full.i != dead) & (full.j != dead)
    assert len(masked) == int(keep.sum()) < len(full)
    assert np.array_equal(masked.i, full.i[keep]) and np.array_equal(masked.j, full.j[keep])
    assert planar(*x, active=mask.astype(np.int64) * 2) == masked  # any truthy mask is a bool mask
    masked2 = planar(*batch, active=mask)  # an (N,) mask broadcast over the batch
    ints = np.where(mask, np.where(np.arange(40) % 2 == 0, 1, 2), 0)  # truthy 1s and 2s (1 & 2 == 0 bitwise)
    assert planar(*batch, active=ints) == masked2
    assert not ((masked2.i == dead) | (masked2.j == dead)).any()


def test_detect_enu_integer_inputs_are_converted_not_overflowed():
    # int32 metres: squaring a 100 km offset overflows int32; detection must see float64 values
    x, y, alt, vx, vy, vs = random_planar(60, 200_000, 2)
    ints = [np.round(a).astype(np.int32) for a in (x, y, alt, vx, vy, vs)]
    floats = [a.astype(np.float64) for a in ints]
    for method in ("brute", "pruned"):
        assert detect_enu(*ints, EN, method) == detect_enu(*floats, EN, method)


def test_separation_agents_only_pairs_of_the_first_slots():
    from skysep.conflicts.detection import separation

    s = TrafficState.stack([random_box(6, 5, seed=k) for k in range(2)])
    full, mine = separation(s), separation(s, agents=2)
    assert len(full.i) == 2 * 15 and len(mine.i) == 2 * (5 + 4)
    assert (mine.i < 2).all() and mine.batch.dtype == np.int64
    key = {(b, i, j): d for b, i, j, d in zip(full.batch, full.i, full.j, full.dist_m)}
    assert all(key[(b, i, j)] == d for b, i, j, d in zip(mine.batch, mine.i, mine.j, mine.dist_m))


def test_separation_against_its_own_haversine_and_rule():
    """``separation`` of a batch against a per-pair loop in the test (haversine, |dh| and the
    documented rule d < R - 1 um, |dh| < H - 1 um), for every scenario and pair it reports."""
    from skysep.conflicts.detection import separation

    rows = [random_box(7, 6, seed=k) for k in range(3)]
    s = TrafficState.stack(rows)
    m = SeparationMinima.enroute()
    sep = separation(s, m)
    assert len(sep.i) == 3 * 21
    for b, i, j, d, dh, los in zip(sep.batch, sep.i, sep.j, sep.dist_m, sep.dalt_m, sep.los):
        r = rows[b]
        p1, p2, l1, l2 = r.lat[i], r.lat[j], r.lon[i], r.lon[j]
        a = math.sin((p2 - p1) / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin((l2 - l1) / 2) ** 2
        want = 2 * 6371008.8 * math.asin(math.sqrt(a))
        assert d == pytest.approx(want, rel=1e-5)
        assert dh == pytest.approx(abs(r.alt[j] - r.alt[i]), abs=1e-9)
        assert los == (want < m.horizontal_m - 1e-6 and abs(r.alt[j] - r.alt[i]) < m.vertical_m - 1e-6)
    assert sep.los.any() and not sep.los.all()
    # NMAC: 500 ft / 100 ft; a pair 400 ft apart on one level, one 400 ft apart and 150 ft above
    close = TrafficState.from_aviation(
        ["A", "B", "C"],
        [47.0, 47.0 + math.degrees(400 * FT / 6371008.8), 47.0],
        [8.0, 8.0, 8.0],
        [33000.0, 33000.0, 33150.0],
        0.0,
        0.0,
    )
    sep = separation(TrafficState.stack([close]), m)
    assert sep.nmac.dtype == bool and sep.nmac.tolist() == [True, False, False] and sep.los.all()


def test_conflict_adjacency_single_and_batched():
    s = random_box(30, 40, seed=2)
    c = detect(s)
    a = c.adjacency(30)
    assert a.dtype == bool and a.shape == (30, 30) and (a == a.T).all() and not a.diagonal().any()
    assert {(int(i), int(j)) for i, j in zip(*np.nonzero(np.triu(a)))} == set(zip(c.i.tolist(), c.j.tolist()))
    assert len(c) > 2
    b = TrafficState.stack([s, random_box(30, 40, seed=3)])
    cb = detect(b)
    ab = cb.adjacency(30, 2)
    assert ab.dtype == bool and ab.shape == (2, 30, 30) and (ab == ab.transpose(0, 2, 1)).all()
    assert np.array_equal(ab[0], a) and int(ab[1].sum()) == 2 * int((cb.batch == 1).sum())


def test_empty_results_keep_their_dtypes_and_separation_skips_inactive():
    from skysep.conflicts.detection import separation

    far = random_box(2, 5, seed=1)
    far = far.replace(lat=far.lat + np.array([0.0, 0.2]))  # 12 NM+ apart: nothing
    for c in (detect(far), detect(random_box(1, 5, seed=1))):
        assert len(c) == 0 and c.los.dtype == bool and c.nmac.dtype == bool
        assert c.tcpa.dtype == np.float64 and c.i.dtype == np.int64
    s = TrafficState.stack([random_box(5, 4, seed=k) for k in range(2)])
    act = np.ones((2, 5), bool)
    act[0, 1] = act[1, 4] = False
    sep = separation(s.replace(active=act))
    assert len(sep.i) == 2 * 6  # C(4, 2) pairs per scenario
    assert not ((sep.batch == 0) & ((sep.i == 1) | (sep.j == 1))).any()
    assert not ((sep.batch == 1) & ((sep.i == 4) | (sep.j == 4))).any()


def _path(method):
    """("pruned-window": the pruned path with every window tested at once, sweep._maybe, as a
    window of more than sweep.FEW_CANDIDATES candidates is) -> (method, context)."""
    if method == "pruned-window":
        return "pruned", mock.patch.object(sweep, "FEW_CANDIDATES", 0)
    return method, mock.patch.object(sweep, "FEW_CANDIDATES", sweep.FEW_CANDIDATES)


@pytest.mark.parametrize("path", ["brute", "pruned", "pruned-window"])
def test_head_on_at_the_edge_of_the_lookahead_is_found(path):
    """The pruned sweep's window is R + v_max T around look-ahead midpoints; a head-on pair at the
    largest speed whose LoS starts just inside T sits right at that bound (a window 2 m too
    small loses it), and at the per-pair bound R + |v_r| T/2 that every path rejects beyond."""
    method, ctx = _path(path)
    ctx.start()
    v = 250.0
    for eps_s in (0.001, 0.002, 0.01, 0.2):  # 0.002 s: the midpoints 1 m inside R + v_max T
        t_in = T - eps_s
        d0 = R + 2 * v * t_in
        x = np.array([0.0, 0.0])
        y = np.array([0.0, d0])
        c = planar(x, y, np.full(2, 10000.0), np.zeros(2), np.array([v, -v]), np.zeros(2), method)
        assert len(c) == 1 and c.t_in[0] == pytest.approx(t_in, abs=1e-6), eps_s
    c = planar(
        x,
        np.array([0.0, R + 2 * v * (T + 0.01)]),
        np.full(2, 10000.0),
        np.zeros(2),
        np.array([v, -v]),
        np.zeros(2),
        method,
    )
    assert len(c) == 0
    ctx.stop()


@pytest.mark.parametrize("path", ["brute", "pruned", "pruned-window"])
def test_a_pair_passing_a_millimetre_inside_the_zone_is_a_conflict_and_outside_none(path):
    """Head-on, the closest approach 1 mm inside R - tol (a conflict, dcpa reported) and 1 mm
    outside it (none), on every path: the windowed pre-reject's d_cpa test must not cut into the
    zone."""
    from skysep.conflicts.pairs import THRESHOLD_TOL_M

    method, ctx = _path(path)
    with ctx:
        for off, found in ((-1e-3, True), (1e-3, False)):
            x = np.array([0.0, R - THRESHOLD_TOL_M + off])
            c = planar(
                x,
                np.array([0.0, 60_000.0]),
                np.full(2, 10000.0),
                np.zeros(2),
                np.array([200.0, -200.0]),
                np.zeros(2),
                method,
            )
            assert len(c) == int(found), off
            if found:
                assert c.dcpa[0] == pytest.approx(R - THRESHOLD_TOL_M - 1e-3, abs=1e-9)


@pytest.mark.parametrize("path", ["brute", "pruned", "pruned-window"])
def test_geodetic_head_on_at_the_edge_of_the_lookahead_is_found(path):
    """The same on the sphere: two UAVs head-on along the equator's meridian (UAV minima: R = 240 m,
    T = 8 s, where the meridian-convergence widening of the rows is a micrometre), LoS from
    T - 0.02 s: their midpoints are 1 m inside R + v_max T."""
    from skysep.units import EARTH_RADIUS_M

    method, ctx = _path(path)
    ctx.start()
    uav = SeparationMinima.uav()
    v_kt = 48.6
    for eps_s, found in ((0.02, True), (-0.02, False)):
        d0 = uav.horizontal_m + 2 * v_kt * KT * (uav.lookahead_s - eps_s)
        s = TrafficState.from_aviation(
            ["A", "B"], [0.0, math.degrees(d0 / EARTH_RADIUS_M)], [20.0, 20.0], 400.0, v_kt, [0.0, 180.0]
        )
        c = detect(s, uav, method=method)
        assert len(c) == int(found), eps_s
        if found:
            assert c.t_in[0] == pytest.approx(uav.lookahead_s - eps_s, abs=1e-6)
    ctx.stop()


def test_pruned_window_is_widened_for_meridian_convergence_near_the_pole():
    """The pair frame turns each velocity by g = dlon/2 sin(lat_m) (meridian convergence), so a pair's
    look-ahead midpoints, indexed per aircraft, can be farther apart than R + v_max T; the pruned
    sweep widens its rows by v_max T |g| for that. A constructed pair (found by a differential-evolution
    search for the largest midpoint separation of a conflict pair, then rounded): 486 kt, 140.268 deg
    of longitude apart within 80 km of the pole, LoS from 299.3 s of the 300 s look-ahead; its
    midpoints' latitudes are 96.2 km apart, 11.9 km more than R + v_max T. C (slow, far below)
    sets the rows' origin so that, without the widening, A and B would land two rows apart."""
    s = TrafficState.from_aviation(
        ["A", "B", "C"],
        [89.9996, 89.2093, 88.7233],
        [0.0, 140.268, 140.268],
        [30000.0, 30000.0, 10000.0],
        [486.0, 486.0, 0.0],
        [29.4959, 49.5501, 0.0],
    )
    b, p = detect(s, method="brute"), detect(s, method="pruned")
    assert b.i.tolist() == [0] and b.j.tolist() == [1] and 299.0 < b.t_in[0] < 300.0
    assert p == b


def test_pruned_sweep_with_more_rows_than_int16_holds():
    """The sweep sorts by a row index narrowed to int16 when fewer than 2**15 rows; UAV minima over
    worldwide traffic give ~5 rows per km of latitude, 60,000 rows from 60 S to 60 N: pairs in LoS
    (100 m apart, UAV R = 240 m) at five latitudes must all be found."""
    lats = np.repeat([-60.0, -20.0, 0.0, 35.0, 60.0], 2)
    lat = lats + np.tile([0.0, 100.0 / 111_195.0], 5)
    s = TrafficState.from_aviation(
        [str(k) for k in range(10)],
        lat,
        np.repeat([10.0, -70.0, 30.0, 140.0, 5.0], 2),
        400.0,
        30.0,
        np.tile([90.0, 270.0], 5),
    )
    uav = SeparationMinima.uav()
    b, p = detect(s, uav, method="brute"), detect(s, uav, method="pruned")
    assert b.i.tolist() == [0, 2, 4, 6, 8] and b.j.tolist() == [1, 3, 5, 7, 9] and b.los.all()
    assert p == b


def test_pruned_longitude_window_uses_the_highest_latitude_of_its_rows():
    """The longitude half-width of rows r..r+1 is (span + cos mismatch) / (R_E cos lat*), lat* the
    highest latitude an aircraft of those rows can have. A pair 7 km from the pole, in LoS
    now (found by a search for the pair farthest out in longitude), with C 2,500 km south setting
    the rows' origin so that A and B are in row 5: a lat* taken from the wrong rows misses it."""
    s = TrafficState.from_aviation(
        ["A", "B", "C"],
        [89.8874, 89.8243, 67.4968],
        [0.0, 10.252, 0.0],
        [30000.0, 30000.0, 10000.0],
        [486.0, 486.0, 0.0],
        [235.26, 164.76, 0.0],
    )
    b, p = detect(s, method="brute"), detect(s, method="pruned")
    assert b.i.tolist() == [0] and b.j.tolist() == [1] and b.los[0]
    assert p == b


@pytest.mark.parametrize("method", ["brute", "pruned"])
def test_conflict_cap_is_more_than_max_conflicts(method, monkeypatch):
    """800 aircraft at one point: 319,600 pairs in LoS. A cap of exactly that many returns them all;
    one fewer is the one-line error, whichever path (the pruned one finds it when its per-chunk
    buffers overflow)."""
    from skysep.conflicts import detection

    n = 800
    s = TrafficState.from_aviation(
        [f"A{k}" for k in range(n)], np.full(n, 52.0), np.full(n, 4.0), 33000.0, 450.0, np.linspace(0, 360, n)
    )
    chunks = {"chunk_pairs": 50_000} if method == "brute" else {}  # the count runs over chunks
    monkeypatch.setattr(detection, "MAX_CONFLICTS", n * (n - 1) // 2)
    assert len(detect(s, method=method, **chunks)) == n * (n - 1) // 2
    monkeypatch.setattr(detection, "MAX_CONFLICTS", n * (n - 1) // 2 - 1)
    with pytest.raises(
        ValueError,
        match=r"^detect: more than 319,599 conflict pairs \(traffic this dense is not an "
        r"airspace: check the input's positions, or detect on parts of it\)$",
    ):
        detect(s, method=method, **chunks)


def _spy_on_sweep(monkeypatch) -> list:
    """Record the arguments of every call of the pruned path's parallel sweep (still run)."""
    from skysep.conflicts import sweep

    calls, run = [], sweep.run

    def spy(*args):
        calls.append(args)
        return run(*args)

    monkeypatch.setattr(sweep, "run", spy)
    return calls


@pytest.mark.parametrize("geodetic", [True, False])
def test_sweep_range_writes_only_its_block_and_reports_an_overflow(monkeypatch, geodetic):
    """The sweep's per-chunk contract: kept pairs go to oi/oj/ov[base : base + cap], nothing past cap
    is written (the chunks share one buffer, and numba does not check indices), and minus the number
    found comes back when cap was too small (the caller then retries with that cap). Called on the
    sorted arrays of a real detection (60 aircraft at one point: 1,770 pairs), into buffers with
    guard cells either side, with cap the exact count, one less, and 5."""
    from skysep.conflicts import sweep

    captured = _spy_on_sweep(monkeypatch)
    n = 60
    if geodetic:
        s = TrafficState.from_aviation(
            [f"A{k}" for k in range(n)],
            np.full(n, 52.0),
            np.full(n, 4.0),
            33000.0,
            450.0,
            np.linspace(0, 360, n, endpoint=False),
        )
        ref = detect(s, method="pruned")
    else:
        z = np.zeros(n)
        ref = detect_enu(z, z, z + 1e4, np.linspace(-200, 200, n), z, z, method="pruned")
    found = n * (n - 1) // 2
    assert len(ref) == found
    sweep_args = captured[0][:3]  # run's (traffic, grid, minima) before (bounds, cap): sweep_range's after (k0, k1)
    base, guard = 3, 4
    for cap in (found, found - 1, 5):
        size = base + cap + guard
        oi, oj, ov = np.full(size, -7, np.int64), np.full(size, -7, np.int64), np.full((size, 6), -7.0)
        got = sweep.sweep_range(0, n, *sweep_args, oi, oj, ov, base, cap)
        assert got == (found if cap >= found else -found)
        for a in (oi, oj, ov):
            assert (a[:base] == -7).all() and (a[base + cap :] == -7).all(), cap  # the guard cells
            assert (a[base : base + cap] != -7).all(), cap  # the block filled up to cap
        if cap == found:
            assert sorted(zip(oi[base : base + cap].tolist(), oj[base : base + cap].tolist())) == list(
                zip(ref.i.tolist(), ref.j.tolist())
            )


def _cap_exactly(monkeypatch, work, state, **kw):
    """A work cap of exactly ``work`` pairs lets ``detect(state, **kw)`` run; one fewer is the one-line error."""
    from skysep.conflicts import detection

    monkeypatch.setattr(detection, "MAX_PAIR_WORK", work)
    detect(state, **kw)
    monkeypatch.setattr(detection, "MAX_PAIR_WORK", work - 1)
    with pytest.raises(
        ValueError,
        match=rf"^detect: about {work:,} aircraft pairs to evaluate, more than {work - 1:,} "
        r"in one call \(traffic this dense or this large is not one airspace\): "
        r"detect on parts of it \(a region, fewer scenarios at once\) or with a "
        r"shorter look-ahead$",
    ):
        detect(state, **kw)


@pytest.mark.parametrize("agents", [None, 2])
def test_batched_work_cap_counts_every_scenarios_pairs(agents, monkeypatch):
    """3 scenarios of 10 aircraft: 3 x 45 pairs (3 x 17 with 2 agents); a cap of exactly that passes,
    one fewer is the one-line error naming the count."""
    s = TrafficState.stack([random_box(10, 40, seed=k) for k in range(3)])
    work = 3 * (45 if agents is None else 9 + 8)
    _cap_exactly(monkeypatch, work, s, agents=agents)


@pytest.mark.parametrize("method", ["brute", "pruned", "batched"])
def test_detect_agents_keeps_the_pairs_of_the_first_slots(method):
    s = random_box(300, 40, seed=11)
    ref = detect(s, method="brute")
    for k in (1, 7, 150):
        if method == "batched":
            c = detect(TrafficState.stack([s, s]), agents=k)
            assert (c.batch == 0).sum() == (c.batch == 1).sum()
            c = Conflicts(
                *(
                    getattr(c, f)[c.batch == 0]
                    for f in ("batch", "i", "j", "tcpa", "dcpa", "t_in", "t_out", "los", "nmac")
                )
            )
        else:
            c = detect(s, method=method, agents=k)
        keep = ref.i < k
        assert keep.any() and not keep.all(), k
        assert c.i.tolist() == ref.i[keep].tolist() and c.j.tolist() == ref.j[keep].tolist(), k
        np.testing.assert_array_equal(c.t_in, ref.t_in[keep])
    for bad in (0, -3, 2.5, "2", 1.0):
        with pytest.raises(ValueError, match=r"^detect: agents must be an integer >= 1, got "):
            detect(s, method="brute" if method == "batched" else method, agents=bad)


def test_pruned_longitude_window_reaches_a_diverging_pair_in_los():
    """Two UAVs 239 m apart east-west (in LoS: R = 240 m), flying apart at 48.6 kt each: their
    look-ahead midpoints are 239 + 2 x 100 m apart, 2.6 m inside the sweep's span R + v_max T + 2 m.
    The longitude window is that span over R_E cos(lat) with a 1 % margin; 1 % too narrow loses the pair."""
    from skysep.units import EARTH_RADIUS_M

    dlon = math.degrees(239.0 / (EARTH_RADIUS_M * math.cos(math.radians(30.0))))
    s = TrafficState.from_aviation(["A", "B"], [30.0, 30.0], [10.0, 10.0 + dlon], 400.0, 48.6, [270.0, 90.0])
    uav = SeparationMinima.uav()
    b, p = detect(s, uav, method="brute"), detect(s, uav, method="pruned")
    assert len(b) == 1 and b.los[0] and b.t_out[0] == pytest.approx(1.0 / (2 * 48.6 * KT), rel=1e-6)
    assert p == b


@pytest.mark.parametrize("method", ["brute", "pruned"])
def test_degenerate_pairs_give_no_numpy_warnings(method):
    """Two aircraft on one spot with one velocity (0/0 for the CPA time), level pairs (dvz = 0) and
    a vertical-speed difference of 1e-305 ft/min (|H / dvz| overflows to inf): the formulas mean
    these cases (the infinities are the answer) and say nothing about them."""
    import warnings

    s = TrafficState.from_aviation(
        [str(k) for k in range(6)],
        [47.0, 47.0, 47.0, 47.01, 50.0, 50.0],
        [8.0, 8.0, 14.0, 14.0, 8.0, 8.01],
        33000.0,
        [450.0, 450.0, 0.0, 0.0, 300.0, 300.0],
        [90.0, 90.0, 0.0, 0.0, 0.0, 180.0],
        [0.0, 0.0, 0.0, 0.0, 0.0, 1e-305],
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        c = detect(s, method=method)
    assert [(int(i), int(j)) for i, j in zip(c.i, c.j)] == [(0, 1), (2, 3), (4, 5)]
    assert c.tcpa[0] == 0.0 and c.dcpa[0] == 0.0 and np.isneginf(c.t_in[0]) and np.isposinf(c.t_out[0])


@pytest.mark.parametrize("method", ["brute", "pruned"])
@pytest.mark.parametrize("dvz", [1.0, -1.0, 2.0, 0.5])
def test_vertical_convergence_at_round_rates(method, dvz):
    # B 400 m below (or above) A on the same spot, closing at |dvz| m/s: LoS from (400 - H) / |dvz|
    # (H = 1000 ft = 304.8 m, the 1 um threshold tolerance aside); a rate of exactly 1 m/s is no
    # different from any other
    dh = -400.0 if dvz > 0 else 400.0
    c = planar([0.0, 0.0], [0.0, 0.0], [10000.0, 10000.0 + dh], [0.0, 0.0], [0.0, 0.0], [0.0, dvz], method)
    assert len(c) == 1 and c.t_in[0] == pytest.approx((400.0 - H) / abs(dvz), abs=3e-6)
    assert c.t_out[0] == pytest.approx((400.0 + H) / abs(dvz), abs=3e-6)


@pytest.mark.parametrize("method", ["brute", "pruned"])
def test_slowly_closing_in_trail_pair(method):
    # one behind the other on one track, 9,300 m apart (40 m outside 5 NM), the follower 0.5 m/s
    # faster: LoS from t = 80 s (a relative speed below 1 m/s is still motion)
    c = planar([0.0, 0.0], [0.0, R + 40.0], [10000.0, 10000.0], [0.0, 0.0], [230.5, 230.0], [0.0, 0.0], method)
    assert len(c) == 1 and not c.los[0] and c.t_in[0] == pytest.approx(80.0, abs=1e-6)
    assert c.tcpa[0] == pytest.approx((R + 40.0) / 0.5, rel=1e-9) and c.dcpa[0] == pytest.approx(0.0, abs=1e-6)


def test_separation_presets_in_aviation_units():
    # the presets' numbers from their definitions in feet and NM (1 NM = 1852 m, 1 ft = 0.3048 m)
    e = SeparationMinima.preset("enroute")
    assert (e.horizontal_m, e.vertical_m, e.lookahead_s, e.nmac_horizontal_m, e.nmac_vertical_m) == (
        5 * 1852.0,
        1000 * 0.3048,
        300.0,
        500 * 0.3048,
        100 * 0.3048,
    )
    assert e == SeparationMinima.enroute() == SeparationMinima()
    u = SeparationMinima.preset("uav")
    assert (u.horizontal_m, u.vertical_m, u.lookahead_s, u.nmac_horizontal_m, u.nmac_vertical_m) == (
        240.0,
        100 * 0.3048,
        8.0,
        500 * 0.3048,
        100 * 0.3048,
    )
    n = SeparationMinima.preset("nmac")
    assert (n.horizontal_m, n.vertical_m, n.lookahead_s) == (500 * 0.3048, 100 * 0.3048, 300.0)
    assert n == SeparationMinima.nmac()
    # overrides replace one field and keep the preset's others
    assert SeparationMinima.preset("uav", lookahead_s=20.0) == SeparationMinima(
        horizontal_m=240.0, vertical_m=100 * 0.3048, lookahead_s=20.0
    )
    assert SeparationMinima.nmac(vertical_m=50.0) == SeparationMinima(
        horizontal_m=500 * 0.3048, vertical_m=50.0, lookahead_s=300.0
    )
    assert SeparationMinima.enroute(horizontal_m=3 * 1852.0).horizontal_m == 3 * 1852.0
    with pytest.raises(
        ValueError,
        match=r"^unknown separation preset 'terminal'; expected one of "
        r"\['enroute', 'nmac', 'uav'\]$",
    ):
        SeparationMinima.preset("terminal")


@pytest.mark.parametrize("field", ["horizontal_m", "vertical_m", "lookahead_s", "nmac_horizontal_m", "nmac_vertical_m"])
@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), "5", None])
def test_separation_minima_refuse_a_bad_field_by_name(field, bad):
    with pytest.raises(ValueError, match=rf"^SeparationMinima\.{field} must be a positive finite number, got "):
        SeparationMinima(**{field: bad})
    assert getattr(SeparationMinima(**{field: 7}), field) == 7  # an int is a number
    assert getattr(SeparationMinima(**{field: 0.25}), field) == 0.25  # below 1 is still positive


@pytest.mark.parametrize("method", ["brute", "pruned"])
def test_the_edges_of_the_tolerance_band_and_of_the_time_window_decide_as_documented(method):
    """Each rule of the module docstring at its exact edge, in planar metres built so that the float
    arithmetic is exact (each precondition is asserted): a distance within ``tol`` (1 um) of a
    threshold counts as on it, so R - tol, H - tol, R_nmac - tol and H_nmac - tol are *not* inside and
    2 tol inside is; a conflict needs t_out > 0 (an exit exactly now is none) and t_in < T (an entry
    exactly at the look-ahead is none); t_in <= t_out (BlueSky's rule): a visit that only touches the
    cylinder, the horizontal entry at the very instant of the vertical exit, is a conflict."""
    from skysep.units import LENGTH_TOL_M as tol

    m = SeparationMinima.enroute()
    R, V, T = m.horizontal_m, m.vertical_m, m.lookahead_s
    Rd, H, Rn, Hn = R - tol, V - tol, m.nmac_horizontal_m - tol, m.nmac_vertical_m - tol
    assert (Rd + 100.0) - Rd == 100.0 and (Rd + T) - Rd == T and H - (H - 100.0) == 100.0  # exact in floats
    cases = [  # (name, j relative to a static i at the origin: dx, dy, dh, vx, vy, vz), expected (conflict, LoS, NMAC)
        ("R - tol apart, static", (0.0, Rd, 0.0, 0.0, 0.0, 0.0), None),
        ("R - 2 tol apart, static", (0.0, R - 2 * tol, 0.0, 0.0, 0.0, 0.0), (True, True, False)),
        ("passing at d_cpa = R - tol", (-50.0, Rd, 0.0, 1.0, 0.0, 0.0), None),
        ("passing at d_cpa = R - 2 tol", (-50.0, R - 2 * tol, 0.0, 1.0, 0.0, 0.0), (True, False, False)),
        ("H - tol above, level", (0.0, 0.0, H, 0.0, 0.0, 0.0), None),
        ("H - 2 tol above, level", (0.0, 0.0, V - 2 * tol, 0.0, 0.0, 0.0), (True, True, False)),
        ("R_nmac - tol apart", (0.0, Rn, 0.0, 0.0, 0.0, 0.0), (True, True, False)),
        ("R_nmac - 2 tol apart", (0.0, m.nmac_horizontal_m - 2 * tol, 0.0, 0.0, 0.0, 0.0), (True, True, True)),
        ("H_nmac - tol above", (0.0, 0.0, Hn, 0.0, 0.0, 0.0), (True, True, False)),
        ("H_nmac - 2 tol above", (0.0, 0.0, m.nmac_vertical_m - 2 * tol, 0.0, 0.0, 0.0), (True, True, True)),
        ("R - tol apart, leaving: exit exactly now", (0.0, Rd, 0.0, 0.0, 1.0, 0.0), None),
        ("closing, entry exactly at T", (0.0, Rd + T, 0.0, 0.0, -1.0, 0.0), None),
        ("closing, entry 1 s before T", (0.0, Rd + T - 1.0, 0.0, 0.0, -1.0, 0.0), (True, False, False)),
        (
            "touching: horizontal entry at 100 s = vertical exit",
            (0.0, Rd + 100.0, H - 100.0, 0.0, -1.0, 1.0),
            (True, False, False),
        ),
        (
            "missing by 0.5 s: entry at 100.5 s, vertical exit at 100 s",
            (0.0, Rd + 100.5, H - 100.0, 0.0, -1.0, 1.0),
            None,
        ),
    ]
    n = len(cases)
    rel = np.array([c[1] for c in cases])
    x0 = 1e6 * np.arange(n)  # pairs far apart from each other
    z = np.zeros(n)
    st2 = lambda a, b: np.stack([a, b], 1).ravel()  # noqa: E731  (i, j) of each pair, interleaved
    c = detect_enu(
        st2(x0, x0 + rel[:, 0]),
        st2(z, rel[:, 1]),
        st2(z, rel[:, 2]),
        st2(z, rel[:, 3]),
        st2(z, rel[:, 4]),
        st2(z, rel[:, 5]),
        m,
        method=method,
    )
    got = {
        int(i) // 2: (bool(cf), bool(los), bool(nm))
        for i, cf, los, nm in zip(c.i, (c.t_in <= c.t_out) & (c.t_out > 0) & (c.t_in < T), c.los, c.nmac)
    }
    for k, (name, _, want) in enumerate(cases):
        assert got.get(k) == want, name
    assert c.j.tolist() == [2 * k + 1 for k in sorted(got)]
    touch = c.i.tolist().index(2 * 13)
    assert c.t_out[touch] == 100.0 and c.t_in[touch] == pytest.approx(100.0 - tol, abs=1e-9)  # t_in from the exact R
    entry = c.i.tolist().index(2 * 12)
    assert c.t_in[entry] == pytest.approx(T - 1.0 - tol, abs=1e-9)


@pytest.mark.parametrize("method", ["brute", "pruned"])
def test_opposite_meridians_give_the_same_pair_in_either_order(method):
    """Longitudes exactly 180 deg apart (0 and 180, or -180 and 0: a longitude difference of exactly
    +-pi, which either reading wraps to itself): near the pole, 2.2 km apart across it, in LoS. The
    pair's result must not depend on which aircraft comes first (the docstring's symmetry: swapping
    a pair negates d and v_r); wrapping pi to -pi on one side only breaks it (dcpa 3,011 m vs 2,996 m)."""
    for lon_b in (180.0, -180.0):
        lat, lon = np.array([89.99, 89.99]), np.array([0.0, lon_b])
        trk, gs = np.array([30.0, 100.0]), np.array([400.0, 300.0])
        out = []
        for order in ([0, 1], [1, 0]):
            s = TrafficState.from_aviation(["A", "B"], lat[order], lon[order], 30000.0, gs[order], trk[order])
            c = detect(s, method=method)
            assert len(c) == 1 and c.los[0]
            out.append((c.tcpa[0], c.dcpa[0], c.t_in[0], c.t_out[0]))
        assert out[0] == out[1], lon_b


def test_brute_memory_is_bounded_by_chunk_pairs(monkeypatch):
    """``chunk_pairs`` bounds the pairs evaluated at once (the brute path's memory): no chunk holds
    more than chunk_pairs pairs unless it is one aircraft's row (unbatched) or one scenario
    (batched), the smallest unit; the chunks cover every pair exactly once; the result is the same."""
    from skysep.conflicts import detection

    sizes, seen = [], []
    real = detection._pairs_numpy

    def spy(p, ia, ja, m):
        sizes.append(ia.size)
        seen.append(ia * 10**6 + ja)
        return real(p, ia, ja, m)

    one = random_box(50, 40, seed=3)
    ref = detect(one, method="brute")
    monkeypatch.setattr(detection, "_pairs_numpy", spy)
    for chunk in (1, 48, 49, 96, 98, 100, 143, 500, 10**6):
        sizes.clear(), seen.clear()
        assert detect(one, method="brute", chunk_pairs=chunk) == ref
        assert max(sizes) <= max(chunk, 49), (chunk, max(sizes))
        allp = np.concatenate(seen)
        assert allp.size == 50 * 49 // 2 and np.unique(allp).size == allp.size
    many = TrafficState.stack([random_box(10, 40, seed=k) for k in range(6)])  # 45 pairs a scenario
    ref = detect(many, method="brute")
    for chunk in (1, 44, 45, 90, 100, 10**6):
        sizes.clear()
        assert detect(many, method="brute", chunk_pairs=chunk) == ref
        assert max(sizes) <= max(chunk, 45) and sum(sizes) == 6 * 45, (chunk, sizes)


@pytest.mark.parametrize("n", [2, 7, 10])
def test_unbatched_brute_work_cap_counts_its_pairs(n, monkeypatch):
    """One scenario of n aircraft, the brute path: n (n - 1) / 2 pairs (1, 21, 45); a cap of exactly
    that passes, one fewer is the one-line error naming the count ("aircraft pairs", not the
    pruned path's "candidate pairs")."""
    s = random_box(n, 40, seed=n)
    work = n * (n - 1) // 2
    _cap_exactly(monkeypatch, work, s, method="brute")


def test_auto_picks_the_pruned_path_from_prune_min_n_active_aircraft_below_80_degrees(monkeypatch):
    """``method="auto"`` is the speed contract: the pruned sweep from PRUNE_MIN_N (200) *active*
    aircraft on, the brute path below and where an aircraft is above 80 deg of latitude (the sweep's
    longitude window degenerates there), exactly 80 deg still pruned; planar input has no latitude."""
    from skysep.conflicts import detection

    calls = []
    for name in ("_pruned", "_brute"):
        real = getattr(detection, name)
        monkeypatch.setattr(
            detection, name, lambda *a, _real=real, _name=name, **k: (calls.append(_name), _real(*a, **k))[1]
        )

    def path(state, **kw):
        calls.clear()
        detect(state, **kw)
        return calls[-1]

    big = random_box(200, 120, seed=1)
    assert path(big) == "_pruned" and path(random_box(199, 120, seed=1)) == "_brute"
    assert path(big.replace(active=np.arange(200) != 7)) == "_brute"  # 199 active
    north = big.replace(lat=big.lat - big.lat.max() + math.radians(80.0))  # the northernmost exactly at 80 deg
    assert path(north) == "_pruned"
    assert path(north.replace(lat=north.lat + 1e-9)) == "_brute"
    assert path(big, method="brute") == "_brute" and path(random_box(3, 40, seed=1), method="pruned") == "_pruned"
    x = np.linspace(0.0, 1e6, 200)
    z = np.zeros(200)
    calls.clear()
    detect_enu(x, z + 1e7, z + 1e4, z, z, z)  # y = 10,000 km: not a latitude
    assert calls == ["_pruned"]
    with pytest.raises(
        ValueError,
        match=r"^detect: the pruned path takes one scenario; use method='brute' or 'auto' "
        r"for a batch$",
    ):
        detect(TrafficState.stack([big, big]), method="pruned")
    with pytest.raises(ValueError, match=r"^detect: method must be 'auto', 'brute' or 'pruned', got 'AUTO'$"):
        detect(big, method="AUTO")


@pytest.mark.parametrize("method", ["brute", "pruned", "auto"])
def test_inactive_aircraft_are_left_out_and_every_field_is_kept(method):
    """Inactive aircraft (a scenario's padding, aircraft that have left) are not detected against; the
    active ones' pairs keep all their fields and their indices into the full state: the same as
    detecting the active aircraft alone, their indices mapped back."""
    from dataclasses import fields as dc_fields

    s = random_box(300, 60, seed=11)
    active = np.random.default_rng(4).random(300) < 0.7
    c = detect(s.replace(active=active), method=method)
    idx = np.flatnonzero(active)
    sub = TrafficState(**{f.name: getattr(s, f.name)[idx] for f in dc_fields(TrafficState)})
    ref = detect(sub, method=method)
    assert len(ref) > 20 and ref.los.any() and active[c.i].all() and active[c.j].all()
    assert c.batch.dtype == np.int64 and c.batch.tolist() == [0] * len(ref)
    assert c.i.tolist() == idx[ref.i].tolist() and c.j.tolist() == idx[ref.j].tolist()
    for k in ("tcpa", "dcpa", "t_in", "t_out", "los", "nmac"):
        assert np.array_equal(getattr(c, k), getattr(ref, k)), k


def test_pruned_finds_a_pair_across_rows_behind_a_far_aircraft():
    """The sweep's binary search for the start of a longitude window in the next row: in row 1 a far
    west aircraft (A) sorts before the one (Q) 1,852 m north of K in row 0 (B, far east, sets the rows'
    origin); the search must stop at Q, not step past it."""
    from skysep.units import NM

    span = 5 * NM + 2.0  # the rows' height for static traffic: R + v_max T + 2 m
    x = np.array([0.0, 5e5, -1e6, 0.0])  # K, B, A, Q
    y = np.array([0.9, 0.0, 1.05, 1.1]) * span
    z = np.zeros(4)
    args = (x, y, z + 1e4, z, z, z)
    b, p = detect_enu(*args, method="brute"), detect_enu(*args, method="pruned")
    assert b.i.tolist() == [0] and b.j.tolist() == [3] and b.los[0]
    assert p == b


@pytest.mark.parametrize("moving", [False, True])
def test_pruned_across_the_antimeridian_finds_each_pair_once(moving):
    """Three aircraft within 3.3 km of each other astride the antimeridian (179.99 E, 179.99 W,
    179.98 W): three pairs in LoS, each once -- the window's images across +-pi must not overlap the
    window itself (a pair found twice) nor miss the pair across the seam."""
    gs = [450.0, 430.0, 410.0] if moving else 0.0
    s = TrafficState.from_aviation(
        ["A", "B", "C"], [0.0, 0.001, -0.001], [179.99, -179.99, -179.98], 30000.0, gs, [90.0, 270.0, 45.0]
    )
    b, p = detect(s, method="brute"), detect(s, method="pruned")
    assert b.i.tolist() == [0, 0, 1] and b.j.tolist() == [1, 2, 2] and b.los.all()
    assert p == b


@pytest.mark.parametrize("lat_deg, lon_deg", [(85.0, -170.0), (86.0, -150.0)])
def test_pruned_window_past_the_seam_does_not_overlap_its_image(monkeypatch, lat_deg, lon_deg):
    """A longitude window of half-width w in (0.32, pi) rad that runs past -pi (at 85 N w = 0.65 rad,
    at 86 N 2.62 rad, for 480 kt over 300 s) is also scanned through its image shifted by 2 pi; shifted
    by less (a wrong 2 pi), image and window overlap and a pair inside both is found twice. Two aircraft
    0.3 deg of longitude apart (2.9 km at 85 N) head-on: one pair, once. The spy asserts the window
    really is in that range, so the test cannot turn vacuous if the window's formula changes."""
    from skysep import geo

    captured = _spy_on_sweep(monkeypatch)
    lat, lon = np.radians([lat_deg, lat_deg + 0.05]), np.radians([lon_deg, lon_deg + 0.3])
    trk = np.degrees([geo.bearing(lat[0], lon[0], lat[1], lon[1]), geo.bearing(lat[1], lon[1], lat[0], lon[0])])
    s = TrafficState.from_aviation(["K", "Q"], np.degrees(lat), np.degrees(lon), 30000.0, 480.0, trk)
    b, p = detect(s, method="brute"), detect(s, method="pruned")
    (w,) = captured[0][1].row_u_halfwidth  # the rows' longitude half-widths
    assert 1.0 / math.pi < w < math.pi and np.radians(lon_deg) - w < -math.pi  # past the seam, not the whole row
    assert b.i.tolist() == [0] and b.j.tolist() == [1] and b.los[0]
    assert p == b


def test_pruned_near_the_pole_and_the_antimeridian_finds_a_pair_once():
    """At 88.5 N the sweep's longitude window is the whole row (its half-width, 4 pi, is past pi): K at
    179.9 W and Q 15 deg east of it, 43 km apart and closing head-on (a conflict in ~80 s), found once
    and across the seam."""
    from skysep import geo

    lat, lon = np.radians([88.5, 88.5]), np.radians([-179.9, -165.0])
    trk = np.degrees([geo.bearing(lat[0], lon[0], lat[1], lon[1]), geo.bearing(lat[1], lon[1], lat[0], lon[0])])
    s = TrafficState.from_aviation(["K", "Q"], np.degrees(lat), np.degrees(lon), 30000.0, 486.0, trk)
    b, p = detect(s, method="brute"), detect(s, method="pruned")
    assert b.i.tolist() == [0] and b.j.tolist() == [1] and 0 < b.t_in[0] < 300.0
    assert p == b
