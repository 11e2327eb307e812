"""Scenario: traffic at t = 0 plus how it was made (the intended conflicts, generator, seed)."""

from __future__ import annotations

from dataclasses import dataclass, field

from skysep.traffic.state import TrafficState


@dataclass(frozen=True)
class IntendedConflict:
    """A conflict placed on purpose with CRECONF (aviation units: this is a file-level record)."""

    target: str
    """flight_id of the target aircraft."""
    intruder: str
    """flight_id of the intruder made by CRECONF."""
    angle_deg: float
    """Conflict angle: intruder track - target track [deg]."""
    dcpa_nm: float
    """Distance at the closest point of approach [NM]."""
    tlos_s: float
    """Time to horizontal loss of separation [s]."""
    intruder_gs_kt: float | None = None
    """Intruder ground speed if not the target's [kt]."""
    dh_ft: float | None = None
    """Intruder altitude - target altitude [ft], if offset."""
    tlosv_s: float | None = None
    """Time to vertical loss of separation [s], with dh_ft."""
    side: int | None = None
    """Side of the closest point of approach: +1 (or None) CRECONF's, -1 its mirror image
    (:func:`skysep.scenarios.creconf.creconf`'s ``side``)."""


@dataclass(frozen=True)
class Scenario:
    """Traffic at t = 0 with its provenance. ``minima`` holds rpz_nm, hpz_ft, lookahead_s."""

    id: str
    state: TrafficState
    conflicts: tuple[IntendedConflict, ...] = ()
    generator: str = "manual"
    params: dict = field(default_factory=dict)
    seed: int | None = None
    base: str | None = None
    """Id of the base scenario it was derived from (Algorithm 1), for leak-free splits."""
    minima: dict = field(default_factory=dict)
