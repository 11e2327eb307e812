"""Separation minima: the protected zone and the look-ahead of state-based detection."""

from __future__ import annotations

import math
from dataclasses import dataclass

from skysep.units import FT, NM


@dataclass(frozen=True)
class SeparationMinima:
    """Protected zone and look-ahead for state-based conflict detection (SI units).

    A pair is in loss of separation when its horizontal distance is below
    ``horizontal_m`` *and* its altitude difference is below ``vertical_m``; it is in
    conflict when that is predicted, flying straight, within ``lookahead_s``.
    """

    horizontal_m: float = 5.0 * NM
    """Protected-zone radius R [m] (en-route: 5 NM)."""
    vertical_m: float = 1000.0 * FT
    """Protected-zone half height H [m] (en-route: 1000 ft)."""
    lookahead_s: float = 300.0
    """Look-ahead time of the detector [s] (BlueSky default: 300 s)."""
    nmac_horizontal_m: float = 500.0 * FT
    """Near mid-air collision radius [m] (manned definition: 500 ft)."""
    nmac_vertical_m: float = 100.0 * FT
    """Near mid-air collision half height [m] (manned definition: 100 ft)."""

    def __post_init__(self) -> None:
        for name in ("horizontal_m", "vertical_m", "lookahead_s", "nmac_horizontal_m", "nmac_vertical_m"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"SeparationMinima.{name} must be a positive finite number, got {value!r}")

    @classmethod
    def enroute(cls, **overrides: float) -> SeparationMinima:
        """En-route radar separation: R = 5 NM, H = 1000 ft, look-ahead 300 s (report §7)."""
        return cls(**overrides)

    @classmethod
    def uav(cls, **overrides: float) -> SeparationMinima:
        """UAV self-separation as in the report's multi-UAV work: R = 240 m, look-ahead 8 s.

        The report gives no vertical minimum (all its UAVs fly at one altitude); skysep uses
        H = 100 ft. NMAC keeps the manned 500 ft / 100 ft definition, inside R.
        """
        params = dict(horizontal_m=240.0, vertical_m=100.0 * FT, lookahead_s=8.0)
        params.update(overrides)
        return cls(**params)

    @classmethod
    def nmac(cls, **overrides: float) -> SeparationMinima:
        """The NMAC volume itself as a protected zone (500 ft / 100 ft), e.g. to time NMACs."""
        params = dict(horizontal_m=500.0 * FT, vertical_m=100.0 * FT, lookahead_s=300.0)
        params.update(overrides)
        return cls(**params)

    @classmethod
    def preset(cls, name: str, **overrides: float) -> SeparationMinima:
        """Preset by name: ``enroute``, ``uav`` or ``nmac``."""
        presets = {"enroute": cls.enroute, "uav": cls.uav, "nmac": cls.nmac}
        if name not in presets:
            raise ValueError(f"unknown separation preset {name!r}; expected one of {sorted(presets)}")
        return presets[name](**overrides)
