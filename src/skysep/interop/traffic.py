"""The ``traffic`` library (Olive et al.) as a trajectory source: ``pip install 'skysep[traffic]'``.

:func:`frame_from_traffic` maps a ``Traffic``/``Flight`` object, or its DataFrame, onto skysep's
trajectory-table contract (:mod:`skysep.traffic.trajectories`):

===================================  =====================
traffic column                       skysep column
===================================  =====================
flight_id, else icao24 + callsign    flight_id
timestamp                            time (UTC)
latitude, longitude                  lat, lon
altitude [ft]                        alt_ft
groundspeed [kt], track [deg]        gs_kt, trk_deg
vertical_rate [ft/min]               vs_fpm
typecode                             type
===================================  =====================

Rows without position, altitude or time (common in ADS-B data) are dropped and counted; a
velocity column with gaps is left out, and skysep derives velocities from the positions.
:func:`load_sample` gives the library's bundled samples (``quickstart``, ``switzerland``), so
real data can be analysed with no download. The traffic package needs pandas < 3.
"""

from __future__ import annotations

import pandas as pd

from skysep.errors import InputError
from skysep.traffic.tables import from_traffic_columns

SAMPLES = ("quickstart", "switzerland")


def frame_from_traffic(obj) -> tuple[pd.DataFrame, int]:
    """(trajectory table, rows dropped for missing values) from a Traffic/Flight or its DataFrame."""
    df = getattr(obj, "data", obj)
    if not isinstance(df, pd.DataFrame):
        raise InputError(f"expected a traffic Traffic/Flight object or a DataFrame, got {type(obj).__name__}")
    return from_traffic_columns(df)


def load_sample(name: str) -> tuple[pd.DataFrame, int]:
    """A sample bundled with the traffic library, as a trajectory table."""
    if name not in SAMPLES:
        raise InputError(f"--sample {name!r}: expected one of {', '.join(SAMPLES)}")
    try:
        from traffic.data import samples
    except ImportError:
        raise InputError(
            "--sample needs the traffic library: pip install 'skysep[traffic]' (it needs pandas < 3)"
        ) from None
    return frame_from_traffic(getattr(samples, name))
