import math

import numpy as np
import oracle
import pytest
from hypothesis import given
from hypothesis import strategies as st

from skysep import TrafficState, geo
from skysep.traffic.kinematics import Commands, KinematicLimits, step, turn_rate
from skysep.units import FPM, FT, G0, KT


def one(trk=90.0, gs=450.0, alt=30000.0, vs=0.0, lat=52.0, lon=4.0):
    return TrafficState.from_aviation(["A"], [lat], [lon], [alt], [gs], [trk], [vs], "A320")


def test_state_units_and_contract():
    s = one()
    assert s.lat[0] == pytest.approx(math.radians(52)) and s.alt[0] == pytest.approx(30000 * FT)
    assert s.gs[0] == pytest.approx(450 * KT) and s.trk[0] == pytest.approx(math.pi / 2)
    assert s.v_east[0] == pytest.approx(450 * KT) and abs(s.v_north[0]) < 1e-9
    with pytest.raises(ValueError):
        s.lat[0] = 1.0  # immutable arrays
    with pytest.raises(ValueError, match="shape"):
        TrafficState(
            id=["A"], lat=[0.0, 1.0], lon=[0.0], alt=[0.0], gs=[0.0], trk=[0.0], vs=[0.0], type=[""], active=[True]
        )
    back = s.to_aviation()
    assert back["trk_deg"][0] == pytest.approx(90.0) and back["alt_ft"][0] == pytest.approx(30000.0)


def test_stack_pads_with_inactive():
    a, b = one(), TrafficState.from_aviation(["B", "C"], [1, 2], [3, 4], 1000, 100, 0)
    s = TrafficState.stack([a, b])
    assert s.shape == (2, 2) and s.active.tolist() == [[True, False], [True, True]]
    assert s.scenario(0).n == 1 and s.scenario(1).id.tolist() == ["B", "C"]


def _unit(lat, lon):
    return np.array([math.cos(lat) * math.cos(lon), math.cos(lat) * math.sin(lon), math.sin(lat)])


@given(st.floats(0, 360), st.floats(100, 600), st.floats(1, 60), st.floats(-70, 70))
def test_straight_flight_is_a_great_circle(trk, gs, dt, lat):
    s = one(trk=trk, gs=gs, lat=lat)
    s2 = s
    for _ in range(10):
        s2 = step(s2, None, dt)
    assert s2.gs[0] == s.gs[0] and s2.alt[0] == s.alt[0]
    # the expected point without skysep.geo (oracle.great_circle: unit vectors)
    want = oracle.great_circle(float(s.lat[0]), float(s.lon[0]), float(s.trk[0]), gs * KT * dt * 10)
    assert (
        np.linalg.norm(_unit(float(s2.lat[0]), float(s2.lon[0])) - want) * 6371008.8 < 1e-6 * gs * KT * dt * 10 + 1e-6
    )
    # the local track is the great circle's course on arrival
    final = geo.bearing(s2.lat[0], s2.lon[0], s.lat[0], s.lon[0]) + math.pi
    assert abs(((s2.trk[0] - final + math.pi) % (2 * math.pi)) - math.pi) < 1e-6


def test_turn_rate_from_bank_angle():
    v = 230.0
    assert turn_rate(v) == pytest.approx(G0 * math.tan(math.radians(25)) / v)
    assert math.degrees(turn_rate(v)) == pytest.approx(1.1, abs=0.05)  # BlueSky's "about 1.1 deg/s"
    s = TrafficState.from_aviation(["A"], [52], [4], [30000], [v / KT], [0.0])
    s2 = step(s, Commands(trk=math.radians(90)), 1.0)
    # plus the great circle's drift of course over 230 m at 52 N (~dlon sin(lat) = 3e-5 rad)
    assert s2.trk[0] == pytest.approx(turn_rate(v) * 1.0, abs=5e-5)


