import json
import math
import re
import warnings
from dataclasses import fields, replace

import numpy as np
import oracle
import pytest
from click.testing import CliRunner

from skysep import SeparationMinima, TrafficState, atmosphere, detect
from skysep.cli import main
from skysep.conflicts.compound import Intervals, compound_conflicts, conflict_intervals
from skysep.errors import InputError
from skysep.scenarios.creconf import creconf, random_conflict_pairs
from skysep.scenarios.enroute import EnrouteConfig, augment, bases_from_snapshot, split, synthetic_bases
from skysep.scenarios.io import from_dict, read_scenarios, to_dict, write_scenarios
from skysep.scenarios.scn import from_scn, write_scn
from skysep.scenarios.synthetic import random_box
from skysep.scenarios.uav import UavConfig, generate_uav
from skysep.traffic.kinematics import step
from skysep.units import DEG, FPM, FT, KT, NM


def pairs_state(tgt, intr):
    return TrafficState(
        **{f.name: np.stack([getattr(tgt, f.name), getattr(intr, f.name)], axis=1) for f in fields(TrafficState)}
    )


def test_atmosphere():
    assert atmosphere.pressure(0.0) == pytest.approx(101325.0)
    assert atmosphere.temperature(11000.0) == pytest.approx(216.65)
    assert atmosphere.pressure(11000.0) == pytest.approx(22632.0, rel=1e-3)
    assert atmosphere.tas_to_cas(100.0, 0.0) == pytest.approx(100.0, rel=1e-12)
    # FL350, M0.78: 449.6 kt TAS, 264 kt CAS (standard conversion tables)
    tas = atmosphere.mach_to_tas(0.78, 35000 * FT)
    assert tas / KT == pytest.approx(449.6, abs=0.3) and atmosphere.tas_to_cas(tas, 35000 * FT) / KT == pytest.approx(
        264, abs=1
    )
    for h in (0.0, 5000.0, 12000.0):
        assert atmosphere.cas_to_tas(atmosphere.tas_to_cas(230.0, h), h) == pytest.approx(230.0, rel=1e-12)


def test_creconf_flown_and_detected_1000_geometries():
    # Random targets over the globe (|lat| <= 60), all conflict angles, CPA 0..4.9 NM, t_los up to
    # 1200 s, intruder speed +-20 %. Fly the pair straight to 30 s before the LoS and detect.
    n = 1200
    pairs, ang, dcpa, tlos = random_conflict_pairs(n, seed=0)
    # intruder track = target track + angle, read in the intruder's own north: they differ by the
    # meridian convergence, up to ~8 deg for a 300 NM placement at 57 S
    turn = pairs.trk[:, 1] - pairs.trk[:, 0] - ang
    assert np.allclose(np.mod(turn + math.pi, 2 * math.pi) - math.pi, 0, atol=0.2)
    m = SeparationMinima.enroute(lookahead_s=400)
    worst_d, worst_t, found = 0.0, 0.0, 0
    for t in np.unique(tlos):
        sel = tlos == t
        sub = TrafficState(**{f.name: getattr(pairs, f.name)[sel] for f in fields(TrafficState)})
        flown = step(sub, None, t - 30.0)
        c = detect(flown, m)
        found += len(c)
        worst_d = max(worst_d, float(np.abs(c.dcpa - dcpa[sel][c.batch]).max()))
        worst_t = max(worst_t, float(np.abs(c.t_in + t - 30.0 - t).max()))
    assert found == n
    assert worst_d < 0.05 * NM  # measured 0.025 NM
    assert worst_t < 3.0  # s, measured 2.4 s (grazing geometries at 1200 s)


def test_creconf_short_range_exact_and_vertical():
    tgt = TrafficState.from_aviation(["A"] * 8, [52] * 8, [4] * 8, [30000] * 8, [450] * 8, [10] * 8)
    ang = np.radians(np.arange(8) * 45.0 + 1.0)
    intr = creconf(tgt, ang, 1.0 * NM, 120.0, 5 * NM)
    c = detect(pairs_state(tgt, intr), SeparationMinima.enroute())
    assert len(c) == 8
    np.testing.assert_allclose(c.dcpa / NM, 1.0, atol=2e-3)
    np.testing.assert_allclose(c.t_in, 120.0, atol=0.2)
    # vertical: 3000 ft above, vertical LoS after 60 s
    v = creconf(tgt.select([0]), 1.5, 0.5 * NM, 60.0, 5 * NM, dh_m=3000 * FT, tlosv_s=60.0, hpz_m=1000 * FT)
    assert v.alt[0] == pytest.approx(tgt.alt[0] + 3000 * FT) and v.vs[0] == pytest.approx(-2000 * FT / 60)
    with pytest.raises(ValueError, match="zero relative velocity"):
        creconf(tgt.select([0]), 0.0, 1 * NM, 60.0, 5 * NM)


def test_uav_algorithm2_properties_and_determinism():
    sc = generate_uav(400, UavConfig(agents=4), seed=5)
    again = generate_uav(400, UavConfig(agents=4), seed=5)
    assert [to_dict(s) for s in sc] == [to_dict(s) for s in again]
    m8 = SeparationMinima.uav()
    batch = TrafficState.stack([s.state for s in sc])
    assert len(detect(batch, m8)) == 0  # the CONFLICT check: nothing inside 8 s
    m16 = SeparationMinima.uav(lookahead_s=16)
    c = detect(batch, m16)
    for b, s in enumerate(sc):
        assert s.state.n == 4 and len(s.conflicts) == 3
        a = s.state.to_aviation()
        assert np.all((a["gs_kt"] >= 5) & (a["gs_kt"] <= 15)) and np.allclose(a["alt_ft"], 150)
        sel = c.batch == b
        found = {frozenset((s.state.id[i], s.state.id[j])) for i, j in zip(c.i[sel], c.j[sel])}
        for k in s.conflicts:
            assert frozenset((k.target, k.intruder)) in found  # every intended conflict is there
            assert 0 <= k.dcpa_nm * NM <= 240 * 0.9 + 1e-9
    with pytest.raises(ValueError):
        generate_uav(3, UavConfig(agents=1))


def test_enroute_algorithm1_and_split():
    cfg = EnrouteConfig(count=120, n_base=12)
    bases = synthetic_bases(cfg, seed=3)
    sc = augment(bases, cfg, seed=3)
    assert len(sc) == 120
    for s in sc[:40]:
        k = s.conflicts[0]
        # the generator's horizon: the intended conflict and nothing else up to t_los + 120 s
        c = detect(s.state, SeparationMinima.enroute(lookahead_s=max(300.0, k.tlos_s + 120.0)))
        assert len(c) == 1 and {s.state.id[c.i[0]], s.state.id[c.j[0]]} == {k.target, k.intruder}
        assert (
            abs(k.angle_deg) in (0, 30, 45, 60, 90) and k.dcpa_nm in (1, 2, 4) and k.tlos_s in (60, 120, 300, 600, 1200)
        )
        assert c.dcpa[0] / NM == pytest.approx(k.dcpa_nm, abs=0.3)
    # per (base, aircraft) no combination twice
    keys = [
        (s.base, s.conflicts[0].target, abs(s.conflicts[0].angle_deg), s.conflicts[0].dcpa_nm, s.conflicts[0].tlos_s)
        for s in sc
    ]
    assert len(set(keys)) == len(keys)
    train, test = split(sc, 0.25, seed=1)
    assert set(train).isdisjoint(test) and len(train) + len(test) == 120
    base_of = {s.id: s.base for s in sc}
    assert {base_of[t] for t in train}.isdisjoint({base_of[t] for t in test})
    assert split(sc, 0.25, seed=1) == (train, test)


def test_bases_from_snapshot():
    s = random_box(800, 200, seed=4)
    bases = bases_from_snapshot(s, radius_nm=60)
    assert bases
    for b in bases[:10]:
        c = detect(b.state)
        assert len(c) == 1 and (c.i[0], c.j[0]) == (0, 1)


def test_compound_conflicts_rule():
    iv = Intervals(
        np.array([0, 1, 0, 3, 5]),
        np.array([1, 2, 2, 4, 6]),
        np.array([0.0, 5.0, 50.0, 0.0, 0.0]),
        np.array([10.0, 20.0, 60.0, 100.0, 100.0]),
    )
    groups = compound_conflicts(iv)
    assert [g.aircraft for g in groups] == [(0, 1, 2), (3, 4), (5, 6), (0, 2)]
    # overlap 5 s of a 100 s conflict is below 10 %: not compound
    iv2 = Intervals(np.array([0, 1]), np.array([1, 2]), np.array([0.0, 95.0]), np.array([100.0, 200.0]))
    assert len(compound_conflicts(iv2)) == 2
    iv3 = Intervals(np.array([0, 1]), np.array([1, 2]), np.array([0.0, 85.0]), np.array([100.0, 185.0]))
    assert len(compound_conflicts(iv3)) == 1


def test_conflict_intervals_from_a_run():
    sc = generate_uav(1, UavConfig(agents=3), seed=2)[0]
    s, times, dets = sc.state, [], []
    m = SeparationMinima.uav(lookahead_s=20)
    for k in range(30):
        times.append(float(k))
        dets.append(detect(s, m))
        s = step(s, None, 1.0)
    iv = conflict_intervals(times, dets, sc.state.n)
    assert len(iv) >= 2 and np.all(iv.end >= iv.start)
    groups = compound_conflicts(iv)
    assert any(len(g.aircraft) == 3 for g in groups)


def test_scenario_file_round_trip_and_errors(tmp_path):
    sc = generate_uav(5, UavConfig(agents=3), seed=1)
    p = write_scenarios(sc, tmp_path / "s.jsonl")
    back = read_scenarios(p)

    def same(x, y):  # deg <-> rad conversions may move the last bit: compare to 1e-12
        dx, dy = to_dict(x), to_dict(y)
        ax, ay = dx.pop("aircraft"), dy.pop("aircraft")
        assert dx == dy and [a["flight_id"] for a in ax] == [a["flight_id"] for a in ay]
        for k in ("lat_deg", "lon_deg", "alt_ft", "gs_kt", "trk_deg", "vs_fpm"):
            np.testing.assert_allclose([a[k] for a in ax], [a[k] for a in ay], rtol=1e-12, atol=1e-12)

    for x, y in zip(back, sc):
        same(x, y)
    write_scenarios(sc[:1], tmp_path / "one.json")
    same(read_scenarios(tmp_path / "one.json")[0], sc[0])
    d = to_dict(sc[0])
    d["aircraft"][1]["alt_ft"] = "high"
    lines = p.read_text().splitlines()
    lines[2] = json.dumps(d)
    (tmp_path / "bad.jsonl").write_text("\n".join(lines))
    with pytest.raises(
        InputError, match=r"bad.jsonl: line 3: aircraft\[1\].alt_ft: expected a finite number, got 'high'"
    ):
        read_scenarios(tmp_path / "bad.jsonl")
    d = to_dict(sc[0])
    d["version"] = 9
    (tmp_path / "v.json").write_text(json.dumps(d))
    v = tmp_path / "v.json"  # a bad record in a .json file: the message names the file
    with pytest.raises(InputError, match="^" + re.escape(f"{v}.version: this skysep reads version 1, got 9") + "$"):
        read_scenarios(v)
    d = to_dict(sc[0])
    d["aircraft"][0]["gs_kt"] = -1
    v.write_text(json.dumps(d))
    with pytest.raises(InputError, match="^" + re.escape(f"{v}: aircraft[0].gs_kt")):
        read_scenarios(v)
    (tmp_path / "x.jsonl").write_text("{not json")
    with pytest.raises(InputError, match="line 1: not valid JSON"):
        read_scenarios(tmp_path / "x.jsonl")


@pytest.mark.parametrize("kind", ["uav", "enroute"])
def test_scn_round_trip_same_traffic(tmp_path, kind):
    if kind == "uav":
        s = generate_uav(1, UavConfig(agents=4), seed=9)[0]
    else:
        cfg = EnrouteConfig(count=2, n_base=1)
        s = augment(synthetic_bases(cfg, seed=2), cfg, seed=2)[0]
    p = write_scn(s, tmp_path / "a.scn")
    text = p.read_text()
    # BlueSky's CRECONFS ignores ZONER: every aircraft is a CRE, the intent a comment
    assert ">CRECONFS" not in text and text.count("# skysep-conflict: CRECONFS ") == len(s.conflicts)
    assert text.count(">CRE ") == s.state.n
    # IC switches detection off and ASAS ON resets the zones: ASAS ON first, then the zones
    cmds = [ln.split(">", 1)[1].split()[0] for ln in text.splitlines() if ">" in ln and not ln.startswith("#")]
    assert cmds[:4] == ["ASAS", "ZONER", "ZONEDH", "DTLOOK"]
    r = from_scn(p)
    assert r.state.id.tolist() == s.state.id.tolist()
    assert [(c.target, c.intruder) for c in r.conflicts] == [(c.target, c.intruder) for c in s.conflicts]
    for c, d in zip(r.conflicts, s.conflicts):
        assert (c.angle_deg, c.dcpa_nm, c.tlos_s) == pytest.approx((d.angle_deg, d.dcpa_nm, d.tlos_s), abs=1e-6)
    a, b = r.state.to_aviation(), s.state.to_aviation()
    for k, tol in (("lat", 1e-7), ("lon", 1e-7), ("alt_ft", 1e-3), ("gs_kt", 1e-4), ("trk_deg", 1e-5)):
        np.testing.assert_allclose(a[k], b[k], atol=tol, err_msg=k)


