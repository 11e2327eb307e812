"""Figures and an HTML page for ``skysep complexity`` (the report's figures 2-6).

One PNG per indicator over time with occupancy on a second axis, and occupancy alone; a map of
the traffic with the interdependency graph of its busiest step, coloured by community
(``map.png``); a page ``index.html`` shows them with the summary table (plain names, units,
times in the plots' own unit) and the configuration. Takes the tables; computes nothing.
"""

from __future__ import annotations

import html
import numbers
from pathlib import Path

import pandas as pd

from skysep.files import atomic_path, write_text
from skysep.report.labels import INDICATORS as _INDICATORS

INDICATORS = {key: f"{name} ({unit})" for key, (name, unit) in _INDICATORS.items()}
"""Axis label of each indicator: its plain name and unit (:data:`skysep.report.labels.INDICATORS`)."""
ROWS = {
    "n_aircraft": "Occupancy (aircraft)",
    **{key: name for key, (name, _) in _INDICATORS.items()},
    "degree": "Mean degree (neighbours per aircraft)",
}
"""Plain names of the summary table's rows."""


def time_x(sector: pd.DataFrame):
    t = sector["time"]
    if pd.api.types.is_datetime64_any_dtype(t):
        return (t.dt.tz_convert("UTC").dt.tz_localize(None) if t.dt.tz is not None else t), "time (UTC)"
    return (t - t.iloc[0]) / 60.0, "minutes from start"


def _step_s(sector: pd.DataFrame) -> float | None:
    """The sector table's time step [s] (None with fewer than two steps)."""
    t = sector["time"]
    if len(t) < 2:
        return None
    dt = t.iloc[1] - t.iloc[0]
    return dt.total_seconds() if hasattr(dt, "total_seconds") else float(dt)


def rolling_window(sector: pd.DataFrame, minutes: float = 5.0) -> int:
    """Samples in a ``minutes`` rolling mean (at least 3) for the sector table's time step."""
    dt_s = _step_s(sector)
    return 1 if dt_s is None else max(3, int(round(minutes * 60.0 / max(dt_s, 1e-9))))


def time_axis(ax, x) -> None:
    from matplotlib import dates as mdates

    if pd.api.types.is_datetime64_any_dtype(x):  # the date once (at its first tick), then hours
        loc = mdates.AutoDateLocator()
        ax.xaxis.set_major_locator(loc)
        ax.xaxis.set_major_formatter(mdates.ConciseDateFormatter(loc))


def _minutes(win: int, sector: pd.DataFrame) -> str:
    """The rolling window's length as the legend says it ("5-min")."""
    dt_s = _step_s(sector)
    return f"{win}-step" if dt_s is None else f"{win * dt_s / 60:g}-min"


