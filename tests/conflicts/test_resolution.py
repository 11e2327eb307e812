import math

import numpy as np
import pytest

from skysep.conflicts.detection import detect_enu
from skysep.conflicts.minima import SeparationMinima
from skysep.conflicts.resolution import mvp_velocity

M = SeparationMinima.uav()


def dcpa_by_hand(x, y, vx, vy):
    dx, dy, ux, uy = x[1] - x[0], y[1] - y[0], vx[1] - vx[0], vy[1] - vy[0]
    t = -(dx * ux + dy * uy) / (ux * ux + uy * uy)
    return math.hypot(dx + ux * t, dy + uy * t)


def test_head_on_both_turn_right():
    # A at the origin flying north, B 2 km north flying south, exactly head-on
    x, y = np.array([[0.0, 0.0]]), np.array([[0.0, 2000.0]])
    vx, vy = np.array([[0.0, 0.0]]), np.array([[10.0, -10.0]])
    c = detect_enu(x, y, np.zeros((1, 2)), vx, vy, np.zeros((1, 2)), minima=M.__class__.uav(lookahead_s=200))
    nvx, nvy = mvp_velocity(x, y, vx, vy, c, M.horizontal_m)
    assert nvx[0, 0] > 0 and nvx[0, 1] < 0  # A (north-bound) east, B (south-bound) west: both right
    assert nvy[0, 0] == pytest.approx(10.0) and nvy[0, 1] == pytest.approx(-10.0)


@pytest.mark.parametrize("angle_deg, offset_m", [(90.0, 50.0), (45.0, -80.0), (135.0, 0.0), (170.0, 120.0)])
def test_mvp_clears_the_zone(angle_deg, offset_m):
    # crossing at the origin in 100 s with a miss of offset_m; after MVP the predicted miss
    # (computed here by hand) is at least R
    v = 10.0
    a = math.radians(angle_deg)
    x = np.array([[0.0, -v * 100 * math.sin(a) + offset_m]])
    y = np.array([[-v * 100, -v * 100 * math.cos(a)]])
    vx, vy = np.array([[0.0, v * math.sin(a)]]), np.array([[v, v * math.cos(a)]])
    c = detect_enu(x, y, np.zeros((1, 2)), vx, vy, np.zeros((1, 2)), minima=SeparationMinima.uav(lookahead_s=300))
    assert len(c) == 1 and dcpa_by_hand(x[0], y[0], vx[0], vy[0]) < M.horizontal_m
    nvx, nvy = mvp_velocity(x, y, vx, vy, c, M.horizontal_m)
    assert dcpa_by_hand(x[0], y[0], nvx[0], nvy[0]) >= M.horizontal_m
    # cooperative: the two share the manoeuvre equally
    assert math.hypot(nvx[0, 0] - vx[0, 0], nvy[0, 0] - vy[0, 0]) == pytest.approx(
        math.hypot(nvx[0, 1] - vx[0, 1], nvy[0, 1] - vy[0, 1])
    )


def test_no_conflict_no_change():
    x, y = np.array([[0.0, 5000.0]]), np.array([[0.0, 0.0]])
    vx, vy = np.array([[0.0, 0.0]]), np.array([[10.0, 10.0]])
    c = detect_enu(x, y, np.zeros((1, 2)), vx, vy, np.zeros((1, 2)), minima=M)
    nvx, nvy = mvp_velocity(x, y, vx, vy, c, M.horizontal_m)
    assert len(c) == 0 and (nvx == vx).all() and (nvy == vy).all()


def test_mvp_beats_no_action_in_the_uav_env():
    from skysep.envs.uav_compound import UavCompoundConfig, UavCompoundVec
    from skysep.evaluation.rollout import rollout_episodes

    # under the report's rule (no fly-out: measured 1.11 vs 2.69 LoS per episode) and judged after
    # the 120 s fly-out (1.64 vs 2.72: MVP's late turns leave some conflicts behind)
    for flyout_s, share in ((0.0, 0.6), (120.0, 0.7)):
        res = {}
        for name in ("none", "mvp"):
            cfg = UavCompoundConfig(pool_size=64, flyout_s=flyout_s)
            vec = UavCompoundVec(64, cfg, auto_reset=False, sequential=True)
            res[name] = rollout_episodes(vec, lambda o, i: vec.baseline_actions(name), seed=3)
        assert res["mvp"]["los"].mean() < share * res["none"]["los"].mean(), flyout_s
        assert res["mvp"]["nmac"].sum() < res["none"]["nmac"].sum()


