"""``enroute_pair_v0``: the versioned PettingZoo entry point, as PettingZoo's own environments are
named: ``enroute_pair_v0.parallel_env()``, ``enroute_pair_v0.env()`` (the AEC form). See :mod:`skysep.envs.enroute_pair`."""

from skysep.envs.enroute_pair import EnroutePairConfig, EnroutePairVec
from skysep.envs.pettingzoo import EnroutePairEnv
from skysep.envs.pettingzoo import enroute_pair_aec_env as env
from skysep.envs.pettingzoo import enroute_pair_parallel_env as parallel_env

__all__ = ["EnroutePairEnv", "env", "EnroutePairConfig", "EnroutePairVec", "parallel_env"]