def test_scn_import_commands_and_warnings(tmp_path):
    p = tmp_path / "b.scn"
    p.write_text(
        "# demo\n00:00:00.00>CRE KL1,A320,52.0,4.0,90,FL300,250\n00:00:00.00>CRE KL2 A320 52.1 4.0 180 30000 0.78\n"
        "00:00:00.00>HDG KL1,100\n00:00:00.00>VS KL2,-1500\n00:00:00.00>TRAIL ON\n00:00:10.00>HDG KL1,120\n"
        "00:00:00.00>CRE KL3,A320,50,3,0,20000,250\n00:00:00.00>DEL KL3\n"
        "00:00:00.00>CRE KL4,A320,50,3,0,20000,250\n00:00:00.00>VS KL4,-1000\n00:00:00.00>ALT KL4,FL150\n"
        "00:00:00.00>CRE KL5,A320,50,4,0,20000,250\n00:00:00.00>ALT KL5,25000\n"
    )
    with pytest.warns(UserWarning) as rec:
        s = from_scn(p)
    msgs = [str(w.message) for w in rec]
    assert any("line 6: unsupported command 'TRAIL'" in m for m in msgs) and any(
        "line 7" in m and "t = 10" in m for m in msgs
    )
    a = s.state.to_aviation()
    assert s.state.id.tolist() == ["KL1", "KL2", "KL4", "KL5"] and a["trk_deg"][0] == pytest.approx(100)
    # BlueSky semantics: VS without an ALT target stays level; ALT is a target, not a jump,
    # flown at the VS rate when one is selected, else the default 1500 fpm
    assert a["vs_fpm"][1] == 0.0 and a["alt_ft"][0] == pytest.approx(30000)
    assert a["alt_ft"][2] == pytest.approx(20000) and a["vs_fpm"][2] == pytest.approx(-1000)
    assert a["alt_ft"][3] == pytest.approx(20000) and a["vs_fpm"][3] == pytest.approx(1500)
    assert a["gs_kt"][0] == pytest.approx(atmosphere.cas_to_tas(250 * KT, 30000 * FT) / KT)
    assert a["gs_kt"][1] == pytest.approx(0.78 * atmosphere.speed_of_sound(30000 * FT) / KT)
    bad = tmp_path / "c.scn"
    bad.write_text("00:00:00.00>CRE KL1,A320,N52,4.0,90,FL300,250\n")
    with pytest.raises(InputError, match=r"c.scn: line 1: latitude 'N52'"):
        from_scn(bad)


