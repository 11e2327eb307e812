"""The decision kernel's two shortcuts (issue 27): small calls on the calling thread alone, and the
settled tail of a long fly-out sampled on straight relative motion. Neither may change what an
episode records beyond the flat earth's centimetres."""

from __future__ import annotations

import math

import numpy as np
import pytest

from skysep.envs import core as core_mod
from skysep.envs.uav_compound import UavCompoundConfig, UavCompoundVec
from skysep.scenarios.scenario import Scenario
from skysep.traffic.kinematics import Commands
from skysep.traffic.state import TrafficState

KT = 1852.0 / 3600.0
R_EARTH = 6371008.8  # the same sphere, written out


def _pair(dy_m: float, kt: float, hdg2: float = 180.0, climb2_fpm: float = 0.0, dx_m: float = 0.0, dz_ft=0.0):
    """Two UAVs at 48 N, 100 ft: C1 at the origin heading north, C2 ``dy_m`` north (``dx_m`` east)
    and ``dz_ft`` above it heading ``hdg2``, both at ``kt``; C2 climbing at ``climb2_fpm``. As a
    (1, 2) state."""
    lat = 48.0 + np.degrees(np.array([0.0, dy_m]) / R_EARTH)
    lon = 8.0 + np.degrees(np.array([0.0, dx_m]) / (R_EARTH * math.cos(math.radians(48.0))))
    s = TrafficState.from_aviation(["C1", "C2"], lat, lon, [100.0, 100.0 + dz_ft], kt, [0.0, hdg2], [0.0, climb2_fpm])
    return TrafficState.stack([s])


def _core(state: TrafficState) -> core_mod.BatchedCore:
    scen = Scenario(id="pair", state=state.scenario(0), generator="uav-algorithm2")
    vec = UavCompoundVec(1, UavCompoundConfig(agents=2), scenarios=[scen], auto_reset=False)
    vec.reset(0)
    return vec.core


def _head_on_samples(gap_m: float, closing_ms: float, r_m: float, n: int) -> tuple[int, float]:
    """By hand: sub-step k (k = 1..n, 1 s each) is a LoS sample when the gap then, gap - closing k
    (negative once they have passed), is within r in absolute value. (events, LoS seconds)."""
    inside = [abs(gap_m - closing_ms * k) < r_m for k in range(1, n + 1)]
    events = sum(1 for k, v in enumerate(inside) if v and (k == 0 or not inside[k - 1]))
    return events, float(sum(inside))


@pytest.mark.parametrize("tail", [False, True])
def test_a_settled_head_on_pair_is_sampled_as_by_hand(tail):
    """Two UAVs flying straight at each other: with or without the tail, the LoS samples of a
    120 s fly-out are the seconds at which the gap is within R, counted by hand; min_dist is the
    smallest sampled gap (to a centimetre)."""
    r = UavCompoundConfig().minima.horizontal_m
    for gap, kt in ((1500.0, 20.0), (3000.0, 15.0), (4000.0, 35.0)):
        state = _pair(gap, kt)
        core = _core(state)
        adv, _ = core.simulate(state, Commands(), 120, tail=tail)
        closing = 2 * kt * KT
        events, secs = _head_on_samples(gap, closing, r, 120)
        assert adv.los_pairs[0] == events and (adv.los_s[0] == secs).all(), (gap, kt)
        sampled = min(abs(gap - closing * k) for k in range(1, 121))
        assert adv.min_dist_m[0] == pytest.approx([sampled, sampled], abs=0.01)


def test_the_tail_agrees_with_flying_every_substep():
    """Fly-outs back to the reference track after random turns (4, 8 and 12 UAVs, 1024 rows each):
    the tail and the sub-stepped flight give the same LoS events in all but a few boundary rows,
    the same LoS seconds in 98 % of the rows and to 0.1 % in all (a pair grazing the minimum on
    near-parallel tracks can be centimetres either side of it for several samples), the nearest
    distance within 0.1 m, the same NMAC."""
    for agents, seed in ((4, 0), (8, 1), (12, 2)):
        vec = UavCompoundVec(1024, UavCompoundConfig(agents=agents), auto_reset=False)
        vec.reset(seed)
        rng = np.random.default_rng(seed)
        for _ in range(3):
            vec.step(rng.integers(0, 3, (1024, agents)))
        rows = np.arange(1024)
        cmd = Commands(trk=vec.core.trk0[rows])
        full = vec.core.fly_on(rows, cmd, 120.0)
        tail = vec.core.fly_on(rows, cmd, 120.0, tail=True)
        assert full.los_events.sum() > 1000  # random turns leave plenty of LoS to compare
        assert (full.los_events != tail.los_events).any(axis=1).sum() <= 3
        assert np.abs(full.los_s - tail.los_s).sum() <= 1e-3 * full.los_s.sum()
        assert (full.los_s != tail.los_s).any(axis=1).sum() <= 0.02 * rows.size
        assert (full.nmac_events == tail.nmac_events).all()
        fin = np.isfinite(full.min_dist_m)
        assert (np.isfinite(tail.min_dist_m) == fin).all()
        assert np.abs(full.min_dist_m[fin] - tail.min_dist_m[fin]).max() < 0.1