def test_turn_no_overshoot_and_shortest_way():
    s = one(trk=350.0)
    for _ in range(200):
        s = step(s, Commands(trk=math.radians(20.0)), 1.0)
        # no overshoot beyond the great circle's drift of course in one step (< 0.01 deg)
        assert math.degrees(s.trk[0]) <= 20.01 or math.degrees(s.trk[0]) >= 350.0 - 1e-9
    assert math.degrees(s.trk[0]) == pytest.approx(20.0, abs=0.01)


@pytest.mark.parametrize("lat,tol_m", [(0.0, 0.01), (41.4, 0.05)])
def test_constant_rate_turn_is_a_circle(lat, tol_m):
    # A 360 deg turn returns to the start point: the chord integration is exact for a constant-rate
    # turn, and flown on great circles the turn is relative to the geodesic, not to a rotating north.
    v = 120.0
    s = TrafficState.from_aviation(["A"], [lat], [2.15], [150], [v / KT], [0.0])
    w = turn_rate(v)
    start = (s.lat[0], s.lon[0])
    steps = 360
    dt = 2 * math.pi / w / steps
    for _ in range(steps):
        target = np.mod(s.trk + w * dt * 1.5, 2 * math.pi)  # always ask for more than one step's turn
        s = step(s, Commands(trk=target), dt)
    assert geo.distance(*start, s.lat[0], s.lon[0]) < tol_m


def test_speed_and_altitude_limits():
    lim = KinematicLimits()
    s = one(gs=400)
    s2 = step(s, Commands(gs=500 * KT), 10.0)
    assert s2.gs[0] == pytest.approx(400 * KT + lim.accel_ms2 * 10)
    s = one(alt=30000)
    target = 31000 * FT
    for _ in range(600):
        s = step(s, Commands(alt=target), 1.0)
        assert s.alt[0] <= target + 1e-9
        assert abs(s.vs[0]) <= lim.climb_rate_ms + 1e-12
    assert s.alt[0] == target and s.vs[0] == 0.0
    # commanded rate
    s = one(alt=30000)
    for _ in range(30):
        s = step(s, Commands(alt=20000 * FT, vs=3000 * FPM), 1.0)
    assert s.vs[0] == pytest.approx(-3000 * FPM)


@pytest.mark.parametrize("sign", [1, -1])
def test_turns_and_speed_changes_are_rate_limited_both_ways(sign):
    """A 90 deg turn right and left moves the track by exactly omega dt = g tan(25 deg) / v dt (by hand;
    at the equator the great circle's drift of course is ~1e-11 rad); a speed command up and down
    changes the speed by exactly accel dt; below 1.001 m/s the turn rate still uses the speed itself
    (floored at 1 mm/s only); a speed command below min_speed stops at min_speed."""
    v, dt = 230.0, 1.0
    s = TrafficState.from_aviation(["A"], [0.0], [4.0], [30000], [v / KT], [90.0])
    w = 9.80665 * math.tan(math.radians(25.0)) / v
    turned = step(s, Commands(trk=math.radians(90.0 + sign * 90.0)), dt)
    assert turned.trk[0] - math.radians(90.0) == pytest.approx(sign * w * dt, abs=1e-9)
    sped = step(s, Commands(gs=v + sign * 100.0), 2.0)
    assert sped.gs[0] == pytest.approx(v + sign * 0.5 * 2.0, rel=1e-13)
    slow = s.replace(gs=np.array([0.5]))
    turned = step(slow, Commands(trk=math.radians(90.0 + sign * 90.0)), 0.1)
    assert turned.trk[0] - math.radians(90.0) == pytest.approx(
        sign * 9.80665 * math.tan(math.radians(25.0)) / 0.5 * 0.1, rel=1e-9
    )
    floor = KinematicLimits(min_speed_ms=100.0)
    capped = step(s.replace(gs=np.array([110.0])), Commands(gs=50.0), 100.0, floor)
    assert capped.gs[0] == 100.0


