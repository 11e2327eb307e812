"""An offline basemap for the pages: coastlines and land borders from Natural Earth 1:10m
(``data/countries-10m.json.gz``, made by ``tools/basemap.py`` from the npm package world-atlas;
public domain data, ISC-licensed packaging, ``data/LICENSE-world-atlas``).

:func:`lines` returns the polylines inside a lat/lon box, ready to draw. Decoding TopoJSON is
written here because no installed library reads it (topojson-client is JavaScript); it is the
format's two rules: each arc is delta-encoded integers, scaled and translated by the transform.
"""

from __future__ import annotations

import functools
import gzip
import json
from importlib import resources

import numpy as np

SOURCE = "Natural Earth 1:10m coastlines and borders (public domain)"


@functools.cache
def _arcs() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(lon, lat, arc start offsets, is-coast per arc) of every arc, decoded once."""
    raw = resources.files("skysep.report").joinpath("data/countries-10m.json.gz").read_bytes()
    topo = json.loads(gzip.decompress(raw))
    arcs = topo["arcs"]
    sizes = np.array([len(a) for a in arcs])
    q = np.concatenate([np.asarray(a, dtype=np.int64).reshape(-1, 2) for a in arcs])
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    total = np.cumsum(q, axis=0)
    # each arc's cumulative sum restarts at its first point: subtract the running total before it
    offset = np.repeat(np.concatenate([[[0, 0]], total[starts[1:] - 1]]), sizes, axis=0)
    pos = total - offset
    (sx, sy), (tx, ty) = topo["transform"]["scale"], topo["transform"]["translate"]
    coast = np.zeros(len(arcs), bool)
    coast[topo["coast"]] = True
    return pos[:, 0] * sx + tx, pos[:, 1] * sy + ty, np.append(starts, q.shape[0]), coast


def lines(lat_min: float, lat_max: float, lon_min: float, lon_max: float, margin: float = 0.1) -> dict:
    """The coastlines and borders that cross the box (degrees, grown by ``margin`` of its size on
    each side): ``{"coast": [[[lon, lat], ...], ...], "border": [...], "source": ...}``, each
    polyline cut to the runs of points inside the grown box (plus one point either side, so a line
    leaves the view instead of stopping short)."""
    lon, lat, bounds, coast = _arcs()
    dlat, dlon = (lat_max - lat_min) * margin, (lon_max - lon_min) * margin
    inside = (lat >= lat_min - dlat) & (lat <= lat_max + dlat) & (lon >= lon_min - dlon) & (lon <= lon_max + dlon)
    out = {"coast": [], "border": [], "source": SOURCE}
    hit = np.flatnonzero(np.add.reduceat(inside, bounds[:-1]) > 0)
    for a in hit:  # the few arcs in view (a box of a few hundred km holds tens)
        lo, hi = bounds[a], bounds[a + 1]
        keep = inside[lo:hi].copy()
        keep[1:] |= inside[lo : hi - 1]
        keep[:-1] |= inside[lo + 1 : hi]
        idx = np.flatnonzero(keep)
        runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
        for r in runs:
            if r.size >= 2:
                pts = np.column_stack([lon[lo + r], lat[lo + r]]).round(5).tolist()
                out["coast" if coast[a] else "border"].append(pts)
    return out
