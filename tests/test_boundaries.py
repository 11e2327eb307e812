"""Thresholds given in feet, flight levels or NM never flip on unit-conversion rounding.

Every case is built through the public API from aviation units (feet, FL, NM) -- never from
pre-converted metres -- and its expected value is computed in feet, independently of the code
under test (issue #11).
"""

import math

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from skysep import SeparationMinima, TrafficState, detect
from skysep.cli import main
from skysep.complexity.graph import build_graph
from skysep.complexity.indicators import node_indicators, step_indicators
from skysep.traffic.trajectories import Filters, resample, samples_from_frame

LEVELS_FT = np.arange(0.0, 60000.0 + 1.0, 25.0)  # FL000..FL600 in 25 ft steps


def stacked_frame(alt_ft, lat=47.0, lon=8.0):
    """One flight per altitude, all at the same point, two samples 10 s apart."""
    n = len(alt_ft)
    ids = [f"F{k:05d}" for k in range(n)]
    return pd.DataFrame(
        {"flight_id": ids * 2, "time": [0.0] * n + [10.0] * n, "lat": lat, "lon": lon, "alt_ft": list(alt_ft) * 2}
    )


def test_rounding_trap_exists():
    # the reason for this file: in metres, FL370 - FL340 is one ulp below 3000 ft
    assert 37000 * 0.3048 - 34000 * 0.3048 < 3000 * 0.3048
    assert 30000 * 0.3048 - 29000 * 0.3048 < 1000 * 0.3048


@pytest.mark.parametrize("method", ["sparse", "brute"])
def test_vertical_ramp_every_level_pair(method):
    grid = resample(samples_from_frame(stacked_frame(LEVELS_FT)), 10.0, Filters(fl_min=None))
    g = build_graph(grid, method=method)
    step0 = g.edge_step == 0
    i, j, w = g.i[step0], g.j[step0], g.w[step0]
    dv_ft = np.abs(LEVELS_FT[grid.flight[j]] - LEVELS_FT[grid.flight[i]])
    # expected edges, in feet: every pair closer than 3000 ft (0 < dv < 3000 in 25 ft steps)
    n = LEVELS_FT.size
    expected_edges = sum(n - k for k in range(1, 120))  # dv = 25 k ft for k = 1..119
    assert i.size == expected_edges
    assert dv_ft.max() == 2975.0
    # same point: w_h = 1 exactly, w_v = (3000 - dv)/2000 clipped to [0, 1], computed in feet
    wv_ft = np.clip((3000.0 - dv_ft) / 2000.0, 0.0, 1.0)
    np.testing.assert_allclose(w, 0.5 * (1.0 + wv_ft), rtol=0, atol=1e-12)
    # exactly 1 at or under 1000 ft (not 1 - 1 ulp)
    assert (w[dv_ft <= 1000.0] == 1.0).all()


def test_four_aircraft_fl330_340_360_370_hand_computed():
    # same point; pairs: 330-340 1000 ft (w = 1), 340-360 2000 ft (w_v = .5, w = .75),
    # 360-370 1000 ft (w = 1); 330-360, 340-370 3000 ft and 330-370 4000 ft: no edge.
    # A path A-B-C-D with weights 1, .75, 1.
    grid = resample(samples_from_frame(stacked_frame([33000, 34000, 36000, 37000])), 10.0, Filters(fl_min=None))
    g = build_graph(grid)
    at0 = g.node_step[g.i] == 0
    assert list(zip(g.i[at0].tolist(), g.j[at0].tolist())) == [(0, 1), (1, 2), (2, 3)]
    np.testing.assert_allclose(g.w[at0], [1.0, 0.75, 1.0], rtol=0, atol=1e-12)
    st = step_indicators(g, grid.n_steps, node_indicators(g))
    assert st["edge_density"][0] == pytest.approx(2.75 / 6, rel=1e-12)
    assert st["strength"][0] == pytest.approx(2 * 2.75 / 4, rel=1e-12)
    assert st["clustering"][0] == 0.0  # no triangle
    # NND: A, D: 2 (their neighbour has degree 2); B, C: (1*1 + .75*2)/1.75 = 10/7
    assert st["nnd"][0] == pytest.approx((2 + 2 + 20 / 7) / 4, rel=1e-12)


def test_flight_level_filters_keep_aircraft_on_the_bound():
    fls = np.arange(0, 601, 5)
    s = samples_from_frame(stacked_frame(fls * 100.0))
    for k, fl in enumerate(fls):  # one filter per level; each run is vectorised
        grid = resample(s, 10.0, Filters(fl_min=float(fl), fl_max=float(fl)))
        assert sorted(set(grid.flight.tolist())) == [k], f"FL{fl}"