@pytest.mark.parametrize("sign", [1, -1])
def test_climb_and_descent_profile_by_hand(sign):
    """Level at 30,000 ft, commanded 1,000 ft up (down), dt = 2 s, default limits (1.52 m/s^2, 1,500
    ft/min = 7.62 m/s): vs ramps 3.04, 6.08, then 7.62 m/s (the rate); altitude by the trapezoid rule
    3.04, 12.16, 25.86 m from the start; then at most the rate, captured exactly at the target, level,
    never beyond it. (A dt of 2 s tells dt from 1/dt.)"""
    s = one(alt=30000)
    alt0, target = s.alt[0], s.alt[0] + sign * 1000 * FT
    got = []
    for _ in range(3):
        s = step(s, Commands(alt=target), 2.0)
        got.append((s.vs[0], s.alt[0] - alt0))
    want = [(3.04, 3.04), (6.08, 12.16), (1500 * FPM, 25.86)]
    for (vs, climb), (wvs, wclimb) in zip(got, want):
        assert vs == pytest.approx(sign * wvs, rel=1e-12) and climb == pytest.approx(sign * wclimb, rel=1e-12)
    for _ in range(30):
        s = step(s, Commands(alt=target), 2.0)
        assert sign * (s.alt[0] - target) <= 0.0 and abs(s.vs[0]) <= 1500 * FPM + 1e-12
    assert s.alt[0] == target and s.vs[0] == 0.0


def test_the_course_at_arrival_is_the_great_circles_also_for_short_and_zero_steps():
    """The track after a step is the great circle's course at arrival: the bearing from the new
    position back to the start, plus 180 deg (hand formula below) -- also for a step of 0.9 m at
    89.99 N, where that course differs from the departure course by ~0.05 deg. A hovering aircraft
    (0 m moved) keeps its track."""
    s = one(lat=89.99, trk=90.0, gs=0.9 / KT)
    out = step(s, None, 1.0)
    p1, l1, p2, l2 = s.lat[0], s.lon[0], out.lat[0], out.lon[0]
    back = math.atan2(
        math.sin(l1 - l2) * math.cos(p1), math.cos(p2) * math.sin(p1) - math.sin(p2) * math.cos(p1) * math.cos(l1 - l2)
    )
    want = (back + math.pi) % (2 * math.pi)
    assert abs(want - s.trk[0]) > math.radians(0.04)  # the case tells the two courses apart
    assert out.trk[0] == pytest.approx(want, abs=1e-9)
    hover = one(trk=45.0, gs=0.0)
    assert step(hover, None, 1.0).trk[0] == pytest.approx(math.radians(45.0), abs=1e-15)


@pytest.mark.parametrize(
    "lat, gs, trk", [(1.5706336727470565, 1036.2703701449304, 0.0), (-1.57063467577397, 1029.880076852217, math.pi)]
)
def test_a_step_that_ends_exactly_on_a_pole_is_finite(lat, gs, trk):
    """A step of exactly the distance to the pole (cases found by a search: here the sine of the
    new latitude rounds to 1 + 1 ulp, so an unclamped asin gives NaN) ends on the pole."""
    s = TrafficState(
        id=np.array(["A"]),
        lat=np.array([lat]),
        lon=np.array([0.3]),
        alt=np.array([1e4]),
        gs=np.array([gs]),
        trk=np.array([trk]),
        vs=np.zeros(1),
        type=np.array([""]),
        active=np.ones(1, bool),
    )
    out = step(s)
    assert np.isfinite([out.lat[0], out.lon[0], out.trk[0]]).all()
    assert abs(out.lat[0]) == pytest.approx(math.pi / 2, abs=1e-7)


