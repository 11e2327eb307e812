import json
import math
import re

import igraph
import networkx as nx
import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from skysep.cli import main
from skysep.complexity.communities import communities
from skysep.complexity.graph import GraphThresholds, build_graph, pair_weights
from skysep.complexity.indicators import node_indicators, step_indicators
from skysep.complexity.timeseries import complexity_timeseries
from skysep.errors import InputError
from skysep.interop.traffic import frame_from_traffic, load_sample
from skysep.scenarios.synthetic import crossing_routes
from skysep.traffic.trajectories import Filters, Sector, TrajectoryGrid, resample, samples_from_frame
from skysep.units import FT, NM

TH = GraphThresholds()


def grid_from_edges(n_steps_nodes, edges):
    """A TrajectoryGrid whose geometry gives exactly the wanted weights is awkward; build the
    indicator input directly: nodes per step and weighted edges (global node indices)."""
    from skysep.complexity.graph import InterdependencyGraph

    node_step = np.repeat(np.arange(len(n_steps_nodes)), n_steps_nodes)
    e = sorted((min(a, b), max(a, b), w) for a, b, w in edges)
    i = np.array([x[0] for x in e], np.int64)
    j = np.array([x[1] for x in e], np.int64)
    w = np.array([x[2] for x in e])
    return InterdependencyGraph(int(node_step.size), node_step, i, j, w, np.zeros(w.size), np.zeros(w.size))


def test_weight_ramps_golden():
    # H=5 NM, th_h=30 NM: 5 NM -> 1, 17.5 NM -> 0.5, 30 NM -> 0; V=1000 ft, th_v=3000 ft: 2000 ft -> 0.5
    dh = np.array([0, 5, 17.5, 30, 40, 10]) * NM
    dv = np.array([0, 1000, 2000, 0, 0, 3000]) * FT
    wh, wv, w = pair_weights(dh, dv, TH)
    np.testing.assert_allclose(wh, [1, 1, 0.5, 0, 0, 0.8])
    np.testing.assert_allclose(wv, [1, 1, 0.5, 1, 1, 0])
    np.testing.assert_allclose(w, [1, 1, 0.5, 0, 0, 0])  # no edge when either ramp is 0


def test_indicators_hand_computed_triangle_plus_pendant():
    # step 0: triangle a-b-c (w_ab=1, w_bc=0.5, w_ac=0.5) with d hanging on c (w_cd=0.2), e isolated.
    g = grid_from_edges([5], [(0, 1, 1.0), (1, 2, 0.5), (0, 2, 0.5), (2, 3, 0.2)])
    nd = node_indicators(g)
    # degrees 2, 2, 3, 1, 0; strengths 1.5, 1.5, 1.2, 0.2, 0
    np.testing.assert_allclose(nd.degree, [2, 2, 3, 1, 0])
    np.testing.assert_allclose(nd.strength, [1.5, 1.5, 1.2, 0.2, 0.0])
    # Barrat CC: a: ordered pairs (b,c),(c,b): 2 * (1 + 0.5)/2 / (1.5 * 1) = 1
    #   c: neighbours a,b,d; only (a,b) closed: 2 * (0.5 + 0.5)/2 / (1.2 * 2) = 1/2.4
    np.testing.assert_allclose(nd.clustering, [1.0, 1.0, 1 / 2.4, 0.0, 0.0])
    # NND: a: (1*2 + 0.5*3)/1.5 = 7/3; c: (0.5*2 + 0.5*2 + 0.2*1)/1.2 = 11/6; d: 0.2*3/0.2 = 3; e: NaN
    np.testing.assert_allclose(nd.nnd[:4], [7 / 3, 7 / 3, 11 / 6, 3.0])
    assert np.isnan(nd.nnd[4])
    st = step_indicators(g, 1, nd)
    assert st["n_aircraft"][0] == 5 and st["n_edges"][0] == 4 and st["n_isolated"][0] == 1
    assert st["edge_density"][0] == pytest.approx(2.2 / 10)
    assert st["strength"][0] == pytest.approx(4.4 / 5)
    assert st["nnd"][0] == pytest.approx((7 / 3 + 7 / 3 + 11 / 6 + 3) / 4)  # over the 4 connected aircraft
    assert st["clustering"][0] == pytest.approx((2 + 1 / 2.4) / 5)


def test_indicators_two_steps_independent_and_empty():
    g = grid_from_edges([2, 3, 1], [(0, 1, 0.7), (2, 3, 0.4), (3, 4, 0.4), (2, 4, 0.4)])
    st = step_indicators(g, 3)
    np.testing.assert_allclose(st["edge_density"][:2], [0.7, 1.2 / 3])
    assert np.isnan(st["edge_density"][2]) and st["n_isolated"][2] == 1  # one aircraft: ED undefined
    np.testing.assert_allclose(st["clustering"][:2], [0.0, 1.0])  # a lone pair has k < 2


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_indicators_against_networkx_and_igraph(seed):
    rng = np.random.default_rng(seed)
    n = 60
    edges = [(a, b, float(rng.uniform(0.05, 1))) for a in range(n) for b in range(a + 1, n) if rng.random() < 0.12]
    g = grid_from_edges([n], edges)
    nd = node_indicators(g)
    G = nx.Graph()
    G.add_nodes_from(range(n))
    G.add_weighted_edges_from(edges)
    s_nx = np.array([d for _, d in G.degree(weight="weight")])
    np.testing.assert_allclose(nd.strength, s_nx, rtol=1e-12)
    ann = nx.average_neighbor_degree(G, weight="weight")  # sum_j w_ij k_j / s_i
    conn = nd.strength > 0
    np.testing.assert_allclose(nd.nnd[conn], np.array([ann[v] for v in range(n)])[conn], rtol=1e-12)
    ig = igraph.Graph(n=n, edges=[(a, b) for a, b, _ in edges])
    ig.es["weight"] = [w for _, _, w in edges]
    barrat = np.array(ig.transitivity_local_undirected(weights="weight", mode="zero"))  # Barrat et al. 2004
    np.testing.assert_allclose(nd.clustering, barrat, rtol=1e-10, atol=1e-12)
    assert np.all((nd.clustering >= 0) & (nd.clustering <= 1))
    assert np.all((nd.nnd[conn] >= 1) & (nd.nnd[conn] <= n - 1))


def synthetic_grid(step_s=10.0, **kw):
    return resample(samples_from_frame(crossing_routes(**kw)), step_s, Filters())


@pytest.mark.parametrize("room", [6, 0])
def test_sparse_graph_identical_to_brute(monkeypatch, room):
    """With room for every step's candidates in one pass (6 a node), and with too little (16 a step:
    the dense steps overflow and everything runs again with the exact counts)."""
    import skysep.complexity.graph as graph

    monkeypatch.setattr(graph, "CANDIDATES_PER_NODE", room)
    calls, real = [], graph._step_candidates

    def spy(*args):
        calls.append(1)
        return real(*args)

    monkeypatch.setattr(graph, "_step_candidates", spy)
    for kw in (dict(seed=1), dict(seed=2, radius_nm=40, flights_per_hour=200), dict(seed=3, center_lon_deg=179.9)):
        g = synthetic_grid(30.0, **kw)
        calls.clear()
        sparse, brute = build_graph(g), build_graph(g, method="brute")
        assert sparse.w.size > 50 and sparse == brute
        assert len(calls) == (1 if room else 2)


def test_trajectory_resampling_and_derived_velocities():
    # A flies due east along the equator, 1 deg per 100 s; samples at 0, 100, 200
    df = pd.DataFrame(
        {
            "flight_id": ["A"] * 3 + ["B"] * 2,
            "time": [0, 100, 200, 15, 45],
            "lat": [0, 0, 0, 1, 1],
            "lon": [0, 1, 2, 0, 0],
            "alt_ft": [30000, 31000, 33000, 26000, 26000],
        }
    )
    g = resample(samples_from_frame(df, "t"), 10.0, Filters())
    assert g.times[0] == 0 and g.times[-1] == 200
    a = g.flight == 0
    np.testing.assert_allclose(np.degrees(g.lon[a]), np.arange(21) * 0.1, atol=1e-12)
    b = g.flight == 1
    np.testing.assert_allclose(g.times[g.step[b]], [20, 30, 40])  # no extrapolation beyond 15..45
    np.testing.assert_allclose(np.degrees(g.trk[a]), 90.0, atol=1e-9)
    np.testing.assert_allclose(g.gs[a], 6371008.8 * np.radians(1) / 100, rtol=1e-9)
    np.testing.assert_allclose(g.vs[a][:10], 1000 * FT / 100)
    # FL band and gaps
    g2 = resample(samples_from_frame(df), 10.0, Filters(fl_min=305))
    assert np.all(g2.alt >= 30500 * FT) and set(g2.flight.tolist()) == {0}
    g3 = resample(samples_from_frame(df), 10.0, Filters(), max_gap_s=50)
    assert (g3.flight == 0).sum() == 3  # only the sample instants 0, 100, 200 survive 100 s gaps


def test_sector_filter(tmp_path):
    poly = {
        "type": "Feature",
        "geometry": {"type": "Polygon", "coordinates": [[[7, 46], [9, 46], [9, 48], [7, 48], [7, 46]]]},
    }
    p = tmp_path / "s.geojson"
    p.write_text(json.dumps(poly))
    sec = Sector.from_geojson(p, floor_ft=28000, ceiling_ft=36000)
    g = resample(samples_from_frame(crossing_routes(seed=4)), 30.0, Filters(sector=sec))
    assert g.lat.size > 0
    assert np.all(
        (np.degrees(g.lon) >= 7) & (np.degrees(g.lon) <= 9) & (np.degrees(g.lat) >= 46) & (np.degrees(g.lat) <= 48)
    )
    assert np.all((g.alt >= 28000 * FT) & (g.alt <= 36000 * FT))
    (tmp_path / "bad.geojson").write_text(json.dumps({"type": "Point", "coordinates": [1, 2]}))
    with pytest.raises(InputError, match="expected a Polygon"):
        Sector.from_geojson(tmp_path / "bad.geojson")


def test_trajectory_errors():
    df = pd.DataFrame({"flight_id": ["A", "A"], "time": [0, 0], "lat": [1, 1], "lon": [2, 2], "alt_ft": [1, 1]})
    with pytest.raises(InputError, match="flight 'A' has two samples at time 0"):
        samples_from_frame(df, "f.csv")
    with pytest.raises(InputError, match=r"missing column\(s\) 'alt_ft'"):
        samples_from_frame(df.drop(columns="alt_ft"), "f.csv")
    with pytest.raises(InputError, match=r"f.csv: row 2 \(line 3\), column 'time'"):
        samples_from_frame(df.assign(time=["2019-02-12T10:00:00", "soon"]), "f.csv", csv=True)


