"""``uav_compound_v0``: the versioned PettingZoo entry point, as PettingZoo's own environments are
named: ``uav_compound_v0.parallel_env()``, ``uav_compound_v0.env()`` (the AEC form). See :mod:`skysep.envs.uav_compound`."""

from skysep.envs.pettingzoo import UavCompoundEnv
from skysep.envs.pettingzoo import uav_compound_aec_env as env
from skysep.envs.pettingzoo import uav_compound_parallel_env as parallel_env
from skysep.envs.uav_compound import UavCompoundConfig, UavCompoundVec

__all__ = ["UavCompoundEnv", "env", "UavCompoundConfig", "UavCompoundVec", "parallel_env"]