def plot_indicators(sector: pd.DataFrame, out: Path, title: str) -> list[Path]:
    """Write occupancy.png, one <indicator>.png per indicator (raw series, its 5-min rolling mean and
    occupancy on a second axis, with a legend) and degree.png (mean degree, isolated aircraft)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    out.mkdir(parents=True, exist_ok=True)
    x, xlabel = time_x(sector)
    win = rolling_window(sector)
    paths = []
    figs = (
        [("occupancy", "Occupancy", "aircraft in the airspace", None)]
        + [(k, name, unit, "n_aircraft") for k, (name, unit) in _INDICATORS.items()]
        + [("degree", "Mean degree", "neighbours per aircraft", "n_isolated")]
    )
    for key, label, unit, twin in figs:
        fig, ax = plt.subplots(figsize=(10, 4.2), dpi=110)
        fig.subplots_adjust(left=0.08, right=0.9, bottom=0.3, top=0.9)  # same plot area on every panel
        col = "n_aircraft" if key == "occupancy" else key
        v = sector[col].astype(float)
        lines = ax.plot(x, v, color="tab:blue", lw=0.8, alpha=0.45, label="every step")
        lines += ax.plot(
            x,
            v.rolling(win, center=True, min_periods=1).mean(),
            color="tab:blue",
            lw=2.0,
            label=f"{_minutes(win, sector)} rolling mean ({win} steps)",
        )
        ax.set_ylabel(label)
        if key == "occupancy":
            ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3)
        time_axis(ax, x)
        if twin:
            ax2 = ax.twinx()
            tw_label = "occupancy (aircraft)" if twin == "n_aircraft" else "isolated aircraft (no neighbour)"
            lines += ax2.plot(x, sector[twin], color="tab:gray", lw=1.0, alpha=0.8, label=tw_label)
            ax2.set_ylabel(tw_label, color="tab:gray")
            ax2.yaxis.set_major_locator(MaxNLocator(integer=True))
        ax.legend(  # below the plot, never over the data
            lines,
            [ln.get_label() for ln in lines],
            fontsize=8,
            loc="upper center",
            bbox_to_anchor=(0.5, -0.2),
            ncol=len(lines),
            frameon=False,
        )
        ax.set_title(f"{label} ({unit}) -- {title}", fontsize=10)
        path = out / f"{key}.png"
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png")
        plt.close(fig)
        paths.append(path)
    return paths


def track_map(tracks: dict):
    """(figure, axes) of a map: the coastlines and borders (Natural Earth) and the flights' tracks
    (grey; ``tracks``: ``flight``, ``lat``, ``lon`` in degrees), framed on them, equirectangular at
    the mid latitude (shapes right), with its axes, grid and credit. The pages draw on it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.collections import LineCollection

    from skysep.report.basemap import lines as basemap_lines

    lat, lon, fl = np.asarray(tracks["lat"]), np.asarray(tracks["lon"]), np.asarray(tracks["flight"])
    la0, la1 = float(np.nanmin(lat)), float(np.nanmax(lat))
    lo0, lo1 = float(np.nanmin(lon)), float(np.nanmax(lon))
    pad_la, pad_lo = max(0.05, 0.05 * (la1 - la0)), max(0.05, 0.05 * (lo1 - lo0))
    kx = float(np.cos(np.radians((la0 + la1) / 2)))
    fig, ax = plt.subplots(figsize=(9, 7.2), dpi=110)
    base = basemap_lines(la0 - pad_la, la1 + pad_la, lo0 - pad_lo, lo1 + pad_lo, margin=0.0)
    for key, color, ls in (("border", "#9aa5b1", "--"), ("coast", "#4f7fa8", "-")):
        if base[key]:
            ax.add_collection(LineCollection([np.asarray(p) for p in base[key]], colors=color, linewidths=0.9, ls=ls))
    cut = np.flatnonzero(np.diff(fl) != 0) + 1  # one polyline per flight
    segs = [np.column_stack([b, a]) for a, b in zip(np.split(lat, cut), np.split(lon, cut)) if a.size > 1]
    ax.add_collection(LineCollection(segs, colors="#b8bec6", linewidths=0.5, alpha=0.6, label="flights (tracks)"))
    ax.set_xlim(lo0 - pad_lo, lo1 + pad_lo)
    ax.set_ylim(la0 - pad_la, la1 + pad_la)
    ax.set_aspect(1 / kx)
    ax.set_xlabel("longitude (°E)")
    ax.set_ylabel("latitude (°N)")
    ax.grid(alpha=0.25)
    fig.text(0.99, 0.01, "map: Natural Earth 1:10m", ha="right", fontsize=7, color="#777")
    return fig, ax


def save_figure(fig, path: Path) -> Path:
    """Write ``fig`` as PNG atomically and close it."""
    import matplotlib.pyplot as plt

    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return path


