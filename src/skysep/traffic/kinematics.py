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
from dataclasses import dataclass

import numpy as np

from skysep.traffic.state import TrafficState
from skysep.geo import bearing, destination
from skysep.units import DEG, FPM, G0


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


def _target(value, current: np.ndarray) -> np.ndarray:
    if value is None:
        return current
    t = np.broadcast_to(np.asarray(value, dtype=np.float64), current.shape)
    return np.where(np.isnan(t), current, t)


def turn_rate(gs, bank_angle_rad: float = 25.0 * DEG):
    """Turn rate [rad/s] at ground speed ``gs`` [m/s]: g tan(bank) / V (V floored at 1 mm/s)."""
    return G0 * math.tan(bank_angle_rad) / np.maximum(gs, 1e-3)


def step(state: TrafficState, commands: Commands | None = None, dt: float = 1.0,
         limits: KinematicLimits | None = None) -> TrafficState:
    """Advance ``state`` by ``dt`` seconds under ``commands`` (see module docstring). Pure."""
    if not dt > 0:
        raise ValueError(f"step: dt must be > 0 s, got {dt}")
    limits = limits or KinematicLimits()
    cmd = commands or Commands()
    gs0, trk0, alt0, vs0 = state.gs, state.trk, state.alt, state.vs

    # -- track: towards the target, shortest way round, at most omega*dt ------------------
    trk_t = _target(cmd.trk, trk0)
    delta = np.mod(trk_t - trk0 + math.pi, 2.0 * math.pi) - math.pi
    max_turn = turn_rate(gs0, limits.bank_angle_rad) * dt
    dpsi = np.clip(delta, -max_turn, max_turn)

    # -- ground speed -------------------------------------------------------------------
    gs_t = np.maximum(_target(cmd.gs, gs0), limits.min_speed_ms)
    dv = np.clip(gs_t - gs0, -limits.accel_ms2 * dt, limits.accel_ms2 * dt)
    gs1 = gs0 + dv

    # -- vertical: vs towards +-rate (or 0 when level), capture the target altitude -----------
    alt_t = _target(cmd.alt, alt0)
    rate = np.abs(_target(cmd.vs, np.full_like(alt0, limits.climb_rate_ms)))
    dalt = alt_t - alt0
    has_alt_cmd = np.zeros(alt0.shape, bool) if cmd.alt is None else ~np.isnan(np.broadcast_to(np.asarray(cmd.alt, float), alt0.shape))
    vs_target = np.where(has_alt_cmd, np.sign(dalt) * rate, vs0)
    dvs = np.clip(vs_target - vs0, -limits.vertical_accel_ms2 * dt, limits.vertical_accel_ms2 * dt)
    vs1 = vs0 + dvs
    climb = 0.5 * (vs0 + vs1) * dt
    captured = has_alt_cmd & (np.abs(dalt) <= np.abs(climb) + 1e-9) & ((np.sign(climb) == np.sign(dalt)) | (dalt == 0))
    alt1 = np.where(captured, alt_t, alt0 + climb)
    vs1 = np.where(captured, 0.0, vs1)

    # -- position: chord of the arc along a great circle ------------------------------------
    half = 0.5 * dpsi
    sinc = np.where(np.abs(half) > 1e-12, np.sin(half) / np.where(half == 0, 1.0, half), 1.0)
    dist = 0.5 * (gs0 + gs1) * dt * sinc
    lat1, lon1 = destination(state.lat, state.lon, trk0 + half, dist)
    # the course at arrival: the great circle's final bearing (its azimuth turns by about
    # dlon*sin(lat) on the way), plus the second half of the commanded turn
    moved = dist > 0.0
    arrive = np.where(moved, bearing(lat1, lon1, state.lat, state.lon) + math.pi, trk0 + half)
    trk1 = np.mod(arrive + half, 2.0 * math.pi)

    act = state.active
    keep = lambda new, old: np.where(act, new, old)  # noqa: E731  (padding slots do not move)
    return state.replace(
        lat=keep(lat1, state.lat), lon=keep(lon1, state.lon), alt=keep(alt1, alt0),
        gs=keep(gs1, gs0), trk=keep(trk1, trk0), vs=keep(vs1, vs0),
    )
