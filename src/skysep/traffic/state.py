"""TrafficState: the traffic at one instant, as a structure of arrays.

Data contract (SI inside; every numeric field is a float64 array of the same shape)
------------------------------------------------------------------------------------

========  ==========  ======================================================================
field     unit        meaning
========  ==========  ======================================================================
id        --          flight identifier (str), unique within a scenario
lat       rad         geodetic latitude, [-pi/2, pi/2]
lon       rad         longitude, [-pi, pi)
alt       m           altitude (pressure altitude for manned traffic, above ground for UAVs)
gs        m/s         ground speed (no wind model: ground speed = true airspeed), >= 0
trk       rad         ground track, clockwise from true north, [0, 2 pi)
vs        m/s         vertical speed, positive up
type      --          aircraft type designator (ICAO, e.g. ``A320``; str, may be empty)
active    --          bool; False marks a padding slot (batched scenarios of unequal size)
========  ==========  ======================================================================

Shapes are ``(N,)`` for one scenario or ``(B, N)`` for ``B`` scenarios stepped at once
(a leading batch axis; scenarios with fewer aircraft are padded with ``active=False``).
Use :meth:`TrafficState.from_aviation` to build one from aviation units (deg, ft, kt, fpm).
States are immutable values: functions return new states (:meth:`replace`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields, replace

import numpy as np

from skysep import units

_FLOAT_FIELDS = ("lat", "lon", "alt", "gs", "trk", "vs")


PHYSICAL_LIMITS: dict[str, tuple[float, float]] = {
    "lat": (-90.0, 90.0),
    "lon": (-180.0, 180.0),
    "alt_ft": (-2000.0, 100_000.0),
    "gs_kt": (0.0, 2000.0),
    "trk_deg": (-360.0, 360.0),
    "vs_fpm": (-30_000.0, 30_000.0),
}
"""Values an input may hold (aviation units), checked where tables, scenario files and BlueSky
files are read: beyond them an input is an error, not traffic (a ground speed of 1e200 kt would
overflow the detector's squared relative speed)."""


@dataclass(frozen=True, eq=False)
class TrafficState:
    """Traffic at one instant (see the module docstring for the data contract)."""

    id: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    alt: np.ndarray
    gs: np.ndarray
    trk: np.ndarray
    vs: np.ndarray
    type: np.ndarray
    active: np.ndarray

    def __post_init__(self) -> None:
        shape = np.shape(self.lat)
        if len(shape) not in (1, 2):
            raise ValueError(f"TrafficState arrays must be (N,) or (B, N), got shape {shape}")
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in _FLOAT_FIELDS:
                arr = np.asarray(value, dtype=np.float64)
            elif f.name == "active":
                arr = np.asarray(value, dtype=bool)
            else:
                arr = np.asarray(value, dtype=str)
            if arr.shape != shape:
                raise ValueError(f"TrafficState.{f.name} has shape {arr.shape}, expected {shape} (the shape of lat)")
            arr.setflags(write=False)
            object.__setattr__(self, f.name, arr)

    # -- construction -------------------------------------------------------------------
    @classmethod
    def from_aviation(
        cls,
        id: Sequence[str] | np.ndarray,
        lat_deg,
        lon_deg,
        alt_ft,
        gs_kt,
        trk_deg,
        vs_fpm=0.0,
        type: Sequence[str] | np.ndarray | str = "",
        active=True,
    ) -> TrafficState:
        """Build a state from aviation units (deg, ft, kt, deg, ft/min); scalars broadcast."""
        lat = np.asarray(lat_deg, dtype=np.float64)
        shape = lat.shape
        b = lambda v, dtype=np.float64: np.broadcast_to(np.asarray(v, dtype=dtype), shape).copy()  # noqa: E731
        return cls(
            id=b(id, str),
            lat=np.radians(lat),
            lon=units.wrap_angle(np.radians(b(lon_deg))),
            alt=b(alt_ft) * units.FT,
            gs=b(gs_kt) * units.KT,
            trk=units.wrap_heading(np.radians(b(trk_deg))),
            vs=b(vs_fpm) * units.FPM,
            type=b(type, str),
            active=b(active, bool),
        )

    @classmethod
    def concat(cls, states: Sequence[TrafficState]) -> TrafficState:
        """Join unbatched states along the aircraft axis (ids should stay unique)."""
        if not states or any(s.batched for s in states):
            raise ValueError("TrafficState.concat takes one or more unbatched (N,) states")
        return cls(**{f.name: np.concatenate([getattr(s, f.name) for s in states]) for f in fields(cls)})

    @classmethod
    def concat_rows(cls, states: Sequence[TrafficState]) -> TrafficState:
        """Join batched states of one width N along the batch axis."""
        if not states or not all(s.batched for s in states) or len({s.n for s in states}) != 1:
            raise ValueError("TrafficState.concat_rows takes batched (B, N) states of one N")
        return cls(**{f.name: np.concatenate([getattr(s, f.name) for s in states]) for f in fields(cls)})

    @classmethod
    def stack(cls, states: Sequence[TrafficState], width: int = 0) -> TrafficState:
        """Stack unbatched states into one batched state (B, max(N_max, ``width``)), padding with
        inactive slots."""
        if not states:
            raise ValueError("TrafficState.stack needs at least one state")
        if any(s.batched for s in states):
            raise ValueError("TrafficState.stack takes unbatched (N,) states")
        n_max = max(width, *(s.n for s in states))
        out = {}
        for f in fields(cls):
            pad = False if f.name == "active" else ("" if f.name in ("id", "type") else 0.0)
            cols = []
            for s in states:
                a = getattr(s, f.name)
                cols.append(np.concatenate([a, np.full(n_max - a.shape[0], pad, dtype=a.dtype)]))
            out[f.name] = np.stack(cols)
        return cls(**out)

    # -- views --------------------------------------------------------------------------
    @property
    def batched(self) -> bool:
        """True for a (B, N) state."""
        return self.lat.ndim == 2

    @property
    def n(self) -> int:
        """Number of aircraft slots N (per scenario when batched)."""
        return self.lat.shape[-1]

    @property
    def shape(self) -> tuple[int, ...]:
        """Array shape, (N,) or (B, N)."""
        return self.lat.shape

    @property
    def v_east(self) -> np.ndarray:
        """East component of the ground velocity [m/s]."""
        return self.gs * np.sin(self.trk)

    @property
    def v_north(self) -> np.ndarray:
        """North component of the ground velocity [m/s]."""
        return self.gs * np.cos(self.trk)

    def replace(self, **changes) -> TrafficState:
        """A new state with some fields replaced."""
        return replace(self, **changes)

    def select(self, index) -> TrafficState:
        """Aircraft subset of an unbatched state (boolean mask or integer index); one scenario of a batch."""
        return TrafficState(**{f.name: getattr(self, f.name)[index] for f in fields(self)})

    def scenario(self, b: int) -> TrafficState:
        """Scenario ``b`` of a batched state, padding removed."""
        if not self.batched:
            raise ValueError("scenario() needs a batched state")
        one = TrafficState(**{f.name: getattr(self, f.name)[b] for f in fields(self)})
        return one.select(one.active)

    def to_aviation(self) -> dict[str, np.ndarray]:
        """Columns in aviation units: flight_id, lat, lon [deg], alt_ft, gs_kt, trk_deg, vs_fpm, type."""
        return {
            "flight_id": self.id,
            "lat": np.degrees(self.lat),
            "lon": np.degrees(self.lon),
            "alt_ft": self.alt / units.FT,
            "gs_kt": self.gs / units.KT,
            "trk_deg": np.degrees(self.trk),
            "vs_fpm": self.vs / units.FPM,
            "type": self.type,
        }

    def __len__(self) -> int:
        return self.n

    def __repr__(self) -> str:
        return f"TrafficState(shape={self.shape}, active={int(self.active.sum())})"
