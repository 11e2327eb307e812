"""``uav_compound_v0``: the versioned PettingZoo entry point (``uav_compound_v0.parallel_env()``),
as PettingZoo's own environments are named. See :mod:`skysep.envs.uav_compound`."""

from skysep.envs.pettingzoo import uav_compound_parallel_env as parallel_env
from skysep.envs.uav_compound import UavCompoundConfig, UavCompoundVec

__all__ = ["UavCompoundConfig", "UavCompoundVec", "parallel_env"]