def _mvp_by_hand(x, y, vx, vy, conflicts, R, cooperative=True, factor=1.05, t_min=1.0):
    # the module docstring's formula, one conflict at a time, in plain Python
    nvx, nvy = vx.astype(float).copy(), vy.astype(float).copy()
    share = 0.5 if cooperative else 1.0
    for b, i, j in zip(conflicts.batch.tolist(), conflicts.i.tolist(), conflicts.j.tolist()):
        dx, dy = x[b, j] - x[b, i], y[b, j] - y[b, i]
        ux, uy = vx[b, j] - vx[b, i], vy[b, j] - vy[b, i]
        u2 = ux * ux + uy * uy
        t = -(dx * ux + dy * uy) / u2 if u2 > 0 else 0.0
        mx, my = dx + ux * t, dy + uy * t
        m = math.hypot(mx, my)
        if m < 1e-6:  # head-on: -m to i's right, i.e. m = (uy, -ux) / |u|
            ex, ey = uy / math.sqrt(u2), -ux / math.sqrt(u2)
        else:
            ex, ey = mx / m, my / m
        k = share * max(factor * R - m, 0.0) / max(t, t_min)
        nvx[b, i] -= k * ex
        nvy[b, i] -= k * ey
        nvx[b, j] += k * ex
        nvy[b, j] += k * ey
    return nvx, nvy


def test_mvp_by_hand_numbers():
    # A at the origin north-bound 10 m/s, B 100 m east and 1000 m north south-bound 10 m/s:
    # tcpa = 50 s, miss m = (100, 0) m, intrusion 1.05 x 240 - 100 = 152 m, k = 152 / 50 / 2
    x, y = np.array([[0.0, 100.0]]), np.array([[0.0, 1000.0]])
    vx, vy = np.array([[0.0, 0.0]]), np.array([[10.0, -10.0]])
    c = detect_enu(x, y, np.zeros((1, 2)), vx, vy, np.zeros((1, 2)), minima=SeparationMinima.uav(lookahead_s=100))
    assert len(c) == 1
    nvx, nvy = mvp_velocity(x, y, vx, vy, c, 240.0)
    np.testing.assert_allclose(nvx, [[-1.52, 1.52]], rtol=1e-12)
    np.testing.assert_allclose(nvy, [[10.0, -10.0]], rtol=1e-12)
    nvx, _ = mvp_velocity(x, y, vx, vy, c, 240.0, cooperative=False)  # only one resolves: the whole of it
    np.testing.assert_allclose(nvx, [[-3.04, 3.04]], rtol=1e-12)
    nvx, _ = mvp_velocity(x, y, vx, vy, c, 240.0, factor=1.0)  # (240 - 100) / 50 / 2
    np.testing.assert_allclose(nvx, [[-1.4, 1.4]], rtol=1e-12)
    nvx, _ = mvp_velocity(x, y, vx, vy, c, 240.0, t_min_s=100.0)  # tcpa below t_min: divided by t_min
    np.testing.assert_allclose(nvx, [[-0.76, 0.76]], rtol=1e-12)
    # a miss beyond f R: no intrusion, no change (the clip at 0, not a push towards the intruder)
    nvx, nvy = mvp_velocity(x, y, vx, vy, c, 90.0)
    assert (nvx == vx).all() and (nvy == vy).all()


