"""Field checks shared by the configuration dataclasses (envs, agents): one rule, one message
naming ``Class.field``."""

from __future__ import annotations

import math


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def check_fields(cfg, positive=(), nonnegative=(), counts=()) -> None:
    """ValueError unless each field in ``positive`` is a finite number > 0, in ``nonnegative`` a
    finite number >= 0, and in ``counts`` an integer >= 1."""
    cls = type(cfg).__name__
    for name in positive:
        v = getattr(cfg, name)
        if not (_number(v) and v > 0):
            raise ValueError(f"{cls}.{name} must be a finite number > 0, got {v!r}")
    for name in nonnegative:
        v = getattr(cfg, name)
        if not (_number(v) and v >= 0):
            raise ValueError(f"{cls}.{name} must be a finite number >= 0, got {v!r}")
    for name in counts:
        v = getattr(cfg, name)
        if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
            raise ValueError(f"{cls}.{name} must be an integer >= 1, got {v!r}")


MAX_LAYER_UNITS = 65_536
"""Largest hidden layer (and heads x head_dim) a network option may ask for: far beyond any useful
size, far below an allocation that takes the machine down."""


def check_layers(cls: str, name: str, sizes) -> None:
    """ValueError unless ``sizes`` is a non-empty sequence of integers in [1, MAX_LAYER_UNITS]
    (``1.5`` is not a layer size; neither is ``10**9``)."""
    ok = isinstance(sizes, (tuple, list)) and len(sizes) > 0
    ok = ok and all(isinstance(h, int) and not isinstance(h, bool) and 1 <= h <= MAX_LAYER_UNITS for h in sizes)
    if not ok:
        raise ValueError(f"{cls}.{name} must be layer sizes, integers in [1, {MAX_LAYER_UNITS:,}], got {sizes!r}")