def test_the_tail_waits_for_every_aircraft_to_settle():
    """A UAV still turning (90 deg off its commanded track) or climbing to an altitude target keeps
    the row on sub-steps: the tail starts only once it is on track and level, so a turn that
    brings it into LoS is flown, not extrapolated from the start."""
    state = _pair(600.0, 20.0, hdg2=90.0, dx_m=-300.0)  # C2 crossing in front, heading east
    core = _core(state)
    turn = Commands(trk=np.radians([[0.0, 0.0]]))  # C2 turns north, parallel to C1
    for cmd in (turn, Commands(alt=np.array([[np.nan, 400 * 0.3048]]))):
        full, after_full = core.simulate(state, cmd, 60)
        tail, after_tail = core.simulate(state, cmd, 60, tail=True)
        assert full.los_s.tolist() == tail.los_s.tolist() and full.los_pairs.tolist() == tail.los_pairs.tolist()
        assert full.min_dist_m == pytest.approx(tail.min_dist_m, abs=0.05)
        # the state after: one step of the rest on the same great circle, within centimetres
        for f in ("lat", "lon"):
            assert np.abs(getattr(after_full, f) - getattr(after_tail, f)).max() * 6_371_000.0 < 0.05
        assert np.abs(after_full.alt - after_tail.alt).max() < 1e-6
        assert np.abs(after_full.trk - after_tail.trk).max() < 1e-5


def test_the_tail_samples_a_climbing_pair_in_three_dimensions():
    """C2 climbs at a constant rate through C1's level (no altitude target: settled at once): the
    samples of LoS need both the horizontal and the vertical minimum, as sub-stepped."""
    state = _pair(1200.0, 20.0, climb2_fpm=-300.0, dz_ft=200.0)
    core = _core(state)
    full, _ = core.simulate(state, Commands(), 120)
    tail, _ = core.simulate(state, Commands(), 120, tail=True)
    assert full.los_s.sum() > 0
    assert full.los_s.tolist() == tail.los_s.tolist() and full.nmac_pairs.tolist() == tail.nmac_pairs.tolist()


def test_one_thread_and_all_threads_give_the_same_bits(monkeypatch):
    """A step of a small batch runs on the calling thread alone, a large one on every thread: the
    same observations, rewards and events whichever way each call went."""
    runs = []
    for limit in (0, 1 << 62):
        monkeypatch.setattr(core_mod, "ONE_THREAD_WORK", limit)
        vec = UavCompoundVec(64, UavCompoundConfig(agents=4))
        obs, _ = vec.reset(3)
        rng = np.random.default_rng(3)
        out = [obs]
        for _ in range(25):
            obs, rew, term, trunc, info = vec.step(rng.integers(0, 3, (64, 4)))
            out += [obs, rew, term, trunc, info["los_s"], info["min_dist_m"]]
        runs.append(out)
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)


def test_a_settled_row_makes_the_rest_of_its_interval_in_one_step():
    """Straight flight with no command is settled after the first sub-step: with the tail the
    state after 60 sub-steps is exactly one 1 s step and then one 59 s step of the point-mass model
    (the public ``kinematics.step``), not sixty 1 s steps -- which it is without the tail. A UAV
    still turning settles later: one 1 s step per sub-step until its track is on target, then the rest
    in one step."""
    from skysep.traffic.kinematics import step

    state = _pair(1500.0, 20.0)
    core = _core(state)
    lim = core.config.limits
    _, after = core.simulate(state, Commands(), 60, tail=True)
    want = step(step(state, Commands(), 1.0, lim), Commands(), 59.0, lim)
    for f in ("lat", "lon", "alt", "gs", "trk", "vs"):
        np.testing.assert_array_equal(getattr(after, f), getattr(want, f), err_msg=f)
    _, full = core.simulate(state, Commands(), 60)
    s = state
    for _ in range(60):
        s = step(s, Commands(), 1.0, lim)
    np.testing.assert_array_equal(full.lat, s.lat)
    assert not np.array_equal(full.lat, after.lat) or not np.array_equal(full.lon, after.lon)
    # C2 turns 90 deg right at the UAV turn rate: one-second steps until on track, then one step
    turn = Commands(trk=np.radians([[0.0, 270.0]]))
    _, after = core.simulate(state, turn, 60, tail=True)
    s, k = state, 0
    while k < 60:  # settled: on track to 1e-6 rad plus twice a second's great-circle drift (written out)
        s, k = step(s, turn, 1.0, lim), k + 1
        off = abs((np.radians(270.0) - s.trk[0, 1] + math.pi) % (2 * math.pi) - math.pi)
        drift = 2 * s.gs[0, 1] * 1.0 * abs(math.tan(s.lat[0, 1])) / R_EARTH
        if off <= 1e-6 + drift:
            break
    assert 2 <= k < 10  # heading west at 48 N, 1.8e-6 rad off track once turned: settled all the same
    want = step(s, turn, float(60 - k), lim)
    for f in ("lat", "lon", "trk"):
        np.testing.assert_array_equal(getattr(after, f), getattr(want, f), err_msg=f)
