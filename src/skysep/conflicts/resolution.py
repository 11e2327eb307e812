r"""Classical conflict resolution, the baselines every learned policy is compared against.

**MVP** -- the Modified Voltage Potential (Eby 1994; Hoekstra et al. 2002), BlueSky's working
default resolver. For each conflict of aircraft i with intruder j, with relative position
:math:`\mathbf d = \mathbf p_j - \mathbf p_i` and relative velocity
:math:`\mathbf u = \mathbf v_j - \mathbf v_i` on the plane, the predicted miss vector is
:math:`\mathbf m = \mathbf d + \mathbf u\,t_{cpa}` and the intrusion
:math:`\delta = f R - |\mathbf m|` (f = 1.05, BlueSky's ``resofach``). MVP moves i's velocity
directly away from the intruder's position at CPA, by just enough to clear the zone at CPA:

.. math::  \Delta\mathbf v_i = -\,c\,\frac{\delta}{\max(t_{cpa}, t_{min})}\,\frac{\mathbf m}{|\mathbf m|}

summed over i's conflicts; c = 1/2 when both aircraft resolve (cooperative, the default), 1 when
only one does. A head-on pair (|m| = 0) turns both right (m taken perpendicular to u). The new
velocity gives a target track and ground speed (:class:`~skysep.traffic.kinematics.Commands`);
each environment maps them onto its actions. Vectorised over the batch and the conflicts.
"""

from __future__ import annotations

import numpy as np

from skysep.conflicts.detection import Conflicts

RESO_FACTOR = 1.05
"""BlueSky's ``resofach``: resolve to 5 % beyond the protected radius."""


def mvp_velocity(
    x,
    y,
    vx,
    vy,
    conflicts: Conflicts,
    rpz_m: float,
    cooperative: bool = True,
    factor: float = RESO_FACTOR,
    t_min_s: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """New (vx, vy) [m/s] of every aircraft after MVP (see the module docstring).

    ``x, y, vx, vy``: (B, N) plane positions [m] and velocities [m/s] (east, north); ``conflicts``
    as from :func:`~skysep.conflicts.detection.detect` on the same (B, N) traffic.
    """
    B, n = x.shape
    b, i, j = conflicts.batch, conflicts.i, conflicts.j
    dx, dy = x[b, j] - x[b, i], y[b, j] - y[b, i]
    ux, uy = vx[b, j] - vx[b, i], vy[b, j] - vy[b, i]
    u2 = ux * ux + uy * uy
    tcpa = np.where(u2 > 0, -(dx * ux + dy * uy) / np.where(u2 > 0, u2, 1.0), 0.0)
    mx, my = dx + ux * tcpa, dy + uy * tcpa
    m = np.hypot(mx, my)
    head_on = m < 1e-6
    un = np.sqrt(np.where(u2 > 0, u2, 1.0))
    # head-on: the miss vector perpendicular to u such that -m points to i's right (and +m to j's)
    mx = np.where(head_on, uy / un, mx / np.where(head_on, 1.0, m))
    my = np.where(head_on, -ux / un, my / np.where(head_on, 1.0, m))
    intrusion = np.maximum(factor * rpz_m - m, 0.0)
    share = 0.5 if cooperative else 1.0
    k = share * intrusion / np.maximum(tcpa, t_min_s)
    dvx = np.zeros(B * n)
    dvy = np.zeros(B * n)
    # i moves away from j's CPA position (-m), j away from i's (+m)
    np.add.at(dvx, b * n + i, -k * mx)
    np.add.at(dvy, b * n + i, -k * my)
    np.add.at(dvx, b * n + j, k * mx)
    np.add.at(dvy, b * n + j, k * my)
    return vx + dvx.reshape(B, n), vy + dvy.reshape(B, n)
