"""A pairwise Python loop over plain floats: the obvious implementation the fast paths are
checked against. Written from the formulas of issue #2 (d_cpa^2 = |d|^2 - t_cpa^2 |v_r|^2),
not from skysep's code."""

import math

import numpy as np

R_EARTH = 6371008.8
TOL = 1e-6
"""The documented threshold convention (README, detection docstring): a distance within 1 um of
a minimum counts as on it, i.e. separated -- written here from the documentation, not imported."""


def great_circle(lat, lon, trk, dist):
    """Unit vectors of points flown ``dist`` [m] on the great circle leaving (lat, lon) [rad] on
    track ``trk`` [rad] (numpy arrays broadcast): p cos d + (e sin t + n cos t) sin d, with e, n
    the start's east and north -- built from vectors, no skysep.geo."""

    lat, lon, trk, dist = np.broadcast_arrays(*(np.asarray(a, float) for a in (lat, lon, trk, dist)))
    p = np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], -1)
    east = np.stack([-np.sin(lon), np.cos(lon), np.zeros_like(lon)], -1)
    north = np.stack([-np.sin(lat) * np.cos(lon), -np.sin(lat) * np.sin(lon), np.cos(lat)], -1)
    d = (dist / R_EARTH)[..., None]
    return p * np.cos(d) + (east * np.sin(trk)[..., None] + north * np.cos(trk)[..., None]) * np.sin(d)


def pair(dx, dy, dvx, dvy, dh, dvz, R, H, T):
    """(conflict, los, tcpa, dcpa, t_in, t_out) for one pair, relative quantities j - i. Decisions
    compare with R - TOL and H - TOL (the open protected cylinder, the documented convention):
    a conflict is a visit to that cylinder within (0, T). The reported entry/exit times of the
    horizontal window use the exact R."""
    Rd, Hd = R - TOL, H - TOL
    d2 = dx * dx + dy * dy
    v2 = dvx * dvx + dvy * dvy
    if v2 > 0:
        tcpa = -(dx * dvx + dy * dvy) / v2
        dcpa = math.sqrt(max(0.0, d2 - tcpa * tcpa * v2))
    else:
        tcpa, dcpa = 0.0, math.sqrt(d2)
    if dcpa < Rd:
        if v2 > 0:
            half = math.sqrt(R * R - dcpa * dcpa) / math.sqrt(v2)
            h_in, h_out = tcpa - half, tcpa + half
        else:
            h_in, h_out = -math.inf, math.inf
    else:
        h_in, h_out = math.inf, -math.inf
    if dvz == 0:
        v_in, v_out = (-math.inf, math.inf) if abs(dh) < Hd else (math.inf, -math.inf)
    else:
        with np.errstate(over="ignore"):  # |dvz| ~ 1e-305 (numpy scalars): the window is +-inf, as meant
            a, b = (dh + Hd) / -dvz, (dh - Hd) / -dvz
        v_in, v_out = min(a, b), max(a, b)
    t_in, t_out = max(h_in, v_in), min(h_out, v_out)
    if dcpa < Rd and v2 > 0:  # the decision's window: the cylinder of radius Rd
        half_d = math.sqrt(Rd * Rd - dcpa * dcpa) / math.sqrt(v2)
        d_in, d_out = max(tcpa - half_d, v_in), min(tcpa + half_d, v_out)
    else:
        d_in, d_out = t_in, t_out
    conflict = dcpa < Rd and d_in <= d_out and d_out > 0 and d_in < T
    los = math.sqrt(d2) < Rd and abs(dh) < Hd
    return conflict, los, tcpa, dcpa, t_in, t_out


def detect_planar(x, y, alt, vx, vy, vs, R, H, T):
    """{(i, j): (tcpa, dcpa, t_in, t_out, los)} for every pair in conflict or LoS."""
    out = {}
    n = len(x)
    for i in range(n):
        for j in range(i + 1, n):
            c, los, *vals = pair(
                x[j] - x[i], y[j] - y[i], vx[j] - vx[i], vy[j] - vy[i], alt[j] - alt[i], vs[j] - vs[i], R, H, T
            )
            if c or los:
                out[(i, j)] = (*vals, los)
    return out


def detect_geodetic(lat, lon, alt, gs, trk, vs, R, H, T):
    """Same on lat/lon [rad]: the tangent plane at the pair's midpoint (equirectangular position at
    the mean latitude, velocities rotated by the meridian convergence, exact sin/cos)."""
    out = {}
    n = len(lat)
    vx = [g * math.sin(t) for g, t in zip(gs, trk)]
    vy = [g * math.cos(t) for g, t in zip(gs, trk)]
    for i in range(n):
        for j in range(i + 1, n):
            dlon = (lon[j] - lon[i] + math.pi) % (2 * math.pi) - math.pi
            lat_m = 0.5 * (lat[i] + lat[j])
            dx = R_EARTH * dlon * math.cos(lat_m)
            dy = R_EARTH * (lat[j] - lat[i])
            # velocities into the midpoint's north: i is turned by +g, j by -g (meridian convergence)
            g = 0.5 * dlon * math.sin(lat_m)
            vxi, vyi = vx[i] * math.cos(g) + vy[i] * math.sin(g), vy[i] * math.cos(g) - vx[i] * math.sin(g)
            vxj, vyj = vx[j] * math.cos(-g) + vy[j] * math.sin(-g), vy[j] * math.cos(-g) - vx[j] * math.sin(-g)
            c, los, *vals = pair(dx, dy, vxj - vxi, vyj - vyi, alt[j] - alt[i], vs[j] - vs[i], R, H, T)
            if c or los:
                out[(i, j)] = (*vals, los)
    return out


def isa_tas(h, mach=None, cas=None):
    """True airspeed [m/s] at altitude h [m] (ISA troposphere) from a Mach number or a CAS [m/s]:
    the textbook formulas, written out here (no skysep helper)."""
    T0, P0, R, L, g, k = 288.15, 101325.0, 287.05287, 0.0065, 9.80665, 1.4
    T = T0 - L * h
    p = P0 * (T / T0) ** (g / (R * L))
    rho = p / (R * T)
    if mach is not None:
        return mach * math.sqrt(k * R * T)
    rho0 = P0 / (R * T0)
    qc = P0 * ((1 + (k - 1) / (2 * k) * rho0 / P0 * cas**2) ** (k / (k - 1)) - 1)
    return math.sqrt(2 * k / (k - 1) * p / rho * ((qc / p + 1) ** ((k - 1) / k) - 1))
