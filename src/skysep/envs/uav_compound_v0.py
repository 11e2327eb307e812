"""``uav_compound_v0``: the versioned PettingZoo entry point (``uav_compound_v0.parallel_env()``),
as PettingZoo's own environments are named. See :mod:`skysep.envs.uav_compound`."""

from skysep.envs.uav_compound import UavCompoundConfig, UavCompoundVec, parallel_env

__all__ = ["UavCompoundConfig", "UavCompoundVec", "parallel_env"]
