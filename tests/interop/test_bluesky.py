"""The plugin in a real BlueSky 1.1.1 (``bluesky-simulator``), in its own environment (it needs
numpy < 2.4): ``SKYSEP_BLUESKY_PYTHON`` names that environment's Python (with skysep installed;
``.ci/run`` builds ``.venv-bluesky`` and sets ``SKYSEP_REQUIRE_BLUESKY=1``, so CI fails instead of
skipping when it is missing). Each test runs BlueSky headless in a subprocess and reads back what
BlueSky itself holds: its method registries, its conflict database, its traffic arrays."""

from __future__ import annotations

import json
import os
import subprocess
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from skysep.interop.bluesky import install_plugin

PY = os.environ.get("SKYSEP_BLUESKY_PYTHON", "")
if not PY and os.environ.get("SKYSEP_REQUIRE_BLUESKY") == "1":
    raise RuntimeError("SKYSEP_REQUIRE_BLUESKY=1 but SKYSEP_BLUESKY_PYTHON is not set")
pytestmark = pytest.mark.skipif(
    not PY, reason="no BlueSky environment: set SKYSEP_BLUESKY_PYTHON (CI builds .venv-bluesky, see .ci/run)"
)

PRELUDE = """
import json, os, sys
import numpy as np
work = sys.argv[1]
os.chdir(work)
import bluesky as bs
bs.init(mode="sim", detached=True, workdir=work)
from bluesky.traffic.asas import ConflictDetection, ConflictResolution
def run(*cmds, steps=1):
    for c in cmds:
        bs.stack.stack(c)
    if steps == 0:  # the commands now, the traffic where it is
        bs.stack.process()
    for _ in range(steps):
        bs.sim.step()
def out(**kw):
    print("RESULT " + json.dumps(kw), flush=True)
"""


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    """One BlueSky working folder with the plugin installed (its navigation cache built once)."""
    work = tmp_path_factory.mktemp("bluesky-work")
    install_plugin(work)
    return work


def bluesky(script: str, work: Path, env: dict | None = None, timeout: int = 600) -> tuple[dict, str]:
    """Run ``script`` (after :data:`PRELUDE`) in BlueSky's Python; (its RESULT dict, its stdout)."""
    path = work / "script.py"
    path.write_text(PRELUDE + textwrap.dedent(script), encoding="utf-8")
    r = subprocess.run(
        [PY, str(path), str(work)], capture_output=True, text=True, timeout=timeout, env={**os.environ, **(env or {})}
    )
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    lines = [line for line in r.stdout.splitlines() if line.startswith("RESULT ")]
    return (json.loads(lines[-1][7:]) if lines else {}), r.stdout


def test_plugin_registers_methods_keeps_zones_and_refuses_bad_names(workdir):
    res, stdout = bluesky(
        """
        run("PLUGIN LOAD SKYSEP")
        cd_names, cr_names = sorted(ConflictDetection.derived()), sorted(ConflictResolution.derived())
        run("ASAS ON", "ZONER 0.1296", "ZONEDH 100", "DTLOOK 8", "CDMETHOD SKYSEP")
        cd = bs.traf.cd
        zones = [cd.rpz_def, cd.hpz_def, cd.dtlookahead_def]
        from skysep.interop.bluesky import plugin
        bad = plugin.skysepreso("no-such-policy")
        good = plugin.skysepreso("mvp")
        run("RESO SKYSEP")
        out(cd=cd_names, cr=cr_names, zones=zones, selected=[ConflictDetection.selected().__name__,
            ConflictResolution.selected().__name__], bad=list(bad), good=list(good))
        """,
        workdir,
    )
    assert "SKYSEP" in res["cd"] and "STATEBASED" in res["cd"]
    assert "SKYSEP" in res["cr"] and "MVP" in res["cr"]
    assert res["selected"] == ["SKYSEP", "SKYSEP"]
    assert res["zones"] == pytest.approx([0.1296 * 1852, 100 * 0.3048, 8.0])  # kept when SKYSEP was selected
    assert res["bad"][0] is False and "no-such-policy" in res["bad"][1]
    assert res["good"][0] is True