def test_trajectory_errors_name_the_source_row_and_line():
    """Every error of a trajectory table names its source ("<table>" by default), and for a CSV the
    file line: an empty flight_id, a number that is not one, one outside its range."""
    df = pd.DataFrame({"flight_id": ["A", "A"], "time": [0, 10], "lat": [1, 1], "lon": [2, 2], "alt_ft": [1, 1]})
    with pytest.raises(InputError, match=r"^<table>: row 2, column 'flight_id': empty flight_id$"):
        samples_from_frame(df.assign(flight_id=["A", " "]))
    with pytest.raises(InputError, match=r"^f\.csv: row 2 \(line 3\), column 'flight_id': empty flight_id$"):
        samples_from_frame(df.assign(flight_id=["A", " "]), "f.csv", csv=True)
    with pytest.raises(InputError, match=r"^f\.csv: row 1 \(line 2\), column 'lat': "):
        samples_from_frame(df.assign(lat=["x", 1]), "f.csv", csv=True)
    with pytest.raises(InputError, match=r"^<table>: row 1, column 'lat': 91 is outside \[-90, 90\]$"):
        samples_from_frame(df.assign(lat=[91, 1]))


def test_a_csv_errors_line_is_counted_in_utf8_on_an_ascii_locale(tmp_path, ascii_locale_python):
    """The file line of a CSV error is counted in the file's own encoding (UTF-8, a BOM allowed),
    not the locale's: a UTF-8 trajectory CSV with non-ASCII flight ids, a blank line and a quoted
    field over two lines names line 6 for its bad latitude on an ASCII locale too (a count in the
    locale's encoding fails to decode and falls back to header + row: line 4)."""
    from skysep.traffic.trajectories import read_trajectories

    p = tmp_path / "t.csv"
    p.write_bytes(
        '\ufeffflight_id,time,lat,lon,alt_ft,type\nZü1,0,1,2,1000,A320\n\nZü1,10,1,2,1000,"A\n320"\n'
        "Zü1,20,x,2,1000,A320\n".encode("utf-8")
    )
    msg = f"{p}: row 3 (line 6), column 'lat': "
    with pytest.raises(InputError, match="^" + re.escape(msg)):
        read_trajectories(p)
    out = ascii_locale_python(
        "import sys\nfrom skysep.traffic.trajectories import read_trajectories\n"
        "try:\n    read_trajectories(sys.argv[1])\nexcept Exception as e:\n    print(e)",
        str(p),
    )
    assert out.startswith(msg), out


def test_resample_interpolates_each_flight_on_its_own_segments_over_a_shared_period():
    """Two flights over the same period 0..1000 s, A sampled unevenly (0, 300, 600, 950, 1000 s), B
    every 500 s (gaps within max_gap_s): every 10 s grid point is the linear interpolation of its
    own flight's samples (np.interp per flight, the oracle). The (flight, time) search must keep the
    flights apart over the whole period: B's first sample must not stand for A's late grid times
    (910 s lies in A's 600..950 segment; taken from its 950..1000 one it would be extrapolated)."""
    ta = np.array([0.0, 300.0, 600.0, 950.0, 1000.0])
    lat_a = np.array([45.0, 45.3, 45.1, 45.9, 46.0])
    alt_a = np.array([30000.0, 31000.0, 29000.0, 33000.0, 32000.0])
    tb, lat_b, alt_b = (
        np.array([0.0, 500.0, 1000.0]),
        np.array([40.0, 40.2, 41.0]),
        np.array([20000.0, 21000.0, 22000.0]),
    )
    df = pd.DataFrame(
        {
            "flight_id": ["A"] * 5 + ["B"] * 3,
            "time": np.r_[ta, tb],
            "lat": np.r_[lat_a, lat_b],
            "lon": 5.0,
            "alt_ft": np.r_[alt_a, alt_b],
        }
    )
    g = resample(samples_from_frame(df), 10.0, Filters(fl_min=None))
    t = np.repeat(g.times, np.diff(g.offsets))
    ids = g.flight_ids[g.flight]
    np.testing.assert_array_equal(g.times, np.arange(0.0, 1001.0, 10.0))
    for fid, (tt, lat, alt) in {"A": (ta, lat_a, alt_a), "B": (tb, lat_b, alt_b)}.items():
        on = ids == fid
        assert on.sum() == 101
        np.testing.assert_allclose(np.degrees(g.lat[on]), np.interp(t[on], tt, lat), rtol=0, atol=1e-9)
        np.testing.assert_allclose(g.alt[on] / 0.3048, np.interp(t[on], tt, alt), rtol=0, atol=1e-6)


def test_resample_work_cap_is_inclusive(monkeypatch):
    """A grid of exactly MAX_GRID_POINTS points (or MAX_STEPS steps) is made; one more is refused."""
    from skysep.traffic import trajectories

    df = pd.DataFrame(
        {
            "flight_id": ["A", "A", "B", "B"],
            "time": [0, 90, 0, 90],
            "lat": [1, 1.1, 2, 2.1],
            "lon": 2.0,
            "alt_ft": 30000.0,
        }
    )
    s = samples_from_frame(df)  # 10 steps of 10 s per flight: 20 points over 10 steps
    monkeypatch.setattr(trajectories, "MAX_GRID_POINTS", 20)
    monkeypatch.setattr(trajectories, "MAX_STEPS", 10)
    assert resample(s, 10.0, Filters()).lat.size == 20
    monkeypatch.setattr(trajectories, "MAX_GRID_POINTS", 19)
    with pytest.raises(InputError, match=r"^the trajectories: 20 resampled points over 10 steps"):
        resample(s, 10.0, Filters())
    monkeypatch.setattr(trajectories, "MAX_GRID_POINTS", 20)
    monkeypatch.setattr(trajectories, "MAX_STEPS", 9)
    with pytest.raises(InputError, match=r"^the trajectories: 20 resampled points over 10 steps"):
        resample(s, 10.0, Filters())


def test_traffic_library_frame_mapping():
    # the traffic library's own column names and units (ft, kt, deg, ft/min), with a gap row
    t0 = pd.Timestamp("2018-08-01T10:00:00Z")
    df = pd.DataFrame(
        {
            "timestamp": [t0, t0 + pd.Timedelta(seconds=10), t0 + pd.Timedelta(seconds=20), t0],
            "icao24": ["4b1801"] * 3 + ["3c6444"],
            "callsign": ["SWR123"] * 3 + ["DLH4"],
            "latitude": [47.0, 47.01, np.nan, 46.5],
            "longitude": [8.0, 8.01, 8.02, 7.5],
            "altitude": [35000.0, 35000.0, 35000.0, 36000.0],
            "groundspeed": [450.0, 451.0, 452.0, 430.0],
            "track": [30.0, 30.0, 30.0, 200.0],
            "vertical_rate": [0.0, 0.0, 0.0, np.nan],
        }
    )
    out, dropped = frame_from_traffic(df)
    assert dropped == 1 and "vs_fpm" not in out.columns  # a velocity column with gaps is derived instead
    assert sorted(out.flight_id.unique()) == ["3c6444-DLH4", "4b1801-SWR123"]
    s = samples_from_frame(out)
    assert s.time_kind == "iso" and s.gs is not None
    grid = resample(s, 10.0, Filters())
    assert grid.time_values(grid.times)[0] == t0


def test_load_sample_without_traffic_gives_clear_error():
    try:
        import traffic  # noqa: F401

        pytest.skip("the traffic library is installed here")
    except ImportError:
        with pytest.raises(InputError, match=r"pip install 'skysep\[traffic\]'"):
            load_sample("switzerland")


def test_timeseries_tables_and_communities():
    g = synthetic_grid(30.0, seed=5)
    res = complexity_timeseries(g)
    assert list(res.sector.columns[:7]) == [
        "time",
        "n_aircraft",
        "n_edges",
        "edge_density",
        "strength",
        "clustering",
        "nnd",
    ]
    assert len(res.sector) == g.n_steps and len(res.aircraft) == g.lat.size
    assert res.sector.n_aircraft.sum() == g.lat.size
    # aircraft table agrees with the sector table
    agg = res.aircraft.groupby("time").strength.mean().to_numpy()
    np.testing.assert_allclose(agg, res.sector.strength.to_numpy()[res.sector.n_aircraft.to_numpy() > 0])
    c = communities(g, res.graph, res.nodes, range(0, g.n_steps, 20), seed=0)
    assert len(c) and (c["size"] >= 2).all() and (c.internal_density <= 1 + 1e-12).all()
    first = c[c.time == c.time.iloc[0]]
    assert first["rank"].tolist() == list(range(1, len(first) + 1))
    assert first.internal_weight.is_monotonic_decreasing


@pytest.mark.mutation_slow  # subprocesses or whole runs: too slow per mutant, other tests cover the code
def test_cli_complexity_synthetic_and_file(tmp_path):
    r = CliRunner().invoke(main, ["complexity", "--out", str(tmp_path / "a"), "--communities-every-s", "600"])
    assert r.exit_code == 0, r.output
    for name in (
        "sector.csv",
        "aircraft.parquet",
        "communities.csv",
        "summary.csv",
        "index.html",
        "config.json",
        "edge_density.png",
        "clustering.png",
        "nnd.png",
        "strength.png",
        "occupancy.png",
    ):
        assert (tmp_path / "a" / name).is_file(), name
    cfg = json.loads((tmp_path / "a" / "config.json").read_text())
    assert cfg["source"] == "synthetic" and cfg["thresh_h_nm"] == 30.0
    p = tmp_path / "traj.csv"
    crossing_routes(seed=2, duration_s=600).to_csv(p, index=False)
    r = CliRunner().invoke(
        main, ["complexity", str(p), "--out", str(tmp_path / "b"), "--step-s", "20", "--fl-min", "300"]
    )
    assert r.exit_code == 0, r.output
    sector = pd.read_csv(tmp_path / "b" / "sector.csv")
    assert (np.diff(sector.time) == 20).all()
    r = CliRunner().invoke(main, ["complexity", str(p), "--out", str(tmp_path / "c"), "--fl-min", "500"])
    assert r.exit_code == 2 and "no traffic left after the filters" in r.output
    r = CliRunner().invoke(main, ["complexity", str(p), "--h-nm", "40"])
    assert r.exit_code == 2 and r.output.startswith("error:")