def test_cli_fl_max_keeps_a_flight_on_it(tmp_path):
    f = tmp_path / "one.csv"
    stacked_frame([36000.0, 36000.0 + 1]).iloc[[0, 2]].to_csv(f, index=False)
    r = CliRunner().invoke(
        main, ["complexity", str(f), "--fl-min", "360", "--fl-max", "360", "--out", str(tmp_path / "out")]
    )
    assert r.exit_code == 0, r.output


def _stacked_state(alt_ft):
    n = len(alt_ft)
    return TrafficState.from_aviation(
        [f"A{k}" for k in range(n)],
        np.full(n, 47.0),
        np.full(n, 8.0),
        np.asarray(alt_ft, float),
        np.full(n, 20.0),
        np.zeros(n),
    )


@pytest.mark.parametrize("method", ["brute", "pruned"])
def test_detection_every_level_pair(method):
    # UAV-like minima so that the pruned path has work: all at one point, level, same velocity:
    # LoS (and conflict) iff |dv| < H, NMAC iff |dv| < 100 ft; exactly H apart is separated.
    alts = LEVELS_FT[LEVELS_FT <= 12000]
    s = _stacked_state(alts)
    for h_ft in (1000.0, 500.0, 100.0):
        m = SeparationMinima.enroute(vertical_m=h_ft * 0.3048)
        c = detect(s, m, method=method)
        dv = np.abs(alts[c.j] - alts[c.i])
        n = alts.size
        k_max = int(math.ceil(h_ft / 25.0)) - 1
        assert len(c) == sum(n - k for k in range(1, k_max + 1)), h_ft
        assert dv.max() == 25.0 * k_max and c.los.all()
        assert (c.nmac == (dv < 100.0)).all()


def test_sector_floor_and_ceiling_keep_aircraft_on_them(tmp_path):
    import json

    from skysep.traffic.trajectories import Sector

    f = tmp_path / "box.geojson"
    f.write_text(json.dumps({"type": "Polygon", "coordinates": [[[7, 46], [9, 46], [9, 48], [7, 48], [7, 46]]]}))
    fls = np.arange(0, 601, 5)
    s = samples_from_frame(stacked_frame(fls * 100.0))
    for k, fl in enumerate(fls):
        sec = Sector.from_geojson(f, floor_ft=fl * 100.0, ceiling_ft=fl * 100.0)
        grid = resample(s, 10.0, Filters(fl_min=None, sector=sec))
        assert sorted(set(grid.flight.tolist())) == [k], f"FL{fl}"


def _core(states, minima=None):
    from skysep.envs.core import BatchedCore, CoreConfig, ScenarioPool
    from skysep.scenarios.scenario import Scenario

    pool = ScenarioPool.from_scenarios([Scenario(id=f"s{k}", state=s) for k, s in enumerate(states)], 1)
    core = BatchedCore(
        pool,
        CoreConfig(minima=minima or SeparationMinima.enroute(), decision_s=2.0, substep_s=1.0),
        len(states),
        sequential=True,
    )
    core.reset(0)
    return core


def test_env_core_every_level_pair_on_the_vertical_thresholds():
    # the environments' fused kernel: everyone at one point, level, not moving -> a pair is in LoS
    # iff |dv| < 1000 ft and in NMAC iff |dv| < 100 ft; exactly on a threshold is separated
    from skysep.traffic.kinematics import Commands

    alts = LEVELS_FT[LEVELS_FT <= 12000]
    n = alts.size
    s = TrafficState.from_aviation(
        [f"A{k}" for k in range(n)], np.full(n, 47.0), np.full(n, 8.0), alts, np.zeros(n), np.zeros(n)
    )
    adv = _core([s]).advance(Commands())
    dv = np.abs(alts[:, None] - alts[None, :])
    upper = np.triu(np.ones((n, n), bool), 1)
    assert adv.los_pairs[0] == (upper & (dv < 1000.0)).sum() and adv.nmac_pairs[0] == (upper & (dv < 100.0)).sum()
    np.testing.assert_array_equal(adv.los_events[0], ((dv < 1000.0) & ~np.eye(n, dtype=bool)).sum(axis=1))


def _meridian_pair(d_ft, lat=47.0, lon=8.0, gs=0.0, trk=(0.0, 0.0)):
    """A and B at FL330 on one meridian, B d_ft north of A (the pair metric's dy = R_E dlat)."""
    from skysep.units import EARTH_RADIUS_M

    dlat = math.degrees(d_ft * 0.3048 / EARTH_RADIUS_M)
    return TrafficState.from_aviation(
        ["A", "B"], [lat, lat + dlat], [lon, lon], [33000.0, 33000.0], [gs, gs], list(trk)
    )


