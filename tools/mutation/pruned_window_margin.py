"""How close do the pruned sweep's geodetic windows come to losing a conflict pair?

The pruned detector (``conflicts/sweep.py::index``) indexes each aircraft by its look-ahead
midpoint and compares only pairs whose midpoints lie within a row height (latitude) and a
longitude half-width of each other. Both are bounds with margins; this script searches (scipy's
differential evolution) for the conflict pair -- decided by the detector's own brute pair
formulas -- whose midpoints lie farthest out relative to each window, and prints the margin left:
negative means every pair found was inside. ``--variant`` evaluates the same search against a
changed window formula (the mutation check's surviving mutants, see issue #13), to tell whether
any input separates it from the real one.

    .venv/bin/python tools/mutation/pruned_window_margin.py [--variant NAME ...] [--quick]

The window formulas are restated here (``_span`` and ``_halfwidth``) so that variants can be
evaluated; ``test_window_formulas_match`` keeps them equal to the detector's for the unchanged
variant (the pair sets of the detector itself are compared in tests/conflicts/test_detection.py).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import differential_evolution

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "src"))

from skysep.conflicts import detection as D  # noqa: E402
from skysep.conflicts import sweep as S  # noqa: E402
from skysep.conflicts.minima import SeparationMinima  # noqa: E402

RE = D.EARTH_RADIUS_M
VARIANTS = {  # name -> what it changes (the mutmut mutant of _pruned it models)
    "real": "the detector's formulas",
    "widening/1.5": "meridian-convergence widening divided by 1.5 instead of times (51)",
    "widening lat_abs-": "lat_abs with the margin subtracted (27)",
    "widening span-vT": "dlon_max from span - vT (41)",
    "widening none": "no meridian-convergence widening at all",
    "mismatch span-vT": "cos-mismatch dlat from span - vT (128)",
    "lat* -vT/2": "lat* lowered by vT/2 instead of raised (133)",
    "margin 1.00": "the longitude window without its 1 % margin",
    "margin 0.99": "the longitude window 1 % too narrow (173)",
}


def _span(lat, v, R, T, variant="real"):
    span = R + v * T + 2.0
    a = (span + v * T) / RE
    lat_abs = min(float(np.abs(lat).max()) + (-a if variant == "widening lat_abs-" else a), math.radians(89.0))
    for _ in range(2):
        dlon_max = 2.0 * (span + (-v * T if variant == "widening span-vT" else v * T)) / (RE * math.cos(lat_abs))
        w = v * T * (0.5 * dlon_max * math.sin(lat_abs)) * 1.5
        w = {"widening/1.5": w / 2.25, "widening none": 0.0}.get(variant, w)
        span = R + v * T + 2.0 + w
    return span


def _halfwidth(span, v, T, w0, r, row_h, variant="real"):
    dlat = ((span - v * T) if variant == "mismatch span-vT" else (span + v * T)) / RE
    lat_star = (
        max(abs(w0 + r * row_h), abs(w0 + (r + 2) * row_h)) + (-1 if variant == "lat* -vT/2" else 1) * v * T / 2 / RE
    )
    lat_star = min(lat_star, 0.5 * math.pi)
    c = math.cos(lat_star)
    mismatch = v * T / 2 * math.tan(min(lat_star, math.radians(89.0))) * dlat
    margin = {"margin 1.00": 1.0, "margin 0.99": 1 / 1.01}.get(variant, 1.01)
    return (span + mismatch) * margin / (RE * c) if c > 1e-9 else 4 * math.pi


def _pair(x, m, v):
    """A pair in conflict by construction: i at lat x[0]; both at speed v on tracks x[1], x[2];
    j placed so that the pair is x[5] R apart at time x[3] on bearing x[4] (flat earth), then
    decided by the detector's brute formulas. None when the detector says no conflict."""
    R = m.horizontal_m
    lat_i, ti, tj, ts, pa, pr = x[:6]
    vi = v * np.array([math.sin(ti), math.cos(ti)])
    vj = v * np.array([math.sin(tj), math.cos(tj)])
    d0 = pr * R * np.array([math.cos(pa), math.sin(pa)]) - (vj - vi) * ts
    lat_j = lat_i + d0[1] / RE
    if abs(lat_j) >= 0.5 * math.pi:
        return None
    lat = np.array([lat_i, lat_j])
    lon = np.array([0.0, d0[0] / (RE * math.cos(0.5 * (lat_i + lat_j)))])
    p = D.prepare_geodetic(lat, lon, np.zeros(2), np.full(2, v), np.array([ti, tj]), np.zeros(2))
    if not D._pairs_numpy(p, np.array([0]), np.array([1]), m)[0][0]:
        return None
    return lat, lon, p


