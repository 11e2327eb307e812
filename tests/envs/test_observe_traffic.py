"""``observe_traffic``: traffic flown by another simulator (BlueSky) observed as the env observes its
own. The oracle is the env itself: a fresh env of the same scenarios, handed the state that a
stepped env reached, must return exactly the observation, conflict graph and ``clear`` flags that
the stepped env returned from its step."""

import numpy as np
import pytest

from skysep.envs.enroute_pair import EnroutePairConfig, EnroutePairVec, generated_scenarios
from skysep.envs.uav_compound import UavCompoundConfig, UavCompoundVec
from skysep.scenarios.uav import UavConfig, generate_uav


def _uav_pair(agents=3, obs="rich", cpa_side_feature=False):
    scen = generate_uav(6, UavConfig(agents=agents), seed=4)
    cfg = UavCompoundConfig(agents=agents, obs=obs, cpa_side_feature=cpa_side_feature)
    make = lambda: UavCompoundVec(len(scen), cfg, scenarios=scen, auto_reset=False, sequential=True)  # noqa: E731
    return make(), make()


@pytest.mark.parametrize("obs,side", [("report", False), ("rich", False), ("rich", True)])
def test_uav_observe_traffic_equals_the_step_it_replaces(obs, side):
    flown, fresh = _uav_pair(obs=obs, cpa_side_feature=side)
    flown.reset(seed=2)
    rng = np.random.default_rng(0)
    for k in range(1, 5):
        o, _, _, _, info = flown.step(rng.integers(0, 3, (flown.num_envs, flown.n_agents)))
        fresh.reset(seed=2)
        o2, info2 = fresh.observe_traffic(flown.core.state, flown.core.t_decisions)
        np.testing.assert_array_equal(o2, o)
        np.testing.assert_array_equal(info2["adjacency"], info["adjacency"])
        np.testing.assert_array_equal(info2["clear"], info["clear"])
        assert (fresh.core.t_decisions == k).all()
    # and the observation is of the new traffic, not of the reset state
    assert not np.array_equal(o2, fresh.reset(seed=2)[0])


def test_enroute_observe_traffic_equals_the_step_it_replaces():
    scen = list(generated_scenarios(5, 3))
    cfg = EnroutePairConfig()
    flown, fresh = (EnroutePairVec(len(scen), cfg, scenarios=scen, auto_reset=False, sequential=True) for _ in "ab")
    flown.reset(seed=1)
    a = np.zeros((len(scen), 2, 3))
    a[..., 0], a[..., 1], a[..., 2] = 0.4, 1.0, 0.0  # a right turn and a slower speed: off the nominal route
    for _ in range(3):
        o, _, _, _, info = flown.step(a)
        fresh.reset(seed=1)
        o2, info2 = fresh.observe_traffic(flown.core.state, flown.core.t_decisions)
        np.testing.assert_array_equal(o2, o)
        np.testing.assert_array_equal(info2["clear"], info["clear"])
    assert np.abs(o2[:, :, 4]).max() > 0  # the cross-track feature saw the deviation


def test_observe_traffic_refuses_other_aircraft_or_shapes():
    flown, fresh = _uav_pair()
    flown.reset(seed=0)
    fresh.reset(seed=0)
    s = flown.core.state
    with pytest.raises(ValueError, match="shape"):
        fresh.observe_traffic(s.select(np.arange(3)))
    with pytest.raises(ValueError, match="ids"):
        fresh.observe_traffic(s.replace(id=np.roll(s.id, 1, axis=1)))