@pytest.mark.parametrize("dalt_m", [0.5, -0.5, 1e-6])
def test_an_altitude_target_within_a_metre_is_captured(dalt_m):  # and the vertical rules around it
    """A level aircraft commanded 0.5 m (or 1 um) up or down is there after one step of 1 s (the first
    step's climb, 0.76 m, reaches it), exactly and level. Climbing at the full rate, a target 2 m
    *below* is not captured at once: the aircraft cannot reverse in a step (vs down by exactly
    vaccel dt, the altitude still going up)."""
    level = one(alt=30000)
    target = level.alt[0] + dalt_m
    s = step(level, Commands(alt=target), 1.0)
    assert s.alt[0] == target and s.vs[0] == 0.0
    farther = step(level, Commands(alt=level.alt[0] + 1.26), 1.0)  # 0.5 m beyond one step
    assert farther.alt[0] == pytest.approx(level.alt[0] + 0.76, abs=1e-9) and farther.vs[0] == 1.52
    coasting = step(one(alt=30000, vs=1000.0), None, 3.0)  # no altitude command: the climb goes on
    assert coasting.vs[0] == pytest.approx(1000 * FPM, rel=1e-12)
    assert coasting.alt[0] - level.alt[0] == pytest.approx(3 * 1000 * FPM, rel=1e-12)
    climbing = one(alt=30000, vs=1500.0)
    below = climbing.alt[0] - 2.0
    s = step(climbing, Commands(alt=below), 1.0)
    assert s.vs[0] == pytest.approx(1500 * FPM - 1.52, rel=1e-12) and s.alt[0] > climbing.alt[0]


def test_batched_step_equals_each_and_padding_frozen():
    a = TrafficState.from_aviation(["A", "B"], [50, 51], [3, 4], [30000, 31000], [450, 420], [10, 200], [0, 1000])
    b = TrafficState.from_aviation(["C"], [40], [-3], [20000], [300], [300], [-500])
    batch = TrafficState.stack([a, b])
    cmd = Commands(trk=np.radians([[90, np.nan], [0, 0]]), gs=np.array([[np.nan, 200], [250, 250]]))
    out = step(batch, cmd, 5.0)
    sa = step(a, Commands(trk=np.radians([90, np.nan]), gs=np.array([np.nan, 200])), 5.0)
    sb = step(b, Commands(trk=np.radians([0]), gs=np.array([250])), 5.0)
    np.testing.assert_array_equal(out.lat[0], sa.lat)
    np.testing.assert_array_equal(out.lat[1, :1], sb.lat)
    assert out.lat[1, 1] == batch.lat[1, 1]  # padding slot did not move
    with pytest.raises(ValueError):
        step(a, None, 0.0)


def test_step_default_is_one_second():
    """``step(state)`` advances 1 s: 450 kt east along the equator is 450 KT / R_E rad of longitude
    (a great circle, so exact), the same as ``dt=1.0`` given explicitly."""
    s = TrafficState.from_aviation(["A"], [0.0], [10.0], 33000.0, 450.0, 90.0)
    out = step(s)
    assert np.array_equal(out.lon, step(s, None, 1.0).lon)
    assert out.lon[0] - s.lon[0] == pytest.approx(450.0 * KT / oracle.R_EARTH, rel=1e-12)
    assert out.lat[0] == pytest.approx(0.0, abs=1e-15)


def test_turn_rate_golden_value():
    # hand-computed: 9.80665 m/s^2 x tan 25 deg (0.466308) / 230 m/s = 0.0198824 rad/s = 1.13918 deg/s
    assert math.degrees(turn_rate(230.0)) == pytest.approx(1.13918, abs=2e-5)
    assert math.degrees(turn_rate(115.0)) == pytest.approx(2.27836, abs=4e-5)  # half the speed, twice the rate