def plot_map(out: Path, tracks: dict, snapshot: dict | None, sector_rings: list, title: str) -> Path:
    """``map.png``: the flights' tracks (grey, ``tracks``: ``flight``, ``lat``, ``lon`` in degrees),
    the sector outline (``sector_rings``: lon/lat rings), the coastlines and borders, and the
    interdependency graph of one step (``snapshot``, :func:`skysep.complexity.timeseries.step_snapshot`):
    its edges (darker for a larger weight) and aircraft coloured by community (grey: no neighbour)."""
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.collections import LineCollection

    fig, ax = track_map(tracks)
    for k, ring in enumerate(sector_rings):
        r = np.asarray(ring)
        ax.plot(r[:, 0], r[:, 1], color="#c0392b", lw=1.6, label="sector" if k == 0 else None)
    if snapshot is not None and len(snapshot["lat"]):
        sl, so = np.asarray(snapshot["lat"]), np.asarray(snapshot["lon"])
        i, j, w = (np.asarray(snapshot[k]) for k in ("i", "j", "w"))
        if w.size:
            edges = [np.array([[so[a], sl[a]], [so[b], sl[b]]]) for a, b in zip(i, j)]
            ax.add_collection(
                LineCollection(edges, colors=plt.cm.Greys(0.35 + 0.65 * w), linewidths=0.6 + 1.6 * w, zorder=3)
            )
        comm = np.asarray(snapshot["community"])
        alone = comm < 0
        ax.scatter(so[alone], sl[alone], s=9, color="#7f8c8d", zorder=4, label="aircraft with no neighbour")
        ax.scatter(
            so[~alone], sl[~alone], s=16, c=comm[~alone] % 20, cmap="tab20", vmin=0, vmax=19, zorder=5,
            label=f"aircraft, coloured by community ({len(set(comm[~alone].tolist()))} communities)",
        )  # fmt: skip
        ax.set_title(
            f"{title}\ninterdependency graph at {snapshot['when']} (the step of highest edge density)", fontsize=10
        )
    else:
        ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=2, frameon=False)
    fig.tight_layout()
    return save_figure(fig, out / "map.png")


CAPTIONS = {
    "map": "Where the traffic flew, and who depended on whom at the busiest moment: each edge joins two aircraft "
    "close enough to interact (darker: closer), each colour one community.",
    "occupancy": "Occupancy: aircraft in the airspace at each step.",
    "edge_density": "Edge density: the share of aircraft pairs that interact, beside occupancy.",
    "strength": "Strength: each aircraft's summed interaction weight (1 per neighbour at or inside H and V), "
    "mean over aircraft, beside occupancy.",
    "clustering": "Clustering coefficient (Barrat, weighted): how often an aircraft's neighbours also interact with "
    "each other, mean over aircraft, beside occupancy.",
    "nnd": "Nearest-neighbour degree: the mean number of neighbours of an aircraft's neighbours, beside occupancy.",
    "degree": "Mean degree (neighbours per aircraft) and the aircraft with no neighbour at all.",
}
"""Caption of each figure, by file stem."""

_SUMMARY_COLUMNS = {
    "min": "Minimum",
    "mean": "Mean",
    "max": "Maximum",
    "time_of_max": "Time of the maximum",
    "corr_with_occupancy": "Correlation with occupancy",
}
_HOTSPOT_COLUMNS = {
    "hotspot": "Hotspot",
    "start": "From",
    "end": "To",
    "steps": "Sampled steps",
    "peak_time": "Peak at",
    "peak_internal_weight": "Internal weight at the peak",
    "max_size": "Most aircraft",
    "members_at_peak": "Aircraft at the peak",
}
_CONFIG = {
    "source": "Traffic",
    "step_s": "Time step (s)",
    "h_nm": "H: full weight at or below (NM)",
    "v_ft": "V: full weight at or below (ft)",
    "thresh_h_nm": "No interaction beyond (NM)",
    "thresh_v_ft": "No interaction beyond (ft)",
    "fl_min": "Lowest flight level kept",
    "fl_max": "Highest flight level kept",
    "sector": "Sector (GeoJSON)",
    "communities_every_s": "Communities every (s)",
    "rpz_nm": "Conflicts: protected radius (NM)",
    "hpz_ft": "Conflicts: protected half height (ft)",
    "lookahead_s": "Conflicts: look-ahead (s)",
    "correlation_window_s": "Correlation window (s)",
    "seed": "Seed (communities)",
    "n_flights": "Flights",
    "n_steps": "Time steps",
    "n_edges": "Edges, all steps",
}