def test_cli_generate_same_seed_same_files(tmp_path):
    r1 = CliRunner().invoke(
        main, ["generate", "uav", "--count", "50", "--agents", "3", "--seed", "4", "--out", str(tmp_path / "a")]
    )
    r2 = CliRunner().invoke(
        main, ["generate", "uav", "--count", "50", "--agents", "3", "--seed", "4", "--out", str(tmp_path / "b")]
    )
    assert r1.exit_code == 0 and r2.exit_code == 0, r1.output
    for name in ("scenarios.jsonl", "manifest.json", "geometry.csv"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    m = json.loads((tmp_path / "a" / "manifest.json").read_text())
    assert m["count"] == 50 and len(m["split"]["train"]) + len(m["split"]["test"]) == 50
    r = CliRunner().invoke(
        main, ["generate", "enroute", "--count", "40", "--seed", "1", "--scn", "--out", str(tmp_path / "e")]
    )
    assert r.exit_code == 0, r.output
    assert len(list((tmp_path / "e" / "scn").glob("*.scn"))) == 40
    r = CliRunner().invoke(main, ["generate", "uav", "--agents", "1", "--out", str(tmp_path / "x")])
    assert r.exit_code == 2 and r.output.startswith("error: --agents")


def test_scn_creconfs_uses_bluesky_default_zone_not_zoner(tmp_path):
    # BlueSky's CRECONFS places the intruder with settings.asas_pzr (5 NM), whatever ZONER says:
    # an intruder at tlos 60 s is then ~5 NM + its closure from its CPA, not 0.13 NM + ...
    from skysep.conflicts.detection import detect
    from skysep.conflicts.minima import SeparationMinima

    p = tmp_path / "c.scn"
    p.write_text(
        "00:00:00.00>ASAS ON\n00:00:00.00>ZONER 0.5\n00:00:00.00>CRE A,A320,50,4,90,30000,250\n"
        "00:00:00.00>CRECONFS B,A320,A,90,0,60\n"
    )
    s = from_scn(p)
    assert s.minima["rpz_nm"] == 0.5
    c = detect(s.state, SeparationMinima.enroute(lookahead_s=600))  # the 5 NM zone: LoS at 60 s
    assert len(c) == 1 and c.t_in[0] == pytest.approx(60.0, abs=0.5)
    c = detect(s.state, SeparationMinima.enroute(horizontal_m=0.5 * 1852, lookahead_s=600))
    assert c.t_in[0] > 60.0 + 10.0  # with ZONER's 0.5 NM it would come much later


def test_enroute_traffic_inside_bluesky_envelopes():
    # BlueSky 1.1.1's OpenAP limits (read from its coefficient tables): ceiling ft, MMO, VMO kt CAS.
    # Aircraft outside them are changed by BlueSky on load (sink to the ceiling, slow down).
    limits = {"A320": (36286, 0.80, 317), "A333": (41109, 0.83, 321)}
    cfg = EnrouteConfig(count=40, n_base=4)
    scen = augment(synthetic_bases(cfg, seed=5), cfg, seed=5)
    assert len(scen) == 40
    for s in scen:
        st = s.state
        for k in range(st.n):
            ceiling, mmo, vmo = limits[str(st.type[k])]
            assert st.alt[k] / FT <= ceiling
            mach = st.gs[k] / atmosphere.speed_of_sound(st.alt[k])
            cas = atmosphere.tas_to_cas(st.gs[k], st.alt[k]) / KT
            assert mach < mmo - 0.005 and cas < vmo - 1.0, (s.id, st.id[k], mach, cas)
            assert mach > 0.6  # a cruise speed, not a crawl
    assert {str(t) for s in scen for t in s.state.type} == {"A320", "A333"}
    fleet = scen[0].params["fleet"]
    assert [f["type"] for f in fleet] == ["A320", "A333"] and fleet[0]["fl"] == [250.0, 350.0]


@pytest.mark.parametrize("cpa_side, clusters", [("fixed", 1), ("random", 1), ("random", 4)])
def test_uav_conflicts_flown_reach_the_intended_cpa_and_time_to_los(cpa_side, clusters):
    # fly the generated UAVs straight and measure each intended pair's real closest approach and
    # first loss of separation: the outcome, not the generator's own draw. Near-parallel pairs close
    # at well under 1 m/s, so the closest approach can come minutes after the LoS: fly 30 min.
    # The side each intruder passes on, measured at the closest approach (z of v_r x r, v_r =
    # v_target - v_intruder, r = intruder - target), is the recorded one: CRECONF's (+1) for every
    # intruder, or either at random.
    from skysep import geo
    from skysep.scenarios.uav import UavConfig, generate_uav
    from skysep.traffic.kinematics import step
    from skysep.traffic.state import TrafficState

    # clusters=4: the dense family, four compound conflicts per scenario, each staggered: its LoS at
    # the recorded (later) time
    cfg = UavConfig(agents=3, cpa_side=cpa_side, clusters=clusters)
    scen = generate_uav(40 // clusters, cfg, seed=11)
    batch = TrafficState.stack([s.state for s in scen])
    pairs = [
        (b, list(s.state.id).index(c.target), list(s.state.id).index(c.intruder), c.dcpa_nm * 1852.0)
        for b, s in enumerate(scen)
        for c in s.conflicts
    ]
    bi = np.array([p[0] for p in pairs])
    ti = np.array([p[1] for p in pairs])
    ii = np.array([p[2] for p in pairs])
    want = np.array([p[3] for p in pairs])
    recorded = np.array([1 if c.side is None else c.side for s in scen for c in s.conflicts])
    assert all((c.side is None) == (cpa_side == "fixed") for s in scen for c in s.conflicts)
    vr = np.stack(
        [
            batch.gs[bi, ti] * np.sin(batch.trk[bi, ti]) - batch.gs[bi, ii] * np.sin(batch.trk[bi, ii]),
            batch.gs[bi, ti] * np.cos(batch.trk[bi, ti]) - batch.gs[bi, ii] * np.cos(batch.trk[bi, ii]),
        ]
    )
    dmin = np.full(len(pairs), np.inf)
    t_min = np.zeros(len(pairs))
    t_los = np.full(len(pairs), np.nan)
    side = np.zeros(len(pairs))
    s, dt, horizon = batch, 0.25, 1800.0
    for k in range(1, int(horizon / dt) + 1):
        s = step(s, None, dt)
        d = geo.distance(s.lat[bi, ti], s.lon[bi, ti], s.lat[bi, ii], s.lon[bi, ii])
        t_min = np.where(d < dmin, k * dt, t_min)
        if k * dt < 60.0:  # the intended pair's side, while the geometry is the intended one
            e, no = geo.enu(s.lat[bi, ii], s.lon[bi, ii], s.lat[bi, ti], s.lon[bi, ti])
            side = np.where(d < dmin, vr[0] * no - vr[1] * e, side)
        dmin = np.minimum(dmin, d)
        t_los = np.where(np.isnan(t_los) & (d < cfg.rpz_m), k * dt, t_los)
    assert len(pairs) == 80
    reached = t_min < horizon - 1.0  # the closest approach happened within the flight (not still closing)
    assert reached.sum() >= 76
    np.testing.assert_allclose(dmin[reached], want[reached], atol=0.5)  # metres, at 240 m scale
    tlos = np.array([c.tlos_s for s in scen for c in s.conflicts])
    assert (tlos == cfg.tlos_s).all() if clusters == 1 else (tlos.max() > cfg.tlos_s + 10)
    if clusters == 1:
        np.testing.assert_allclose(t_los, tlos, atol=dt + 1e-6)  # every intended pair loses separation at 15 s
    else:  # moved and flown back: mm-level changes, which a pair closing at cm/s turns into a fraction of a second
        fast = np.hypot(vr[0], vr[1]) > 0.5
        np.testing.assert_allclose(t_los[fast], tlos[fast], atol=dt + 1e-6)
        np.testing.assert_allclose(t_los, tlos, atol=1.0)
        assert fast.sum() >= 60
    sure = reached & (want > 5.0)  # a head-on d_cpa of ~0 has no side
    assert np.array_equal(np.sign(side[sure]), recorded[sure]) and sure.sum() >= 70
    if cpa_side == "random":
        assert 20 < (recorded < 0).sum() < 60


def test_scn_writes_every_field_and_reads_alt_targets(tmp_path):
    # every field of the file is checked against its source value, and ALT is read as a climb
    from skysep.scenarios.scenario import Scenario
    from skysep.scenarios.scn import from_scn, to_scn
    from skysep.traffic.state import TrafficState

    s = TrafficState.from_aviation(
        ["A", "B"], [52, 52.1], [4, 4.1], [33000, 30000], [450, 400], [90, 270], [0, 1500], ["A320", "B738"]
    )
    text = to_scn(Scenario(id="x", state=s, minima={"rpz_nm": 4.0, "hpz_ft": 900.0, "lookahead_s": 250.0}))
    lines = [ln.split(">", 1)[1] for ln in text.splitlines() if ">" in ln and not ln.startswith("#")]
    assert "ZONER 4.000000000" in lines and "ZONEDH 900.000" in lines and "DTLOOK 250" in lines
    cre = {ln.split()[1].split(",")[0]: ln.split()[1].split(",") for ln in lines if ln.startswith("CRE ")}
    assert cre["A"][1] == "A320" and cre["B"][1] == "B738"  # the aircraft type
    assert float(cre["B"][5]) == 30000.0 and float(cre["A"][4]) == 90.0
    alt = [ln for ln in lines if ln.startswith("ALT ")]
    assert alt == ["ALT B,100000.000,1500.000000"]  # a climb: a target above (capped) at 1500 fpm; A level: none
    p = tmp_path / "x.scn"
    p.write_text(text)
    back = from_scn(p)
    assert back.minima == {"rpz_nm": 4.0, "hpz_ft": 900.0, "lookahead_s": 250.0}
    assert list(back.state.type) == ["A320", "B738"]
    np.testing.assert_allclose(back.state.vs / FPM, [0.0, 1500.0], atol=1e-9)
    # ALT alone (no rate) climbs at BlueSky's default; a VS without ALT stays level
    p.write_text("CRE C,A320,52,4,90,FL300,300\nALT C,FL340\nCRE D,A320,52,5,90,FL300,300\nVS D,2000\n")
    c = from_scn(p)
    assert c.state.vs[0] > 0 and c.state.vs[1] == 0.0


def test_creconf_intruder_passes_on_the_documented_side():
    # creconf lays the intruder off on the bearing of v_r = v_target - v_intruder rotated by
    # -atan2(d_cpa, s): flown, the intruder's position relative to the target at the closest point
    # of approach must lie to the LEFT of v_r (z of v_r x r_cpa > 0 in east-north-up); a sign slip
    # in the rotation moves every intruder to the other side and fails this
    from skysep import geo

    rng = np.random.default_rng(3)
    n = 60
    tgt = TrafficState.from_aviation(
        [f"T{k}" for k in range(n)],
        rng.uniform(-50, 50, n),
        rng.uniform(-170, 170, n),
        np.full(n, 33000.0),
        rng.uniform(380, 480, n),
        rng.uniform(0, 360, n),
    )
    ang = rng.choice([-150.0, -90.0, -45.0, 30.0, 90.0, 135.0], n) * DEG
    dcpa = rng.uniform(1.0, 4.0, n) * NM
    sides = rng.choice([-1.0, 1.0], n)
    intr = creconf(tgt, ang, dcpa, 300.0, 5 * NM, ids=[f"I{k}" for k in range(n)], side=sides)
    default = creconf(tgt, ang, dcpa, 300.0, 5 * NM, ids=[f"I{k}" for k in range(n)])
    plus = sides > 0
    assert np.array_equal(default.lat[plus], intr.lat[plus]) and np.array_equal(default.lon[plus], intr.lon[plus])
    s = pairs_state(tgt, intr)
    vr = np.stack(
        [
            s.gs[:, 0] * np.sin(s.trk[:, 0]) - s.gs[:, 1] * np.sin(s.trk[:, 1]),
            s.gs[:, 0] * np.cos(s.trk[:, 0]) - s.gs[:, 1] * np.cos(s.trk[:, 1]),
        ],
        axis=1,
    )
    best = np.full(n, np.inf)
    side = np.zeros(n)
    for _ in range(800):  # fly 800 s in 1 s steps; the CPA comes after the LoS at 300 s
        s = step(s, None, 1.0)
        e, no = geo.enu(s.lat[:, 1], s.lon[:, 1], s.lat[:, 0], s.lon[:, 0])  # intruder in the target's plane
        d = np.hypot(e, no)
        closer = d < best
        best = np.where(closer, d, best)
        side = np.where(closer, vr[:, 0] * no - vr[:, 1] * e, side)  # z of v_r x r
    np.testing.assert_allclose(best, dcpa, rtol=0.02, atol=0.05 * NM)
    assert np.array_equal(np.sign(side), sides)  # +1 (the default, CRECONF's): left of v_r; -1 mirrored
    assert 15 < plus.sum() < 45
    for bad in (0.0, 2.0, np.where(plus, 1.0, 0.5)):
        with pytest.raises(ValueError, match=r"^creconf: side must be \+1 \(CRECONF's\) or -1 \(mirrored\)$"):
            creconf(tgt, ang, dcpa, 300.0, 5 * NM, side=bad)


def test_compound_rule_uses_ten_percent_of_each_duration():
    # A-B lasts 100 s, B-C 10 s: an overlap of 5 s is > 10 % of the shorter (1 s) but not of the
    # longer (10 s) -> two separate conflicts under "more than 10 % of the duration of each";
    # 12 s of overlap links them; exactly 10 s (= 10 % of 100 s) does not (strictly more)
    def groups(b_start, b_end, frac=0.1):
        iv = Intervals(np.array([0, 1]), np.array([1, 2]), np.array([0.0, b_start]), np.array([100.0, b_end]))
        return sorted(len(g.aircraft) for g in compound_conflicts(iv, min_overlap=frac))

    assert groups(95.0, 105.0) == [2, 2]
    assert groups(88.0, 108.0) == [3]  # overlap 12 s of durations 100 s and 20 s
    # exactly on the threshold (0.25 x 100 s = 25 s, exact in binary): not "more than"
    assert groups(75.0, 125.0, 0.25) == [2, 2] and groups(74.0, 125.0, 0.25) == [3]


# BlueSky 1.1.1's CRECONFS flown (shared/reference/bluesky-facts.md): target A320 at FL300, 52 N.
# (angle deg, CPA NM, t_los s, intruder kt or None) -> BlueSky's first LoS [s] and minimum distance
# [NM] (None: no LoS). Its placement uses the target's latitude cosine, so its errors grow with
# distance; skysep's is exact. The expected values here are BlueSky's and the asked ones, never
# skysep's creconf; the flight is a great circle built from unit vectors in this test.
_BLUESKY_FLOWN = [
    (90.0, 0.0, 120.0, None, 120.05, 0.09),
    (180.0, 2.0, 200.0, None, 200.1, 2.19),
    (45.0, 1.0, 150.0, 300.0, 149.25, 0.91),
    (270.0, 4.5, 100.0, None, 100.05, 4.52),
    (135.0, 6.0, 150.0, None, None, 5.95),
]


def _fly_great_circles(lat_deg, lon_deg, trk_deg, gs_ms, t):
    """(n,) aircraft flown straight for each time in t: unit-vector positions (len(t), n, 3)."""
    la, lo, tr = (np.radians(np.asarray(a, float))[None, :] for a in (lat_deg, lon_deg, trk_deg))
    return oracle.great_circle(la, lo, tr, np.asarray(gs_ms, float)[None, :] * np.asarray(t, float)[:, None])


@pytest.mark.parametrize("angle,cpa,tlos,spd,bs_los,bs_min", _BLUESKY_FLOWN)
def test_scn_creconfs_flies_as_asked_and_as_bluesky_flies_it(tmp_path, angle, cpa, tlos, spd, bs_los, bs_min):
    p = tmp_path / "c.scn"
    extra = f",0,0,{spd:g}" if spd is not None else ""
    p.write_text(
        f"00:00:00.00>CRE A,A320,52,4,90,FL300,250\n00:00:00.00>CRECONFS B,A320,A,{angle:g},{cpa:g},{tlos:g}{extra}\n"
    )
    s = from_scn(p)
    a = s.state.to_aviation()
    assert s.state.id.tolist() == ["A", "B"] and a["alt_ft"][1] == pytest.approx(30000.0, abs=1e-6)
    if spd is not None:
        # BlueSky's spd is CAS: 300 kt at FL300 is 466 kt TAS (ISA, no wind)
        assert a["gs_kt"][1] == pytest.approx(atmosphere.cas_to_tas(spd * KT, 30000 * FT) / KT, abs=0.01)
        assert 460 < a["gs_kt"][1] < 470
    t = np.arange(0.0, 2 * tlos + 600.0, 0.05)
    pos = _fly_great_circles(a["lat"], a["lon"], a["trk_deg"], a["gs_kt"] * 1852.0 / 3600.0, t)
    dist_nm = 6371008.8 * np.arccos(np.clip((pos[:, 0] * pos[:, 1]).sum(-1), -1, 1)) / 1852.0
    los = np.flatnonzero(dist_nm < 5.0)
    assert dist_nm.min() == pytest.approx(cpa, abs=0.02)  # exactly as asked (BlueSky misses by up to 0.2)
    assert dist_nm.min() == pytest.approx(bs_min, abs=0.2)
    if bs_los is None:
        assert los.size == 0
    else:
        assert t[los[0]] == pytest.approx(tlos, abs=0.1)
        assert t[los[0]] == pytest.approx(bs_los, abs=1.0)


def test_random_conflict_pairs_draws_what_it_documents():
    """The benchmark's and tests' input: same seed same pairs, and every drawn quantity spans
    exactly its documented range (a shifted bound, a unit slip or a missing seed fails)."""
    n = 100_000
    pairs, ang, dcpa, tlos = random_conflict_pairs(n, seed=5)
    again = random_conflict_pairs(n, seed=5)
    other = random_conflict_pairs(n, seed=6)
    for f in fields(TrafficState):
        assert np.array_equal(getattr(pairs, f.name), getattr(again[0], f.name)), f.name
    assert np.array_equal(ang, again[1]) and not np.array_equal(ang, other[1])
    assert pairs.shape == (n, 2) and pairs.id[:3, 0].tolist() == ["T0", "T1", "T2"]

    def spans(x, lo, hi, eps):
        assert lo <= x.min() < lo + eps and hi - eps < x.max() <= hi, (x.min(), x.max())

    tgt = TrafficState(**{f.name: getattr(pairs, f.name)[:, 0] for f in fields(TrafficState)}).to_aviation()
    spans(tgt["lat"], -60.0, 60.0, 0.1)
    spans(tgt["lon"], -180.0, 180.0, 0.2)
    spans(tgt["alt_ft"], 25000.0, 40000.0, 1.0)
    spans(tgt["gs_kt"], 380.0, 500.0, 0.2)
    spans(tgt["trk_deg"], 0.0, 360.0, 0.2)
    spans(np.degrees(ang), 0.0, 360.0, 0.2)
    # angles wrap: a range one degree too wide would show only as a doubled first or last degree
    # (expected n / 360 = 278 in each, sd ~ 17)
    for x in (tgt["lon"] + 180.0, tgt["trk_deg"], np.degrees(ang)):
        edges = np.histogram(np.mod(x, 360.0), bins=360, range=(0.0, 360.0))[0][[0, -1]]
        assert np.all(np.abs(edges - n / 360) < 90), edges
    # the default protected zone is 5 NM
    for a, b in zip(random_conflict_pairs(50, seed=2), random_conflict_pairs(50, seed=2, rpz_m=5 * NM)):
        for f in fields(TrafficState) if isinstance(a, TrafficState) else ():
            assert np.array_equal(getattr(a, f.name), getattr(b, f.name)), f.name
    assert not np.array_equal(
        random_conflict_pairs(50, seed=2)[0].lat, random_conflict_pairs(50, seed=2, rpz_m=5 * NM + 1)[0].lat
    )
    spans(dcpa / NM, 0.0, 4.9, 0.01)
    assert set(np.unique(tlos)) == {60.0, 120.0, 300.0, 600.0, 1200.0}
    ratio = pairs.gs[:, 1] / pairs.gs[:, 0]
    spans(ratio, 0.8, 1.2, 0.01)
    narrow = random_conflict_pairs(500, seed=1, max_lat_deg=10.0)[0]
    assert np.degrees(np.abs(narrow.lat[:, 0])).max() <= 10.0


def _one_target(**kw):
    base = dict(lat=52.0, lon=4.0, alt_ft=30000.0, gs_kt=450.0, trk_deg=90.0, vs_fpm=0.0)
    base.update(kw)
    return TrafficState.from_aviation(
        ["T"],
        [base["lat"]],
        [base["lon"]],
        [base["alt_ft"]],
        [base["gs_kt"]],
        [base["trk_deg"]],
        [base["vs_fpm"]],
        "A333",
    )


def test_creconf_arguments_ids_types_and_errors():
    """creconf's options and refusals (each named), checked through what they do."""
    t = _one_target()
    R = 5 * NM
    default = creconf(t, 90 * DEG, 1 * NM, 120.0, R)
    assert default.id.tolist() == ["T_INT"] and default.type.tolist() == ["A333"]
    named = creconf(t, 90 * DEG, 1 * NM, 120.0, R, ids=["X1"], aircraft_type="B738")
    assert named.id.tolist() == ["X1"] and named.type.tolist() == ["B738"]
    assert named.lat[0] == default.lat[0] and named.gs[0] == default.gs[0]
    msg = r"^creconf: dcpa_m and tlos_s must be >= 0 and rpz_m > 0$"
    for bad in (dict(dcpa_m=-1.0), dict(tlos_s=-0.5), dict(rpz_m=0.0), dict(rpz_m=-R)):
        args = {**dict(angle_rad=90 * DEG, dcpa_m=1 * NM, tlos_s=120.0, rpz_m=R), **bad}
        with pytest.raises(ValueError, match=msg):
            creconf(t, **args)
    ok = creconf(t, 90 * DEG, 0.0, 0.0, 0.5)  # dcpa 0 and t_los 0 are allowed (the boundary), R tiny
    assert np.isfinite(ok.lat).all()
    with pytest.raises(
        ValueError,
        match=r"^creconf: zero relative velocity \(same track and speed\): no conflict "
        r"geometry exists; give the intruder another speed or angle$",
    ):
        creconf(t, 0.0, 1 * NM, 120.0, R)
    nan = creconf(
        TrafficState.stack([t, t]).replace(), np.array([[0.0], [90 * DEG]]), 1 * NM, 120.0, R, on_degenerate="nan"
    )
    assert np.isnan(nan.lat[0, 0]) and np.isfinite(nan.lat[1, 0])
    with pytest.raises(ValueError, match=r"^creconf: on_degenerate must be 'raise' or 'nan', got 'NaN'$"):
        creconf(t, 90 * DEG, 1 * NM, 120.0, R, on_degenerate="NaN")  # a typo is not taken for "raise"
    with pytest.raises(
        ValueError, match=r"^creconf: a vertical offset dh_m needs the protected zone half height hpz_m$"
    ):
        creconf(t, 90 * DEG, 1 * NM, 120.0, R, dh_m=600.0)


def test_creconf_beyond_r_and_vertical_offset_flown():
    """d_cpa > R (no LoS, the CPA exactly as asked) and a vertical offset whose vertical LoS starts
    at t_losv (its own, or t_los by default) -- measured by flying, not from the formula."""
    t = _one_target()
    R = 5 * NM
    far = creconf(t, 135 * DEG, 6 * NM, 150.0, R)
    pair = pairs_state(t, far)
    times = np.arange(0, 900.0, 0.5)
    d = []
    s = pair
    for _ in times:
        d.append(float(np.hypot(*_enu_offset(s))))
        s = step(s, None, 0.5)
    d = np.array(d)
    assert d.min() == pytest.approx(6 * NM, abs=20.0) and (d > R).all()
    # beyond R the placement distance is exactly hypot(t_los |v_r|, d_cpa) (no sqrt(R^2 - d^2) term)
    from skysep import geo

    vr = np.hypot(450 * KT * (np.sin(90 * DEG) - np.sin(225 * DEG)), 450 * KT * (np.cos(90 * DEG) - np.cos(225 * DEG)))
    placed = float(geo.distance(t.lat[0], t.lon[0], far.lat[0], far.lon[0]))
    assert placed == pytest.approx(math.hypot(150.0 * vr, 6 * NM), rel=1e-9)
    H = 1000 * FT
    for tlosv, want in ((None, 120.0), (60.0, 60.0), (0.5, 0.5)):
        up = creconf(t, 90 * DEG, 1 * NM, 120.0, R, dh_m=2000 * FT, tlosv_s=tlosv, hpz_m=H)
        assert up.alt[0] == pytest.approx(t.alt[0] + 2000 * FT)
        # descends towards the target: |dh| reaches H (vertical LoS starts) at t_losv
        t_v = (up.alt[0] - t.alt[0] - H) / -(up.vs[0] - t.vs[0])
        assert t_v == pytest.approx(want, rel=1e-9) and up.vs[0] < 0
    below = creconf(t, 90 * DEG, 1 * NM, 120.0, R, dh_m=-2000 * FT, hpz_m=H)
    assert below.vs[0] > 0 and below.alt[0] < t.alt[0]
    level = creconf(t, 90 * DEG, 1 * NM, 120.0, R, dh_m=2000 * FT, tlosv_s=0.0, hpz_m=H)
    assert level.vs[0] == 0.0  # t_losv = 0: no vertical closure to build (the guard, not a division by 0)


def _enu_offset(s):
    """(east, north) [m] of slot 1 relative to slot 0 of a (1, 2) state: equirectangular."""
    lat0 = s.lat[0, 0]
    return (6371008.8 * (s.lon[0, 1] - s.lon[0, 0]) * math.cos(lat0), 6371008.8 * (s.lat[0, 1] - s.lat[0, 0]))


def _conflicts_of_pairs(pairs):
    from skysep.conflicts.detection import Conflicts

    ij = np.array(sorted(pairs), dtype=np.int64).reshape(-1, 2)
    f = np.zeros(len(ij))
    return Conflicts(np.zeros(len(ij), np.int64), ij[:, 0], ij[:, 1], f, f, f, f, f > 0, f > 0)


def test_conflict_intervals_match_a_step_by_step_scan():
    # oracle: per pair, walk the steps in order; a run of consecutive steps is one interval from the
    # time of its first step to the time of its last (the times are uneven: the steps, not the
    # seconds, decide what is consecutive)
    rng = np.random.default_rng(11)
    n, steps = 7, 40
    times = np.cumsum(rng.uniform(0.5, 3.0, steps)) + 1000.0
    all_pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    seen = [{p for p in all_pairs if rng.random() < 0.3} for _ in range(steps)]
    seen[5] = set()  # a step with no conflict at all
    iv = conflict_intervals(times, [_conflicts_of_pairs(s) for s in seen], n)
    expected = []
    for p in all_pairs:
        k = 0
        while k < steps:
            if p in seen[k]:
                first = k
                while k + 1 < steps and p in seen[k + 1]:
                    k += 1
                expected.append((p[0], p[1], times[first], times[k]))
            k += 1
    got = list(zip(iv.i.tolist(), iv.j.tolist(), iv.start.tolist(), iv.end.tolist()))
    assert got == expected  # sorted by pair, then by start, as the docstring's key order says
    assert len(iv) == len(expected) > 50 and iv.i.dtype == iv.j.dtype == np.int64
    # the pair key must use the n given: aircraft 6 of 7 is pair (0, 6), not (1, -1) or (0, 6 % k)
    one = conflict_intervals([0.0, 1.0], [_conflicts_of_pairs([(0, 6)]), _conflicts_of_pairs([(5, 6)])], 7)
    assert list(zip(one.i.tolist(), one.j.tolist(), one.start.tolist(), one.end.tolist())) == [
        (0, 6, 0.0, 0.0),
        (5, 6, 1.0, 1.0),
    ]


def test_conflict_intervals_empty_and_mismatched():
    iv = conflict_intervals([0.0, 1.0], [_conflicts_of_pairs([]), _conflicts_of_pairs([])], 3)
    assert len(iv) == 0 and iv.i.dtype == iv.j.dtype == np.int64 and iv.start.dtype == iv.end.dtype == np.float64
    assert iv.i.size == iv.j.size == iv.start.size == iv.end.size == 0
    ints = conflict_intervals([0, 2], [_conflicts_of_pairs([(0, 1)])] * 2, 3)  # integer times: seconds as floats
    assert ints.start.dtype == ints.end.dtype == np.float64 and (ints.start[0], ints.end[0]) == (0.0, 2.0)
    assert compound_conflicts(iv) == []
    assert len(conflict_intervals([], [], 3)) == 0
    with pytest.raises(ValueError, match=r"^conflict_intervals: one detection per time step$"):
        conflict_intervals([0.0, 1.0, 2.0], [_conflicts_of_pairs([(0, 1)])] * 2, 3)


def _compound_by_hand(i, j, start, end, f):
    # the documented rule read literally: intervals sharing an aircraft are linked when their overlap
    # is more than f of the duration of each; two zero-length ones when they are at the same time
    m = len(i)
    parent = list(range(m))

    def root(a):
        while parent[a] != a:
            a = parent[a]
        return a

    for a in range(m):
        for b in range(a + 1, m):
            if not ({i[a], j[a]} & {i[b], j[b]}):
                continue
            ov = min(end[a], end[b]) - max(start[a], start[b])
            da, db = end[a] - start[a], end[b] - start[b]
            linked = ov >= 0 if da == db == 0 else (ov > f * da and ov > f * db)
            if linked:
                parent[root(a)] = root(b)
    groups = {}
    for a in range(m):
        groups.setdefault(root(a), []).append(a)
    out = []
    for idx in groups.values():
        out.append(
            (
                tuple(sorted({i[a] for a in idx} | {j[a] for a in idx})),
                tuple((i[a], j[a]) for a in idx),
                min(start[a] for a in idx),
                max(end[a] for a in idx),
            )
        )
    return sorted(out, key=lambda g: (g[2], g[0]))


@pytest.mark.parametrize("seed", range(12))
def test_compound_conflicts_match_the_rule_by_hand(seed):
    # integer times and f = 0.25 / 0.5 put many overlaps exactly on f x duration ("more than": not linked)
    rng = np.random.default_rng(seed)
    n, m = 8, 30
    i = rng.integers(0, n - 1, m)
    j = np.minimum(i + rng.integers(1, 4, m), n - 1)
    start = rng.integers(0, 80, m).astype(float)
    end = start + np.where(rng.random(m) < 0.2, 0.0, rng.integers(1, 41, m))
    f = (0.1, 0.25, 0.5)[seed % 3]
    got = [
        (g.aircraft, g.pairs, g.start, g.end) for g in compound_conflicts(Intervals(i, j, start, end), min_overlap=f)
    ]
    want = _compound_by_hand(i.tolist(), j.tolist(), start.tolist(), end.tolist(), f)
    assert got == want
    assert any(len(g[1]) > 1 for g in want) and any(len(g[1]) == 1 for g in want)


def test_compound_conflicts_of_sub_second_intervals():
    # durations under 1 s follow the 10 % rule too: 0.02 s of overlap is not 10 % of 0.5 s
    iv = Intervals(np.array([0, 1]), np.array([1, 2]), np.array([0.0, 0.48]), np.array([0.5, 0.98]))
    assert len(compound_conflicts(iv)) == 2
    iv = Intervals(np.array([0, 1]), np.array([1, 2]), np.array([0.0, 0.3]), np.array([0.5, 0.8]))
    assert len(compound_conflicts(iv)) == 1


def test_compound_conflicts_zero_length_intervals():
    # two single-step conflicts of one aircraft at the same time are one compound conflict; at
    # different times, or a single-step one inside a long one (overlap 0 is not > 10 % of 50 s), not
    iv = Intervals(
        np.array([0, 0, 2, 2, 4]),
        np.array([1, 3, 3, 5, 5]),
        np.array([10.0, 10.0, 20.0, 21.0, 0.0]),
        np.array([10.0, 10.0, 20.0, 21.0, 50.0]),
    )
    got = [(g.aircraft, g.pairs, g.start, g.end) for g in compound_conflicts(iv)]
    assert got == [
        ((4, 5), ((4, 5),), 0.0, 50.0),
        ((0, 1, 3), ((0, 1), (0, 3)), 10.0, 10.0),
        ((2, 3), ((2, 3),), 20.0, 20.0),
        ((2, 5), ((2, 5),), 21.0, 21.0),
    ]


_SCN_GOLDEN = """# a comment line
00:00:00.00>CRE KLM1,A320,52.0,4.0,90,FL300,250   # trailing comment
0:00:00>cre afr2 B738 -90 -180 -360 10000 0.5
00:00:00.00>
00:00:00.00 > CRE DLH3,A333,90,180,360,-2000,0
00:00:00.00>HDG KLM1 95.5
00:00:00.00>SPD AFR2,300
00:00:00.00>ALT KLM1,FL340 # climb # later
00:00:00.00>VS KLM1,2000
00:00:00.00>CRE TMP4,A320,1,1,1,1000,100
00:00:00.00>DEL tmp4
00:00:00.00>ZONER 3
00:00:00.00>ZONEDH 800
00:00:00.00>DTLOOK 120
00:00:00.00>CRECONFS INT5,A320,KLM1,45,1.5,90,2000,60,280
00:00:00.50>HDG KLM1,100
0:01:00>HDG KLM1,100
1:00:00.00>HDG KLM1,100
00:00:00.00>TRAIL ON
00:00:00.00>CRECONFS int6,B744,int5,90,0,120,1500,100
"""


@pytest.mark.mutation_slow  # looks at the caller's frame: mutmut's trampoline adds one
def test_scn_import_warnings_point_at_the_callers_line(tmp_path):
    """The ignored-command warnings are reported at the line that called ``from_scn`` (stacklevel 2),
    not inside skysep."""
    p = tmp_path / "golden.scn"
    p.write_text(_SCN_GOLDEN)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        from_scn(p)
    assert len(rec) == 4 and {w.filename for w in rec} == {__file__}


def test_scn_import_by_hand(tmp_path):
    # every command the reader knows, on values checked by hand: FL and feet, CAS and Mach (below 1),
    # the limits of latitude, longitude and heading (accepted), case, separators, comments, times
    p = tmp_path / "golden.scn"
    p.write_text(_SCN_GOLDEN)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        s = from_scn(p)
    assert [str(w.message) for w in rec] == [
        f"{p}: line 16: HDG at t = 0.5 s ignored (only t = 0 is imported)",
        f"{p}: line 17: HDG at t = 60 s ignored (only t = 0 is imported)",
        f"{p}: line 18: HDG at t = 3600 s ignored (only t = 0 is imported)",
        f"{p}: line 19: unsupported command 'TRAIL' ignored",
    ]
    assert s.id == "golden" and s.generator == "bluesky-scn"
    assert s.minima == {"rpz_nm": 3.0, "hpz_ft": 800.0, "lookahead_s": 120.0}
    assert s.state.id.tolist() == ["KLM1", "AFR2", "DLH3", "INT5", "INT6"]
    assert s.state.type.tolist() == ["A320", "B738", "A333", "A320", "B744"]
    a = s.state.to_aviation()
    kt, ft = 1852 / 3600, 0.3048
    np.testing.assert_allclose(a["lat"][:3], [52.0, -90.0, 90.0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.abs(a["lon"][1:3]), [180.0, 180.0], rtol=0, atol=1e-12)
    assert a["lon"][0] == pytest.approx(4.0, abs=1e-12)
    np.testing.assert_allclose(a["trk_deg"][:3] % 360, [95.5, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(a["alt_ft"][:3], [30000.0, 10000.0, -2000.0], atol=1e-9)
    # KLM1: 250 kt CAS at FL300; AFR2: its SPD, 300 kt CAS at 10,000 ft (the Mach 0.5 of its CRE
    # replaced); DLH3: 0
    assert a["gs_kt"][0] == pytest.approx(oracle.isa_tas(30000 * ft, cas=250 * kt) / kt, rel=1e-9)
    assert a["gs_kt"][1] == pytest.approx(oracle.isa_tas(10000 * ft, cas=300 * kt) / kt, rel=1e-9)
    assert a["gs_kt"][2] == 0.0
    # ALT FL340 with VS 2000: climbs at 2000 fpm; the others level
    assert a["vs_fpm"][0] == pytest.approx(2000.0) and (a["vs_fpm"][1:3] == 0).all()
    # INT5: CRECONFS on KLM1 as it is then (level, 30,000 ft, 95.5 deg), in BlueSky's 5 NM / 1000 ft
    # zone, with dH 2000 ft, tlosv 60 s (a descent of (2000 - 1000) ft / 60 s) and 280 kt CAS at the
    # intruder's altitude
    gs5 = oracle.isa_tas(32000 * ft, cas=280 * kt)
    klm1 = TrafficState.from_aviation(["KLM1"], [52.0], [4.0], [30000.0], [a["gs_kt"][0]], [95.5])
    want5 = creconf(
        klm1,
        math.radians(45),
        1.5 * 1852,
        90.0,
        5 * 1852,
        intruder_gs=gs5,
        dh_m=2000 * ft,
        tlosv_s=60.0,
        hpz_m=1000 * ft,
        ids=["INT5"],
    )
    row5 = TrafficState.from_aviation(
        ["INT5"],
        *(np.degrees(getattr(want5, k)) for k in ("lat", "lon")),
        want5.alt / ft,
        want5.gs / kt,
        np.degrees(want5.trk),
        want5.vs / (ft / 60),
    )
    for k in ("lat", "lon", "alt", "gs", "trk", "vs"):
        np.testing.assert_allclose(getattr(s.state, k)[3], getattr(row5, k)[0], rtol=1e-12, atol=1e-9, err_msg=k)
    assert a["vs_fpm"][3] == pytest.approx(-1000.0, rel=1e-9) and a["alt_ft"][3] == pytest.approx(32000.0)
    # INT6 (ids upper-cased): on INT5, which climbs or descends: the target's vertical speed carries over
    int5 = TrafficState.from_aviation(
        ["INT5"], [a["lat"][3]], [a["lon"][3]], [a["alt_ft"][3]], [a["gs_kt"][3]], [a["trk_deg"][3]], [a["vs_fpm"][3]]
    )
    want6 = creconf(
        int5, math.radians(90), 0.0, 120.0, 5 * 1852, dh_m=1500 * ft, tlosv_s=100.0, hpz_m=1000 * ft, ids=["INT6"]
    )
    for k in ("lat", "lon", "alt", "gs", "trk", "vs"):
        np.testing.assert_allclose(getattr(s.state, k)[4], getattr(want6, k)[0], rtol=1e-9, atol=1e-9, err_msg=k)
    assert a["vs_fpm"][4] == pytest.approx(-1000.0 - 500 / 100 * 60, rel=1e-9)  # its target's -1000 fpm and its own
    assert [(c.target, c.intruder, c.angle_deg, c.dcpa_nm, c.tlos_s, c.dh_ft, c.tlosv_s) for c in s.conflicts] == [
        ("KLM1", "INT5", 45.0, 1.5, 90.0, 2000.0, 60.0),
        ("INT5", "INT6", 90.0, 0.0, 120.0, 1500.0, 100.0),
    ]
    assert s.conflicts[0].intruder_gs_kt == pytest.approx(gs5 / kt, rel=1e-12) and s.conflicts[1].intruder_gs_kt is None
    # no zone commands: BlueSky's defaults; scenario_id names the scenario
    q = tmp_path / "plain.scn"
    q.write_text("00:00:00.00>CRE A,A320,50,4,90,FL300,250\n")
    r = from_scn(q, scenario_id="mine")
    assert r.minima == {"rpz_nm": 5.0, "hpz_ft": 1000.0, "lookahead_s": 300.0} and r.id == "mine" and r.conflicts == ()


@pytest.mark.mutation_slow  # mutmut's trampoline adds a frame between the caller and from_scn
def test_scn_warnings_point_at_the_caller(tmp_path):
    p = tmp_path / "w.scn"
    p.write_text(_SCN_GOLDEN)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        from_scn(p)
    assert len(rec) == 4 and all(w.filename == __file__ for w in rec)  # stacklevel: the line that called from_scn


def test_scn_creconfs_with_dh_only_and_an_intruder_given_a_target_altitude(tmp_path):
    p = tmp_path / "d.scn"
    p.write_text(_SCN_BASE + "00:00:00.00>CRECONFS INT,A320,KLM1,90,1,120,3000\n00:00:00.00>ALT INT,FL250\n")
    s = from_scn(p)
    (c,) = s.conflicts
    assert (c.dh_ft, c.tlosv_s) == (3000.0, None)  # tlosv defaults to tlos in creconf
    a = s.state.to_aviation()
    assert a["alt_ft"][2] == pytest.approx(33000.0)
    # ALT on the intruder: it descends towards FL250 at the default 1500 fpm, not at its CRECONFS rate
    assert a["vs_fpm"][2] == pytest.approx(-1500.0)


_SCN_BASE = "00:00:00.00>CRE KLM1,A320,52,4,90,FL300,250\n00:00:00.00>CRE AFR2,A320,52.5,4,270,FL300,250\n"


@pytest.mark.parametrize(
    "line, message",
    [
        ("CRE X,A320,90.5,4,90,FL300,250", "latitude '90.5': expected a value in [-90, 90]"),
        ("CRE X,A320,-90.5,4,90,FL300,250", "latitude '-90.5': expected a value in [-90, 90]"),
        ("CRE X,A320,50,180.5,90,FL300,250", "longitude '180.5': expected a value in [-180, 180]"),
        ("CRE X,A320,50,-180.5,90,FL300,250", "longitude '-180.5': expected a value in [-180, 180]"),
        ("CRE X,A320,50,4,360.5,FL300,250", "heading '360.5': expected a value in [-360, 360]"),
        ("CRE X,A320,50,4,-360.5,FL300,250", "heading '-360.5': expected a value in [-360, 360]"),
        ("CRE X,A320,nan,4,90,FL300,250", "latitude 'nan': expected a finite number"),
        ("CRE X,A320,N50,4,90,FL300,250", "latitude 'N50': expected a number (decimal degrees for positions)"),
        ("CRE X,A320,50,4,90,FL300", "CRE needs 7 arguments, got 6"),
        ("CRE X,A320,50,4,90,FLabc,250", "altitude 'FLabc': expected feet or FLnnn"),
        ("CRE X,A320,50,4,90,100001,250", "altitude '100001': expected -2000 to 100000 ft"),
        ("CRE X,A320,50,4,90,-2001,250", "altitude '-2001': expected -2000 to 100000 ft"),
        ("CRE X,A320,50,4,90,FL300,-1", "speed '-1': expected a value in [0, 2000]"),
        ("CRE X,A320,50,4,90,FL300,2000.5", "speed '2000.5': expected a value in [0, 2000]"),
        ("CRE X,A320,50,4,90,FL300,1900", "speed '1900': a CAS of 1900 kt is beyond 2000 kt true airspeed"),
        ("HDG ZZZ,90", "HDG: unknown aircraft 'ZZZ'"),
        ("HDG KLM1", "HDG needs 2 arguments, got 1"),
        ("HDG KLM1,361", "heading '361': expected a value in [-360, 360]"),
        ("SPD KLM1", "SPD needs 2 arguments, got 1"),
        ("SPD ZZZ,250", "SPD: unknown aircraft 'ZZZ'"),
        ("ALT KLM1", "ALT needs 2 arguments, got 1"),
        ("ALT KLM1,FL350,30000.5", "vertical speed '30000.5': expected a value in [-30000, 30000]"),
        ("VS KLM1,-30001", "vertical speed '-30001': expected a value in [-30000, 30000]"),
        ("VS ZZZ,1000", "VS: unknown aircraft 'ZZZ'"),
        ("DEL ZZZ", "DEL: unknown aircraft 'ZZZ'"),
        ("DEL", "DEL needs 1 arguments, got 0"),
        ("ZONER", "ZONER needs 1 arguments, got 0"),
        ("ZONER 0", "ZONER '0': expected a value in [1e-06, 1000]"),
        ("ZONER 1000.5", "ZONER '1000.5': expected a value in [1e-06, 1000]"),
        ("ZONEDH 100001", "ZONEDH '100001': expected a value in [1e-06, 100000]"),
        ("DTLOOK 86401", "DTLOOK '86401': expected a value in [1e-06, 86400]"),
        ("CRECONFS INT,A320,KLM1,90,1", "CRECONFS needs 6 arguments, got 5"),
        ("CRECONFS INT,A320,ZZZ,90,1,60", "CRECONFS: unknown aircraft 'ZZZ'"),
        ("CRECONFS klm1,A320,KLM1,90,1,60", "CRECONFS: 'klm1' cannot be its own intruder"),
        ("CRECONFS afr2,A320,KLM1,90,1,60", "CRECONFS: aircraft 'afr2' exists already"),
        ("CRECONFS INT,A320,KLM1,360.5,1,60", "dpsi '360.5': expected a value in [-360, 360]"),
        ("CRECONFS INT,A320,KLM1,-360.5,1,60", "dpsi '-360.5': expected a value in [-360, 360]"),
        ("CRECONFS INT,A320,KLM1,90,1000.5,60", "dcpa '1000.5': expected a value in [0, 1000]"),
        ("CRECONFS INT,A320,KLM1,90,-0.5,60", "dcpa '-0.5': expected a value in [0, 1000]"),
        ("CRECONFS INT,A320,KLM1,90,1,86400.5", "tlosh '86400.5': expected a value in [0, 86400]"),
        ("CRECONFS INT,A320,KLM1,90,1,-0.5", "tlosh '-0.5': expected a value in [0, 86400]"),
        ("CRECONFS INT,A320,KLM1,90,1,60,x", "dH 'x': expected a number (decimal degrees for positions)"),
        ("CRECONFS INT,A320,KLM1,90,1,60,500,y", "tlosv 'y': expected a number (decimal degrees for positions)"),
        (
            "CRECONFS INT,A320,KLM1,90,1,60,500,30,fast",
            "speed 'fast': expected a number (decimal degrees for positions)",
        ),
        ("SPD KLM1,-5", "speed '-5': expected a value in [0, 2000]"),
        ("ALT KLM1,FL9999", "altitude 'FL9999': expected -2000 to 100000 ft"),
    ],
)
def test_scn_errors_name_the_line_and_the_field(tmp_path, line, message):
    p = tmp_path / "bad.scn"
    p.write_text(_SCN_BASE + "00:00:00.00>" + line + "\n")
    with pytest.raises(InputError, match="^" + re.escape(f"{p}: line 3: {message}") + "$"):
        from_scn(p)


def test_scn_speed_limit_is_inclusive_in_true_airspeed(tmp_path):
    # 2000 kt CAS at 0 ft is 2000 kt TAS (the conversion rounds it 5e-13 kt below): accepted; 1 ft higher the
    # TAS is 0.03 kt above the limit: refused; Mach 0 is a CAS of 0 (BlueSky reads only 0 < v < 1 as Mach)
    p = tmp_path / "v.scn"
    p.write_text("00:00:00.00>CRE X,A320,50,4,90,0,2000\n00:00:00.00>CRE Y,A320,50,5,90,FL300,0\n")
    a = from_scn(p).state.to_aviation()
    assert a["gs_kt"][0] == pytest.approx(2000.0, abs=1e-9) and a["gs_kt"][1] == 0.0
    p.write_text("00:00:00.00>CRE X,A320,50,4,90,1,2000\n")
    with pytest.raises(
        InputError,
        match="^" + re.escape(f"{p}: line 1: speed '2000': a CAS of 2000 kt is beyond 2000 kt true airspeed") + "$",
    ):
        from_scn(p)


def test_scn_file_level_errors(tmp_path):
    p = tmp_path / "none.scn"
    with pytest.raises(InputError, match="^" + re.escape(f"{p}: no such file") + "$"):
        from_scn(p)
    p.write_text("# zones only\n00:00:00.00>ZONER 5\n00:00:10.00>CRE A,A320,50,4,90,FL300,250\n")
    with (
        pytest.warns(UserWarning),
        pytest.raises(
            InputError, match="^" + re.escape(f"{p}: no aircraft created (no CRE or CRECONFS at t = 0)") + "$"
        ),
    ):
        from_scn(p)
    for tag, message in (
        ("X,A320,KLM1,90", "skysep-conflict CRECONFS needs 6 arguments, got 4"),
        ("AFR2,A320,KLM1,ninety,1,60", "dpsi 'ninety': expected a number (decimal degrees for positions)"),
        ("AFR2,A320,KLM1,90,one,60", "dcpa 'one': expected a number (decimal degrees for positions)"),
        ("AFR2,A320,KLM1,90,1,60,up", "dH 'up': expected a number (decimal degrees for positions)"),
        ("AFR2,A320,KLM1,90,1,60,500,soon", "tlosv 'soon': expected a number (decimal degrees for positions)"),
        ("AFR2,A320,KLM1,90,1,60,500,30,-4", "speed '-4': expected a value in [0, 2000]"),
        ("X,A320,KLM1,90,1,60", "skysep-conflict names an aircraft that is not created (X, KLM1)"),
        ("AFR2,A320,ZZZ,90,1,60", "skysep-conflict names an aircraft that is not created (AFR2, ZZZ)"),
        ("AFR2,A320,KLM1,90,1,six", "tlosh 'six': expected a number (decimal degrees for positions)"),
    ):
        p.write_text(_SCN_BASE + "# skysep-conflict: CRECONFS " + tag + "\n")
        with pytest.raises(InputError, match="^" + re.escape(f"{p}: line 3: {message}") + "$"):
            from_scn(p)
    # a recorded intent with dH only (7 fields): no tlosv
    p.write_text(_SCN_BASE + "# skysep-conflict: CRECONFS AFR2,A320,KLM1,90,1,60,1500\n")
    (c,) = from_scn(p).conflicts
    assert (c.dh_ft, c.tlosv_s, c.intruder_gs_kt) == (1500.0, None, None)
    # a recorded intent with dH, tlosv and a speed (CAS at the target's altitude + dH)
    p.write_text(_SCN_BASE + "# skysep-conflict: CRECONFS afr2,A320,klm1,170,0.5,120,-1000,90,260\n")
    (c,) = from_scn(p).conflicts
    assert (c.target, c.intruder, c.angle_deg, c.dcpa_nm, c.tlos_s, c.dh_ft, c.tlosv_s) == (
        "KLM1",
        "AFR2",
        170.0,
        0.5,
        120.0,
        -1000.0,
        90.0,
    )
    assert c.intruder_gs_kt == pytest.approx(
        oracle.isa_tas(29000 * 0.3048, cas=260 * 1852 / 3600) / (1852 / 3600), rel=1e-9
    )


def test_a_split_read_on_an_ascii_locale_is_the_split_written_in_utf8(tmp_path, ascii_locale_python):
    """A manifest.json is UTF-8 whatever the reader's locale: a split whose scenario ids are not
    ASCII (a manifest edited by hand, written without escapes) loads the same scenarios in a Python
    whose locale encoding is ASCII -- a read in the locale's encoding fails there, or reads other
    ids on a Latin-1 one."""
    import dataclasses

    from skysep.scenarios.io import load_scenario_set

    sc = [dataclasses.replace(s, id=f"Zürich-{k}") for k, s in enumerate(generate_uav(3, UavConfig(agents=2), seed=1))]
    d = tmp_path / "set"
    d.mkdir()
    write_scenarios(sc, d / "scenarios.jsonl")
    (d / "manifest.json").write_bytes(
        json.dumps({"split": {"test": ["Zürich-0", "Zürich-2"]}}, ensure_ascii=False).encode("utf-8")
    )
    out = ascii_locale_python(
        "import json, sys; from skysep.scenarios.io import load_scenario_set; "
        "print(json.dumps([s.id for s in load_scenario_set(sys.argv[1], 'test')[0]]))",
        str(d),
    )
    assert json.loads(out) == ["Zürich-0", "Zürich-2"]
    assert [s.id for s in load_scenario_set(d, "test")[0]] == ["Zürich-0", "Zürich-2"]  # and here


def test_load_scenario_set_from_list_file_folder_and_split(tmp_path):
    from skysep.scenarios.io import load_scenario_set

    sc = generate_uav(4, UavConfig(agents=2), seed=1)
    assert load_scenario_set(sc) == (sc, "scenarios") and load_scenario_set(tuple(sc))[0] == sc
    d = tmp_path / "set"
    d.mkdir()
    p = write_scenarios(sc, d / "scenarios.jsonl")
    for given in (p, str(p), d, str(d)):
        got, name = load_scenario_set(given)
        assert [s.id for s in got] == [s.id for s in sc] and name == str(p)
    man = d / "manifest.json"
    for bad in (None, "{", json.dumps({"split": {}}), json.dumps({"split": []})):
        if bad is None:
            man.unlink(missing_ok=True)
        else:
            man.write_text(bad)
        with pytest.raises(
            ValueError,
            match="^"
            + re.escape(f"{man}: split='test' needs the manifest.json of `skysep generate` beside scenarios.jsonl (")
            + "(FileNotFoundError|"
            "JSONDecodeError|KeyError|TypeError): ",
        ):
            load_scenario_set(d, "test")
    man.write_text(json.dumps({"split": {"train": [sc[0].id, sc[2].id], "test": [sc[3].id, "other"], "none": []}}))
    assert [s.id for s in load_scenario_set(d, "train")[0]] == [sc[0].id, sc[2].id]
    assert [s.id for s in load_scenario_set(p, "test")[0]] == [sc[3].id]
    assert len(load_scenario_set(d, "all")[0]) == 4
    with pytest.raises(ValueError, match="^" + re.escape(f"{p}: no scenario of the 'none' split") + "$"):
        load_scenario_set(d, "none")


def test_only_intended_fraction_against_a_scenario_by_scenario_check():
    from skysep.scenarios.uav import only_intended_fraction

    assert math.isnan(only_intended_fraction([], 8.0))
    sc = generate_uav(30, UavConfig(agents=4), seed=3)

    def by_hand(scen, look, rpz):  # per scenario: the detected pairs equal the intended ones
        ok = []
        for s in scen:
            c = detect(s.state, SeparationMinima.uav(horizontal_m=rpz, lookahead_s=look))
            found = {frozenset((s.state.id[i], s.state.id[j])) for i, j in zip(c.i, c.j)}
            ok.append(found == {frozenset((k.target, k.intruder)) for k in s.conflicts})
        return float(np.mean(ok))

    seen = set()
    for look, rpz in ((16.0, 240.0), (30.0, 240.0), (16.0, 300.0), (60.0, 240.0), (8.0, 240.0)):
        f = only_intended_fraction(sc, look, rpz)
        assert f == by_hand(sc, look, rpz), (look, rpz)
        seen.add(f)
    assert len(seen) >= 3 and 0.0 in seen  # the cases tell fractions apart (8 s: none detected yet)
    # a scenario whose intended pair is the second and third UAV, not the first: the slots matter
    s = sc[0]
    perm = np.array([3, 2, 1, 0])
    swapped = type(s)(id="p", state=s.state.select(perm), conflicts=s.conflicts, generator=s.generator)
    assert only_intended_fraction([swapped], 16.0) == by_hand([swapped], 16.0, 240.0)
    assert only_intended_fraction(sc[:1] + [swapped], 16.0) == by_hand(sc[:1] + [swapped], 16.0, 240.0)
    # an intended conflict that is not there (its intruder moved 1 deg north) fails its own scenario
    # only: [a matching scenario, the broken one] is 1/2 -- the missing pair counted per *scenario*
    good = [x for x in sc if by_hand([x], 16.0, 240.0) == 1.0][:2]
    k = good[1].conflicts[0]
    ids = list(good[1].state.id)
    lat = good[1].state.lat.copy()
    lat[ids.index(k.intruder)] += np.radians(1.0)
    broken = type(s)(id="b", state=good[1].state.replace(lat=lat), conflicts=good[1].conflicts, generator=s.generator)
    assert min(ids.index(k.target), ids.index(k.intruder)) != 1  # its slot is not the broken scenario's index
    assert only_intended_fraction([good[0], broken], 16.0) == by_hand([good[0], broken], 16.0, 240.0) == 0.5
    # the default protected zone is the report's 240 m (UavConfig's): two hovering UAVs with no
    # intended conflict, 240.5 m apart, are only-intended; 239.5 m apart they are in LoS
    from skysep.units import EARTH_RADIUS_M

    def hovering(gap_m):
        st = TrafficState.from_aviation(
            ["U1", "U2"],
            [47.0, 47.0 + math.degrees(gap_m / EARTH_RADIUS_M)],
            [8.0, 8.0],
            [1000.0, 1000.0],
            [0.0, 0.0],
            [0.0, 0.0],
        )
        return type(s)(id=f"h{gap_m}", state=st, conflicts=(), generator=s.generator)

    assert UavConfig().rpz_m == 240.0
    assert [only_intended_fraction([hovering(g)], 16.0) for g in (240.5, 239.5)] == [1.0, 0.0]


def test_write_scenarios_formats_and_errors(tmp_path):
    from skysep.scenarios.io import _short

    sc = generate_uav(2, UavConfig(agents=2), seed=4)
    one = write_scenarios(sc[:1], tmp_path / "one.json")
    assert one.read_text(encoding="utf-8") == json.dumps(to_dict(sc[0]), indent=1) + "\n"
    many = write_scenarios(sc, tmp_path / "many.jsonl")
    lines = many.read_text(encoding="utf-8").splitlines()
    assert lines == [json.dumps(to_dict(s), separators=(",", ":")) for s in sc]
    with pytest.raises(
        ValueError,
        match="^" + re.escape(f"{tmp_path / 'x.json'}: a .json file holds one scenario; use .jsonl for 2") + "$",
    ):
        write_scenarios(sc, tmp_path / "x.json")
    assert not (tmp_path / "x.json").exists()
    assert [s.id for s in read_scenarios(one)] == [sc[0].id] and len(read_scenarios(many)) == 2
    assert _short("a" * 38) == repr("a" * 38) and len(repr("a" * 38)) == 40
    assert _short("a" * 39) == "'" + "a" * 36 + "..." and len(_short("a" * 39)) == 40
    assert _short(7) == "7"


def test_scn_export_lines_and_full_round_trip(tmp_path):
    from skysep.scenarios.scn import to_scn

    src = tmp_path / "src.scn"
    src.write_text(
        "00:00:00.00>CRE KLM1,A320,52.0,4.0,90,FL300,250\n00:00:00.00>CRE LOW2,XXXX,51.0,3.0,0,3000,200\n"
        "00:00:00.00>ALT LOW2,0,1000\n00:00:00.00>CRE UP3,B738,51.5,3.5,0,FL200,280\n00:00:00.00>VS UP3,800\n"
        "00:00:00.00>ALT UP3,FL250\n"
        "00:00:00.00>CRECONFS PLAIN4,A320,KLM1,90,1,120\n"
        "00:00:00.00>CRECONFS DH5,A320,KLM1,45,0.5,120,2000,90\n"
        "00:00:00.00>CRECONFS GS6,A333,KLM1,135,2,150,0,150,300\n"
        "00:00:00.00>CRECONFS BOTH7,A320,KLM1,-60,1.5,100,-1500,80,220\n"
    )
    s = from_scn(src)
    untyped = np.isin(s.state.id, ["LOW2", "PLAIN4"])  # an aircraft and an intruder without a type
    s = replace(s, state=s.state.replace(type=np.where(untyped, "", s.state.type)))
    text = to_scn(s)
    lines = text.splitlines()
    assert lines[1:4] == [
        "# BlueSky flies rhumb lines, skysep great circles: intended conflicts replay within ~0.5 s",
        "# and 0.1 NM for t_los <= 120 s, but up to ~30 s and ~1.4 NM off at t_los = 1200 s.",
        "00:00:00.00>ASAS ON",
    ]
    cre = {ln.split()[1].split(",")[0]: ln for ln in lines if ln.startswith("00:00:00.00>CRE ")}
    assert cre["LOW2"].split(",")[1] == "B744" and cre["UP3"].split(",")[1] == "B738"  # no type: BlueSky's B744
    # ALT targets: where the vertical speed leads in an hour, never below 0 ft
    assert "00:00:00.00>ALT LOW2,0.000,1000.000000" in lines
    assert "00:00:00.00>ALT UP3,68000.000,800.000000" in lines
    tags = {
        ln.split(" ")[3].split(",")[0]: ln.split(" ")[3].split(",")
        for ln in lines
        if ln.startswith("# skysep-conflict")
    }
    assert tags["PLAIN4"] == ["PLAIN4", "B744", "KLM1", "90.000000", "1.000000", "120"]  # BlueSky's default type
    assert tags["DH5"] == ["DH5", "A320", "KLM1", "45.000000", "0.500000", "120", "2000", "90"]
    assert tags["GS6"][:8] == ["GS6", "A333", "KLM1", "135.000000", "2.000000", "150", "0", "150"]
    assert float(tags["GS6"][8]) == pytest.approx(300.0, abs=1e-5)  # the CAS back, at the intruder's altitude
    assert tags["BOTH7"][:8] == ["BOTH7", "A320", "KLM1", "-60.000000", "1.500000", "100", "-1500", "80"]
    assert float(tags["BOTH7"][8]) == pytest.approx(220.0, abs=1e-5)
    p = tmp_path / "back.scn"
    p.write_text(text)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # its own file reads back without a warning (ASAS ON included)
        back = from_scn(p)
    key = lambda c: (c.target, c.intruder, c.angle_deg, c.dcpa_nm, c.tlos_s, c.dh_ft, c.tlosv_s)  # noqa: E731
    assert [key(c) for c in back.conflicts] == [key(c) for c in s.conflicts]
    assert [c.dh_ft for c in back.conflicts] == [None, 2000.0, None, -1500.0]
    for c, d in zip(back.conflicts, s.conflicts):
        assert (c.intruder_gs_kt is None) == (d.intruder_gs_kt is None)
        if d.intruder_gs_kt is not None:
            assert c.intruder_gs_kt == pytest.approx(d.intruder_gs_kt, rel=1e-8)
    a, b = back.state.to_aviation(), s.state.to_aviation()
    for k, tol in (
        ("lat", 1e-9),
        ("lon", 1e-9),
        ("alt_ft", 1e-3),
        ("gs_kt", 1e-5),
        ("trk_deg", 1e-6),
        ("vs_fpm", 1e-6),
    ):
        np.testing.assert_allclose(a[k], b[k], atol=tol, err_msg=k)
    assert b["vs_fpm"][1] == pytest.approx(-1000.0) and b["vs_fpm"][2] == pytest.approx(800.0)


def test_uav_algorithm2_records_and_a_non_default_config_by_hand():
    from dataclasses import asdict

    from skysep.scenarios.uav import ANGLES_DEG

    cfg = UavConfig(
        agents=4,
        lat_deg=10.0,
        lon_deg=-20.0,
        alt_ft=300.0,
        spd_min_kt=20.0,
        spd_max_kt=30.0,
        angle_jitter_deg=0.0,
        severity_min=0.5,
        tlos_s=20.0,
        rpz_m=300.0,
        lookahead_s=5.0,
    )
    seen = []
    sc = generate_uav(12, cfg, seed=8, progress=seen.append)
    assert seen == [1, 2, 3]
    assert [s.id for s in sc] == [f"uav-{k:02d}" for k in range(1, 13)]
    assert [s.id for s in generate_uav(3, UavConfig(agents=2), seed=1)] == ["uav-1", "uav-2", "uav-3"]
    for s in sc:
        assert s.generator == "uav-algorithm2" and s.seed == 8
        assert s.params == {**asdict(cfg), "angles_deg": list(ANGLES_DEG)}
        assert s.minima == {"rpz_nm": 300.0 / 1852, "hpz_ft": pytest.approx(100.0), "lookahead_s": 5.0}
        a = s.state.to_aviation()
        assert s.state.id.tolist() == ["UAV1", "UAV2", "UAV3", "UAV4"] and s.state.type.tolist() == ["M600"] * 4
        assert (a["lat"][0], a["lon"][0]) == pytest.approx((10.0, -20.0), abs=1e-12)
        np.testing.assert_allclose(a["alt_ft"], 300.0, rtol=1e-12)
        assert (a["vs_fpm"] == 0).all() and 20.0 <= a["gs_kt"][0] <= 30.0 and 1.0 <= a["trk_deg"][0] % 360 <= 360.0
        for k, c in enumerate(s.conflicts, 1):
            assert c.intruder == f"UAV{k + 1}" and c.target in [f"UAV{m}" for m in range(1, k + 1)]
            assert c.angle_deg in ANGLES_DEG  # no jitter
            assert 0.0 <= c.dcpa_nm * 1852 <= 300.0 * 0.5 + 1e-9 and c.tlos_s == 20.0 and c.side is None
        # flown straight (the detector's exact straight-line prediction): each intended pair loses
        # 300 m separation at 20 s, and nothing conflicts within the 5 s check
        c = detect(s.state, SeparationMinima.uav(horizontal_m=300.0, lookahead_s=60.0))
        ids = s.state.id
        t_in = {frozenset((ids[i], ids[j])): t for i, j, t in zip(c.i, c.j, c.t_in)}
        for k in s.conflicts:
            assert t_in[frozenset((k.target, k.intruder))] == pytest.approx(20.0, abs=0.05)
        assert len(detect(s.state, SeparationMinima.uav(horizontal_m=300.0, lookahead_s=5.0))) == 0
    assert generate_uav(2, cfg, seed=np.random.default_rng(3))[0].seed is None  # a Generator is not a seed
    # the default jitter: each angle within 10 deg of a listed one, and the draws reach most of it
    off = np.array(
        [
            min(abs(c.angle_deg - a) for a in ANGLES_DEG)
            for s in generate_uav(60, UavConfig(), seed=2)
            for c in s.conflicts
        ]
    )
    assert off.max() <= 10.0 and off.max() > 9.0 and np.median(off) > 3.0 and off.min() < 1.0
    # the reference UAV: its own speed and heading per scenario, over the whole ranges
    ref = generate_uav(60, UavConfig(), seed=2)
    gs0 = np.array([s.state.gs[0] for s in ref]) / (1852 / 3600)
    hdg0 = np.degrees([s.state.trk[0] for s in ref]) % 360
    assert len(set(gs0.tolist())) == 60 and gs0.min() < 6.0 and gs0.max() > 14.0
    assert len(set(hdg0.tolist())) == 60 and hdg0.min() < 30.0 and hdg0.max() > 330.0
    # the geometry flown is the recorded angle: intruder track - target track
    for s in ref[:20]:
        for c in s.conflicts:
            it, tt = (s.state.trk[list(s.state.id).index(x)] for x in (c.intruder, c.target))
            assert (math.degrees(it - tt) - c.angle_deg + 180.0) % 360.0 - 180.0 == pytest.approx(
                0.0, abs=0.05
            )  # at CPA exactly; great circles turn
    # patience counts consecutive idle rounds: 5 is enough here (4 is not), though the agents take
    # more than 20 rounds in all
    assert len(generate_uav(40, UavConfig(agents=4, patience_rounds=5), seed=1)) == 40
    with pytest.raises(ValueError, match=r"no proposal accepted in 4 consecutive rounds"):
        generate_uav(40, UavConfig(agents=4, patience_rounds=4), seed=1)
    with pytest.raises(RuntimeError, match=r"found no acceptable UAV"):
        generate_uav(40, UavConfig(agents=4, max_rounds=20), seed=1)
    sev = np.array([1 - c.dcpa_nm * 1852 / 240.0 for s in generate_uav(60, UavConfig(), seed=2) for c in s.conflicts])
    assert sev.min() >= 0.1 - 1e-9 and sev.min() < 0.15 and sev.max() > 0.95  # severity U(0.1, 1)
    for bad, msg in ((UavConfig(agents=1), "generate_uav: agents must be >= 2, got 1"),):
        with pytest.raises(ValueError, match="^" + re.escape(msg) + "$"):
            generate_uav(3, bad)
    with pytest.raises(ValueError, match=r"^generate_uav: count must be >= 1, got 0$"):
        generate_uav(0)
    with pytest.raises(ValueError, match=r"^UavConfig\.cpa_side must be 'fixed' or 'random', got 'left'$"):
        UavConfig(cpa_side="left")
    msg = (
        "generate_uav: UAV 2 of 3: no proposal accepted in 5 consecutive rounds (4 of 4 scenarios still short); "
        "the conflict check (look-ahead 100 s vs t_los 15 s) rejects them all -- fewer agents or a shorter look-ahead"
    )
    with pytest.raises(ValueError, match="^" + re.escape(msg) + "$"):
        generate_uav(4, UavConfig(agents=3, lookahead_s=100.0, patience_rounds=5), seed=1)
    with pytest.raises(RuntimeError, match=r"^generate_uav: 4 scenarios found no acceptable UAV 2 in 3 rounds$"):
        generate_uav(4, UavConfig(agents=3, lookahead_s=100.0, max_rounds=3), seed=1)


def test_uav_reference_heading_is_algorithm2s_uniform_1_to_360_and_patience_counts_every_round(monkeypatch):
    """Algorithm 2 draws the reference UAV's heading from UNIFORM(1, 360) degrees: over 5,000
    scenarios every heading lies in [1, 360), and both ends are reached within a degree (a range
    that starts at 2 or reaches 361 fails). ``patience_rounds`` counts the idle rounds from an
    agent's very first: a hopeless configuration (look-ahead beyond t_los: every proposal conflicts
    with its own target) runs exactly that many conflict checks, one per round, before it gives up."""
    import skysep.scenarios.uav as uav

    s = generate_uav(5000, UavConfig(agents=2), seed=3)
    hdg = np.degrees(np.array([x.state.trk[0] for x in s]))
    assert hdg.min() >= 1.0 and hdg.max() < 360.0 and hdg.min() < 2.0 and hdg.max() > 359.0
    calls = []
    real = uav.detect
    monkeypatch.setattr(uav, "detect", lambda *a, **k: calls.append(1) or real(*a, **k))
    for patience in (1, 3):
        calls.clear()
        with pytest.raises(ValueError, match=f"no proposal accepted in {patience} consecutive rounds"):
            generate_uav(4, UavConfig(agents=3, lookahead_s=100.0, patience_rounds=patience), seed=1)
        assert len(calls) == patience


def _record():
    return to_dict(generate_uav(1, UavConfig(agents=3), seed=1)[0])


def _set(path, value):
    def patch(d):
        *head, last = path
        for k in head:
            d = d[k]
        if value is KeyError:
            del d[last]
        else:
            d[last] = value

    return patch


@pytest.mark.parametrize(
    "path, value, message",
    [
        (("schema",), "x", "<scenario>.schema: expected 'skysep.scenario', got 'x'"),
        (("schema",), KeyError, "<scenario>.schema: expected 'skysep.scenario', got None"),
        (("version",), 2, "<scenario>.version: this skysep reads version 1, got 2"),
        (("id",), "", "<scenario>.id: expected a non-empty string"),
        (("id",), 5, "<scenario>.id: expected a non-empty string"),
        (("aircraft",), [], "<scenario>.aircraft: expected a non-empty list"),
        (("aircraft",), {"a": 1}, "<scenario>.aircraft: expected a non-empty list"),
        (("aircraft", 1), 5, "<scenario>: aircraft[1]: expected an object"),
        (("aircraft", 1, "flight_id"), "", "<scenario>: aircraft[1].flight_id: expected a non-empty string"),
        (("aircraft", 1, "flight_id"), 7, "<scenario>: aircraft[1].flight_id: expected a non-empty string"),
        (("aircraft", 1, "flight_id"), "UAV1", "<scenario>: aircraft[1].flight_id: duplicate 'UAV1'"),
        (("aircraft", 1, "type"), 3, "<scenario>: aircraft[1].type: expected a string, got 3"),
        (("aircraft", 1, "lat_deg"), KeyError, "<scenario>: aircraft[1].lat_deg: missing"),
        (("aircraft", 1, "lat_deg"), "41", "<scenario>: aircraft[1].lat_deg: expected a finite number, got '41'"),
        (("aircraft", 1, "lat_deg"), True, "<scenario>: aircraft[1].lat_deg: expected a finite number, got True"),
        (("aircraft", 1, "lat_deg"), 90.5, "<scenario>: aircraft[1].lat_deg: 90.5 is outside [-90, 90]"),
        (
            ("aircraft", 1, "lat_deg"),
            10**400,
            "<scenario>: aircraft[1].lat_deg: the number " + repr(10**400)[:37] + "... is too large",
        ),
        (
            ("aircraft", 1, "lat_deg"),
            float("nan"),
            "<scenario>: aircraft[1].lat_deg: expected a finite number, got nan",
        ),
        (("aircraft", 1, "lon_deg"), -180.5, "<scenario>: aircraft[1].lon_deg: -180.5 is outside [-180, 180]"),
        (("aircraft", 1, "alt_ft"), 100000.5, "<scenario>: aircraft[1].alt_ft: 100000.5 is outside [-2000, 100000]"),
        (("aircraft", 1, "gs_kt"), -0.5, "<scenario>: aircraft[1].gs_kt: -0.5 is outside [0, 2000]"),
        (("aircraft", 1, "trk_deg"), 360.5, "<scenario>: aircraft[1].trk_deg: 360.5 is outside [-360, 360]"),
        (("aircraft", 1, "vs_fpm"), 30000.5, "<scenario>: aircraft[1].vs_fpm: 30000.5 is outside [-30000, 30000]"),
        (("conflicts",), 5, "<scenario>.conflicts: expected a list, got 5"),
        (("conflicts", 0), "x", "<scenario>: conflicts[0]: expected an object"),
        (
            ("conflicts", 0, "target"),
            "NOPE",
            "<scenario>: conflicts[0].target: 'NOPE' is not an aircraft of the scenario",
        ),
        (("conflicts", 0, "intruder"), 4, "<scenario>: conflicts[0].intruder: 4 is not an aircraft of the scenario"),
        (("conflicts", 0, "intruder"), "UAV1", None),  # replaced below: the target's own id
        (("conflicts", 0, "dcpa_nm"), -0.5, "<scenario>: conflicts[0].dcpa_nm: -0.5 is outside [0, inf]"),
        (("conflicts", 0, "tlos_s"), -1, "<scenario>: conflicts[0].tlos_s: -1 is outside [0, inf]"),
        (("conflicts", 0, "angle_deg"), KeyError, "<scenario>: conflicts[0].angle_deg: missing"),
        (("conflicts", 0, "dh_ft"), "x", "<scenario>: conflicts[0].dh_ft: expected a finite number, got 'x'"),
        (
            ("conflicts", 0, "side"),
            0,
            "<scenario>: conflicts[0].side: expected 1 (CRECONF's side) or -1 (mirrored), got 0",
        ),
        (
            ("conflicts", 0, "side"),
            True,
            "<scenario>: conflicts[0].side: expected 1 (CRECONF's side) or -1 (mirrored), got True",
        ),
        (("params",), [1], "<scenario>.params: expected an object, got [1]"),
        (("seed",), -1, "<scenario>.seed: expected a non-negative integer or null, got -1"),
        (("seed",), 2**63, "<scenario>.seed: expected a non-negative integer or null, got 9223372036854775808"),
        (("seed",), 1.5, "<scenario>.seed: expected a non-negative integer or null, got 1.5"),
        (("seed",), False, "<scenario>.seed: expected a non-negative integer or null, got False"),
        (("generator",), 3, "<scenario>.generator: expected a string, got 3"),
        (("base",), ["b"], "<scenario>.base: expected a string, got ['b']"),
        (
            ("minima",),
            "5 NM",
            "<scenario>.minima: expected an object with ['hpz_ft', 'lookahead_s', 'rpz_nm'], got '5 NM'",
        ),
        (("minima",), {"rpz": 5}, "<scenario>.minima.rpz: unknown key; expected ['hpz_ft', 'lookahead_s', 'rpz_nm']"),
        (("minima",), {"rpz_nm": 0}, "<scenario>.minima.rpz_nm: 0 is outside [1e-06, 1000]"),
    ],
)
def test_scenario_record_errors_name_the_field(path, value, message):
    d = _record()
    if message is None:
        value, message = (
            d["conflicts"][0]["target"],
            f"<scenario>: conflicts[0]: an aircraft cannot be its own intruder ({d['conflicts'][0]['target']!r})",
        )
    _set(path, value)(d)
    with pytest.raises(InputError, match="^" + re.escape(message) + "$"):
        from_dict(d)
    assert not isinstance(from_dict(_record()), Exception)


def test_scenario_record_defaults_and_limits_by_hand():
    d = _record()
    for k, v in (
        ("lat_deg", -90.0),
        ("lon_deg", 180.0),
        ("alt_ft", -2000.0),
        ("gs_kt", 2000.0),
        ("trk_deg", -360.0),
        ("vs_fpm", 30000.0),
    ):
        d["aircraft"][0][k] = v  # each limit is inclusive
    del d["aircraft"][1]["type"], d["aircraft"][1]["vs_fpm"]
    d["aircraft"][2]["vs_fpm"] = -250.0
    d.update(generator=None, params=None, conflicts=None, minima=None, seed=None, base="b-1")
    s = from_dict(d, "f.jsonl: line 3")
    a = s.state.to_aviation()
    assert s.state.type.tolist() == ["M600", "", "M600"] and a["vs_fpm"].tolist() == pytest.approx(
        [30000.0, 0.0, -250.0]
    )
    assert (a["lat"][0], a["alt_ft"][0], a["gs_kt"][0]) == pytest.approx((-90.0, -2000.0, 2000.0))
    assert abs(a["lon"][0]) == pytest.approx(180.0)
    assert (s.generator, s.params, s.conflicts, s.minima, s.seed, s.base) == ("manual", {}, (), {}, None, "b-1")
    d["aircraft"][0]["lat_deg"] = 91.0
    with pytest.raises(InputError, match=r"^f\.jsonl: line 3: aircraft\[0\]\.lat_deg: 91 is outside \[-90, 90\]$"):
        from_dict(d, "f.jsonl: line 3")
    with pytest.raises(InputError, match=r"^<scenario>: expected a JSON object$"):
        from_dict([1])


def test_scenario_records_round_trip_every_field_and_read_errors(tmp_path):
    from skysep.scenarios.io import to_dict

    p = tmp_path / "g.scn"
    p.write_text(_SCN_GOLDEN)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = from_scn(p)
    s = replace(s, base="base-7", seed=2**63 - 1, params={"k": [1, 2]})
    back = from_dict(json.loads(json.dumps(to_dict(s))))
    assert (back.id, back.base, back.seed, back.params, back.minima, back.generator) == (
        s.id,
        "base-7",
        2**63 - 1,
        {"k": [1, 2]},
        s.minima,
        "bluesky-scn",
    )
    assert back.conflicts == s.conflicts and back.conflicts[0].intruder_gs_kt is not None
    assert back.conflicts[0].tlosv_s == 60.0 and back.conflicts[1].dh_ft == 1500.0
    for k in ("lat", "lon", "alt", "gs", "trk", "vs"):
        np.testing.assert_allclose(getattr(back.state, k), getattr(s.state, k), rtol=1e-12, atol=1e-12)
    assert from_dict({**to_dict(s), "seed": 127}).seed == 127
    with pytest.raises(ValueError, match=r"^to_dict takes a scenario with an unbatched state$"):
        to_dict(replace(s, state=TrafficState.stack([s.state, s.state])))
    # reading: the line of a broken JSON line, .json's own line numbers, nesting
    good = json.dumps(to_dict(s))
    f = tmp_path / "s.jsonl"
    f.write_text(good + "\n\n" + good.replace('"id": "g"', '"id": "h"') + "\n{broken\n")
    with pytest.raises(InputError, match="^" + re.escape(f"{f}: line 4: not valid JSON (")):
        read_scenarios(f)
    f.write_text(good + "\n" + "[" * 100000 + "]" * 100000 + "\n")
    with pytest.raises(InputError, match="^" + re.escape(f"{f}: line 2: JSON nested too deeply") + "$"):
        read_scenarios(f)
    f.write_text(good + "\n\n" + good + "\n")
    assert len(read_scenarios(f)) == 2  # blank lines are skipped, not the end
    j = tmp_path / "s.json"
    j.write_text('{\n "schema": 1,\n oops\n}')
    with pytest.raises(InputError, match="^" + re.escape(f"{j}: line 3: not valid JSON (")):
        read_scenarios(j)
    j.write_text("[" * 100000 + "]" * 100000)
    with pytest.raises(InputError, match="^" + re.escape(f"{j}: JSON nested too deeply") + "$"):
        read_scenarios(j)


def test_scn_speed_below_one_is_mach_and_one_is_a_cas(tmp_path):
    p = tmp_path / "m.scn"
    p.write_text(
        "00:00:00.00>CRE A,A320,50,4,90,FL300,0.99\n00:00:00.00>CRE B,A320,51,4,90,FL300,1\n"
        "00:00:00.00>CRE C,A320,52,4,90,FL300,1.5\n"
    )
    gs = from_scn(p).state.gs
    h, kt = 30000 * 0.3048, 1852 / 3600
    assert gs[0] == pytest.approx(oracle.isa_tas(h, mach=0.99), rel=1e-12)
    assert gs[1] == pytest.approx(oracle.isa_tas(h, cas=1 * kt), rel=1e-9)
    assert gs[2] == pytest.approx(oracle.isa_tas(h, cas=1.5 * kt), rel=1e-9)


@pytest.mark.parametrize("cpa_side", ["fixed", "random"])
def test_enroute_pairs_pass_on_the_recorded_side(cpa_side):
    """Algorithm 1's intruders pass their target on CRECONF's side (+1) with ``fixed`` and on either
    side with ``random``, as recorded: measured from the pair's geometry, the sign of z(v_r x r) at
    the start (r = intruder - target, v_r = v_target - v_intruder; constant along straight
    relative motion), over the intended crossing pairs with t_los <= 300 s (d_cpa 1-4 NM: never on
    the line; within ~60 NM the start's flat-earth frame is the pair's, while 200 NM apart the great
    circles' convergence moves the CPA by more than its distance). An overtake (0 deg) is left out:
    its relative track, and with it the geometric side of creconf's ``side``, turns with which of
    the two is faster."""
    from skysep import geo
    from skysep.scenarios.enroute import EnrouteConfig, augment, synthetic_bases

    cfg = EnrouteConfig(count=80, n_base=8, cpa_side=cpa_side)
    rng = np.random.default_rng(31)
    scen = augment(synthetic_bases(cfg, seed=rng), cfg, seed=rng)
    measured, recorded = [], []
    for s in scen:
        (c,) = s.conflicts
        if c.angle_deg == 0.0 or c.tlos_s > 300.0:
            continue
        t, i = list(s.state.id).index(c.target), list(s.state.id).index(c.intruder)
        st = s.state
        e, n = geo.enu(st.lat[i], st.lon[i], st.lat[t], st.lon[t])
        vx = st.gs[t] * np.sin(st.trk[t]) - st.gs[i] * np.sin(st.trk[i])
        vy = st.gs[t] * np.cos(st.trk[t]) - st.gs[i] * np.cos(st.trk[i])
        measured.append(np.sign(vx * n - vy * e))
        recorded.append(1 if c.side is None else c.side)
        assert (c.side is None) == (cpa_side == "fixed")
    assert len(scen) == 80 and len(measured) >= 30 and measured == recorded
    assert set(recorded) == ({1} if cpa_side == "fixed" else {-1, 1})
    with pytest.raises(ValueError, match=r"^EnrouteConfig\.cpa_side must be 'fixed' or 'random', got 'left'$"):
        EnrouteConfig(cpa_side="left")


def test_mixed_n_sets_draw_every_count_in_the_range_and_repeat_with_the_seed():
    from skysep.scenarios.uav import UavConfig, generate_uav

    cfg = UavConfig(agents=2, agents_max=6)
    a = generate_uav(60, cfg, seed=4)
    n = np.array([s.state.n for s in a])
    assert set(n.tolist()) == {2, 3, 4, 5, 6} and [s.id for s in a] == [f"uav-{k:02d}" for k in range(1, 61)]
    assert all(len(s.conflicts) == s.state.n - 1 for s in a)  # Algorithm 2: one intruder per added UAV
    b = generate_uav(60, cfg, seed=4)
    assert all(np.array_equal(x.state.lat, y.state.lat) for x, y in zip(a, b))
    assert a[0].params["agents_max"] == 6
    with pytest.raises(ValueError, match="agents_max"):
        UavConfig(agents=4, agents_max=3)


def test_dense_clusters_start_free_of_each_other_and_spread_at_the_density():
    """No UAV of one cluster has a conflict with another cluster's within the 8 s look-ahead at the
    start (straight-line CPA by hand), and the clusters' reference UAVs lie in the square of the
    stated density (widened by how far a cluster is flown back)."""
    from skysep import geo
    from skysep.scenarios.uav import UavConfig, generate_uav

    cfg = UavConfig(agents=3, clusters=4, density_per_km2=2.0)
    scen = generate_uav(25, cfg, seed=8)
    side = 1000.0 * math.sqrt(12 / 2.0)
    for s in scen:
        st = s.state
        e, no = geo.enu(st.lat, st.lon, np.radians(cfg.lat_deg), np.radians(cfg.lon_deg))
        vx, vy = st.gs * np.sin(st.trk), st.gs * np.cos(st.trk)
        for i in range(12):
            for j in range(i + 1, 12):
                if i // 3 == j // 3:
                    continue
                dx, dy, ux, uy = e[j] - e[i], no[j] - no[i], vx[j] - vx[i], vy[j] - vy[i]
                t = min(max(-(dx * ux + dy * uy) / (ux * ux + uy * uy), 0.0), cfg.lookahead_s)
                assert math.hypot(dx + ux * t, dy + uy * t) >= cfg.rpz_m - 0.5  # projections differ by < 0.5 m
        back = cfg.spd_max_kt * 1852 / 3600 * cfg.stagger_s
        ref = np.arange(0, 12, 3)
        assert (np.abs(e[ref]) <= side / 2 + back + 1.0).all() and (np.abs(no[ref]) <= side / 2 + back + 1.0).all()
    spread = np.array([geo.enu(s.state.lat[0], s.state.lon[0], np.radians(41.4), np.radians(2.15)) for s in scen])
    assert spread.std() > side / 5  # spread over the square, not stacked at the reference point
