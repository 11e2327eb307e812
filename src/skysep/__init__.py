"""skysep: air traffic separation research toolkit.

Exact, vectorised conflict detection on a structure-of-arrays traffic state, airspace
complexity as a dynamic graph, conflict scenario generation and multi-agent RL resolution.
SI units inside (m, s, m/s, rad); aviation units only at the edges (files, CLI, plots).
"""

from skysep.conflicts.detection import Conflicts, detect
from skysep.conflicts.minima import SeparationMinima
from skysep.traffic.state import TrafficState

__all__ = ["Conflicts", "SeparationMinima", "TrafficState", "detect", "__version__"]
__version__ = "0.1.0"