def _oracle(lat, lon, alt, gs, trk, vs, R, H, T):
    """Directed conflicts {(i, j): (t_in, dcpa, tcpa)} by a pairwise loop on the pair's own local
    flat earth (mean-latitude cosine) -- written apart from skysep's detector; exact enough at the
    60 NM of the test (the equirectangular error there is ~1e-4 of a distance)."""
    Re = 6371000.0
    out = {}
    n = len(lat)
    for i in range(n):
        for j in range(n):
            if i == j:
                continue
            c = np.cos(np.radians(0.5 * (lat[i] + lat[j])))
            dx = Re * np.radians(((lon[j] - lon[i] + 180) % 360) - 180) * c
            dy = Re * np.radians(lat[j] - lat[i])
            vx = gs[j] * np.sin(np.radians(trk[j])) - gs[i] * np.sin(np.radians(trk[i]))
            vy = gs[j] * np.cos(np.radians(trk[j])) - gs[i] * np.cos(np.radians(trk[i]))
            v2 = vx * vx + vy * vy
            tcpa = -(dx * vx + dy * vy) / v2
            dcpa2 = (dx + vx * tcpa) ** 2 + (dy + vy * tcpa) ** 2
            if dcpa2 >= R * R:
                continue
            half = np.sqrt((R * R - dcpa2) / v2)
            t_in_h, t_out_h = tcpa - half, tcpa + half
            dh, dvz = alt[j] - alt[i], vs[j] - vs[i]
            if abs(dvz) < 1e-9:
                if abs(dh) >= H:
                    continue
                t_in_v, t_out_v = -np.inf, np.inf
            else:
                a, b = (-H - dh) / dvz, (H - dh) / dvz
                t_in_v, t_out_v = min(a, b), max(a, b)
            t_in, t_out = max(t_in_h, t_in_v), min(t_out_h, t_out_v)
            if t_in < t_out and t_out > 0 and t_in < T:
                out[(i, j)] = (t_in, np.sqrt(dcpa2), tcpa)  # t_in < 0: in LoS (as BlueSky's tLOS)
    return out


def test_skysep_detection_fills_bluesky_conflict_database(workdir):
    # 60 aircraft in a 60 NM box, on FL300/FL310 (adjacent levels: exactly H apart, separated) and
    # some climbing: BlueSky's conflict database under CDMETHOD SKYSEP against a pairwise oracle
    # written apart; BlueSky 1.1.1's own StateBased is no oracle (its compiled bearing routine makes
    # ~40 % of its conflicts false: shared/reference/bluesky-facts.md)
    res, _ = bluesky(
        """
        run("PLUGIN LOAD SKYSEP")
        rng = np.random.default_rng(3)
        n = 60
        lat = 52 + rng.uniform(-0.5, 0.5, n); lon = 4 + rng.uniform(-0.8, 0.8, n)
        fl = rng.choice([300, 310], n); hdg = rng.uniform(0, 360, n); spd = rng.uniform(250, 300, n)
        run(*[f"CRE AC{k},A320,{lat[k]:.6f},{lon[k]:.6f},{hdg[k]:.3f},FL{fl[k]},{spd[k]:.1f}" for k in range(n)])
        run(*[f"ALT AC{k},FL350,1500" for k in range(0, n, 7)])
        run("ASAS ON", "DTLOOK 300", "ZONER 5", "ZONEDH 1000", "CDMETHOD SKYSEP", steps=400)
        cd, t = bs.traf.cd, bs.traf
        cd.update(t, t)
        out(conf=[list(p) for p in cd.confpairs], los=[list(p) for p in cd.lospairs],
            tcpa=list(map(float, cd.tcpa)), dcpa=list(map(float, cd.dcpa)), tlos=list(map(float, cd.tLOS)),
            dist=list(map(float, cd.dist)), qdr=list(map(float, cd.qdr)), inconf=list(map(bool, cd.inconf)),
            tcpamax=list(map(float, cd.tcpamax)), ids=list(t.id),
            **{k: list(map(float, getattr(t, k))) for k in ("lat", "lon", "alt", "gs", "trk", "vs")})
        """,
        workdir,
    )
    ids = res["ids"]
    st = {k: np.array(res[k]) for k in ("lat", "lon", "alt", "gs", "trk", "vs")}
    assert np.abs(st["vs"]).max() > 5  # some are climbing
    R, H = 5 * 1852.0, 1000 * 0.3048
    want = _oracle(st["lat"], st["lon"], st["alt"], st["gs"], st["trk"], st["vs"], R, H, 300.0)
    got = {(ids.index(a), ids.index(b)): k for k, (a, b) in enumerate(res["conf"])}
    assert len(want) >= 10
    for p in set(got) ^ set(want):  # only at a threshold: d_cpa within 0.5 % of R, or t_in of T
        t_in, dcpa, _ = want[p] if p in want else (res["tlos"][got[p]], res["dcpa"][got[p]], None)
        assert abs(dcpa - R) < 0.005 * R or abs(t_in - 300) < 1.0, (p, dcpa, t_in)
    both = sorted(set(got) & set(want))
    assert len(both) >= 0.95 * len(want)
    # the oracle's flat earth against skysep's exact geometry: ~1 % of R at 50 NM, a second of time
    for name, col, atol in (("tlos", 0, 2.0), ("dcpa", 1, 0.01 * R), ("tcpa", 2, 2.0)):
        got_v, want_v = [res[name][got[p]] for p in both], [want[p][col] for p in both]
        np.testing.assert_allclose(got_v, want_v, atol=atol, rtol=5e-3)
    for p in both:  # qdr from i to j in (-180, 180], dist in m: the plugin's conversions
        i, j = p
        k = got[p]
        d_lat, d_lon = np.radians(st["lat"][j] - st["lat"][i]), np.radians(st["lon"][j] - st["lon"][i])
        c = np.cos(np.radians(0.5 * (st["lat"][i] + st["lat"][j])))
        q = np.degrees(np.arctan2(d_lon * c, d_lat))
        # the great-circle initial bearing against a flat-earth one: within the meridian convergence
        assert abs((res["qdr"][k] - q + 180) % 360 - 180) < 0.5 and -180 < res["qdr"][k] <= 180
        assert res["dist"][k] == pytest.approx(6371000.0 * np.hypot(d_lat, d_lon * c), rel=2e-3)
    assert res["inconf"] == [any(i == k for i, _ in got) for k in range(len(ids))]
    for k in range(len(ids)):
        mine = [res["tcpa"][v] for (i, _), v in got.items() if i == k]
        assert res["tcpamax"][k] == pytest.approx(max(mine + [0.0]))
    los = {(ids.index(a), ids.index(b)) for a, b in res["los"]}
    assert los <= set(got) and all((j, i) in los for i, j in los)  # LoS pairs, both directions


