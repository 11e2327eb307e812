"""``enroute_pair_v0``: the versioned PettingZoo entry point (``enroute_pair_v0.parallel_env()``),
as PettingZoo's own environments are named. See :mod:`skysep.envs.enroute_pair`."""

from skysep.envs.enroute_pair import EnroutePairConfig, EnroutePairVec
from skysep.envs.pettingzoo import enroute_pair_parallel_env as parallel_env

__all__ = ["EnroutePairConfig", "EnroutePairVec", "parallel_env"]