@pytest.mark.parametrize("n_steps", [1, 10])
def test_quarter_turn_lands_at_radius_r_east_and_north(n_steps):
    # a right turn from north at the equator: after 90 deg the aircraft is r east and r north of
    # its start, r = V^2 / (g tan 25 deg) = 2186.8 m at 100 m/s -- hand-derived, no kinematics or geo
    v = 100.0
    r = v * v / (9.80665 * math.tan(math.radians(25.0)))
    t_turn = (math.pi / 2) * r / v
    s = TrafficState.from_aviation(["A"], [0.0], [0.0], [3000.0], [v / KT], [0.0])
    for _ in range(n_steps):
        s = step(s, Commands(trk=math.radians(90.0)), t_turn / n_steps)
    east = s.lon[0] * 6371008.8  # small offsets at the equator: arc lengths
    north = s.lat[0] * 6371008.8
    assert east == pytest.approx(r, abs=0.01) and north == pytest.approx(r, abs=0.01)
    assert math.degrees(s.trk[0]) == pytest.approx(90.0, abs=1e-5)  # + the geodesic's course drift, ~3e-6 deg


def test_sin_cos_polynomial_is_within_an_ulp_of_libm_and_libm_beyond():
    # the step's small-angle sin/cos: below 1e-3 rad Taylor polynomials, within 2 ulp of libm
    # (a wrong coefficient shows at x ~ 1e-3); from 1e-3 on, libm itself (bit-identical)
    from skysep.traffic.kinematics import _sin_cos

    xs = np.concatenate(
        [
            np.linspace(-1e-3, 1e-3, 2001),
            np.geomspace(1e-300, 1e-3, 300),
            [np.nextafter(1e-3, 0.0), -np.nextafter(1e-3, 0.0)],
        ]
    )
    for x in xs:
        s, c = _sin_cos(float(x))
        assert abs(s - math.sin(x)) <= 2 * np.spacing(abs(math.sin(x))) and abs(c - math.cos(x)) <= 2 * np.spacing(
            1.0
        ), x
    for x in (1e-3, -1e-3, 1.5e-3, 0.01, 0.3, 1.0, -2.0, 3.1):
        assert _sin_cos(x) == (math.sin(x), math.cos(x)), x


@pytest.mark.parametrize("alt_ft", [25000.0, 35000.0])
@pytest.mark.parametrize("kind", ["A320", "narrow cruise band"])
def test_cruise_tas_range_by_hand(monkeypatch, kind, alt_ft):
    # Mach in [cruise_min - 0.04, min(cruise_max, MMO - 0.04)] (and 0.02 below the top at least),
    # CAS at most 0.9 VMO, the bottom at least 10 kt below the top. The A320's own envelope takes
    # the CAS cap at FL250 and the Mach top (MMO - 0.04) at FL350; a made-up type whose cruise band
    # is narrower than the margins takes the cruise-max top, "0.02 below the top" and (at FL250)
    # "10 kt below the top".
    from skysep.traffic import performance

    e = performance.envelope("A320")
    assert (e.vmo_ms / 0.514444, e.mmo, e.cruise_mach_min, e.cruise_mach_max) == pytest.approx(
        (350, 0.82, 0.75, 0.80), rel=1e-3
    )
    if kind != "A320":
        e = performance.Envelope("XNRW", 12500.0, e.vmo_ms, 0.86, 0.83, 0.80)
        monkeypatch.setattr(performance, "envelope", lambda t: e)
    h = alt_ft * 0.3048
    m_hi = min(e.cruise_mach_max, e.mmo - 0.04)
    m_lo = min(e.cruise_mach_min - 0.04, m_hi - 0.02)
    hi = min(oracle.isa_tas(h, mach=m_hi), oracle.isa_tas(h, cas=0.9 * e.vmo_ms))
    lo = min(oracle.isa_tas(h, mach=m_lo), hi - 10 * 1852 / 3600)
    got_lo, got_hi = performance.cruise_tas_range("A320", np.array([h]))
    assert got_hi[0] == pytest.approx(hi, rel=1e-12) and got_lo[0] == pytest.approx(lo, rel=1e-12)
    branch = (
        oracle.isa_tas(h, mach=m_hi) < oracle.isa_tas(h, cas=0.9 * e.vmo_ms),
        oracle.isa_tas(h, mach=m_lo) < hi - 10 * 1852 / 3600,
    )
    assert (
        branch
        == {
            ("A320", 25000.0): (False, True),
            ("A320", 35000.0): (True, True),
            ("narrow cruise band", 25000.0): (False, False),
            ("narrow cruise band", 35000.0): (True, True),
        }[kind, alt_ft]
    )