def test_env_core_horizontal_thresholds_antimeridian_and_padding():
    # pairs on one meridian at exactly 5 NM / 500 ft (separated) and just inside (LoS / NMAC),
    # a pair across the antimeridian 0.001 deg of longitude apart at the equator (111 m: LoS and
    # NMAC), and an inactive slot on top of an active aircraft (ignored)
    from skysep.traffic.kinematics import Commands
    from skysep.units import EARTH_RADIUS_M

    pair = _meridian_pair

    nm = 1852.0 / 0.3048
    rows = [
        pair(5 * nm),
        pair(5 * nm - 1.0),
        pair(500.0),
        pair(499.0),
        pair(5 * nm, gs=450.0),
        pair(5 * nm - 1.0, gs=450.0),
        TrafficState.from_aviation(
            ["A", "B"], [0.0, 0.0], [179.9995, -179.9995], [33000.0, 33000.0], [0.0, 0.0], [0.0, 0.0]
        ),
        TrafficState.from_aviation(
            ["A", "B"], [0.0, 0.0], [-179.9995, 179.9995], [33000.0, 33000.0], [0.0, 0.0], [0.0, 0.0]
        ),
    ]
    pad = TrafficState.from_aviation(
        ["A", "B", "C"], [47.0, 47.2, 47.0], [8.0, 8.0, 8.0], [33000.0] * 3, [0.0] * 3, [0.0] * 3
    )
    rows.append(pad.replace(active=np.array([True, True, False])))
    core = _core(rows)
    adv = core.advance(Commands())
    assert adv.los_pairs.tolist() == [0, 1, 1, 1, 0, 1, 1, 1, 0]
    assert adv.nmac_pairs.tolist() == [0, 0, 0, 1, 0, 0, 1, 1, 0]
    np.testing.assert_allclose(
        adv.min_dist_m[6:8, :2], 2 * math.radians(0.0005) * EARTH_RADIUS_M * np.ones((2, 2)), rtol=1e-6
    )  # either way round the antimeridian
    assert np.isinf(adv.min_dist_m[8, 2]) and adv.min_dist_m[8, 0] > 22_000.0  # C is nobody's neighbour
    c = adv.conflicts
    assert sorted(set(c.batch.tolist())) == [1, 2, 3, 5, 6, 7] and not ((c.batch == 8) & (c.j == 2)).any()


def _exact_meridian_lat(d_m):
    """A latitude [rad] whose north offset from the equator squares to exactly d_m**2 in floats
    (R_E * lat computed as the pair metric does) and that a stationary step leaves unmoved
    (asin(sin(lat)) == lat): the search walks the floats around d_m / R_E."""
    from skysep.units import EARTH_RADIUS_M

    x = np.nextafter(np.nextafter(d_m / EARTH_RADIUS_M, -np.inf), -np.inf)
    for _ in range(40):
        dy = EARTH_RADIUS_M * x
        if dy * dy == d_m * d_m and math.asin(math.sin(x)) == x:
            return float(x)
        x = np.nextafter(x, np.inf)
    raise AssertionError(f"no exact latitude near {d_m} m")