def _pair_free(x, m, v):
    """A pair free in latitude and longitude (near the pole meridian convergence is large):
    latitudes x[0], x[1], longitude gap x[2], tracks x[3], x[4]; None unless in conflict."""
    lat = np.array([x[0], x[1]])
    p = D.prepare_geodetic(lat, np.array([0.0, x[2]]), np.zeros(2), np.full(2, v), np.array([x[3], x[4]]), np.zeros(2))
    if not D._pairs_numpy(p, np.array([0]), np.array([1]), m)[0][0]:
        return None
    return lat, np.array([0.0, x[2]]), p


def row_excess(x, m, v, variant, free=False):
    """(latitude gap of the midpoints - row height) / row height: > 0 means the sweep skips the pair."""
    got = _pair_free(x, m, v) if free else _pair(x, m, v)
    if got is None:
        return -2.0
    lat, _, p = got
    span = _span(lat, v, m.horizontal_m, m.lookahead_s, variant)
    lat_m = lat + p.vy * 0.5 * m.lookahead_s / RE
    return (RE * abs(lat_m[1] - lat_m[0]) - span) / span


def lon_excess(x, m, v, variant):
    """(longitude gap of the midpoints - half-width) / half-width, the rows' origin x[6] rows below."""
    got = _pair(x, m, v)
    if got is None:
        return -2.0
    lat, lon, p = got
    T = m.lookahead_s
    span = _span(lat, v, m.horizontal_m, T, variant)
    row_h = span / RE
    lat_m = lat + p.vy * 0.5 * T / RE
    if abs(lat_m[1] - lat_m[0]) > row_h:
        return -1.5
    lon_m = lon + p.vx * 0.5 * T / (RE * np.cos(lat))
    du = abs((lon_m[1] - lon_m[0] + math.pi) % (2 * math.pi) - math.pi)
    f = x[6]
    hw = _halfwidth(span, v, T, lat_m.min() - f * row_h, math.floor(f), row_h, variant)
    return (du - hw) / hw


def search(fn, m, v, lat_lo_deg, seed, quick):
    bounds = [
        (math.radians(lat_lo_deg), math.radians(min(lat_lo_deg + 10.0, 89.99))),
        (-math.pi, math.pi),
        (-math.pi, math.pi),
        (0.0, m.lookahead_s),
        (-math.pi, math.pi),
        (0.0, 0.999),
        (0.0, 6.0),
    ]
    r = differential_evolution(
        lambda x: -fn(x), bounds, seed=seed, maxiter=60 if quick else 150, popsize=15 if quick else 25, tol=1e-12
    )
    return -r.fun, r.x


def test_window_formulas_match():
    """The detector's window lines are still the ones restated here (its windows are internal:
    a change there must be made here too, or this search measures something else)."""
    import inspect

    src = inspect.getsource(S.index)
    for piece in (
        "span = R + vmax * T + 2.0 + vmax * T * (0.5 * dlon_max * math.sin(lat_abs)) * 1.5",
        "halfwidth = (span + mismatch) * 1.01 / (EARTH_RADIUS_M * c)",
        "lat_star = np.maximum(np.abs(w0 + r * row_h), np.abs(w0 + (r + 2) * row_h)) + vmax * half_t / EARTH_RADIUS_M",
        "mismatch = vmax * half_t * np.tan(np.minimum(lat_star, math.radians(89.0))) * dlat",
    ):
        assert piece in src, f"the detector's window changed; update {__file__}: {piece}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variant", action="append", choices=sorted(VARIANTS), help="default: real")
    ap.add_argument(
        "--quick",
        action="store_true",
        help="smaller searches (seconds; they can miss what the full "
        "search finds: the widening removed shows +0.14 in full, -0.0001 quick)",
    )
    args = ap.parse_args(argv)
    test_window_formulas_match()
    cases = [
        ("en route (5 NM, 300 s, 486 kt)", SeparationMinima.enroute(), 250.0),
        ("UAV (240 m, 8 s, 48.6 kt)", SeparationMinima.uav(), 25.0),
    ]
    for variant in args.variant or ["real"]:
        print(f"{variant}: {VARIANTS[variant]}")
        for name, m, v in cases:
            rows = [search(lambda x: row_excess(x, m, v, variant), m, v, lo, 3, args.quick) for lo in (60, 85)]
            free = [(math.radians(85.0), 0.5 * math.pi)] * 2 + [(-math.pi, math.pi)] * 3
            r = differential_evolution(
                lambda x: -row_excess(x, m, v, variant, free=True),
                free,
                seed=1,
                maxiter=80 if args.quick else 200,
                popsize=20 if args.quick else 30,
                tol=1e-14,
            )
            best_row = max(rows + [(-r.fun, r.x)], key=lambda t: t[0])
            best_lon = max(
                (search(lambda x: lon_excess(x, m, v, variant), m, v, lo, 3, args.quick) for lo in (30, 80)),
                key=lambda t: t[0],
            )
            print(
                f"  {name}: rows {best_row[0]:+.4f}, longitude {best_lon[0]:+.4f} (> 0: a conflict pair is lost)",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
