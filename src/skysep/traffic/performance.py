"""Aircraft performance: flight envelopes (OpenAP), and the en-route fleet skysep draws from.

An :class:`Envelope` holds what OpenAP (``openap.prop.aircraft`` and its WRAP kinematic model)
says of a type: ceiling, maximum operating speed (VMO, CAS) and Mach (MMO), and the cruise Mach
range of real flights. :func:`cruise_tas_range` turns it into a ground-speed window (no wind)
at an altitude that a performance model will not change: Mach in
``[cruise_min - 0.04, min(cruise_max, MMO - 0.04)]`` and CAS at most ``0.9 VMO``. The margins
keep the traffic inside BlueSky 1.1.1's own (older, tighter) OpenAP limits as well -- e.g. its
A320 caps at 36,286 ft, M 0.80 and 317 kt CAS -- so an exported ``.scn`` is flown as written.

:data:`ENROUTE_FLEET` assigns types by level: A320 from FL250 to FL350, A333 from FL360 to
FL400 (BlueSky's A333 ceiling is 41,109 ft). Results are cached per type.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from skysep import atmosphere, units

ENROUTE_FLEET: tuple[tuple[str, float, float], ...] = (("A320", 250.0, 350.0), ("A333", 360.0, 400.0))
"""(type, lowest FL, highest FL) of the en-route traffic skysep generates."""

MACH_MARGIN = 0.04
CAS_FRACTION = 0.9


@dataclass(frozen=True)
class Envelope:
    """A type's flight envelope (SI): OpenAP's ``prop.aircraft`` and WRAP cruise Mach."""

    type: str
    ceiling_m: float
    vmo_ms: float
    """Maximum operating speed, CAS [m/s]."""
    mmo: float
    cruise_mach_min: float
    cruise_mach_max: float


@functools.cache
def envelope(aircraft_type: str) -> Envelope:
    """The envelope of ``aircraft_type`` (ICAO designator) from OpenAP; ValueError if unknown."""
    import openap
    from openap import prop

    t = aircraft_type.upper()
    try:
        a = prop.aircraft(t)
        mach = openap.WRAP(t).cruise_mach()
    except Exception as exc:  # openap raises RuntimeError/KeyError/FileNotFoundError by version
        raise ValueError(f"aircraft type {aircraft_type!r}: not in OpenAP ({exc})") from None
    return Envelope(
        t,
        float(a["ceiling"]),
        float(a["vmo"]) * units.KT,
        float(a["mmo"]),
        float(mach["minimum"]),
        float(mach["maximum"]),
    )


def known_type(aircraft_type: str) -> bool:
    """True when OpenAP has ``aircraft_type`` (cached, as :func:`envelope`)."""
    try:
        envelope(str(aircraft_type))
    except ValueError:
        return False
    return True


def enroute_types(types, alt_m) -> np.ndarray:
    """Each aircraft's type where OpenAP knows it, else the :data:`ENROUTE_FLEET` type of its level
    (clamped to the fleet's levels): real traffic's missing or rare type codes (``""``, ``C56X``)
    flown as the nearest fleet type, so performance and fuel models apply."""
    types = np.asarray(types).astype(str)
    out = types.astype(object)
    lo, hi = ENROUTE_FLEET[0][1], ENROUTE_FLEET[-1][2]
    fl = np.clip(np.round(np.asarray(alt_m, dtype=np.float64) / units.FL / 10.0) * 10.0, lo, hi)
    unknown = ~np.isin(types, [t for t in np.unique(types) if known_type(t)])
    if unknown.any():
        out[unknown] = fleet_type(fl[unknown])
    return out.astype(str)


def cruise_tas_range(aircraft_type: str, alt_m) -> tuple[np.ndarray, np.ndarray]:
    """(lowest, highest) cruise true airspeed [m/s] at ``alt_m`` (see the module docstring)."""
    e = envelope(aircraft_type)
    alt_m = np.asarray(alt_m, dtype=np.float64)
    m_hi = min(e.cruise_mach_max, e.mmo - MACH_MARGIN)
    m_lo = min(e.cruise_mach_min - MACH_MARGIN, m_hi - 0.02)
    cas_cap = atmosphere.cas_to_tas(CAS_FRACTION * e.vmo_ms, alt_m)
    hi = np.minimum(atmosphere.mach_to_tas(m_hi, alt_m), cas_cap)
    lo = np.minimum(atmosphere.mach_to_tas(m_lo, alt_m), hi - 10.0 * units.KT)
    return lo, hi


def fleet_type(fl) -> np.ndarray:
    """The :data:`ENROUTE_FLEET` type flying at flight level ``fl``; ValueError outside it."""
    fl = np.atleast_1d(np.asarray(fl, dtype=np.float64))
    out = np.full(fl.shape, "", dtype=object)
    for t, lo, hi in ENROUTE_FLEET:
        alt = fl * units.FL
        out[units.at_least(alt, lo * units.FL) & units.at_most(alt, hi * units.FL)] = t
    if (out == "").any():
        bad = fl[out == ""][0]
        lo, hi = ENROUTE_FLEET[0][1], ENROUTE_FLEET[-1][2]
        raise ValueError(f"FL{bad:g} is outside the en-route fleet's levels FL{lo:g}-FL{hi:g}")
    return out.astype(str)


def draw_cruise_speed(types, alt_m, rng: np.random.Generator) -> np.ndarray:
    """A true airspeed [m/s] uniform in each aircraft's :func:`cruise_tas_range` (vectorised per type)."""
    types = np.asarray(types).astype(str)
    alt_m = np.broadcast_to(np.asarray(alt_m, dtype=np.float64), types.shape)
    u = rng.random(types.shape)
    out = np.empty(types.shape)
    for t in np.unique(types):  # one vectorised draw per aircraft type
        sel = types == t
        lo, hi = cruise_tas_range(str(t), alt_m[sel])
        out[sel] = lo + u[sel] * (hi - lo)
    return out


# -- fuel flow at cruise (the en-route env's fuel term) --------------------------------------------
FUEL_GRID = np.linspace(0.90, 1.06, 33)
"""Speed ratios v / v0 at which the fuel flow is tabulated (linear in between, clamped outside)."""


@functools.lru_cache(maxsize=32)
def _fuel_flow(aircraft_type: str):
    from openap import FuelFlow, prop  # as envelope(): openap loads only where used

    return FuelFlow(aircraft_type), float(prop.aircraft(aircraft_type)["mtow"])


def fuel_flow(aircraft_type: str, alt_m, tas_ms, mass_fraction: float = 0.8) -> np.ndarray:
    """OpenAP ``FuelFlow.enroute`` [kg/s] of one type, level, at true airspeeds ``tas_ms`` and
    altitudes ``alt_m`` (vectorised), mass ``mass_fraction`` MTOW."""
    ff, mtow = _fuel_flow(str(aircraft_type))
    tas = np.asarray(tas_ms, dtype=np.float64) / units.KT
    alt = np.broadcast_to(np.asarray(alt_m, dtype=np.float64) / units.FT, tas.shape)
    out = ff.enroute(mass=np.full(tas.shape, mass_fraction * mtow), tas=tas, alt=alt, vs=0.0)
    return np.asarray(out, dtype=np.float64).reshape(tas.shape)


def fuel_table(types: np.ndarray, alt_m: np.ndarray, gs0_ms: np.ndarray, mass_fraction: float) -> np.ndarray:
    """(..., G) OpenAP ``FuelFlow.enroute`` [kg/s] of each aircraft at v0 x :data:`FUEL_GRID`, level,
    TAS = ground speed, mass ``mass_fraction`` MTOW: one OpenAP call per type."""
    types = np.asarray(types)
    out = np.zeros(types.shape + FUEL_GRID.shape)
    for t in np.unique(types):  # one vectorised OpenAP call per aircraft type
        ff, mtow = _fuel_flow(str(t))
        sel = types == t
        tas = (gs0_ms[sel][:, None] * FUEL_GRID[None, :]) / units.KT
        alt = np.broadcast_to((alt_m[sel] / units.FT)[:, None], tas.shape)
        out[sel] = np.asarray(
            ff.enroute(mass=np.full(tas.shape, mass_fraction * mtow), tas=tas, alt=alt, vs=0.0), dtype=np.float64
        ).reshape(tas.shape)
    return out


def interp_table(table: np.ndarray, ratio: np.ndarray) -> np.ndarray:
    """Linear interpolation of ``table`` (..., G) over :data:`FUEL_GRID` at ``ratio`` (...), clamped."""
    g = FUEL_GRID
    u = np.clip((ratio - g[0]) / (g[1] - g[0]), 0.0, g.size - 1.0)
    k = np.minimum(u.astype(np.int64), g.size - 2)
    f = u - k
    lo = np.take_along_axis(table, k[..., None], axis=-1)[..., 0]
    hi = np.take_along_axis(table, k[..., None] + 1, axis=-1)[..., 0]
    return lo + f * (hi - lo)