def test_resolution_in_bluesky_separates_a_head_on_pair_and_spares_resooff(workdir):
    # two UAVs head-on at 10 kt, 600 m apart, UAV zones: no resolution -> LoS; RESO SKYSEP
    # (dgn-uav-sides, then vo) -> both turn, the closest approach grows; with one RESOOFF only
    # the other manoeuvres
    res, stdout = bluesky(
        """
        run("PLUGIN LOAD SKYSEP")
        from skysep.geo import distance
        def closest(*cmds, resooff=False):
            bs.sim.reset()
            run("ASAS ON", "ZONER 0.1296", "ZONEDH 100", "DTLOOK 8",
                "CRE U1,M600,48.0,7.996,90,150,10", "CRE U2,M600,48.0,8.004,270,150,10", steps=2)
            run("CDMETHOD SKYSEP", *cmds, *(["RESOOFF U2"] if resooff else []), steps=1)
            dmin, active, trk = 1e9, [False, False], [0.0, 0.0]
            for _ in range(1200):  # 60 s
                bs.sim.step()
                t = bs.traf
                d = float(distance(*np.radians([t.lat[0], t.lon[0], t.lat[1], t.lon[1]])))
                dmin = min(dmin, d)
                active = [a or bool(x) for a, x in zip(active, t.cr.active)]
                trk = [max(m, abs((x - h0 + 180) % 360 - 180)) for m, x, h0 in zip(trk, t.trk, (90, 270))]
            return dict(dmin=dmin, active=active, turn=trk)
        out(off=closest("RESO OFF"), dgn=closest("RESO SKYSEP", "SKYSEPRESO dgn-uav-sides"),
            vo=closest("RESO SKYSEP", "SKYSEPRESO vo"), vo_resooff=closest("RESO SKYSEP", "SKYSEPRESO vo", resooff=True))
        """,
        workdir,
    )
    assert res["off"]["dmin"] < 50 and res["off"]["active"] == [False, False]
    for m in ("dgn", "vo"):
        assert res[m]["active"] == [True, True] and min(res[m]["turn"]) > 10
        assert res[m]["dmin"] > res["off"]["dmin"] + 50
    assert res["vo_resooff"]["active"] == [True, False] and res["vo_resooff"]["turn"][1] < 1e-6
    assert "SKYSEP: resolving with dgn-uav-sides" in stdout