@pytest.mark.parametrize("cooperative", [True, False])
def test_mvp_matches_the_formula_over_a_batch(cooperative):
    # several scenarios, aircraft in several conflicts each (their manoeuvres add up), diverging
    # pairs in LoS (tcpa < 0 -> t_min), the head-on case: every conflict by hand
    rng = np.random.default_rng(5)
    B, n = 4, 10
    x, y = rng.uniform(-700, 700, (B, n)), rng.uniform(-700, 700, (B, n))
    hdg, spd = rng.uniform(0, 2 * math.pi, (B, n)), rng.uniform(5, 25, (B, n))
    vx, vy = spd * np.sin(hdg), spd * np.cos(hdg)
    x[3, :2], y[3, :2], vx[3, :2], vy[3, :2] = [0.0, 600.0], [0.0, 800.0], [7.2, -7.2], [9.6, -9.6]  # head-on, diagonal
    x[2, :2], y[2, :2], vx[2, :2], vy[2, :2] = [0.0, 0.0], [0.0, 280.0], [5.0, 5.0], [5.0, 4.6]  # head-on at 0.4 m/s
    x[1, :2], y[1, :2], vx[1, :2], vy[1, :2] = (
        [0.0, 100.0],
        [0.0, 0.0],
        [3.0, 3.0],
        [4.0, 4.0],
    )  # LoS, no relative motion
    x[0, :2], y[0, :2], vx[0, :2], vy[0, :2] = [0.0, 0.5], [0.0, 300.0], [0.0, 0.0], [8.0, -8.0]  # a miss of 0.5 m
    minima = SeparationMinima.uav(lookahead_s=120)
    c = detect_enu(x, y, np.zeros((B, n)), vx, vy, np.zeros((B, n)), minima=minima)
    counts = np.bincount(np.r_[c.batch * n + c.i, c.batch * n + c.j], minlength=B * n)
    assert len(c) > 20 and counts.max() >= 3 and (c.tcpa < 0).any() and set(c.batch.tolist()) == set(range(B))
    for t_min in (1.0, 0.5):  # t_min below 1 s: the pair without relative motion divides by it
        got = mvp_velocity(x, y, vx, vy, c, minima.horizontal_m, cooperative=cooperative, t_min_s=t_min)
        want = _mvp_by_hand(x, y, vx, vy, c, minima.horizontal_m, cooperative=cooperative, t_min=t_min)
        np.testing.assert_allclose(got[0], want[0], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(got[1], want[1], rtol=1e-9, atol=1e-9)
    first = {b: (c.i == 0) & (c.j == 1) & (c.batch == b) for b in range(B)}
    assert all(first[b].sum() == 1 for b in range(B))
    assert c.dcpa[first[3]][0] < 1e-6 and c.dcpa[first[2]][0] < 1e-6  # the head-on branch, fast and slow
    assert c.los[first[1]][0] and c.dcpa[first[0]][0] == pytest.approx(0.5, abs=1e-6)


def _vo_one(x, y, vx, vy, trk_pref, reciprocal, horizon_s=300.0, offsets=tuple(range(-90, 91, 5)), **kw):
    """vo_track for every aircraft of one row, each observing all others (the env's call shape)."""
    from skysep.conflicts.resolution import vo_track

    x, y, vx, vy = (np.asarray(a, float)[None] for a in (x, y, vx, vy))
    n = x.shape[1]
    dx, dy = x[:, None, :] - x[:, :, None], y[:, None, :] - y[:, :, None]
    valid = ~np.eye(n, dtype=bool)[None]
    gs, trk = np.hypot(vx, vy), np.arctan2(vx, vy)
    return vo_track(
        dx,
        dy,
        np.broadcast_to(vx[:, None, :], dx.shape),
        np.broadcast_to(vy[:, None, :], dx.shape),
        vx,
        vy,
        gs,
        trk,
        np.asarray(trk_pref, float)[None],
        valid,
        valid & np.asarray(reciprocal, bool),
        M.horizontal_m,
        horizon_s,
        offsets,
        **kw,
    )[0]


def _miss_by_hand(p, v, q, w, horizon_s):
    """Smallest distance of two straight tracks within [0, horizon_s], in plain Python."""
    dx, dy, ux, uy = q[0] - p[0], q[1] - p[1], w[0] - v[0], w[1] - v[1]
    t = min(max(-(dx * ux + dy * uy) / (ux * ux + uy * uy), 0.0), horizon_s) if ux or uy else 0.0
    return math.hypot(dx + ux * t, dy + uy * t)


def test_vo_head_on_both_turn_right_just_enough():
    """Head-on, 2 km apart at 10 m/s each, both running the reciprocal VO: each turns right (the
    tie-break) by the smallest candidate that clears 1.05 R between them, flown as chosen."""
    x, y, vx, vy = [0.0, 0.0], [0.0, 2000.0], [0.0, 0.0], [10.0, -10.0]
    trk = _vo_one(x, y, vx, vy, [0.0, math.pi], [[False, True], [True, False]])
    off = np.degrees(np.mod(trk - np.array([0.0, math.pi]) + math.pi, 2 * math.pi) - math.pi)
    assert off[0] > 0 and off[1] > 0 and off[0] == pytest.approx(off[1])  # both to their right, symmetric
    v = [(10 * math.sin(t), 10 * math.cos(t)) for t in trk]
    miss = _miss_by_hand((0.0, 0.0), v[0], (0.0, 2000.0), v[1], 300.0)
    assert miss >= 1.05 * M.horizontal_m
    smaller = math.radians(off[0] - 5.0)  # the next candidate in: not enough
    v_small = [(10 * math.sin(smaller), 10 * math.cos(smaller)), (-10 * math.sin(smaller), -10 * math.cos(smaller))]
    assert _miss_by_hand((0.0, 0.0), v_small[0], (0.0, 2000.0), v_small[1], 300.0) < 1.05 * M.horizontal_m


def test_vo_against_a_non_cooperative_intruder_takes_the_whole_manoeuvre():
    """An intruder that does not manoeuvre: the observer alone must clear it (a larger turn than
    half of the head-on's), and its preferred track wins as soon as it is free."""
    x, y, vx, vy = [0.0, 0.0], [0.0, 2000.0], [0.0, 0.0], [10.0, -10.0]
    coop = _vo_one(x, y, vx, vy, [0.0, math.pi], [[False, True], [True, False]])
    alone = _vo_one(x, y, vx, vy, [0.0, math.pi], [[False, False], [False, False]])
    assert alone[0] > coop[0] > 0
    v = (10 * math.sin(alone[0]), 10 * math.cos(alone[0]))
    assert _miss_by_hand((0.0, 0.0), v, (0.0, 2000.0), (0.0, -10.0), 300.0) >= 1.05 * M.horizontal_m
    # far apart and diverging: the preferred track (here 30 deg off the current one) is free, chosen exactly
    free = _vo_one(
        [0.0, 5000.0], [0.0, 0.0], [0.0, 10.0], [10.0, 0.0], [math.radians(30), math.pi / 2], [[0, 0], [0, 0]]
    )
    assert free[0] == pytest.approx(math.radians(30))


def test_vo_with_every_candidate_blocked_picks_the_least_penetration():
    """Inside the zone and closing head-on, only a few candidates: the one that opens the most (the
    widest turn) is chosen, not the preferred straight track."""
    x, y, vx, vy = [0.0, 0.0], [0.0, 200.0], [0.0, 0.0], [10.0, -10.0]
    trk = _vo_one(x, y, vx, vy, [0.0, math.pi], [[False, False], [False, False]], offsets=(-15.0, 0.0, 15.0))
    assert abs(math.degrees(trk[0])) == pytest.approx(15.0)


@pytest.mark.parametrize(
    "alt_a_ft, alt_b_ft, vs_b_fpm, overlap",
    [
        (35000.0, 36000.0, 0.0, False),  # adjacent levels, exactly H apart: never
        (35000.0, 35999.0, 0.0, True),
        (35000.0, 37000.0, -1000.0, True),  # descends through A's level within the horizon (300 s)
        (35000.0, 37000.0, 1000.0, False),
        (34000.0, 37000.0, -300.0, False),  # 1,500 ft above A at the horizon's end: not yet
        (34000.0, 37000.0, -500.0, True),  # 500 ft above at the end
    ],
)
def test_vertical_overlap_compares_as_detection(alt_a_ft, alt_b_ft, vs_b_fpm, overlap):
    from skysep.conflicts.resolution import vertical_overlap
    from skysep.units import FPM, FT

    dalt = np.array(alt_b_ft * FT - alt_a_ft * FT)
    assert bool(vertical_overlap(dalt, np.array(vs_b_fpm * FPM), 1000.0 * FT, 300.0)) is overlap
