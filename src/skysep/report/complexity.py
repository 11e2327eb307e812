"""Figures and an HTML page for ``skysep complexity`` (the report's figures 2-6).

One PNG per indicator over time with occupancy on a second axis, and occupancy alone; a page
``index.html`` shows them with the summary table and the configuration. Takes the tables;
computes nothing.
"""

from __future__ import annotations

import html
import json
from pathlib import Path

import pandas as pd

from skysep.files import atomic_path, write_text

INDICATORS = {
    "edge_density": "Edge density ED",
    "clustering": "Clustering coefficient CC (Barrat)",
    "nnd": "Nearest-neighbour degree NND",
    "strength": "Strength (mean)",
}


def _x(sector: pd.DataFrame):
    t = sector["time"]
    if pd.api.types.is_datetime64_any_dtype(t):
        return (t.dt.tz_convert("UTC").dt.tz_localize(None) if t.dt.tz is not None else t), "time (UTC)"
    return (t - t.iloc[0]) / 60.0, "minutes from start"


def rolling_window(sector: pd.DataFrame, minutes: float = 5.0) -> int:
    """Samples in a ``minutes`` rolling mean (at least 3) for the sector table's time step."""
    t = sector["time"]
    if len(t) < 2:
        return 1
    dt = t.iloc[1] - t.iloc[0]
    dt_s = dt.total_seconds() if hasattr(dt, "total_seconds") else float(dt)
    return max(3, int(round(minutes * 60.0 / max(dt_s, 1e-9))))


def _time_axis(ax, x) -> None:
    from matplotlib import dates as mdates

    if pd.api.types.is_datetime64_any_dtype(x):
        ax.xaxis.set_major_formatter(mdates.DateFormatter("%Y-%m-%d\n%H:%M"))  # unambiguous: date and UTC time


def plot_indicators(sector: pd.DataFrame, out: Path, title: str) -> list[Path]:
    """Write occupancy.png, one <indicator>.png per indicator (raw series, its 5-min rolling mean and
    occupancy on a second axis, with a legend) and degree.png (mean degree, isolated aircraft)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    out.mkdir(parents=True, exist_ok=True)
    x, xlabel = _x(sector)
    win = rolling_window(sector)
    paths = []
    figs = (
        [("occupancy", "Occupancy (aircraft)", None)]
        + [(k, v, "n_aircraft") for k, v in INDICATORS.items()]
        + [("degree", "Mean degree (neighbours per aircraft)", "n_isolated")]
    )
    for key, label, twin in figs:
        fig, ax = plt.subplots(figsize=(10, 3.8), dpi=110)
        fig.subplots_adjust(left=0.08, right=0.9, bottom=0.22, top=0.88)  # same plot area on every panel
        col = "n_aircraft" if key == "occupancy" else key
        v = sector[col].astype(float)
        lines = ax.plot(x, v, color="tab:blue", lw=0.8, alpha=0.45, label=f"{label}, every step")
        lines += ax.plot(
            x,
            v.rolling(win, center=True, min_periods=1).mean(),
            color="tab:blue",
            lw=2.0,
            label=f"{label}, {win}-step rolling mean",
        )
        ax.set_ylabel(label)
        if key == "occupancy":
            ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3)
        _time_axis(ax, x)
        if twin:
            ax2 = ax.twinx()
            tw_label = "occupancy (aircraft)" if twin == "n_aircraft" else "isolated aircraft (no neighbour)"
            lines += ax2.plot(x, sector[twin], color="tab:gray", lw=1.0, alpha=0.8, label=tw_label)
            ax2.set_ylabel(tw_label, color="tab:gray")
            ax2.yaxis.set_major_locator(MaxNLocator(integer=True))
        ax.legend(lines, [ln.get_label() for ln in lines], fontsize=8, loc="upper left")
        ax.set_title(f"{title}: {label}", fontsize=10)
        path = out / f"{key}.png"
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png")
        plt.close(fig)
        paths.append(path)
    return paths


def write_page(
    out: Path,
    title: str,
    summary: pd.DataFrame,
    config: dict,
    images: list[Path],
    communities: pd.DataFrame | None = None,
    hotspots: pd.DataFrame | None = None,
) -> Path:
    """index.html beside the images and tables; ``hotspots``: the communities followed over time
    (:func:`skysep.complexity.communities.track_communities`, computed by the job), the first 15 shown."""
    rows = summary.to_html(float_format=lambda v: f"{v:.4g}", border=0, classes="t")
    unit = (
        ""
        if "time_of_max" not in summary or pd.api.types.is_datetime64_any_dtype(summary["time_of_max"])
        else "<p>Times are seconds from the start of the data.</p>"
    )
    comm = ""
    comm_link = ', <a href="communities.csv">communities.csv</a>' if communities is not None else ""
    if communities is not None and len(communities) and hotspots is not None:
        hot = hotspots.head(15).copy()
        hot["members_at_peak"] = [
            " ".join(f'<span class="m">{html.escape(m)}</span>' for m in ms.split()) for ms in hot["members_at_peak"]
        ]
        comm = (
            "<h2>Hotspots: the most interdependent communities, followed over time</h2>"
            "<p>A community (Louvain, weighted) continues a hotspot of the previous sampled step when half or more "
            "of its members are shared (Jaccard); each hotspot appears once with its start, end and peak.</p>"
            + hot.to_html(index=False, float_format=lambda v: f"{v:.3g}", border=0, classes="t", escape=False)
        )
    imgs = "\n".join(
        f'<figure><img src="{p.name}" alt="{p.stem}"><figcaption>{p.stem}</figcaption></figure>' for p in images
    )
    page = f"""<!doctype html><html><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body{{font-family:system-ui,sans-serif;margin:2em;max-width:1100px}} img{{max-width:100%}}
table.t{{border-collapse:collapse}} table.t td,table.t th{{padding:2px 8px;border-bottom:1px solid #ddd;text-align:right}}
pre{{background:#f6f6f6;padding:1em}} span.m{{white-space:nowrap;margin-right:.4em}}</style></head><body>
<h1>{html.escape(title)}</h1>
<p>Airspace complexity as the connectivity of the interdependency graph of each time step (Isufaj, §7):
edge density, strength, clustering coefficient and nearest-neighbour degree, beside plain occupancy.
Tables: <a href="sector.csv">sector.csv</a>, <a href="aircraft.parquet">aircraft.parquet</a>{comm_link}.</p>
<h2>Summary over the period</h2>{rows}{unit}
{imgs}
{comm}
<h2>Configuration</h2><pre>{html.escape(json.dumps(config, indent=1))}</pre>
</body></html>"""
    return write_text(page, out / "index.html")
