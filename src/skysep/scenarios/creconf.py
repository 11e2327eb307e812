r"""CRECONF: place an intruder in conflict with a target, on purpose (BlueSky's ``CRECONFS``).

Given the target (position, ground velocity), a conflict angle :math:`\Delta\psi` (intruder
track = target track + :math:`\Delta\psi`), the distance at the closest point of approach
:math:`d_{cpa}`, the time to horizontal loss of separation :math:`t_{los}` and the protected
radius :math:`R`, with both flying straight:

.. math::
    \mathbf v_r = \mathbf v_{target} - \mathbf v_{intruder},\quad
    s = t_{los}|\mathbf v_r| + \sqrt{R^2 - d_{cpa}^2}\ (d_{cpa} < R;\ \text{else } t_{los}|\mathbf v_r|),\quad
    D = \sqrt{s^2 + d_{cpa}^2}

and the intruder sits at distance :math:`D` from the target on the bearing of
:math:`\mathbf v_r` rotated by :math:`-\operatorname{atan2}(d_{cpa}, s)`. Optionally it is
``dh`` above (or below) the target with a vertical speed that makes the vertical loss of
separation start after ``tlosv``: :math:`v_{s,int} = v_{s,tgt} - \operatorname{sign}(dh)(|dh| - H)/t_{losv}`.

Unlike BlueSky (flat earth with the target's latitude cosine, +0.19 NM cross-track error at 53
NM, 52 N), the distance and bearing are laid off on the great circle from the target, the
straight line of the target's tangent plane, and the intruder's track is carried to its own
north along that great circle (at 200 NM and 47 N the two norths differ by ~3.6 deg). Vectorised:
every argument broadcasts to the
target state's shape.
"""

from __future__ import annotations

import numpy as np

from skysep import geo
from skysep.traffic.state import TrafficState

CPA_SIDES = ("fixed", "random")
"""Where a generator puts its intruders' closest point of approach: ``fixed`` on CRECONF's side of
the target (``side=+1``, BlueSky's one side, the report's scenarios) or ``random`` (+1 or -1 with
equal odds per intruder)."""