def when(t, t0=None) -> str:
    """A time of the analysis in the plots' unit: ``mm:ss`` from the start for seconds (``t0``: the
    first step), or the UTC date and time for timestamps."""
    if t is None or (isinstance(t, float) and t != t):
        return "–"
    if isinstance(t, numbers.Real):
        s = float(t) - float(t0 or 0.0)
        return f"{int(s // 60)}:{int(round(s % 60)):02d} min from the start"
    ts = pd.Timestamp(t)
    ts = ts.tz_convert("UTC") if ts.tzinfo is not None else ts
    return ts.strftime("%Y-%m-%d %H:%M:%S UTC")


def cell(v) -> str:
    return "–" if v is None or (isinstance(v, float) and v != v) else f"{v:.4g}" if isinstance(v, float) else str(v)


_CORRELATION_COLUMNS = {
    "per_step_pearson": "Per step: Pearson",
    "per_step_spearman": "Per step: Spearman",
    "per_window_pearson": "Per window: Pearson",
    "per_window_spearman": "Per window: Spearman",
}


def _correlation_section(correlation: pd.DataFrame, config: dict) -> str:
    """The report's open question, answered for this traffic: each indicator against conflicts."""
    head = "".join(f"<th>{html.escape(c)}</th>" for c in ["Indicator", *_CORRELATION_COLUMNS.values()])
    body = "".join(
        f"<tr><th>{html.escape(ROWS.get(k, k))}</th>"
        + "".join(f"<td>{cell(row[c])}</td>" for c in _CORRELATION_COLUMNS)
        + "</tr>"
        for k, row in correlation.iterrows()
    )
    minutes = cell(correlation.attrs.get("window_s", config.get("correlation_window_s", 600)) / 60.0)
    return (
        "<h2>Indicators and conflicts</h2>"
        f"<p>Conflicts are the engine's state-based predictions at every step (R {cell(config.get('rpz_nm'))} NM, "
        f"H {cell(config.get('hpz_ft'))} ft, look-ahead {cell(config.get('lookahead_s'))} s, losses of separation "
        f"included): {cell(config.get('n_conflicts'))} conflicts began over the period. Per step: the indicator "
        "against the number of pairs in conflict at that step. Per window: its mean over each "
        f"{minutes}-minute window against the conflicts that began in the window. 1 and -1: the two move together "
        "(or oppositely); 0: no linear (Pearson) or rank (Spearman) relation; – where undefined (a constant "
        f'series). Table: <a href="correlation.csv">correlation.csv</a>; the counts per step are in sector.csv.</p>'
        f'<div class="wide"><table class="t"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table></div>'
    )