def test_switzerland_sample_when_traffic_is_installed():
    pytest.importorskip("traffic")
    df, dropped = load_sample("switzerland")
    s = samples_from_frame(df, "sample:switzerland")
    g = resample(s, 60.0, Filters())
    res = complexity_timeseries(g)
    assert s.flight_ids.size > 1000 and res.sector.n_aircraft.max() > 20
    assert res.sector.edge_density.max() < 1 and (res.aircraft.clustering <= 1 + 1e-12).all()


def test_hotspots_follow_a_community_across_steps():
    import pandas as pd

    from skysep.complexity.communities import track_communities

    df = pd.DataFrame(
        {
            "time": [0, 0, 60, 60, 120, 180],
            "members": ["A B C", "X Y", "A B C D", "P Q", "B C D", "A B"],
            "size": [3, 2, 4, 2, 3, 2],
            "internal_weight": [1.0, 0.5, 2.5, 0.4, 1.5, 0.3],
        }
    )
    h = track_communities(df)
    first = h.iloc[0]
    # A B C -> A B C D (J = 3/4) -> B C D (J = 3/4) is one hotspot; A B at 180 s overlaps B C D by 1/4: new
    assert (first["start"], first["end"], first["steps"], first["peak_time"], first["max_size"]) == (0, 120, 3, 60, 4)
    assert first["members_at_peak"] == "A B C D" and first["peak_internal_weight"] == 2.5
    assert len(h) == 4 and sorted(h["steps"].tolist()) == [1, 1, 1, 3]
    assert track_communities(df.iloc[:0]).empty


def test_weight_mixes_both_ramps_when_they_differ():
    # cases where w_h != w_v, so max, min or either ramp alone would give another number:
    # 10 NM -> wh = (30 - 10) / 25 = 0.8; 2000 ft -> wv = 0.5; w = (0.8 + 0.5) / 2 = 0.65
    # 5 NM -> wh = 1; 2500 ft -> wv = 0.25; w = 0.625.  22.5 NM -> wh = 0.3; 1000 ft -> wv = 1; w = 0.65
    dh = np.array([10.0, 5.0, 22.5]) * NM
    dv = np.array([2000.0, 2500.0, 1000.0]) * FT
    wh, wv, w = pair_weights(dh, dv, TH)
    np.testing.assert_allclose(wh, [0.8, 1.0, 0.3], rtol=1e-12)
    np.testing.assert_allclose(wv, [0.5, 0.25, 1.0], rtol=1e-12)
    np.testing.assert_allclose(w, [0.65, 0.625, 0.65], rtol=1e-12)


