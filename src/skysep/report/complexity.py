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
        return t.dt.tz_convert(None) if t.dt.tz is not None else t, "time (UTC)"
    return (t - t.iloc[0]) / 60.0, "minutes from start"


def plot_indicators(sector: pd.DataFrame, out: Path, title: str) -> list[Path]:
    """Write occupancy.png and one <indicator>.png per indicator into ``out``; returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    x, xlabel = _x(sector)
    paths = []
    figs = [("occupancy", "Occupancy (aircraft)", None)] + [(k, v, "n_aircraft") for k, v in INDICATORS.items()]
    for key, label, twin in figs:
        fig, ax = plt.subplots(figsize=(9, 3.6), dpi=110)
        col = "n_aircraft" if key == "occupancy" else key
        ax.plot(x, sector[col], color="tab:blue", lw=1.4, label=label)
        ax.set_ylabel(label, color="tab:blue")
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3)
        if twin:
            ax2 = ax.twinx()
            ax2.plot(x, sector[twin], color="tab:gray", lw=1.0, alpha=0.7, label="occupancy")
            ax2.set_ylabel("occupancy (aircraft)", color="tab:gray")
        ax.set_title(f"{title}: {label}")
        fig.tight_layout()
        path = out / f"{key}.png"
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png")
        plt.close(fig)
        paths.append(path)
    return paths


def write_page(out: Path, title: str, summary: pd.DataFrame, config: dict, images: list[Path],
               communities: pd.DataFrame | None = None) -> Path:
    """index.html beside the images and tables."""
    rows = summary.to_html(float_format=lambda v: f"{v:.4g}", border=0, classes="t")
    comm = ""
    if communities is not None and len(communities):
        top = communities.sort_values("internal_weight", ascending=False).head(15)
        comm = "<h2>Most interdependent communities</h2>" + top.to_html(index=False, float_format=lambda v: f"{v:.3g}",
                                                                           border=0, classes="t")
    imgs = "\n".join(f'<figure><img src="{p.name}" alt="{p.stem}"><figcaption>{p.stem}</figcaption></figure>'
                     for p in images)
    page = f"""<!doctype html><html><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body{{font-family:system-ui,sans-serif;margin:2em;max-width:1100px}} img{{max-width:100%}}
table.t{{border-collapse:collapse}} table.t td,table.t th{{padding:2px 8px;border-bottom:1px solid #ddd;text-align:right}}
pre{{background:#f6f6f6;padding:1em}}</style></head><body>
<h1>{html.escape(title)}</h1>
<p>Airspace complexity as the connectivity of the interdependency graph of each time step (Isufaj, §7):
edge density, strength, clustering coefficient and nearest-neighbour degree, beside plain occupancy.
Tables: <a href="sector.csv">sector.csv</a>, <a href="aircraft.parquet">aircraft.parquet</a>,
<a href="communities.csv">communities.csv</a>.</p>
<h2>Summary over the period</h2>{rows}
{imgs}
{comm}
<h2>Configuration</h2><pre>{html.escape(json.dumps(config, indent=1))}</pre>
</body></html>"""
    return write_text(page, out / "index.html")
