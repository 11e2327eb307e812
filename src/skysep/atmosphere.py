r"""International Standard Atmosphere (ICAO Doc 7488) up to 20 km, and airspeed conversions.

Needed where skysep meets calibrated airspeed: BlueSky's CRE/SPD commands take CAS, skysep's
state holds ground speed (= true airspeed, no wind). Scalars or numpy arrays, SI units.

.. math::
    T = T_0 + L h \ (h \le 11\,\mathrm{km}),\quad p = p_0 (T/T_0)^{-g_0/(L R)};\quad
    T = 216.65\,\mathrm{K},\ p = p_{11} e^{-g_0 (h - h_{11})/(R T)} \ (11 < h \le 20\,\mathrm{km})

    q_c = p\left[\left(1 + \tfrac{\gamma-1}{2}\tfrac{V_{tas}^2}{a^2}\right)^{\gamma/(\gamma-1)} - 1\right],\quad
    V_{cas} = \sqrt{\tfrac{2\gamma}{\gamma-1}\tfrac{p_0}{\rho_0}\left[\left(\tfrac{q_c}{p_0} + 1\right)^{(\gamma-1)/\gamma} - 1\right]}
"""

from __future__ import annotations

import numpy as np

from skysep.units import G0

T0 = 288.15
"""Sea-level temperature [K]."""
P0 = 101325.0
"""Sea-level pressure [Pa]."""
R_AIR = 287.05287
"""Specific gas constant of dry air [J/(kg K)]."""
GAMMA = 1.4
"""Ratio of specific heats of air."""
LAPSE = -0.0065
"""Tropospheric temperature lapse rate [K/m]."""
H_TROP = 11000.0
"""Tropopause altitude [m]."""
RHO0 = P0 / (R_AIR * T0)
"""Sea-level density [kg/m^3] (1.225)."""
A0 = float(np.sqrt(GAMMA * R_AIR * T0))
"""Sea-level speed of sound [m/s] (340.29)."""


def temperature(h):
    """ISA temperature [K] at altitude h [m] (h <= 20 km)."""
    h = np.asarray(h, dtype=np.float64)
    return np.where(h <= H_TROP, T0 + LAPSE * h, T0 + LAPSE * H_TROP)


def pressure(h):
    """ISA static pressure [Pa] at altitude h [m] (h <= 20 km)."""
    h = np.asarray(h, dtype=np.float64)
    t_trop = T0 + LAPSE * H_TROP
    p_trop = P0 * (t_trop / T0) ** (-G0 / (LAPSE * R_AIR))
    low = P0 * ((T0 + LAPSE * np.minimum(h, H_TROP)) / T0) ** (-G0 / (LAPSE * R_AIR))
    high = p_trop * np.exp(-G0 * (h - H_TROP) / (R_AIR * t_trop))
    return np.where(h <= H_TROP, low, high)


def density(h):
    """ISA density [kg/m^3]."""
    return pressure(h) / (R_AIR * temperature(h))


def speed_of_sound(h):
    """ISA speed of sound [m/s]."""
    return np.sqrt(GAMMA * R_AIR * temperature(h))


def tas_to_cas(tas, h):
    """True airspeed [m/s] at altitude h [m] -> calibrated airspeed [m/s] (compressible)."""
    p, a = pressure(h), speed_of_sound(h)
    qc = p * ((1.0 + 0.5 * (GAMMA - 1.0) * (np.asarray(tas) / a) ** 2) ** (GAMMA / (GAMMA - 1.0)) - 1.0)
    return np.sqrt(2.0 * GAMMA / (GAMMA - 1.0) * P0 / RHO0 * ((qc / P0 + 1.0) ** ((GAMMA - 1.0) / GAMMA) - 1.0))


def cas_to_tas(cas, h):
    """Calibrated airspeed [m/s] at altitude h [m] -> true airspeed [m/s] (compressible)."""
    p, rho = pressure(h), density(h)
    qc = P0 * ((1.0 + 0.5 * (GAMMA - 1.0) * (np.asarray(cas) / A0) ** 2) ** (GAMMA / (GAMMA - 1.0)) - 1.0)
    return np.sqrt(2.0 * GAMMA / (GAMMA - 1.0) * p / rho * ((qc / p + 1.0) ** ((GAMMA - 1.0) / GAMMA) - 1.0))


def mach_to_tas(mach, h):
    """Mach number -> true airspeed [m/s]."""
    return np.asarray(mach) * speed_of_sound(h)