def test_graph_against_a_pairwise_loop_with_its_own_ramps():
    # an oracle that shares nothing with graph.py: haversine distance and the ramps written from
    # the report (1 inside H/V, linear to 0 at th_h/th_v, w = (wh + wv) / 2, no edge if either is 0)
    g = synthetic_grid(60.0, seed=4)
    got = build_graph(g)
    H, V, TH_H, TH_V = 5 * 1852.0, 1000 * 0.3048, 30 * 1852.0, 3000 * 0.3048
    want = {}
    for k in range(g.n_steps):  # the oracle loops over pairs on purpose
        a, b = g.offsets[k], g.offsets[k + 1]
        for i in range(a, b):
            for j in range(i + 1, b):
                p1, p2, l1, l2 = g.lat[i], g.lat[j], g.lon[i], g.lon[j]
                h = (
                    2
                    * 6371008.8
                    * math.asin(
                        math.sqrt(
                            math.sin((p2 - p1) / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin((l2 - l1) / 2) ** 2
                        )
                    )
                )
                v = abs(g.alt[i] - g.alt[j])
                wh = 1.0 if h <= H + 1e-6 else max(0.0, (TH_H - h) / (TH_H - H))
                wv = 1.0 if v <= V + 1e-6 else max(0.0, (TH_V - v) / (TH_V - V))
                if v >= TH_V - 1e-6 or h >= TH_H - 1e-6:
                    continue
                if wh > 0 and wv > 0:
                    want[(i, j)] = 0.5 * (wh + wv)
    have = {(int(i), int(j)): float(w) for i, j, w in zip(got.i, got.j, got.w)}
    assert set(have) == set(want) and len(want) > 50
    for key, w in want.items():
        assert have[key] == pytest.approx(w, abs=1e-6)


def test_graph_equality_compares_every_array():
    g = build_graph(synthetic_grid(seed=1))
    assert g == build_graph(synthetic_grid(seed=1)) and g != "a graph"
    for k in ("node_step", "i", "j", "w", "dh", "dv"):
        v = getattr(g, k).copy()
        v[0] = v[0] + 1
        assert g != type(g)(**{**{f: getattr(g, f) for f in g.__dataclass_fields__}, k: v}), k
    assert g != type(g)(**{**{f: getattr(g, f) for f in g.__dataclass_fields__}, "n_nodes": g.n_nodes + 1})


def test_step_indicators_dtypes_trailing_empty_steps_and_no_warnings():
    """Integer counts, the mean degree, empty steps at the end (still rows), and no numpy
    warning from the guarded divisions (isolated aircraft, empty steps)."""
    import warnings

    g = grid_from_edges([5, 0, 2, 0, 0], [(0, 1, 1.0), (1, 2, 0.5), (0, 2, 0.5), (2, 3, 0.2)])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        nd = node_indicators(g)
        st = step_indicators(g, 5, nd)
    assert all(v.shape == (5,) for v in st.values())
    for k in ("n_aircraft", "n_edges", "n_isolated"):
        assert st[k].dtype == np.int64, k
    assert st["n_aircraft"].tolist() == [5, 0, 2, 0, 0] and st["n_isolated"].tolist() == [1, 0, 2, 0, 0]
    assert st["degree"][0] == pytest.approx((2 + 2 + 3 + 1 + 0) / 5) and st["degree"][2] == 0.0
    assert np.isnan(st["edge_density"][1]) and st["edge_density"][2] == 0.0 and np.isnan(st["nnd"][2])


def test_graph_thresholds_boundaries_and_the_small_cases():
    from skysep.complexity.graph import InterdependencyGraph
    from skysep.traffic.trajectories import TrajectoryGrid

    msg = r"^GraphThresholds: need 0 < H < thresh_h and 0 < V < thresh_v$"
    for bad in (dict(h_m=0.0), dict(h_m=55560.0), dict(v_m=0.0), dict(v_m=914.4)):
        with pytest.raises(ValueError, match=msg):
            GraphThresholds(**{**dict(h_m=9260.0, v_m=304.8, thresh_h_m=55560.0, thresh_v_m=914.4), **bad})
    GraphThresholds(h_m=1e-3, v_m=1e-3, thresh_h_m=55560.0, thresh_v_m=914.4)  # just above 0 is valid

    def grid(lats, alts):
        n = len(lats)
        return TrajectoryGrid(
            np.zeros(1),
            np.array([0, n]),
            np.arange(n),
            np.array([f"F{k}" for k in range(n)]),
            np.array(["A320"] * n),
            np.radians(lats),
            np.zeros(n),
            np.array(alts, float),
            np.full(n, 230.0),
            np.zeros(n),
            np.zeros(n),
        )

    for n in (0, 1):
        g = build_graph(grid([50.0] * n, [10000.0] * n))
        assert isinstance(g, InterdependencyGraph) and g.n_nodes == n and g.i.dtype == np.int64
        assert g.node_step.shape == (n,) and g.edge_step.size == 0
        assert all(getattr(g, k).size == 0 for k in ("i", "j", "w", "dh", "dv"))
    # two aircraft 10 NM apart, 500 ft: one edge, its distances measured independently
    d = 10 * NM / 6371008.8
    g = build_graph(grid([50.0, 50.0 + math.degrees(d)], [10000.0, 10000.0 + 500 * FT]))
    assert g.w.size == 1 and g.dh[0] == pytest.approx(10 * NM, rel=1e-9) and g.dv[0] == pytest.approx(500 * FT)
    assert g == build_graph(grid([50.0, 50.0 + math.degrees(d)], [10000.0, 10000.0 + 500 * FT]), method="brute")
    # exactly at the horizontal threshold: no edge (weight 0 there); just inside: an edge
    th = GraphThresholds()
    for gap, edges in ((0.0, 0), (5e-4, 1), (55.0, 1)):  # metres inside the threshold
        dd = (th.thresh_h_m - gap) / 6371008.8
        assert build_graph(grid([50.0, 50.0 + math.degrees(dd)], [10000.0, 10000.0])).w.size == edges, gap
    # at drone scale (th_h 1 km) a chord is within a micrometre of its arc: the KD-tree's query radius
    # must not fall below th_h, or a pair 10 um inside it is lost (brute, every pair, finds it)
    small = GraphThresholds(h_m=50.0, v_m=10.0, thresh_h_m=1000.0, thresh_v_m=30.0)
    for gap, edges in ((0.0, 0), (1e-5, 1), (2e-4, 1)):
        g2 = grid([50.0, 50.0 + math.degrees((1000.0 - gap) / 6371008.8)], [100.0, 100.0])
        sparse = build_graph(g2, small)
        assert sparse.w.size == edges and sparse == build_graph(g2, small, method="brute"), gap
        if edges:
            assert sparse.w[0] == pytest.approx(0.5 * (gap / 950.0 + 1.0), rel=1e-9, abs=0)
    with pytest.raises(ValueError, match=r"^build_graph: method must be 'sparse' or 'brute', got 'fast'$"):
        build_graph(grid([50.0, 50.1], [10000.0, 10000.0]), method="fast")


def test_hotspots_split_merge_ties_and_columns():
    import pandas as pd

    from skysep.complexity.communities import track_communities

    cols = ["hotspot", "start", "end", "steps", "peak_time", "peak_internal_weight", "max_size", "members_at_peak"]
    df = pd.DataFrame(
        {
            # t=0: H0 = A B C D, H1 = X Y. t=10: H0 splits into A B C (J 3/4, continues) and C D (J 2/4:
            # exactly min_overlap, but H0 is taken: a new hotspot H2); X Y continues H1 (J 1).
            # t=20: A B C and C D merge into A B C D: J 3/4 with A B C (H0 continues), 2/4 with C D
            # (taken: H2 ends at 10). X Y Z: J 2/3 with X Y -> H1. t=30: U V is new (H3).
            "time": [0, 0, 10, 10, 10, 20, 20, 30],
            "members": ["A B C D", "X Y", "A B C", "C D", "X Y", "A B C D", "X Y Z", "U V"],
            "size": [4, 2, 3, 2, 2, 4, 3, 2],
            "internal_weight": [0.25, 0.5, 0.25, 0.75, 0.5, 0.1, 0.5, 0.05],
        }
    )
    h = track_communities(df)
    assert list(h.columns) == cols and list(h.index) == [0, 1, 2, 3]
    got = {
        r.hotspot: (r.start, r.end, r.steps, r.peak_time, r.peak_internal_weight, r.max_size, r.members_at_peak)
        for r in h.itertuples(index=False)
    }
    assert got == {
        0: (0, 20, 3, 0, 0.25, 4, "A B C D"),  # its peak 0.25 first at t=0 (a tie at t=10 keeps the first)
        1: (0, 20, 3, 0, 0.5, 3, "X Y"),  # 0.5 at 0, 10 and 20: the first
        2: (10, 10, 1, 10, 0.75, 2, "C D"),
        3: (30, 30, 1, 30, 0.05, 2, "U V"),  # weights below 1 still make a peak
    }
    assert h.hotspot.tolist() == [2, 1, 0, 3]  # strongest peak first
    tie = track_communities(
        pd.DataFrame(
            {"time": [0, 0, 5], "members": ["A B", "C D", "E F"], "size": [2, 2, 2], "internal_weight": [1.0, 1.0, 3.0]}
        )
    )
    assert tie.hotspot.tolist() == [2, 0, 1]  # equal peaks: the older hotspot (lower id) first
    # J exactly 0.5 continues a free hotspot ("at least min_overlap")
    two = track_communities(
        pd.DataFrame({"time": [0, 1], "members": ["A B", "B C D"], "size": [2, 3], "internal_weight": [1.0, 2.0]}),
        min_overlap=0.25,
    )
    assert len(two) == 1 and two.steps[0] == 2
    two = track_communities(
        pd.DataFrame({"time": [0, 1], "members": ["A B", "B C"], "size": [2, 2], "internal_weight": [1.0, 2.0]}),
        min_overlap=1 / 3,
    )
    assert len(two) == 1  # J = 1/3 exactly, as the same float
    for empty in (None, df.iloc[:0]):
        e = track_communities(empty)
        assert e.empty and list(e.columns) == cols


def test_windowed_complexity_local_is_the_single_run_with_its_thresholds():
    # the local engine in the fast selection (tests/test_parallel.py adds the process engine):
    # non-default thresholds reach every window, community steps are counted from step 0 across
    # windows, the progress callback sees each window once, in order
    from skysep.complexity.timeseries import windowed_complexity

    grid = resample(samples_from_frame(crossing_routes(seed=1)), 10.0, Filters())
    th = GraphThresholds(h_m=3 * NM, v_m=800 * FT, thresh_h_m=20 * NM, thresh_v_m=2000 * FT)
    one = complexity_timeseries(grid, th)
    assert one.graph.w.size != complexity_timeseries(grid).graph.w.size  # the thresholds matter here
    every = [k for k in range(grid.n_steps) if k % 7 == 0]
    comm = communities(grid, one.graph, one.nodes, every, seed=0)
    assert len(comm) > 10
    for window in (1, 5, grid.n_steps - 1, 10**6):
        seen = []
        res, c = windowed_complexity(grid, th, window_steps=window, community_every=7, progress=seen.append)
        assert res.graph == one.graph, window
        for k in ("degree", "strength", "clustering", "nnd"):
            assert np.array_equal(getattr(res.nodes, k), getattr(one.nodes, k), equal_nan=True), (window, k)
        pd.testing.assert_frame_equal(res.sector, one.sector)
        pd.testing.assert_frame_equal(res.aircraft, one.aircraft)
        pd.testing.assert_frame_equal(c, comm)
        assert seen == list(range(1, -(-grid.n_steps // window) + 1))
    res, c = windowed_complexity(grid, window_steps=50)  # defaults: the default thresholds, no communities
    assert c is None and res.graph == complexity_timeseries(grid).graph
    # communities asked for where no sampled step has an edge: the empty table with its columns
    _, c = windowed_complexity(
        grid, GraphThresholds(h_m=1.0, v_m=1.0, thresh_h_m=2.0, thresh_v_m=2.0), window_steps=40, community_every=7
    )
    assert c is not None and c.empty and list(c.columns) == list(comm.columns)
    for bad in (0, -3, 2.5, "10"):
        with pytest.raises(
            ValueError, match=rf"^windowed_complexity: window_steps must be an integer >= 1, got {bad!r}$"
        ):
            windowed_complexity(grid, window_steps=bad)


def test_window_grid_is_the_steps_it_names():
    from skysep.complexity.timeseries import window_grid

    grid = resample(samples_from_frame(crossing_routes(seed=1)), 10.0, Filters())
    k0, k1 = 3, 9
    w = window_grid(grid, k0, k1)
    a, b = grid.offsets[k0], grid.offsets[k1]
    assert w.n_steps == k1 - k0 and np.array_equal(w.times, grid.times[k0:k1])
    assert np.array_equal(w.offsets, grid.offsets[k0 : k1 + 1] - a) and w.offsets[0] == 0 and w.offsets[-1] == b - a
    for k in ("flight", "lat", "lon", "alt", "gs", "trk", "vs"):
        assert np.array_equal(getattr(w, k), getattr(grid, k)[a:b]), k
    assert w.flight_ids is grid.flight_ids and w.types is grid.types and w.time_kind == grid.time_kind


def _communities_grid(time_kind="seconds"):
    # step 0: a prism whose bridges (0-5, 1-3, 2-4) are heavy and triangles light: weighted
    # Louvain pairs the bridges (unweighted it would take the triangles); step 1: a 4-clique with
    # a light pendant; step 2: two triangles (weights 1 and 0.5) on a light bridge, an isolated
    # aircraft; step 3: two aircraft, no edge
    tri = lambda o, w: [(o, o + 1, w), (o + 1, o + 2, w), (o, o + 2, w)]  # noqa: E731
    k4 = [(a, b, 1.0) for a in range(6, 10) for b in range(a + 1, 10)]
    edges = (
        tri(0, 0.05)
        + tri(3, 0.05)
        + [(0, 5, 1.0), (1, 3, 1.0), (2, 4, 1.0)]
        + k4
        + [(9, 10, 0.2)]
        + tri(11, 1.0)
        + tri(14, 0.5)
        + [(13, 14, 0.1)]
    )
    nodes = [6, 5, 7, 2]
    g = grid_from_edges(nodes, edges)
    n = sum(nodes)
    flight = np.concatenate([np.arange(k) for k in nodes])
    grid = TrajectoryGrid(
        np.array([0.0, 10.0, 20.0, 30.0]) + 1.7e9,
        np.r_[0, np.cumsum(nodes)],
        flight,
        np.array([f"F{k}" for k in range(7)]),
        np.array([""] * 7),
        *(np.zeros(n) for _ in range(6)),
        time_kind=time_kind,
    )
    return grid, g


def test_communities_by_hand():
    grid, g = _communities_grid()
    nd = node_indicators(g)
    df = communities(grid, g, nd)
    assert list(df.columns) == [
        "time",
        "rank",
        "size",
        "members",
        "internal_weight",
        "internal_density",
        "mean_strength",
        "mean_clustering",
    ]
    t0 = 1.7e9
    want = [  # equal internal weights rank by their lowest member
        (t0, 1, 2, "F0 F5", 1.0, 1.0, 1.1, 0.1 / 2.2),
        (t0, 2, 2, "F1 F3", 1.0, 1.0, 1.1, 0.1 / 2.2),
        (t0, 3, 2, "F2 F4", 1.0, 1.0, 1.1, 0.1 / 2.2),
        # the clique and its pendant: 6.2 over 10 pairs; strengths 3, 3, 3, 3.2, 0.2; clustering 1, 1, 1, 6/9.6, 0
        (t0 + 10, 1, 5, "F0 F1 F2 F3 F4", 6.2, 0.62, 12.4 / 5, (3 + 6 / 9.6) / 5),
        (t0 + 20, 1, 3, "F0 F1 F2", 3.0, 1.0, 6.1 / 3, (2 + 2 / 4.2) / 3),
        (t0 + 20, 2, 3, "F3 F4 F5", 1.5, 0.5, 3.1 / 3, (1 / 2.2 + 2) / 3),
    ]
    got = list(df.itertuples(index=False, name=None))
    assert [r[:4] for r in got] == [w[:4] for w in want]
    np.testing.assert_allclose([r[4:] for r in got], [w[4:] for w in want], rtol=1e-12)
    assert df["rank"].dtype.kind == df["size"].dtype.kind == "i"
    # the steps asked for only; a higher resolution splits the clique into singletons (left out) and the
    # pendant pair
    only = communities(grid, g, nd, steps=[1, 3], resolution=2.0)
    (row,) = list(only.itertuples(index=False, name=None))
    assert row[:4] == (t0 + 10, 1, 2, "F3 F4")
    np.testing.assert_allclose(row[4:], (0.2, 0.2, 1.7, 0.625 / 2), rtol=1e-12)
    assert communities(grid, g, nd, steps=[3]).empty and list(communities(grid, g, nd, steps=[]).columns) == list(
        df.columns
    )
    # a step without edges does not end the scan: steps after it still count
    assert communities(grid, g, nd, steps=[3, 2])["time"].tolist() == [t0 + 20, t0 + 20]
    iso_grid, _ = _communities_grid("iso")
    iso = communities(iso_grid, g, nd, steps=[2])
    assert list(iso["time"]) == list(iso_grid.time_values(np.array([t0 + 20, t0 + 20])))
    assert str(iso["time"].iloc[0]).startswith("2023-11-14")


def test_communities_follow_their_seed():
    # a random weighted graph on which Louvain's partition depends on its seed (one of seeds 1-7 differs from 0):
    # the default is seed 0, and a seed gives the same table every time
    rng = np.random.default_rng(0)
    n = 30
    edges = [(a, b, float(rng.uniform(0.1, 1))) for a in range(n) for b in range(a + 1, n) if rng.random() < 0.15]
    g = grid_from_edges([n], edges)
    grid = TrajectoryGrid(
        np.array([0.0]),
        np.array([0, n]),
        np.arange(n),
        np.array([f"F{k:02d}" for k in range(n)]),
        np.array([""] * n),
        *(np.zeros(n) for _ in range(6)),
    )
    nd = node_indicators(g)
    zero = communities(grid, g, nd, seed=0)
    other = next(t for t in (communities(grid, g, nd, seed=s) for s in range(1, 8)) if not t.equals(zero))
    pd.testing.assert_frame_equal(communities(grid, g, nd), zero)
    seed = next(s for s in range(1, 8) if communities(grid, g, nd, seed=s).equals(other))
    for _ in range(3):
        pd.testing.assert_frame_equal(communities(grid, g, nd, seed=seed), other)


def test_timeseries_table_columns_and_summary_by_hand():
    from skysep.complexity.timeseries import summarize

    g = synthetic_grid(30.0, seed=5)
    res = complexity_timeseries(g)
    assert list(res.sector.columns) == [
        "time",
        "n_aircraft",
        "n_edges",
        "edge_density",
        "strength",
        "clustering",
        "nnd",
        "degree",
        "n_isolated",
    ]
    assert list(res.aircraft.columns) == ["time", "flight_id", "degree", "strength", "clustering", "nnd"]
    assert res.aircraft.degree.dtype == np.int64
    assert res.aircraft.flight_id.tolist() == g.flight_ids[g.flight].tolist()
    np.testing.assert_array_equal(res.aircraft.nnd, res.nodes.nnd)
    np.testing.assert_array_equal(res.aircraft.clustering, res.nodes.clustering)
    # summary: every indicator below 1 with NaNs (a NaN must not become the max), a constant one
    # (no correlation), an all-NaN one (no time of max), exactly 3 usable rows for one (the least
    # a correlation is given for) and 2 for another (none)
    nan = float("nan")
    sector = pd.DataFrame(
        {
            "time": [0.0, 10.0, 20.0, 30.0, 40.0],
            "n_aircraft": [2, 3, 2, 3, 3],  # a spread below 1: a correlation still
            "edge_density": [0.1, nan, 0.5, 0.2, 0.3],
            "strength": [0.4, 0.4, 0.4, 0.4, 0.4],
            "clustering": [nan, nan, nan, nan, nan],
            "nnd": [0.9, nan, 0.1, nan, 0.6],
            "degree": [nan, nan, 0.7, 0.2, nan],
        }
    )
    s = summarize(sector)
    assert list(s.index) == ["n_aircraft", "edge_density", "strength", "clustering", "nnd", "degree"]
    assert list(s.columns) == ["min", "mean", "max", "time_of_max", "corr_with_occupancy"]
    assert s.loc["edge_density", "time_of_max"] == 20.0 and s.loc["nnd", "time_of_max"] == 0.0
    assert s.loc["degree", "time_of_max"] == 20.0 and pd.isna(s.loc["clustering", "time_of_max"])
    assert s.loc["n_aircraft", "time_of_max"] == 10.0  # the first of equal maxima
    assert (s.loc["edge_density", "min"], s.loc["edge_density", "max"]) == (0.1, 0.5)
    assert s.loc["edge_density", "mean"] == pytest.approx(1.1 / 4)
    r = np.corrcoef([0.1, 0.5, 0.2, 0.3], [2, 2, 3, 3])[0, 1]
    assert s.loc["edge_density", "corr_with_occupancy"] == pytest.approx(r, rel=1e-12)
    assert s.loc["nnd", "corr_with_occupancy"] == pytest.approx(
        np.corrcoef([0.9, 0.1, 0.6], [2, 2, 3])[0, 1], rel=1e-12
    )
    assert s.loc["n_aircraft", "corr_with_occupancy"] == pytest.approx(1.0)
    for col in ("strength", "clustering", "degree"):  # constant, all NaN, 2 rows: no correlation
        assert math.isnan(s.loc[col, "corr_with_occupancy"]), col


def test_sector_from_geojson_shapes_limits_and_errors(tmp_path):
    sq = lambda x0, y0: [[[x0, y0], [x0 + 1, y0], [x0 + 1, y0 + 1], [x0, y0 + 1], [x0, y0]]]  # noqa: E731
    fc = {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "geometry": {"type": "Polygon", "coordinates": sq(0, 0)}},
            {"type": "Feature", "geometry": {"type": "MultiPolygon", "coordinates": [sq(5, 5)]}},
        ],
    }
    p = tmp_path / "two.geojson"
    p.write_text(json.dumps(fc))
    sec = Sector.from_geojson(p)
    assert sec.name == "two" and sec.floor_m == -math.inf and sec.ceiling_m == math.inf
    lat, lon = np.radians([0.5, 5.5, 3.0]), np.radians([0.5, 5.5, 3.0])
    assert sec.contains(lat, lon, np.array([-1e9, 1e9, 0.0])).tolist() == [True, True, False]  # the union
    bare = tmp_path / "bare.geojson"  # a bare geometry
    bare.write_text(json.dumps({"type": "Polygon", "coordinates": sq(0, 0)}))
    lim = Sector.from_geojson(bare, floor_ft=10000, ceiling_ft=20000)
    assert (lim.floor_m, lim.ceiling_m) == (10000 * FT, 20000 * FT)
    assert (
        Sector.from_geojson(bare, floor_ft=0).floor_m == 0.0
        and Sector.from_geojson(bare, ceiling_ft=0).ceiling_m == 0.0
    )
    cases = [
        ("{not json", "not valid GeoJSON ("),
        (
            json.dumps({"type": "FeatureCollection", "features": []}),
            "a FeatureCollection needs a non-empty 'features' list",
        ),
        (
            json.dumps({"type": "FeatureCollection", "features": {"a": 1}}),
            "a FeatureCollection needs a non-empty 'features' list",
        ),
        (
            json.dumps({"type": "FeatureCollection", "features": [5]}),
            "feature 0: expected a Polygon or MultiPolygon geometry",
        ),
        (
            json.dumps(
                {
                    "type": "FeatureCollection",
                    "features": [
                        fc["features"][0],
                        {"type": "Feature", "geometry": {"type": "LineString", "coordinates": [[0, 0], [1, 1]]}},
                    ],
                }
            ),
            "feature 1: expected a Polygon or MultiPolygon geometry",
        ),
        (json.dumps({"type": "Polygon", "coordinates": [[[0, 0], [1]]]}), "feature 0: invalid polygon ("),
        ("[" * 100000 + "]" * 100000, "not valid GeoJSON (nested too deeply)"),
    ]
    bad = tmp_path / "bad.geojson"
    for text, msg in cases:
        bad.write_text(text)
        with pytest.raises(InputError, match="^" + re.escape(f"{bad}: {msg}")):
            Sector.from_geojson(bad)


def test_grid_state_at_and_time_values():
    grid = resample(samples_from_frame(crossing_routes(seed=1)), 10.0, Filters())
    k = grid.n_steps // 2
    s = grid.state_at(k)
    a, b = grid.offsets[k], grid.offsets[k + 1]
    assert s.n == b - a > 1 and not s.batched and s.active.all()
    assert s.id.tolist() == grid.flight_ids[grid.flight[a:b]].tolist()
    assert s.type.tolist() == grid.types[grid.flight[a:b]].tolist()
    for f in ("lat", "lon", "alt", "gs", "trk", "vs"):
        np.testing.assert_array_equal(getattr(s, f), getattr(grid, f)[a:b])
    t = np.array([0.0, 1.5e9])
    np.testing.assert_array_equal(grid.time_values(t), t)  # seconds stay seconds
    iso = TrajectoryGrid(
        *(
            getattr(grid, f)
            for f in ("times", "offsets", "flight", "flight_ids", "types", "lat", "lon", "alt", "gs", "trk", "vs")
        ),
        time_kind="iso",
    )
    assert [str(v) for v in iso.time_values(t)] == ["1970-01-01 00:00:00+00:00", "2017-07-14 02:40:00+00:00"]


def test_read_trajectories_names_the_file_and_its_line(tmp_path):
    from skysep.traffic.trajectories import read_trajectories

    df = pd.DataFrame(
        {"flight_id": ["A", "A"], "time": [0, 10], "lat": [50, 95], "lon": [4, 4], "alt_ft": [30000, 30000]}
    )
    csv, pq = tmp_path / "t.csv", tmp_path / "t.parquet"
    csv.write_text(df.to_csv(index=False).replace("\nA,10", "\n\nA,10"))  # a blank line: record 2 is on line 4
    df.to_parquet(pq, index=False)
    with pytest.raises(
        InputError, match="^" + re.escape(f"{csv}: row 2 (line 4), column 'lat': 95 is outside [-90, 90]") + "$"
    ):
        read_trajectories(csv)
    with pytest.raises(InputError, match="^" + re.escape(f"{pq}: row 2, column 'lat': 95 is outside [-90, 90]") + "$"):
        read_trajectories(pq)
    good = tmp_path / "good.csv"
    df.assign(lat=[50, 51]).to_csv(good, index=False)
    ok = read_trajectories(good)
    assert ok.flight_ids.tolist() == ["A"] and ok.time.tolist() == [0.0, 10.0] and ok.lat.tolist() == [50.0, 51.0]


def test_windowed_complexity_keeps_the_seed_the_time_kind_and_an_empty_grid():
    import dataclasses

    from skysep.complexity.timeseries import window_grid, windowed_complexity

    grid = resample(samples_from_frame(crossing_routes(seed=1)), 10.0, Filters())
    one = complexity_timeseries(grid)
    every = list(range(0, grid.n_steps, 7))
    by_seed = {sd: communities(grid, one.graph, one.nodes, every, seed=sd) for sd in (0, 1)}
    assert not by_seed[0].equals(by_seed[1])  # Louvain's partitions here depend on the seed
    for sd in (0, 1):
        _, c = windowed_complexity(grid, window_steps=9, community_every=7, seed=sd)
        pd.testing.assert_frame_equal(c, by_seed[sd])
    pd.testing.assert_frame_equal(windowed_complexity(grid, window_steps=9, community_every=7)[1], by_seed[0])
    # ISO times: the windows' tables (communities included) give timestamps as the single run does
    iso = dataclasses.replace(grid, time_kind="iso")
    res, c = windowed_complexity(iso, window_steps=9, community_every=7)
    single = complexity_timeseries(iso)
    pd.testing.assert_frame_equal(res.sector, single.sector)
    pd.testing.assert_frame_equal(c, communities(iso, single.graph, single.nodes, every, seed=0))
    assert str(c["time"].iloc[0]).endswith("+00:00")
    # a grid of no steps: empty tables with their columns (and the empty communities table)
    empty = window_grid(grid, 0, 0)
    res, c = windowed_complexity(empty, community_every=5)
    ref = complexity_timeseries(empty)
    pd.testing.assert_frame_equal(res.sector, ref.sector)
    pd.testing.assert_frame_equal(res.aircraft, ref.aircraft)
    assert res.graph.i.dtype == res.graph.j.dtype == np.int64 and res.graph.w.size == 0
    assert c.empty and list(c.columns) == list(by_seed[0].columns)
    assert windowed_complexity(empty)[1] is None


def _resample_by_hand(df, step, fl_min=None, fl_max=None, max_gap=600.0, box=None):
    # one flight and one grid instant at a time, in plain Python: the bracketing samples, linear
    # lat/alt (and gs/trk/vs when given, track and longitude the short way round), or derived
    # speeds (haversine distance and initial bearing over the segment, climb over its time)
    from skysep.geo import EARTH_RADIUS_M as R

    out = []
    for fid in sorted(set(df.flight_id)):
        f = df[df.flight_id == fid].sort_values("time")
        t = f.time.to_numpy(float)
        k = math.ceil(t[0] / step - 1e-9)
        while k * step <= t[-1] + 1e-9 * step:
            tg = k * step
            a = max([i for i in range(len(t)) if t[i] <= tg + 1e-12] or [0]) if len(t) > 1 else 0
            a = min(a, max(len(t) - 2, 0))
            b = min(a + 1, len(t) - 1)
            dt = t[b] - t[a]
            w = (tg - t[a]) / dt if dt > 0 else 0.0
            ra, rb = f.iloc[a], f.iloc[b]
            lat = math.radians(ra.lat + w * (rb.lat - ra.lat))
            dlon = (rb.lon - ra.lon + 180.0) % 360.0 - 180.0
            lon = math.radians((ra.lon + w * dlon + 180.0) % 360.0 - 180.0)
            alt = (ra.alt_ft + w * (rb.alt_ft - ra.alt_ft)) * 0.3048
            p1, p2, l1, l2 = map(math.radians, (ra.lat, rb.lat, ra.lon, rb.lon))
            if "gs_kt" in f:
                gs = (ra.gs_kt + w * (rb.gs_kt - ra.gs_kt)) * 1852 / 3600
                trk = math.radians((ra.trk_deg + w * ((rb.trk_deg - ra.trk_deg + 180.0) % 360.0 - 180.0)) % 360.0)
                vs = (ra.vs_fpm + w * (rb.vs_fpm - ra.vs_fpm)) * 0.3048 / 60
            elif dt > 0:
                h = math.sin((p2 - p1) / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin((l2 - l1) / 2) ** 2
                gs = 2 * R * math.asin(math.sqrt(h)) / dt
                trk = math.atan2(
                    math.sin(l2 - l1) * math.cos(p2),
                    math.cos(p1) * math.sin(p2) - math.sin(p1) * math.cos(p2) * math.cos(l2 - l1),
                ) % (2 * math.pi)
                vs = (rb.alt_ft - ra.alt_ft) * 0.3048 / dt
            else:
                gs = trk = vs = 0.0
            on_sample = tg in (t[a], t[b])
            ok = max_gap is None or dt <= max_gap or on_sample
            ok &= fl_min is None or alt >= fl_min * 100 * 0.3048 - 1e-6
            ok &= fl_max is None or alt <= fl_max * 100 * 0.3048 + 1e-6
            ok &= box is None or (box[0] < math.degrees(lon) < box[1] and box[2] < math.degrees(lat) < box[3])
            if ok:
                out.append((k, fid, lat, lon, alt, gs, trk, vs))
            k += 1
    return sorted(out, key=lambda r: (r[0], r[1]))


@pytest.mark.parametrize("given_speeds,shift", [(True, 0.0), (False, 0.0), (True, 1_000_020.0)])
def test_resample_matches_a_point_by_point_oracle(given_speeds, shift):
    # shift: the same traffic 11.6 days later (a multiple of every step below), so nothing may
    # assume that the data starts at 0 s
    rows = [  # A: across the antimeridian between 25 and 60 s, then a 940 s gap; B: one instant inside;
        # C: one sample; D: climbing through FL250 (kept above it only); E: track across north
        ("A", 0.0, 50.0, 179.0, 30000, 400, 80, 0),
        ("A", 25.0, 50.1, 179.5, 30000, 410, 85, 0),
        ("A", 60.0, 50.2, -179.8, 30100, 420, 90, 600),
        ("A", 1000.0, 51.0, -170.0, 31000, 430, 95, 0),
        ("B", 5.0, 40.0, 10.0, 33000, 300, 180, 0),
        ("B", 17.0, 39.9, 10.0, 33000, 300, 180, 0),
        ("B", 29.0, 39.7, 10.1, 33000, 310, 170, 0),  # B's keys sit below A's last: the search must stay sorted
        ("C", 30.0, 45.0, 5.0, 35000, 350, 270, 0),
        ("D", 0.0, 46.0, 6.0, 24000, 280, 45, 2000),
        ("D", 40.0, 46.1, 6.1, 26000, 290, 45, 2000),
        ("E", 3.0, 47.0, 7.0, 38000, 450, 350, 0),
        ("E", 33.0, 47.1, 7.0, 38000, 450, 10, -300),
        # F: no grid instant inside its span; G: four samples (the search must find the right segment
        # of a flight between two long ones); H: a segment of 0.5 s around a grid instant
        ("F", 1.0, 44.0, 8.0, 30000, 400, 0, 0),
        ("F", 8.0, 44.1, 8.0, 30000, 400, 0, 0),
        ("G", 0.0, 43.0, 9.0, 32000, 400, 0, 0),
        ("G", 10.0, 43.1, 9.0, 32000, 400, 5, 100),
        ("G", 20.0, 43.3, 9.1, 32500, 410, 10, 200),
        ("G", 30.0, 43.6, 9.3, 33000, 420, 15, 0),
        ("H", 9.8, 42.0, 9.5, 34000, 400, 90, 0),
        ("H", 10.3, 42.0, 9.51, 34100, 401, 91, 50),
        # I: its first sample a hair after a grid instant (within the 1e-9 step tolerance): that instant is
        # its own first point, not one interpolated from the flight before it
        ("I", 20.000000001, 41.0, 9.0, 34000, 400, 0, 0),
        ("I", 40.0, 41.1, 9.0, 34000, 400, 0, 0),
    ]
    df = pd.DataFrame(rows, columns=["flight_id", "time", "lat", "lon", "alt_ft", "gs_kt", "trk_deg", "vs_fpm"])
    df["time"] += shift
    if not given_speeds:
        df = df.drop(columns=["gs_kt", "trk_deg", "vs_fpm"])
    s = samples_from_frame(df)
    import shapely.geometry

    box = (0.0, 20.0, 30.0, 60.0)  # a sector without A (near the antimeridian): the grid then starts after 0 s
    sector = Sector(shapely.geometry.box(box[0], box[2], box[1], box[3]))
    for step, filters, fl, gap, bx in (
        (10.0, Filters(fl_min=None), (None, None), 600.0, None),
        (10.0, Filters(), (250, None), 600.0, None),
        (7.5, Filters(fl_min=None, fl_max=340), (None, 340), 600.0, None),
        (10.0, Filters(fl_min=None), (None, None), None, None),
        (10.0, Filters(fl_min=None), (None, None), 30.0, None),
        (5.0, Filters(fl_min=330, sector=sector), (330, None), 600.0, box),
    ):
        g = resample(s, step, filters, max_gap_s=gap)
        want = _resample_by_hand(df, step, *fl, max_gap=gap, box=bx)
        got_k = np.repeat(np.arange(g.n_steps), np.diff(g.offsets)) + int(round(g.times[0] / step))
        assert list(zip(got_k.tolist(), g.flight_ids[g.flight].tolist())) == [(r[0], r[1]) for r in want], (
            step,
            fl,
            gap,
        )
        for col, idx in (("lat", 2), ("lon", 3), ("alt", 4), ("gs", 5), ("trk", 6), ("vs", 7)):
            np.testing.assert_allclose(getattr(g, col), [r[idx] for r in want], rtol=1e-9, atol=1e-9, err_msg=col)
        # the grid: every step from the first kept instant to the last, empty ones included
        ks = [r[0] for r in want]
        np.testing.assert_allclose(g.times, np.arange(min(ks), max(ks) + 1) * step)
        assert g.offsets[0] == 0 and g.offsets[-1] == len(want) and g.time_kind == "seconds"
    k0 = round(shift / 10.0)
    assert k0 + 100 in [r[0] for r in _resample_by_hand(df, 10.0)]  # A's last sample, alone after its gap, is kept
    assert min(r[0] for r in _resample_by_hand(df, 5.0, 330, None, box=box)) > 2 * k0
    if shift:
        return
    # the defaults: a 10 s step and no point inside a gap of more than 600 s
    gap = samples_from_frame(
        pd.DataFrame(
            {
                "flight_id": ["P", "P"],
                "time": [0.0, 600.5],
                "lat": [1.0, 1.0],
                "lon": [1.0, 2.0],
                "alt_ft": [30000, 30000],
            }
        )
    )
    assert resample(gap, filters=Filters(fl_min=None)).times.tolist() == [0.0]  # only the sample at 0 s
    assert resample(gap, 10.0, Filters(fl_min=None), max_gap_s=601.0).times.size == 61
    assert resample(s).times.tolist() == resample(s, 10.0).times.tolist() != resample(s, 11.0).times.tolist()
    none = resample(s, 10.0, Filters(fl_min=450))
    assert none.n_steps == 0 and none.lat.size == 0 and none.offsets.tolist() == [0] and none.flight_ids.size == 9
    assert none.flight.size == 0 and none.flight.dtype == none.offsets.dtype == np.int64
    assert none.types.tolist() == s.types.tolist() and none.time_kind == "seconds"
    assert all(getattr(none, k).size == 0 for k in ("lon", "alt", "gs", "trk", "vs"))
    iso = samples_from_frame(df.assign(time=pd.to_datetime(df.time, unit="s", utc=True)))
    assert iso.time_kind == "iso" and resample(iso, 10.0, Filters(fl_min=450)).time_kind == "iso"  # an empty grid too
    with pytest.raises(InputError, match=r"^--step-s must be > 0, got 0$"):
        resample(s, 0.0)
    msg = (
        "the trajectories: 40,000,001 resampled points over 40,000,001 steps of 1e-06 s (0 .. 40 s) exceed the limits "
        "(20,000,000 points, 5,000,000 steps); use a coarser --step-s, or a file with a shorter period or fewer flights"
    )
    with pytest.raises(InputError, match="^" + re.escape(msg) + "$"):
        resample(samples_from_frame(df[df.flight_id == "D"]), 1e-6)
    msg = msg.replace(
        "40,000,001 resampled points over 40,000,001 steps of 1e-06 s",
        "6 resampled points over 10,000,001 steps of 1e-06 s",
    )
    msg = msg.replace("(0 .. 40 s)", "(0 .. 10 s)")
    far = pd.DataFrame(
        {"flight_id": ["P", "Q"], "time": [0.0, 10.0], "lat": [1.0, 1.0], "lon": [1.0, 2.0], "alt_ft": [30000, 30000]}
    )
    with pytest.raises(InputError, match="^" + re.escape(msg.replace("6 resampled", "2 resampled")) + "$"):
        resample(samples_from_frame(far), 1e-6)  # few points, too many steps between them
    edge = far.assign(time=[0.0, 4_999_999.0])  # exactly MAX_STEPS steps: allowed
    assert resample(samples_from_frame(edge), 1.0, Filters(fl_min=None)).n_steps == 5_000_000


def test_samples_from_frame_by_hand():
    df = pd.DataFrame(
        {
            "flight_id": ["B", "A", "B", "A"],
            "time": [20.0, 10.0, 0.0, 0.0],
            "lat": [1.0, 2.0, 3.0, 4.0],
            "lon": [5.0, 6.0, 7.0, 8.0],
            "alt_ft": [1000.0, 2000.0, 3000.0, 4000.0],
            "gs_kt": [100.0, 200.0, 300.0, 400.0],
            "trk_deg": [10.0, 20.0, 30.0, 40.0],
            "vs_fpm": [60.0, 120.0, 180.0, 240.0],
            "type": ["B738 ", "A320", "X", "Y"],
        }
    )
    s = samples_from_frame(df)
    assert (
        s.flight_ids.tolist() == ["A", "B"] and s.flight.tolist() == [0, 0, 1, 1] and s.time.tolist() == [0, 10, 0, 20]
    )
    assert s.lat.tolist() == [4.0, 2.0, 3.0, 1.0] and s.lon.tolist() == [8.0, 6.0, 7.0, 5.0]
    np.testing.assert_allclose(s.alt, np.array([4000, 2000, 3000, 1000]) * FT, rtol=1e-15)
    np.testing.assert_allclose(s.gs, np.array([400, 200, 300, 100]) * 1852 / 3600, rtol=1e-15)
    np.testing.assert_allclose(s.trk, [40, 20, 30, 10], rtol=1e-15)
    np.testing.assert_allclose(s.vs, np.array([240, 120, 180, 60]) * 0.3048 / 60, rtol=1e-15)
    assert s.types.tolist() == ["A320", "B738"] and s.time_kind == "seconds"  # each flight's first row's type, stripped
    bare = samples_from_frame(df.drop(columns=["gs_kt", "trk_deg", "vs_fpm", "type"]))
    assert bare.gs is None and bare.trk is None and bare.vs is None and bare.types.tolist() == ["", ""]
    iso = samples_from_frame(
        df.assign(time=["2024-01-01T00:00:20Z", "2024-01-01T00:00:10Z", "2024-01-01T00:00:00Z", "2024-01-01T00:00:00Z"])
    )
    assert iso.time_kind == "iso" and iso.time.tolist() == [1704067200.0, 1704067210.0, 1704067200.0, 1704067220.0]
    for col, v, msg in (
        ("lat", 90.5, "90.5 is outside [-90, 90]"),
        ("lon", -180.5, "-180.5 is outside [-180, 180]"),
        ("gs_kt", -1.0, "-1 is outside [0, inf]"),
    ):
        bad = df.copy()
        bad.loc[2, col] = v
        with pytest.raises(InputError, match="^" + re.escape(f"src: row 3, column '{col}': {msg}") + "$"):
            samples_from_frame(bad, "src")
    edge = df.assign(lat=[90.0, -90.0, 0.0, 0.0], lon=[180.0, -180.0, 0.0, 0.0], gs_kt=[0.0, 1e5, 1.0, 1.0])
    assert samples_from_frame(edge).lat.tolist() == [0.0, -90.0, 0.0, 90.0]  # limits are inclusive
    dup = pd.concat([df, df.iloc[[1]]], ignore_index=True)
    with pytest.raises(InputError, match=r"^src: rows 2 and 5: flight 'A' has two samples at time 10$"):
        samples_from_frame(dup, "src")
    dup = pd.concat([df, df.iloc[[0]]], ignore_index=True)  # in the second flight (B) this time
    with pytest.raises(InputError, match=r"^src: rows 1 and 5: flight 'B' has two samples at time 20$"):
        samples_from_frame(dup, "src")
    # user columns named "index" and "level_0", and a frame whose index is not 0..n-1: read as any other
    odd = df.assign(index=[9, 8, 7, 6], level_0=0).set_axis([40, 30, 20, 10])  # (the names reset_index gives)
    assert samples_from_frame(odd).lat.tolist() == s.lat.tolist()
    with pytest.raises(InputError, match=r"^src: row 3, column 'lat': 90.5 is outside \[-90, 90\]$"):
        samples_from_frame(odd.assign(lat=[1.0, 2.0, 90.5, 4.0]), "src")
    with pytest.raises(InputError, match=r"^src: the table has no rows$"):
        samples_from_frame(df.iloc[:0], "src")
    with pytest.raises(InputError, match=r"^src: row 2, column 'flight_id': empty flight_id$"):
        samples_from_frame(df.assign(flight_id=["B", "  ", "B", "A"]), "src")
    with pytest.raises(
        InputError,
        match=r"^src: missing column\(s\) 'time', 'lon'; required: flight_id, time, lat, lon, "
        r"alt_ft \(optional: gs_kt, trk_deg, vs_fpm, type\)$",
    ):
        samples_from_frame(df.drop(columns=["time", "lon"]), "src")


def test_the_partition_is_networkx_louvain_on_planted_communities():
    """igraph's compiled Louvain against networkx's (an independent implementation) on 8 planted
    groups of 5-12 nodes, dense and heavy inside, sparse and light between, nodes labelled in a
    shuffled order: the same communities, each node's label consistent with its group."""
    import networkx as nx

    from skysep.complexity.communities import partition

    rng = np.random.default_rng(4)
    sizes = rng.integers(5, 13, 8)
    group = np.repeat(np.arange(8), sizes)
    label_of = rng.permutation(group.size) * 3 + 7  # sparse, shuffled node labels
    edges = []
    for a in range(group.size):
        for b in range(a + 1, group.size):
            inside = group[a] == group[b]
            if rng.random() < (0.8 if inside else 0.02):
                edges.append((label_of[a], label_of[b], rng.uniform(0.5, 1.0) if inside else rng.uniform(0.01, 0.1)))
    i, j, w = (np.array(x) for x in zip(*edges))
    nodes, member = partition(i, j, w, seed=3)
    assert np.array_equal(nodes, np.unique(label_of))
    got = {frozenset(nodes[member == c].tolist()) for c in np.unique(member)}
    G = nx.Graph()
    G.add_weighted_edges_from(zip(i.tolist(), j.tolist(), w.tolist()))
    want = {frozenset(c) for c in nx.community.louvain_communities(G, weight="weight", seed=3)}
    planted = {frozenset(label_of[group == k].tolist()) for k in range(8)}
    assert got == want == planted
    # labels spread far apart (sorted, not masked): the same partition of the same nodes
    far, far_member = partition(i * 1000, j * 1000, w, seed=3)
    assert np.array_equal(far, nodes * 1000) and np.array_equal(far_member, member)


def _hotspots_all_pairs(df, min_overlap):
    """The hotspot rule by all pairs of (hotspot, community) per step: a test-only reference."""
    live, rec, nxt = {}, {}, 0
    for t in list(dict.fromkeys(df["time"].tolist())):
        now = df[df["time"] == t].reset_index(drop=True)
        sets = [frozenset(m.split()) for m in now["members"]]
        pairs = sorted(
            ((len(s & p) / len(s | p), h, k) for k, s in enumerate(sets) for h, p in live.items()), reverse=True
        )
        th, tk, assign = set(), set(), {}
        for j, h, k in pairs:
            if j >= min_overlap and h not in th and k not in tk:
                assign[k], _, _ = h, th.add(h), tk.add(k)
        new = {}
        for k, s in enumerate(sets):
            h = assign.get(k)
            if h is None:
                h, nxt = nxt, nxt + 1
                rec[h] = [h, t, t, 0, None, -1.0, 0, None]
            r = rec[h]
            r[2], r[3], r[6] = t, r[3] + 1, max(r[6], int(now["size"][k]))
            if now["internal_weight"][k] > r[5]:
                r[4], r[5], r[7] = t, float(now["internal_weight"][k]), now["members"][k]
            new[h] = s
        live = new
    return sorted(tuple(r) for r in rec.values())


@pytest.mark.parametrize("min_overlap", [0.0, 0.2, 0.5, 1.0])
def test_hotspot_tracking_through_shared_members_is_the_all_pairs_rule(min_overlap):
    from skysep.complexity.communities import track_communities

    rng = np.random.default_rng(int(min_overlap * 10))
    for _ in range(20):
        rows = []
        for t in range(int(rng.integers(1, 7))):
            for _ in range(int(rng.integers(0, 5))):  # members may repeat across a step's communities
                m = sorted(rng.choice(list("ABCDEFGHIJ"), int(rng.integers(2, 6)), replace=False))
                rows.append((t * 10, " ".join(m), len(m), float(rng.choice([0.1, 0.2, 0.5, 1.0]))))
        df = pd.DataFrame(rows, columns=["time", "members", "size", "internal_weight"])
        got = track_communities(df, min_overlap=min_overlap)
        assert sorted(tuple(r) for r in got.itertuples(index=False, name=None)) == _hotspots_all_pairs(df, min_overlap)


@pytest.mark.parametrize("lat_deg, lon_deg", [(0.0, 179.8), (-60.0, -179.9), (88.9, 30.0), (47.0, 8.0)])
def test_the_sweep_graph_is_the_brute_graph_across_the_antimeridian_and_near_the_pole(lat_deg, lon_deg):
    """Dense random traffic (3 steps of 400 aircraft in a 200 NM box, 500 ft levels): the compiled
    sweep finds exactly the brute build's edges, where the longitude window wraps across +-180 and
    where an arc of 30 NM spans every longitude (89 N)."""
    rng = np.random.default_rng(int(abs(lat_deg) + abs(lon_deg)))
    steps, n = 3, 400
    east, north = rng.uniform(-100, 100, (2, steps * n)) * NM
    lat = math.radians(lat_deg) + north / 6371008.8
    lon = math.radians(lon_deg) + east / (6371008.8 * math.cos(math.radians(lat_deg)))
    lon = np.mod(lon + math.pi, 2 * math.pi) - math.pi
    grid = TrajectoryGrid(
        np.arange(steps) * 10.0,
        np.arange(steps + 1) * n,
        np.tile(np.arange(n), steps),
        np.array([f"F{k}" for k in range(n)]),
        np.array(["A320"] * n),
        np.clip(lat, -math.pi / 2, math.pi / 2),
        lon,
        rng.choice(np.arange(25, 41) * 500.0 * FT, steps * n),
        np.full(steps * n, 230.0),
        np.zeros(steps * n),
        np.zeros(steps * n),
    )
    sparse, brute = build_graph(grid), build_graph(grid, method="brute")
    assert sparse.w.size > 1000 and sparse == brute
    crossing = np.abs(grid.lon[sparse.i] - grid.lon[sparse.j]) > math.pi
    assert crossing.any() == (abs(lon_deg) > 179)  # edges across the antimeridian were found


@pytest.mark.parametrize("step_s, window", [(10.0, 37), (7.0, 100), (30.0, 1)])
def test_windows_resample_from_their_own_samples_exactly_as_the_whole_period(step_s, window):
    """A long period cut into windows of instants: each window resampled from only the samples it
    needs (:func:`window_samples`) gives, step for step, the whole-period grid's points -- gaps, the
    FL filter, derived speeds and tracks included -- and windows outside the traffic are empty."""
    from skysep.traffic.trajectories import instant_span, window_samples

    df = crossing_routes(duration_s=1800, sample_s=13.0, radius_nm=60, flights_per_hour=300, seed=8)
    df = df[
        ~((df.flight_id == df.flight_id.iloc[0]) & (df.time > df.time.min() + 300) & (df.time < df.time.min() + 1200))
    ]
    s = samples_from_frame(df.drop(columns=[c for c in ("gs_kt", "trk_deg", "vs_fpm") if c in df]))
    filters = Filters(fl_min=300.0)
    whole = resample(s, step_s, filters, max_gap_s=600.0)
    k_first, k_end = instant_span(s, step_s)
    k_whole0 = int(round(whole.times[0] / step_s))
    seen = 0
    for k_lo in range(k_first - 3, k_end + 3, window):
        span = (k_lo, k_lo + window)
        part = resample(window_samples(s, step_s, span), step_s, filters, 600.0, span=span)
        assert np.array_equal(part.times, np.arange(*span) * step_s) and part.offsets.size == window + 1
        for q in range(window):
            k = k_lo + q - k_whole0
            a, b = part.offsets[q], part.offsets[q + 1]
            if not 0 <= k < whole.n_steps:
                assert a == b
                continue
            wa, wb = whole.offsets[k], whole.offsets[k + 1]
            assert np.array_equal(part.flight[a:b], whole.flight[wa:wb])
            for name in ("lat", "lon", "alt", "gs", "trk", "vs"):
                assert np.array_equal(getattr(part, name)[a:b], getattr(whole, name)[wa:wb]), name
            seen += b - a
    assert seen == whole.lat.size > 1000


@pytest.mark.parametrize("window, every", [(25, 7), (1000, 3), (1, 0)])
def test_the_streamed_analysis_is_the_whole_period_one(window, every):
    """``stream_complexity`` (windows resampled one at a time from their own samples, the aircraft
    table handed out window by window) against resampling the whole period and analysing it at once:
    the same sector table (first to last instant with traffic), aircraft rows and communities."""
    from skysep.complexity.timeseries import stream_complexity, windowed_complexity
    from skysep.traffic.trajectories import instant_span

    df = crossing_routes(duration_s=1500, sample_s=20.0, radius_nm=50, flights_per_hour=240, seed=21)
    df = df[~((df.time < 300) & (df.alt_ft >= 33000))]  # nobody above FL330 in the first 5 minutes
    s = samples_from_frame(df)
    filters = Filters(fl_min=330.0)  # trims the period's start: the sector table must start at traffic
    grid = resample(s, 10.0, filters, 600.0)
    assert int(round(grid.times[0] / 10.0)) > instant_span(s, 10.0)[0]
    k_shift = int(round(grid.times[0] / 10.0)) - instant_span(s, 10.0)[0]
    # the stream counts community instants from the period's first instant; the whole run from its grid's
    th = GraphThresholds()
    whole, comm = windowed_complexity(grid, th, window_steps=10_000, community_every=every or 0)
    parts = []
    got = stream_complexity(s, 10.0, filters, 600.0, th, window, every, on_aircraft=parts.append)
    pd.testing.assert_frame_equal(got.sector, whole.sector)
    pd.testing.assert_frame_equal(pd.concat(parts, ignore_index=True), whole.aircraft)
    assert (got.n_nodes, got.n_edges) == (grid.lat.size, whole.graph.w.size)
    if not every:
        assert got.communities is None
        return
    steps = [k for k in range(grid.n_steps) if (k + k_shift) % every == 0]
    want = communities(grid, whole.graph, whole.nodes, steps)
    pd.testing.assert_frame_equal(got.communities.reset_index(drop=True), want)
    assert len(want) > 5


def test_a_period_beyond_one_grid_streams_and_only_unbounded_work_is_refused(monkeypatch):
    """A grid of more points than one resampling may make (the limit made 3,000 here) is refused at
    once, and streamed in windows under it; a period beyond the streamed limit is refused before
    any window runs, naming the limits and --step-s."""
    import skysep.traffic.trajectories as tr
    from skysep.complexity.timeseries import stream_complexity

    monkeypatch.setattr(tr, "MAX_GRID_POINTS", 3_000)
    s = samples_from_frame(crossing_routes(duration_s=1800, radius_nm=40, flights_per_hour=200, seed=4))
    with pytest.raises(InputError, match=r"exceed the limits \(3,000 points"):
        resample(s, 10.0, Filters())
    got = stream_complexity(s, 10.0, Filters(), window_steps=20)
    assert got.n_nodes > 3_000 and len(got.sector) > 150
    monkeypatch.setattr(tr, "MAX_PERIOD_POINTS", got.n_nodes // 2)
    ran = []
    with pytest.raises(InputError, match=r"exceed the limits .* steps\); use a coarser --step-s"):
        stream_complexity(s, 10.0, Filters(), window_steps=20, on_aircraft=ran.append)
    assert not ran


def test_the_local_engine_overlaps_windows_on_threads_and_keeps_their_order(monkeypatch):
    """Several windows: the local engine runs them on two threads (their work overlaps where it
    releases the GIL), hands the aircraft tables on in time order, and gives the one-thread run's
    tables and communities exactly (igraph's process-wide generator is taken under a lock)."""
    import threading

    import skysep.complexity.timeseries as ts

    s = samples_from_frame(crossing_routes(duration_s=1800, radius_nm=40, flights_per_hour=240, seed=6))
    runs, threads = {}, set()
    real = ts._stream_window

    def spy(*args):
        threads.add(threading.get_ident())
        return real(*args)

    monkeypatch.setattr(ts, "_stream_window", spy)
    for n in (1, 2):
        monkeypatch.setattr(ts, "WINDOW_THREADS", n)
        parts = []
        threads.clear()
        got = ts.stream_complexity(s, 10.0, Filters(), window_steps=15, community_every=3, on_aircraft=parts.append)
        runs[n] = (got, pd.concat(parts, ignore_index=True), len(threads))
    import os

    assert runs[1][2] == 1 and runs[2][2] == min(2, os.cpu_count() or 1)
    pd.testing.assert_frame_equal(runs[1][0].sector, runs[2][0].sector)
    pd.testing.assert_frame_equal(runs[1][0].communities, runs[2][0].communities)
    pd.testing.assert_frame_equal(runs[1][1], runs[2][1])
    assert runs[2][1]["time"].is_monotonic_increasing and len(runs[2][0].communities) > 20


def test_the_compiled_weights_and_distances_are_the_formulas():
    """``pair_weights`` (one compiled ramp) against the ramp written here in numpy, on random
    distances and on every threshold +-0.5 um (snapped onto it), +-2 um (not snapped), NaN-free; the
    graph's edge distances against ``geo.distance`` (numpy's haversine) to 1e-12 relative."""
    from skysep import geo
    from skysep.complexity.graph import pair_weights

    th = GraphThresholds()
    rng = np.random.default_rng(5)
    edges = [th.h_m, th.thresh_h_m, th.v_m, th.thresh_v_m]
    dh = np.r_[rng.uniform(0, 70_000, 2000), [e + o for e in edges for o in (-2e-6, -5e-7, 0.0, 5e-7, 2e-6)]]
    dv = np.r_[rng.uniform(-1500, 1500, 2000), [e + o for e in edges for o in (-2e-6, -5e-7, 0.0, 5e-7, 2e-6)]]

    def oracle(d, full, zero):
        d = np.where(np.abs(d - full) <= 1e-6, full, d)
        d = np.where(np.abs(d - zero) <= 1e-6, zero, d)
        return np.clip((zero - d) / (zero - full), 0.0, 1.0)

    wh, wv, w = pair_weights(dh, dv, th)
    np.testing.assert_array_equal(wh, oracle(dh, th.h_m, th.thresh_h_m))
    np.testing.assert_array_equal(wv, oracle(np.abs(dv), th.v_m, th.thresh_v_m))
    np.testing.assert_array_equal(w, np.where((wh > 0) & (wv > 0), 0.5 * (wh + wv), 0.0))
    assert (wh[-20:-15] == [1.0, 1.0, 1.0, 1.0, wh[-16]]).all() and wh[-16] < 1.0  # H: -2 um .. +0.5 um on it
    g = synthetic_grid(30.0, seed=4)
    gr = build_graph(g)
    ref = geo.distance(g.lat[gr.i], g.lon[gr.i], g.lat[gr.j], g.lon[gr.j])
    np.testing.assert_allclose(gr.dh, ref, rtol=1e-12, atol=1e-9)
    assert gr.w.size > 100