def creconf(
    target: TrafficState,
    angle_rad,
    dcpa_m,
    tlos_s,
    rpz_m,
    intruder_gs=None,
    dh_m=None,
    tlosv_s=None,
    hpz_m=None,
    ids=None,
    aircraft_type=None,
    on_degenerate: str = "raise",
    side=1.0,
) -> TrafficState:
    """Intruders (one per target slot, same shape) in conflict with ``target`` (see module doc).

    ``intruder_gs`` [m/s] defaults to the target's ground speed; ``dh_m`` (vertical offset) needs
    ``hpz_m`` and uses ``tlosv_s`` (default ``tlos_s``). Raises ValueError where the geometry is
    impossible (zero relative velocity: same track and speed), or with ``on_degenerate="nan"``
    returns NaN positions there (for rejection sampling over many targets). ``side`` (+1 or -1 per
    intruder): +1 is BlueSky's CRECONF (the one side it knows), -1 the mirror image, the closest
    point of approach ``dcpa_m`` on the other side of the relative track.
    """
    if on_degenerate not in ("raise", "nan"):
        raise ValueError(f"creconf: on_degenerate must be 'raise' or 'nan', got {on_degenerate!r}")
    shape = target.shape
    b = lambda v: np.broadcast_to(np.asarray(v, dtype=np.float64), shape)  # noqa: E731
    angle, dcpa, tlos, R, sd = b(angle_rad), b(dcpa_m), b(tlos_s), b(rpz_m), b(side)
    if np.any(dcpa < 0) or np.any(tlos < 0) or np.any(R <= 0):
        raise ValueError("creconf: dcpa_m and tlos_s must be >= 0 and rpz_m > 0")
    if not np.all((sd == 1.0) | (sd == -1.0)):
        raise ValueError("creconf: side must be +1 (CRECONF's) or -1 (mirrored)")
    gs_t, trk_t = target.gs, target.trk
    gs_i = gs_t if intruder_gs is None else b(intruder_gs)
    trk_i = np.mod(trk_t + angle, 2.0 * np.pi)
    # relative velocity v_r = v_target - v_intruder, (east, north)
    vre = gs_t * np.sin(trk_t) - gs_i * np.sin(trk_i)
    vrn = gs_t * np.cos(trk_t) - gs_i * np.cos(trk_i)
    vr = np.hypot(vre, vrn)
    degenerate = vr < 1e-9
    if np.any(degenerate) and on_degenerate != "nan":
        raise ValueError(
            "creconf: zero relative velocity (same track and speed): no conflict geometry exists; "
            "give the intruder another speed or angle"
        )
    inside = dcpa < R
    s = tlos * vr + np.where(inside, np.sqrt(np.where(inside, R * R - dcpa * dcpa, 0.0)), 0.0)
    dist = np.hypot(s, dcpa)
    brg = np.arctan2(vre, vrn) - sd * np.arctan2(dcpa, s)
    lat, lon = geo.destination(target.lat, target.lon, brg, dist)
    lat = np.where(degenerate, np.nan, lat)
    # the intruder's track was constructed in the target's north; at the intruder that direction
    # reads differently by the geodesic's change of azimuth (meridian convergence, ~dlon sin(lat))
    arrive = geo.bearing(lat, lon, target.lat, target.lon) + np.pi
    trk_i = np.mod(trk_i + (arrive - brg), 2.0 * np.pi)
    alt, vs = target.alt, np.zeros(shape)
    if dh_m is not None:
        if hpz_m is None:
            raise ValueError("creconf: a vertical offset dh_m needs the protected zone half height hpz_m")
        dh = b(dh_m)
        tv = tlos if tlosv_s is None else b(tlosv_s)
        alt = target.alt + dh
        vs = target.vs - np.sign(dh) * (np.abs(dh) - b(hpz_m)) / np.where(tv > 0, tv, np.inf)
    ids = np.char.add(target.id.astype(str), "_INT") if ids is None else np.broadcast_to(np.asarray(ids, str), shape)
    types = target.type if aircraft_type is None else np.broadcast_to(np.asarray(aircraft_type, str), shape)
    return TrafficState(
        id=ids,
        lat=lat,
        lon=lon,
        alt=np.broadcast_to(alt, shape),
        gs=np.broadcast_to(gs_i, shape),
        trk=trk_i,
        vs=vs,
        type=types,
        active=target.active,
    )


def random_conflict_pairs(n: int, seed=None, rpz_m: float = 9260.0, max_lat_deg: float = 60.0):
    """``n`` random en-route CRECONF geometries as a (n, 2) batch: target and intruder.

    Targets anywhere with |lat| <= ``max_lat_deg`` (FL250-FL400, 380-500 kt, any track); conflict
    angle 0-360 deg, d_cpa 0-4.9 NM, t_los in {60, 120, 300, 600, 1200} s, intruder speed
    +-20 % of the target's. Returns (pairs, angle_rad, dcpa_m, tlos_s) -- the accuracy benchmark's and the
    tests' common input.
    """
    from dataclasses import fields

    from skysep.units import DEG, NM

    rng = np.random.default_rng(seed)
    tgt = TrafficState.from_aviation(
        np.char.add("T", np.arange(n).astype(str)),
        rng.uniform(-max_lat_deg, max_lat_deg, n),
        rng.uniform(-180, 180, n),
        rng.uniform(25000, 40000, n),
        rng.uniform(380, 500, n),
        rng.uniform(0, 360, n),
    )
    ang = rng.uniform(0, 360, n) * DEG
    dcpa = rng.uniform(0, 4.9, n) * NM
    tlos = rng.choice([60.0, 120.0, 300.0, 600.0, 1200.0], n)
    intr = creconf(tgt, ang, dcpa, tlos, rpz_m, intruder_gs=tgt.gs * rng.uniform(0.8, 1.2, n))
    pairs = TrafficState(
        **{f.name: np.stack([getattr(tgt, f.name), getattr(intr, f.name)], axis=1) for f in fields(TrafficState)}
    )
    return pairs, ang, dcpa, tlos
