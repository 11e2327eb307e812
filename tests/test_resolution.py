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
        math.hypot(nvx[0, 1] - vx[0, 1], nvy[0, 1] - vy[0, 1]))


def test_no_conflict_no_change():
    x, y = np.array([[0.0, 5000.0]]), np.array([[0.0, 0.0]])
    vx, vy = np.array([[0.0, 0.0]]), np.array([[10.0, 10.0]])
    c = detect_enu(x, y, np.zeros((1, 2)), vx, vy, np.zeros((1, 2)), minima=M)
    nvx, nvy = mvp_velocity(x, y, vx, vy, c, M.horizontal_m)
    assert len(c) == 0 and (nvx == vx).all() and (nvy == vy).all()


def test_mvp_beats_no_action_in_the_uav_env():
    from skysep.envs.uav_compound import UavCompoundConfig, UavCompoundVec
    from skysep.evaluation import rollout_episodes

    res = {}
    for name in ("none", "mvp"):
        vec = UavCompoundVec(64, UavCompoundConfig(pool_size=64), auto_reset=False, sequential=True)
        res[name] = rollout_episodes(vec, lambda o, i: vec.baseline_actions(name), seed=3)
    assert res["mvp"]["los"].mean() < 0.6 * res["none"]["los"].mean()
    assert res["mvp"]["nmac"].sum() < res["none"]["nmac"].sum()
