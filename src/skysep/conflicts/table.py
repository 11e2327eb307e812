"""Conflicts as a table in aviation units (the output contract of ``skysep detect``)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from skysep.conflicts.detection import Conflicts
from skysep.traffic.state import TrafficState
from skysep.units import NM

COLUMNS = ("flight_id_1", "flight_id_2", "tcpa_s", "dcpa_nm", "t_in_s", "t_out_s", "los", "nmac")


def conflicts_frame(conflicts: Conflicts, state: TrafficState) -> pd.DataFrame:
    """One row per conflict pair with ``flight_id_1 < flight_id_2``, sorted by the two ids.

    Columns: flight_id_1, flight_id_2, tcpa_s, dcpa_nm, t_in_s, t_out_s, los, nmac. All the
    pair quantities are symmetric, so ordering the ids changes no value.
    """
    if state.batched:
        raise ValueError("conflicts_frame takes an unbatched state")
    a = state.id[conflicts.i]
    b = state.id[conflicts.j]
    swap = b < a
    id1 = np.where(swap, b, a)
    id2 = np.where(swap, a, b)
    df = pd.DataFrame(
        {
            "flight_id_1": id1,
            "flight_id_2": id2,
            "tcpa_s": conflicts.tcpa,
            "dcpa_nm": conflicts.dcpa / NM,
            "t_in_s": conflicts.t_in,
            "t_out_s": conflicts.t_out,
            "los": conflicts.los,
            "nmac": conflicts.nmac,
        },
        columns=list(COLUMNS),
    )
    # (pandas applies a sort ``kind`` to one column only; the id pairs are unique, so no ties anyway)
    return df.sort_values(["flight_id_1", "flight_id_2"]).reset_index(drop=True)