def write_page(
    out: Path,
    title: str,
    summary: pd.DataFrame,
    config: dict,
    images: list[Path],
    communities: pd.DataFrame | None = None,
    hotspots: pd.DataFrame | None = None,
    t0=None,
    correlation: pd.DataFrame | None = None,
) -> Path:
    """index.html beside the images and tables; ``hotspots``: the communities followed over time
    (:func:`skysep.complexity.communities.track_communities`, computed by the job), the first 15
    shown; ``t0``: the first step's time (seconds input), from which times are counted."""
    corr = _correlation_section(correlation, config) if correlation is not None else ""
    shown = summary.copy()
    if "time_of_max" in shown:
        shown["time_of_max"] = [when(t, t0) for t in shown["time_of_max"]]
    shown = shown.rename(columns=_SUMMARY_COLUMNS)
    head = "".join(f"<th>{html.escape(c)}</th>" for c in ["Indicator", *shown.columns])
    body = "".join(
        f"<tr><th>{html.escape(ROWS.get(k, k))}</th>" + "".join(f"<td>{cell(v)}</td>" for v in row) + "</tr>"
        for k, row in zip(shown.index, shown.itertuples(index=False))
    )
    rows = f'<table class="t"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'
    units = "".join(f"<li><b>{html.escape(name)}</b>: {html.escape(unit)}</li>" for name, unit in _INDICATORS.values())
    comm = ""
    comm_link = ', <a href="communities.csv">communities.csv</a>' if communities is not None else ""
    if communities is not None and len(communities) and hotspots is not None:
        hot = hotspots.head(15).copy()
        for col in ("start", "end", "peak_time"):
            if col in hot:
                hot[col] = [when(t, t0) for t in hot[col]]
        hot["members_at_peak"] = [
            " ".join(f'<span class="m">{html.escape(m)}</span>' for m in ms.split()) for ms in hot["members_at_peak"]
        ]
        comm = (
            "<h2>Hotspots: the most interdependent communities, followed over time</h2>"
            "<p>A community (Louvain, weighted) continues a hotspot of the previous sampled step when half or more "
            "of its members are shared (Jaccard); each hotspot appears once with its start, end and peak. "
            "Internal weight: the summed interaction weight of the edges inside the community.</p>"
            + hot.rename(columns=_HOTSPOT_COLUMNS).to_html(
                index=False, float_format=lambda v: f"{v:.3g}", border=0, classes="t", escape=False, na_rep="–"
            )
        )
    imgs = "\n".join(
        f'<figure><img src="{p.name}" alt="{html.escape(CAPTIONS.get(p.stem, p.stem))}">'
        f"<figcaption>{html.escape(CAPTIONS.get(p.stem, p.stem))}</figcaption></figure>"
        for p in images
    )
    conf = "".join(
        f"<tr><th>{html.escape(label)}</th><td>{html.escape(cell(config.get(key)))}</td></tr>"
        for key, label in _CONFIG.items()
        if key in config and config.get(key) is not None
    )
    page = f"""<!doctype html><html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body{{font-family:system-ui,sans-serif;margin:2em auto;max-width:1100px;padding:0 1em;color:#222}} img{{max-width:100%}}
table.t{{border-collapse:collapse;font-size:14px}} table.t td,table.t th{{padding:3px 9px;border-bottom:1px solid #ddd;text-align:right}}
table.t thead th{{background:#f3f3f3}} table.t tbody th{{text-align:left;font-weight:600}} figure{{margin:1.6em 0}}
figcaption{{color:#444;font-size:14px}} span.m{{white-space:nowrap;margin-right:.4em}} .wide{{overflow-x:auto}}</style></head><body>
<h1>{html.escape(title)}</h1>
<p>Airspace complexity as the connectivity of the interdependency graph of each time step (Isufaj, §7): two
aircraft interact when they are within {cell(config.get("thresh_h_nm"))} NM and {cell(config.get("thresh_v_ft"))} ft
of each other, with full weight at or inside {cell(config.get("h_nm"))} NM and {cell(config.get("v_ft"))} ft, falling
linearly to zero at the thresholds. Four indicators of that graph are shown beside plain occupancy:</p>
<ul>{units}</ul>
<p>Tables: <a href="sector.csv">sector.csv</a> (a row per step), <a href="aircraft.parquet">aircraft.parquet</a>
(a row per aircraft and step){comm_link}, <a href="summary.csv">summary.csv</a>, <a href="config.json">config.json</a>.</p>
<h2>Summary over the period</h2><div class="wide">{rows}</div>
<p>Correlation with occupancy (Pearson, over the steps): how much of an indicator occupancy alone already says.</p>
{corr}
{imgs}
<div class="wide">{comm}</div>
<h2>Configuration</h2><table class="t">{conf}</table>
</body></html>"""
    return write_text(page, out / "index.html")
