"""skysep: air traffic separation research toolkit.

Exact, vectorised conflict detection on a structure-of-arrays traffic state, airspace
complexity as a dynamic graph, conflict scenario generation and multi-agent RL resolution.
SI units inside (m, s, m/s, rad); aviation units only at the edges (files, CLI, plots).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the names below, for type checkers; at run time they load on first use
    from skysep.conflicts.detection import Conflicts, detect
    from skysep.conflicts.minima import SeparationMinima
    from skysep.traffic.state import TrafficState

__all__ = ["Conflicts", "SeparationMinima", "TrafficState", "detect", "__version__"]
__version__ = "0.1.0"

_LAZY = {
    "Conflicts": "skysep.conflicts.detection",
    "detect": "skysep.conflicts.detection",
    "SeparationMinima": "skysep.conflicts.minima",
    "TrafficState": "skysep.traffic.state",
}
"""The package's public names and the modules that define them. They load on first use (PEP 562), so
``import skysep`` -- and every ``skysep`` command, which imports the package first -- does not pay
numpy's and numba's import (~0.9 s) before it knows it needs them."""


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'skysep' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # once loaded, a plain module attribute
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
