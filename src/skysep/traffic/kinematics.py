r"""Point-mass kinematics: :func:`step` moves a :class:`TrafficState` by ``dt`` seconds.

A pure function, vectorised over aircraft and over a leading batch axis. Each aircraft flies
towards its commanded track, ground speed and altitude within its limits, and straight and
level at constant speed where there is no command:

- turn rate from the bank angle, :math:`\omega = g \tan\varphi / V` (BlueSky's model, default
  :math:`\varphi = 25^\circ`, about 1.1 deg/s at 230 m/s), shortest way round, no overshoot;
- ground speed changes at most ``accel_ms2`` (default 0.5 m/s², BlueSky/OpenAP's minimum);
- vertical speed moves towards ``±climb_rate`` at most ``vertical_accel_ms2`` (BlueSky: 1.52
  m/s²) and the commanded altitude is captured exactly (no overshoot);
- the horizontal displacement over the step is the chord of the flown arc,
  :math:`\bar V\,dt\,\mathrm{sinc}(\Delta\psi/2)` on the bearing :math:`\psi + \Delta\psi/2` (exact for
  a constant-rate turn), flown along a great circle: with wings level an aircraft follows a
  geodesic (no lateral acceleration), whose local track drifts by about
  :math:`\Delta\lambda\sin\phi`. That is the straight line of the tangent plane the detector
  predicts on, to second order. (BlueSky instead steps at constant track on a flat earth: a
  rhumb line, which curves away from the great circle by :math:`s^2\tan\phi\sin\psi/2R`,
  4 NM after 150 NM eastbound at 52 N.)
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass

import numpy as np

from skysep._jit import njit
from skysep.traffic.state import TrafficState
from skysep.units import DEG, EARTH_RADIUS_M, FPM, G0


@dataclass(frozen=True)
class KinematicLimits:
    """Performance limits of the point-mass model (SI units)."""

    bank_angle_rad: float = 25.0 * DEG
    """Bank angle used in turns [rad]; turn rate is g tan(bank) / V."""
    accel_ms2: float = 0.5
    """Magnitude of the horizontal (ground-speed) acceleration [m/s^2]."""
    climb_rate_ms: float = 1500.0 * FPM
    """Default climb/descent rate when an altitude is commanded without a rate [m/s]."""
    vertical_accel_ms2: float = 1.52
    """Magnitude of the vertical acceleration [m/s^2] (BlueSky's default)."""
    min_speed_ms: float = 0.0
    """Ground speeds are never commanded below this [m/s]."""

    def __post_init__(self) -> None:
        if not 0.0 < self.bank_angle_rad < math.pi / 2:
            raise ValueError(f"KinematicLimits.bank_angle_rad must be in (0, pi/2), got {self.bank_angle_rad}")
        for name in ("accel_ms2", "climb_rate_ms", "vertical_accel_ms2"):
            if not getattr(self, name) > 0:
                raise ValueError(f"KinematicLimits.{name} must be > 0, got {getattr(self, name)}")
        if not 0.0 <= self.min_speed_ms < math.inf:
            raise ValueError(f"KinematicLimits.min_speed_ms must be >= 0 and finite, got {self.min_speed_ms}")


@dataclass(frozen=True)
class Commands:
    """Targets per aircraft, arrays of the state's shape (or broadcastable); NaN or None = no command.

    trk: target track [rad]; gs: target ground speed [m/s]; alt: target altitude [m];
    vs: climb/descent rate magnitude to use towards ``alt`` [m/s] (default: the limit's).
    """

    trk: np.ndarray | float | None = None
    gs: np.ndarray | float | None = None
    alt: np.ndarray | float | None = None
    vs: np.ndarray | float | None = None


def turn_rate(gs, bank_angle_rad: float = 25.0 * DEG):
    """Turn rate [rad/s] at ground speed ``gs`` [m/s]: g tan(bank) / V (V floored at 1 mm/s)."""
    return G0 * math.tan(bank_angle_rad) / np.maximum(gs, 1e-3)


MOVING_FIELDS = ("lat", "lon", "alt", "gs", "trk", "vs")
"""The state fields a step changes."""

FlatTraffic = namedtuple("FlatTraffic", "lat lon alt gs trk vs active")
"""A state's fields as flat contiguous arrays for the compiled kernels (float64; ``active`` bool):
what :func:`flat_traffic` gives and the kernels move in place."""

FlatCommands = namedtuple("FlatCommands", "trk gs alt vs")
""":class:`Commands` as flat float64 arrays of the state's size, NaN where there is none."""

StepLimits = namedtuple("StepLimits", "g_tan accel climb_rate vaccel vmin")
"""The scalars :func:`step_one` takes from :class:`KinematicLimits`: g tan(bank) [m/s^2], accel
[m/s^2], climb rate [m/s], vertical accel [m/s^2], min speed [m/s] (:func:`step_limits`)."""


def flat_traffic(state: TrafficState) -> FlatTraffic:
    """Copies of ``state``'s moving fields (and ``active``) as a :class:`FlatTraffic`."""
    moving = (np.array(getattr(state, k), dtype=np.float64).ravel() for k in MOVING_FIELDS)
    return FlatTraffic(*moving, np.ascontiguousarray(state.active).ravel())


def flat_commands(commands: Commands, shape) -> FlatCommands:
    """``commands`` as a :class:`FlatCommands` for a state of ``shape``."""

    def field(value) -> np.ndarray:
        if value is None:
            return np.full(int(np.prod(shape)), np.nan)
        return np.ascontiguousarray(np.broadcast_to(np.asarray(value, dtype=np.float64), shape)).ravel()

    return FlatCommands(field(commands.trk), field(commands.gs), field(commands.alt), field(commands.vs))


def unflat(state: TrafficState, flat: FlatTraffic) -> TrafficState:
    """``state`` with the moving fields of ``flat`` (reshaped to the state's shape)."""
    return state.replace(**{k: getattr(flat, k).reshape(state.lat.shape) for k in MOVING_FIELDS})


def step(
    state: TrafficState, commands: Commands | None = None, dt: float = 1.0, limits: KinematicLimits | None = None
) -> TrafficState:
    """Advance ``state`` by ``dt`` seconds under ``commands`` (see module docstring). Pure."""
    if not dt > 0:
        raise ValueError(f"step: dt must be > 0 s, got {dt}")
    limits = limits or KinematicLimits()
    flat = flat_traffic(state)
    _step_all(flat, flat_commands(commands or Commands(), state.lat.shape), float(dt), step_limits(limits))
    return unflat(state, flat)


def step_limits(limits: KinematicLimits) -> StepLimits:
    """The :class:`StepLimits` of ``limits``."""
    return StepLimits(
        G0 * math.tan(limits.bank_angle_rad),
        float(limits.accel_ms2),
        float(limits.climb_rate_ms),
        float(limits.vertical_accel_ms2),
        float(limits.min_speed_ms),
    )


@njit(nogil=True)
def _sin_cos(x):
    """(sin x, cos x); below 1e-3 rad (a step's arc: 6 km) by their Taylor polynomials to x^7 and
    x^6, whose truncation error (< 3e-29) is far below the last bit -- two transcendentals fewer per
    aircraft and step, a third of the step's cost."""
    if abs(x) < 1e-3:
        x2 = x * x
        return (
            x * (1.0 - x2 * (1.0 / 6.0 - x2 * (1.0 / 120.0 - x2 * (1.0 / 5040.0)))),
            1.0 - x2 * (0.5 - x2 * (1.0 / 24.0 - x2 * (1.0 / 720.0))),
        )
    return math.sin(x), math.cos(x)


# The point-mass step is written per aircraft for numba (one pass over each aircraft's fields, no
# temporaries), so that the batched environments' fused decision kernel (skysep.envs.core) moves
# aircraft with this same code -- numpy cannot fuse it and numba's vectorize cannot return six values.
@njit(nogil=True)
def step_one(lat, lon, alt, gs0, trk0, vs0, ctrk, cgs, calt, cvs, dt, lim):
    """One aircraft moved by ``dt`` within the :class:`StepLimits` ``lim`` (module docstring); a
    NaN command is no command. Returns (lat, lon, alt, gs, trk, vs)."""
    g_tan, accel, climb_rate, vaccel, vmin = lim.g_tan, lim.accel, lim.climb_rate, lim.vaccel, lim.vmin
    two_pi = 2.0 * math.pi
    # -- track: towards the target, shortest way round, at most omega*dt ------------------
    trk_t = trk0 if math.isnan(ctrk) else ctrk
    delta = (trk_t - trk0 + math.pi) % two_pi - math.pi
    max_turn = g_tan / max(gs0, 1e-3) * dt
    dpsi = min(max(delta, -max_turn), max_turn)
    # -- ground speed -------------------------------------------------------------------
    gs_t = max(gs0 if math.isnan(cgs) else cgs, vmin)
    dv = min(max(gs_t - gs0, -accel * dt), accel * dt)
    gs1 = gs0 + dv
    # -- vertical: vs towards +-rate (or 0 when level), capture the target altitude -----------
    has_alt = not math.isnan(calt)
    alt_t = calt if has_alt else alt
    rate = abs(climb_rate if math.isnan(cvs) else cvs)
    dalt = alt_t - alt
    sign_dalt = 1.0 if dalt > 0.0 else (-1.0 if dalt < 0.0 else 0.0)
    vs_target = sign_dalt * rate if has_alt else vs0
    dvs = min(max(vs_target - vs0, -vaccel * dt), vaccel * dt)
    vs1 = vs0 + dvs
    climb = 0.5 * (vs0 + vs1) * dt
    sign_climb = 1.0 if climb > 0.0 else (-1.0 if climb < 0.0 else 0.0)
    captured = has_alt and abs(dalt) <= abs(climb) + 1e-9 and (sign_climb == sign_dalt or dalt == 0.0)
    if captured:
        alt1 = alt_t
        vs1 = 0.0
    else:
        alt1 = alt + climb
    # -- position: chord of the arc along a great circle ------------------------------------
    half = 0.5 * dpsi
    sinc = math.sin(half) / half if abs(half) > 1e-12 else 1.0
    dist = 0.5 * (gs0 + gs1) * dt * sinc
    # destination on the initial bearing trk0 + half (skysep.geo.destination's formula)
    brg = trk0 + half
    d = dist / EARTH_RADIUS_M
    sin_lat1, cos_lat1 = math.sin(lat), math.cos(lat)
    sin_d, cos_d = _sin_cos(d)
    sin_lat2 = min(max(sin_lat1 * cos_d + cos_lat1 * sin_d * math.cos(brg), -1.0), 1.0)
    lat1 = math.asin(sin_lat2)
    lon1 = lon + math.atan2(math.sin(brg) * sin_d * cos_lat1, cos_d - sin_lat1 * sin_lat2)
    lon1 = (lon1 + math.pi) % two_pi - math.pi
    # the course at arrival: the great circle's final bearing (its azimuth turns by about
    # dlon*sin(lat) on the way; skysep.geo.bearing back to the start, plus pi), plus the second
    # half of the commanded turn
    if dist > 0.0:
        sin_dlon, cos_dlon = _sin_cos((lon - lon1 + math.pi) % two_pi - math.pi)
        y = sin_dlon * cos_lat1
        x = math.cos(lat1) * sin_lat1 - sin_lat2 * cos_lat1 * cos_dlon
        arrive = math.atan2(y, x) % two_pi + math.pi
    else:
        arrive = brg
    return lat1, lon1, alt1, gs1, (arrive + half) % two_pi, vs1


@njit(nogil=True)
def _step_all(st, cmd, dt, lim):
    """:func:`step_one` over a :class:`FlatTraffic` ``st`` under :class:`FlatCommands` ``cmd``, in
    place; padding slots (``active`` False) do not move."""
    lat, lon, alt, gs, trk, vs = st.lat, st.lon, st.alt, st.gs, st.trk, st.vs
    for k in range(lat.size):
        if st.active[k]:
            lat[k], lon[k], alt[k], gs[k], trk[k], vs[k] = step_one(
                lat[k], lon[k], alt[k], gs[k], trk[k], vs[k], cmd.trk[k], cmd.gs[k], cmd.alt[k], cmd.vs[k], dt, lim
            )
