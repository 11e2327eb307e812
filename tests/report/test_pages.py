"""The pages as a controller, a reviewer and an analyst read them (issue 31): the basemap decoded
as TopoJSON says, the replay's radar data (R/2 zones, nearest-aircraft timeline, levels), the GIF
export, the complexity page's map of the busiest step, plain names and units on every page, and
the landing page's benchmark card -- which must be the card of the code that ships it."""

from __future__ import annotations

import gzip
import json
import math
from importlib import resources

import numpy as np
import pandas as pd
import pytest


def _topology():
    raw = resources.files("skysep.report").joinpath("data/countries-10m.json.gz").read_bytes()
    return json.loads(gzip.decompress(raw))


def _decode_arc(topo, k):
    """TopoJSON's rule by hand, one point at a time: running sums of the deltas, then scale and translate."""
    (sx, sy), (tx, ty) = topo["transform"]["scale"], topo["transform"]["translate"]
    x = y = 0
    pts = []
    for dx, dy in topo["arcs"][k]:
        x, y = x + dx, y + dy
        pts.append((x * sx + tx, y * sy + ty))
    return pts


def test_basemap_arcs_decode_as_topojson_says():
    from skysep.report.basemap import _arcs

    topo = _topology()
    lon, lat, bounds, coast = _arcs()
    for k in (0, 1, 2, 17, 999, len(topo["arcs"]) - 1):
        ref = np.array(_decode_arc(topo, k))
        got = np.column_stack([lon[bounds[k] : bounds[k + 1]], lat[bounds[k] : bounds[k + 1]]])
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9)
    assert coast.sum() == len(topo["coast"]) and 0 < coast.sum() < coast.size


@pytest.mark.parametrize(
    "box, kind, near",
    [
        ((41.30, 41.50, 2.05, 2.35), "coast", (41.38, 2.19)),  # Barcelona's shore
        ((47.40, 47.80, 7.40, 7.80), "border", (47.59, 7.59)),  # Basel: France, Germany, Switzerland
    ],
)
def test_basemap_lines_are_where_the_map_has_them(box, kind, near):
    from skysep.report.basemap import lines

    got = lines(*box)
    assert got[kind], got
    pts = np.array([p for line in got[kind] for p in line])
    d_km = np.hypot((pts[:, 1] - near[0]) * 111.2, (pts[:, 0] - near[1]) * 111.2 * math.cos(math.radians(near[0])))
    assert d_km.min() < 3.0  # 1:10m data, 0.002-0.004 degree quantisation
    grown = (box[1] - box[0]) * 0.1, (box[3] - box[2]) * 0.1
    inner = pts[1:-1]
    assert (inner[:, 1] > box[0] - 3 * grown[0]).all() and (inner[:, 1] < box[1] + 3 * grown[0]).all()
    assert lines(0.0, 0.1, -30.0, -29.9) == {"coast": [], "border": [], "source": got["source"]}  # mid-Atlantic


@pytest.fixture(scope="module")
def uav_run(tmp_path_factory):
    from skysep.jobs.evaluate import evaluate
    from skysep.jobs.generate import generate_set

    base = tmp_path_factory.mktemp("pages")
    generate_set("uav", base / "u", count=8, agents=3, seed=11)
    evaluate(["none", "mvp", "dgn-uav"], base / "u", base / "ev")
    return base / "ev"


def _page_data(path):
    page = path.read_text(encoding="utf-8")
    return json.loads(page.split('type="application/json">')[1].split("</script>")[0].replace("<\\/", "</"))