def test_env_core_the_edges_of_the_tolerance_band_in_the_sampled_los_and_nmac():
    """The environments' sampled LoS / NMAC and nearest-aircraft distance at the tolerance band's
    exact edges, as detection's docstring decides them: a separation within ``tol`` (1 um) of a
    minimum counts as on it (separated), so exactly R - tol, H - tol, R_nmac - tol and H_nmac - tol
    are outside and 2 tol inside is inside; the nearest-aircraft distance counts only aircraft
    strictly within H - tol vertically. Stationary pairs on the equator / one meridian in metres
    built so that the floats are exact (asserted: the state after the step is the state before,
    and the squared offset is the squared edge). The feet / NM versions of the same thresholds are
    the tests above; these are the edges a ``<`` vs ``<=`` decides."""
    from skysep.traffic.kinematics import Commands
    from skysep.units import EARTH_RADIUS_M
    from skysep.units import LENGTH_TOL_M as tol

    m = SeparationMinima.enroute()
    R, V, Rn0, Vn = m.horizontal_m, m.vertical_m, m.nmac_horizontal_m, m.nmac_vertical_m

    def pair(dlat=0.0, dh=0.0):
        return TrafficState(
            id=np.array(["A", "B"]),
            lat=np.array([0.0, dlat]),
            lon=np.zeros(2),
            alt=np.array([0.0, dh]),
            gs=np.zeros(2),
            trk=np.zeros(2),
            vs=np.zeros(2),
            type=np.array(["A320", "A320"]),
            active=np.ones(2, bool),
        )

    rows = [
        pair(dlat=_exact_meridian_lat(R - tol)),
        pair(dlat=(R - 2 * tol) / EARTH_RADIUS_M),
        pair(dlat=_exact_meridian_lat(Rn0 - tol)),
        pair(dlat=(Rn0 - 2 * tol) / EARTH_RADIUS_M),
        pair(dh=V - tol),
        pair(dh=V - 2 * tol),
        pair(dh=Vn - tol),
        pair(dh=Vn - 2 * tol),
    ]
    core = _core(rows)
    adv = core.advance(Commands())  # two 1 s sub-steps, each sampled
    after = core.state
    for f in ("lat", "lon", "alt"):  # the edges survive the step exactly
        np.testing.assert_array_equal(getattr(after, f), np.stack([getattr(r, f) for r in rows]))
    assert adv.los_pairs.tolist() == [0, 1, 1, 1, 0, 1, 1, 1]
    assert adv.nmac_pairs.tolist() == [0, 0, 0, 1, 0, 0, 0, 1]
    np.testing.assert_array_equal(adv.los_s, np.array([[0, 2, 2, 2, 0, 2, 2, 2]] * 2).T)
    np.testing.assert_array_equal(adv.nmac_events, np.array([[0, 0, 0, 1, 0, 0, 0, 1]] * 2).T)
    dist = adv.min_dist_m[:, 0]
    assert np.isinf(dist[4]) and dist[0] == R - tol and dist[2] == Rn0 - tol and (dist[5:] == 0.0).all()
    c = adv.conflicts  # the predicted conflicts follow the same edges (detection's own rule)
    assert c.batch.tolist() == [1, 2, 3, 5, 6, 7] and c.nmac.tolist() == [False, False, True, False, False, True]


@pytest.mark.parametrize("method", ["brute", "pruned"])
def test_detect_horizontal_thresholds_from_feet_and_nm(method):
    # level pairs on meridians 1 deg of longitude apart (unrelated): exactly 5 NM (separated, no
    # conflict: they do not move), 1 ft inside (LoS), exactly 500 ft (LoS, no NMAC), 1 ft inside 500 ft (NMAC)
    nm_ft = 1852.0 / 0.3048
    gaps_ft = [5 * nm_ft, 5 * nm_ft - 1.0, 500.0, 499.0]
    s = TrafficState.concat([_meridian_pair(g, lon=float(k)) for k, g in enumerate(gaps_ft)])
    s = s.replace(id=np.array([str(k) for k in range(8)]))
    c = detect(s, method=method)
    assert c.i.tolist() == [2, 4, 6] and c.j.tolist() == [3, 5, 7]
    assert c.los.tolist() == [True, True, True] and c.nmac.tolist() == [False, False, True]
    assert c.batch.dtype == np.int64 and c.i.dtype == np.int64 and c.los.dtype == bool


@pytest.mark.parametrize("method", ["brute", "pruned"])
def test_a_pair_exactly_5_nm_apart_and_diverging_is_no_conflict(method):
    # exactly R apart (from NM), moving apart at many speeds and bearings: they have left the
    # protected zone (its exit time in exact arithmetic is 0; rounded, up to +1e-14 s, which
    # once made them a conflict); the same pairs closing are conflicts from t = 0
    from skysep.conflicts.detection import detect_enu
    from skysep.units import KT, NM

    rng = np.random.default_rng(5)
    n = 60
    bearing = rng.uniform(0, 2 * math.pi, n)
    v = rng.uniform(50, 600, n) * KT
    ux, uy = np.sin(bearing), np.cos(bearing)
    for sign in (1.0, -1.0):  # diverging, closing
        x = np.stack([np.zeros(n), 5 * NM * ux], 1) + 1e6 * np.arange(n)[:, None]  # pairs far apart
        y = np.stack([np.zeros(n), 5 * NM * uy], 1)
        vx = sign * np.stack([-0.5 * v * ux, 0.5 * v * ux], 1)
        vy = sign * np.stack([-0.5 * v * uy, 0.5 * v * uy], 1)
        c = detect_enu(
            x.ravel(), y.ravel(), np.full(2 * n, 10000.0), vx.ravel(), vy.ravel(), np.zeros(2 * n), method=method
        )
        assert not c.los.any()
        if sign > 0:
            assert len(c) == 0, c.t_out
        else:
            assert len(c) == n and np.abs(c.t_in).max() < 1e-9
    assert len(detect(_meridian_pair(5 * NM / 0.3048, gs=450.0, trk=(180.0, 0.0)), method=method)) == 0