def test_plugin_without_skysep_leaves_bluesky_running_and_says_why(workdir, tmp_path):
    # a skysep that cannot be imported (shadowed by a broken package first on the path)
    broken = tmp_path / "shadow" / "skysep"
    broken.mkdir(parents=True)
    (broken / "__init__.py").write_text("raise ImportError('simulated: skysep is not installed')\n")
    res, stdout = bluesky(
        """
        run("PLUGIN LOAD SKYSEP")
        run("CRE A1,A320,52,4,90,FL300,250", "ASAS ON", "CDMETHOD SKYSEP", "RESO SKYSEP", steps=40)
        out(t=float(bs.sim.simt), cd=ConflictDetection.selected().__name__, n=bs.traf.ntraf)
        """,
        workdir,
        env={"PYTHONPATH": str(tmp_path / "shadow")},
    )
    assert "SKYSEP plugin: skysep cannot be imported" in stdout and "simulated" in stdout
    assert res["n"] == 1 and res["t"] > 1.0 and res["cd"] != "SKYSEP"


def test_a_broken_policy_turns_resolution_off_and_says_why(workdir, tmp_path):
    bad = tmp_path / "policy.pt"
    bad.write_bytes(b"not a policy")
    res, stdout = bluesky(
        f"""
        run("PLUGIN LOAD SKYSEP")
        from skysep.interop.bluesky import plugin
        plugin.SkysepResolution.spec = {str(bad)!r}  # as if it had been a good file when named
        run("CRE A1,A320,52,4,90,FL300,250", "CRE B1,A320,52,4.6,270,FL300,250", "ASAS ON", "RESO SKYSEP", steps=60)
        out(t=float(bs.sim.simt), cr=ConflictResolution.selected().__name__, n=bs.traf.ntraf)
        """,
        workdir,
    )
    assert "SKYSEP: cannot resolve with" in stdout and "RESO OFF" in stdout
    assert res["cr"] == "ConflictResolution" and res["n"] == 2 and res["t"] > 2.0


def test_bluesky_evaluate_no_action_agrees_with_skysep_and_a_policy_acts(tmp_path):
    from skysep.jobs.bluesky import run_bluesky_evaluate
    from skysep.scenarios.io import write_scenarios
    from skysep.scenarios.uav import UavConfig, generate_uav

    scen = generate_uav(3, UavConfig(agents=3), seed=1)
    write_scenarios(scen, tmp_path / "set" / "scenarios.jsonl")
    summ = run_bluesky_evaluate(
        tmp_path / "set", ["none", "dgn-uav-sides"], tmp_path / "out", PY, dt=0.1, progress=lambda s: None
    )
    e = pd.read_csv(tmp_path / "out" / "episodes.csv")
    assert set(zip(summ["method"], summ["sim"])) == {
        (m, s) for m in ("none", "dgn-uav-sides") for s in ("bluesky", "skysep")
    }
    none = e[e["method"] == "none"].pivot(index="scenario", columns="sim")
    # with no action BlueSky flies the scenarios as skysep does: the same LoS, within 3 s and 5 m
    assert (none["los"]["bluesky"] == none["los"]["skysep"]).all() and none["los"]["skysep"].min() >= 1
    np.testing.assert_allclose(none["los_s"]["bluesky"], none["los_s"]["skysep"], atol=3.0)
    np.testing.assert_allclose(none["min_dist_nm"]["bluesky"] * 1852, none["min_dist_nm"]["skysep"] * 1852, atol=5.0)
    dgn = e[(e["method"] == "dgn-uav-sides") & (e["sim"] == "bluesky")]
    assert (dgn["controlled_s"] > 0).all() and (dgn["max_heading_change_deg"] >= 15).all()
    assert (dgn["steps"] == 1800).all() and np.allclose(dgn["flown_s"], 180.0)  # 180 s at DT 0.1
    assert json.loads((tmp_path / "out" / "config.json").read_text())["kind"] == "uav_compound"