def _haversine_nm(lat1, lon1, lat2, lon2):
    p1, p2 = math.radians(lat1), math.radians(lat2)
    a = math.sin((p2 - p1) / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(math.radians(lon2 - lon1) / 2) ** 2
    return 2 * 6371008.8 * math.asin(math.sqrt(a)) / 1852.0


def test_replay_records_the_nearest_aircraft_within_the_vertical_minimum(uav_run):
    from skysep.jobs.evaluate import replay_from_run

    d = _page_data(replay_from_run(uav_run, 1, "none"))
    assert d["env"] == "uav_compound" and d["map"]["source"].startswith("Natural Earth")
    na, h_ft = d["n_agents"], d["hpz_ft"]
    for f in d["frames"]:
        assert len(f["alt_ft"]) == len(f["lat"]) and len(f["vs_fpm"]) == len(f["lat"])
        for i in range(na):
            cand = [
                (_haversine_nm(f["lat"][i], f["lon"][i], f["lat"][j], f["lon"][j]), j)
                for j in range(len(f["lat"]))
                if j != i and abs(f["alt_ft"][j] - f["alt_ft"][i]) < h_ft
            ]
            if not cand:
                assert f["closest"][i] is None
                continue
            dist = min(cand)[0]
            tied = {j for d_nm, j in cand if d_nm < dist + 2e-4}  # equidistant within the page's 1e-6 deg rounding
            assert f["closest"][i][0] in tied and f["closest"][i][1] == pytest.approx(dist, abs=2e-4)
    # the page draws R/2 zones and says so: two circles touch exactly at the minimum
    page = (uav_run / next(p.name for p in uav_run.glob("replay-*.html"))).read_text(encoding="utf-8")
    assert "D.rpz_nm / 2 * s" in page and "radius R/2" in page


def test_replay_gif_has_a_frame_per_step_and_moves(uav_run, tmp_path):
    from PIL import Image

    from skysep.jobs.evaluate import replay_from_run

    replay_from_run(uav_run, 2, "mvp", tmp_path / "r.html", tmp_path / "r.gif")
    d = _page_data(tmp_path / "r.html")
    im = Image.open(tmp_path / "r.gif")
    assert im.format == "GIF" and im.size == (640, 640)
    assert im.n_frames == (len(d["frames"]) - 1) * 4 + 1
    first = np.asarray(im.convert("RGB"))
    im.seek(im.n_frames - 1)
    last = np.asarray(im.convert("RGB"))
    assert (first != last).any(axis=2).sum() > 200  # the aircraft moved


def test_replay_cli_refuses_a_gif_name_that_is_not_a_gif(uav_run, tmp_path):
    from click.testing import CliRunner

    from skysep.cli import main

    r = CliRunner().invoke(main, ["replay", str(uav_run), "--episode", "1", "--gif", str(tmp_path / "x.png")])
    assert r.exit_code == 2 and "expected a .gif" in r.output


def test_evaluation_page_speaks_plain_names_and_units(uav_run):
    page = (uav_run / "index.html").read_text(encoding="utf-8")
    for code in ("solved_pct", "los_per_episode", "nmac_per_episode", "los_s_per_episode", "solved_in_"):
        assert f"<th>{code}" not in page, code
    assert "Solved (%) [95 % CI]" in page and "LoS per episode [95 % CI]" in page
    assert "Solved in 2-5 decisions (%)" in page and ">nan<" not in page.lower() and ">NaN<" not in page
    assert "figures 7-14" not in page and "(report fig. 7)" in page
    assert "<th>Policies</th><td>none, mvp, dgn-uav</td>" in page  # the configuration as a table
    assert "stage 1 of 2" in page or "dgn-uav" in page


def test_the_stages_of_a_curriculum_are_labelled_with_their_agents():
    from skysep.jobs.evaluate import _stage_label

    assert _stage_label({"env": {"config": {"agents": 4}}}, 1, 2) == "stage 2 of 2, 4 agents"
    assert _stage_label({"env": None}, 0, 2) == "stage 1 of 2"
    assert _stage_label({"env": {"config": {"agents": 3}}}, 0, 1) == "3 agents"


def test_plain_names():
    from skysep.report.labels import plain

    assert plain("solved_in_>10_pct") == "Solved in more than 10 decisions (%)"
    assert plain("solved_in_6-10_pct") == "Solved in 6-10 decisions (%)"
    assert plain("los_per_episode") == "LoS per episode"
    assert plain("min_dist_nm") == "Min dist (NM)"
    assert plain("nmac_rate_pct") == "NMAC rate (%)"


def test_complexity_page_maps_the_busiest_step_with_the_analysis_graph(tmp_path):
    from skysep.complexity.graph import GraphThresholds, build_graph
    from skysep.complexity.timeseries import step_snapshot
    from skysep.jobs.complexity import ComplexityConfig, run_complexity
    from skysep.jobs.sources import load_samples
    from skysep.traffic.trajectories import Filters, resample

    cfg = ComplexityConfig(source="synthetic", out=str(tmp_path / "cx"), seed=3, communities_every_s=120)
    res = run_complexity(cfg)
    out = tmp_path / "cx"
    page = (out / "index.html").read_text(encoding="utf-8")
    assert (out / "map.png").is_file() and 'src="map.png"' in page
    assert "<th>Edge density</th>" in page and "<th>Nearest-neighbour degree</th>" in page
    assert "min from the start" in page and "<th>Time of the maximum</th>" in page
    assert "<th>edge_density" not in page and "<th>nnd" not in page and "<th>time_of_max" not in page
    assert "Correlation with occupancy" in page and "rolling mean" not in page  # the window is in the figures
    # the map's step: the analysis' own grid and graph at that instant, edge for edge
    samples = load_samples(cfg.source, cfg.seed)
    k = int(round(float(res["summary"].loc["edge_density", "time_of_max"]) / cfg.step_s))
    th = GraphThresholds()
    snap = step_snapshot(samples, cfg.step_s, k, Filters(cfg.fl_min, cfg.fl_max), cfg.max_gap_s, th, cfg.seed)
    grid = resample(samples, cfg.step_s, Filters(cfg.fl_min, cfg.fl_max), cfg.max_gap_s)
    g = build_graph(grid, th)
    step = int(np.flatnonzero(np.isclose(grid.times, k * cfg.step_s))[0])
    lo, hi = grid.offsets[step], grid.offsets[step + 1]
    on = g.edge_step == step
    np.testing.assert_array_equal(snap["i"], g.i[on] - lo)
    np.testing.assert_array_equal(snap["j"], g.j[on] - lo)
    np.testing.assert_allclose(snap["w"], g.w[on], rtol=0, atol=0)
    np.testing.assert_allclose(snap["lat"], np.degrees(grid.lat[lo:hi]))
    sector = pd.read_csv(out / "sector.csv")
    assert len(snap["i"]) == int(sector["n_edges"].iloc[step])
    comm = np.asarray(snap["community"])
    has_edge = np.zeros(hi - lo, bool)
    has_edge[snap["i"]] = has_edge[snap["j"]] = True
    assert ((comm >= 0) == has_edge).all()


def test_the_shipped_card_is_the_card_of_this_code():
    """The landing page shows the card shipped beside the policies; it must have been measured on
    today's suite (families, seeds, methods, size), so a change to the suite fails here until the
    card is re-measured."""
    from skysep.jobs.benchmark import suite_config
    from skysep.jobs.demo import shipped_card

    card, meta = shipped_card()
    assert card is not None, "policies/card.csv is missing"
    assert meta["config"] == json.loads(json.dumps(suite_config("default", "default")))
    fams = [f["name"] for f in meta["config"]["families"]]
    assert list(dict.fromkeys(card["family"])) == fams
    for fam in meta["config"]["families"]:
        got = card[card["family"] == fam["name"]]["policy"].tolist()
        assert got == meta["config"]["policies"][fam["kind"]], fam["name"]
    assert (card["episodes"] == meta["config"]["scenarios_per_family"]).all()


def test_landing_page_shows_the_card_and_every_fresh_set(tmp_path):
    from skysep.jobs.demo import shipped_card
    from skysep.report.landing import write_landing

    summ = pd.DataFrame({"policy": ["none", "dgn-uav-sides"], "episodes": [10, 10], "solved_pct": [0.0, 80.5]})
    summ = summ.assign(solved_pct_ci95_lo=[0.0, 49.2], solved_pct_ci95_hi=[27.8, 94.3], los_per_episode=[2.0, 0.1])
    sections = [("uav3", "UAV, 3 agents", {"summary": summ, "replays": ["replay-a.html"]})]
    comp = {"n_flights": 1000, "n_steps": 361, "n_edges": 19770}
    det = {"n_aircraft": 5000, "n_conflicts": 10556, "pruned_ms": 70.1, "brute_ms": 5400.0, "paths_identical": True}
    card, meta = shipped_card()
    page = write_landing(tmp_path, sections, {"uav3": {"count": 10}}, comp, det, 42.0, card, meta).read_text()
    assert (tmp_path / "card.png").is_file() and "The benchmark card of the shipped policies" in page
    assert "3 UAVs, intruders on one side" in page and "dgn-uav-sides" in page and meta["commit"] in page
    assert "10,556 conflicts" in " ".join(page.split()) and "19,770" in page and "80.5 [49.2, 94.3]" in page
    assert 'href="uav3/replay-a.html"' in page and "LoS per episode" in page