def test_turn_rate_floors_the_speed_at_1_mm_s():
    w = G0 * math.tan(math.radians(25)) / 1e-3
    np.testing.assert_allclose(turn_rate(np.array([0.0, 1e-4, 1e-3, 2e-3])), [w, w, w, w / 2], rtol=1e-12)
    assert turn_rate(100.0, math.radians(30)) == pytest.approx(G0 * math.tan(math.radians(30)) / 100.0, rel=1e-12)


def test_fleet_type_by_level_and_its_gap():
    from skysep.traffic.performance import fleet_type

    got = fleet_type([250, 300.5, 350, 360, 399.99, 400])
    assert got.tolist() == ["A320", "A320", "A320", "A333", "A333", "A333"] and got.dtype.kind == "U"
    assert fleet_type(330).tolist() == ["A320"]
    for bad, name in (([300, 355, 410], "FL355"), ([410], "FL410"), ([249.9], "FL249.9"), ([300, 200], "FL200")):
        with pytest.raises(ValueError, match=rf"^{name} is outside the en-route fleet's levels FL250-FL400$"):
            fleet_type(bad)


def test_draw_cruise_speed_is_uniform_in_each_types_range():
    from skysep.traffic.performance import cruise_tas_range, draw_cruise_speed

    types = np.array(["A320", "A333", "A320", "A333", "A320"] * 40)
    alt = np.where(types == "A320", 33000.0, 38000.0) * 0.3048
    v = draw_cruise_speed(types, alt, np.random.default_rng(4))
    u = np.random.default_rng(4).random(types.shape)  # the draw: one uniform per aircraft, in order
    for t in ("A320", "A333"):
        lo, hi = cruise_tas_range(t, alt[types == t])
        np.testing.assert_allclose(v[types == t], lo + u[types == t] * (hi - lo), rtol=1e-12)
        assert (v[types == t] >= lo).all() and (v[types == t] <= hi).all() and (hi - lo).min() > 5.0
    np.testing.assert_array_equal(v, draw_cruise_speed(list(types), alt, np.random.default_rng(4)))


def test_kinematic_limits_refuse_bad_values_by_name():
    for bank in (0.0, -0.1, math.pi / 2, 2.0, float("nan")):
        with pytest.raises(ValueError, match=rf"^KinematicLimits\.bank_angle_rad must be in \(0, pi/2\), got {bank}$"):
            KinematicLimits(bank_angle_rad=bank)
    for bank in (1e-6, math.radians(60), 1.5):  # steep but legal banks are taken
        assert KinematicLimits(bank_angle_rad=bank).bank_angle_rad == bank
    for name in ("accel_ms2", "climb_rate_ms", "vertical_accel_ms2"):
        for bad in (0.0, -1.0, float("nan")):
            with pytest.raises(ValueError, match=rf"^KinematicLimits\.{name} must be > 0, got {bad}$"):
                KinematicLimits(**{name: bad})
        assert getattr(KinematicLimits(**{name: 1e-9}), name) == 1e-9
    for bad in (-1.0, float("inf"), float("nan")):
        with pytest.raises(ValueError, match=rf"^KinematicLimits\.min_speed_ms must be >= 0 and finite, got {bad}$"):
            KinematicLimits(min_speed_ms=bad)
    assert KinematicLimits(min_speed_ms=0.0).min_speed_ms == 0.0
    s = TrafficState.from_aviation(["A"], [50.0], [5.0], 30000, 400, 90)
    for dt in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match=rf"^step: dt must be > 0 s, got {dt}$"):
            step(s, None, dt)
