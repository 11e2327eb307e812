"""The what-if page: recorded traffic before and after resolution, from the job's tables (this
module computes nothing; :mod:`skysep.evaluation.whatif` and :mod:`skysep.jobs.whatif` do)."""

from __future__ import annotations

import html
from pathlib import Path

import pandas as pd

from skysep.files import write_text
from skysep.report.complexity import cell, rolling_window, save_figure, time_axis, time_x, track_map, when
from skysep.report.labels import INDICATORS

SERIES = {
    "n_aircraft": "Occupancy (aircraft)",
    "conflicts": "Pairs in conflict (predicted, LoS included)",
    **{k: name for k, (name, _) in INDICATORS.items()},
}
"""The sector-table columns drawn before and after, with their plain names."""

ROWS = {
    "conflicts_began": "Conflicts (began over the period)",
    "los": "Losses of separation (pairs)",
    "nmac": "Near mid-air collisions (pairs)",
    "occupancy_mean": "Occupancy, mean (aircraft)",
    **{f"{k}_mean": f"{name}, mean" for k, (name, _) in INDICATORS.items()},
    **{f"{k}_max": f"{name}, maximum" for k, (name, _) in INDICATORS.items()},
}
"""Plain names of the comparison table's rows."""


def plot_series(before: pd.DataFrame, after: pd.DataFrame, out: Path, title: str) -> Path:
    """``series.png``: occupancy, conflicts and the four indicators over the period, recorded
    (grey) and resolved (blue), each as a rolling mean over about 5 minutes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    win = rolling_window(before)
    fig, axes = plt.subplots(len(SERIES), 1, figsize=(10, 2.0 * len(SERIES)), dpi=100, sharex=True)
    xb, label = time_x(before)
    xa, _ = time_x(after)
    for ax, (col, name) in zip(axes, SERIES.items()):
        ax.plot(xb, before[col].rolling(win, min_periods=1).mean(), color="#8a8f96", lw=1.2, label="as recorded")
        ax.plot(xa, after[col].rolling(win, min_periods=1).mean(), color="#1f6fb2", lw=1.2, label="resolved")
        ax.set_ylabel(name, fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="upper right")
    axes[0].set_title(title, fontsize=10)
    time_axis(axes[-1], xb)
    axes[-1].set_xlabel(label)
    fig.tight_layout()
    return save_figure(fig, out / "series.png")


def plot_map(out: Path, tracks: dict, resolutions: pd.DataFrame, title: str) -> Path:
    """``map.png``: the recorded tracks (grey), the coastlines and borders, and where each pair
    was handed to the policy (a dot per resolved aircraft: blue solved, red not)."""
    fig, ax = track_map(tracks)
    if len(resolutions):
        ok = resolutions["solved"].to_numpy(bool)
        ax.scatter(resolutions["lon"][ok], resolutions["lat"][ok], s=10, color="#1f6fb2", zorder=4,
                   label=f"handed to the policy, solved ({int(ok.sum())})")  # fmt: skip
        ax.scatter(resolutions["lon"][~ok], resolutions["lat"][~ok], s=14, color="#c0392b", zorder=5,
                   label=f"handed to the policy, not solved in the episode ({int((~ok).sum())})")  # fmt: skip
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=2, frameon=False)
    ax.set_title(f"{title}\nwhere conflicts were handed to the policy", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, out / "map.png")


def _table(df: pd.DataFrame, names: dict) -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c in ["", *df.columns])
    body = "".join(
        f"<tr><th>{html.escape(names.get(k, k))}</th>" + "".join(f"<td>{cell(v)}</td>" for v in row) + "</tr>"
        for k, row in zip(df.index, df.itertuples(index=False))
    )
    return f'<div class="wide"><table class="t"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table></div>'


def write_page(
    out: Path, title: str, comparison: pd.DataFrame, aircraft: pd.DataFrame, config: dict, images: list[Path], t0=None
) -> Path:
    """``index.html``: the before/after table, the resolved aircraft's costs, the figures."""
    shown = comparison.rename(columns={"before": "As recorded", "after": "Resolved", "change": "Change"})
    imgs = "\n".join(f'<figure><img src="{p.name}" alt="{html.escape(p.stem)}"></figure>' for p in images)
    conf = "".join(
        f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(cell(v))}</td></tr>"
        for k, v in config.items()
        if not isinstance(v, (dict, list))
    )
    period = f"{when(config.get('start'), t0)} to {when(config.get('end'), t0)}" if "start" in config else ""
    page = f"""<!doctype html><html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body{{font-family:system-ui,sans-serif;margin:2em auto;max-width:1100px;padding:0 1em;color:#222}} img{{max-width:100%}}
table.t{{border-collapse:collapse;font-size:14px}} table.t td,table.t th{{padding:3px 9px;border-bottom:1px solid #ddd;text-align:right}}
table.t thead th{{background:#f3f3f3}} table.t tbody th{{text-align:left;font-weight:600}} .wide{{overflow-x:auto}}</style></head><body>
<h1>{html.escape(title)}</h1>
<p>The recorded traffic ({html.escape(period)}) flown again: whenever the engine predicted a conflict (R {cell(config.get("rpz_nm"))} NM,
H {cell(config.get("hpz_ft"))} ft, look-ahead {cell(config.get("lookahead_s"))} s), the pair was handed to
<b>{html.escape(str(config.get("policy")))}</b>, steered until its conflict was clear, held on those headings until the two had
passed their closest point of approach, then sent direct to its recorded route {cell(config.get("rejoin_s"))} s ahead and
flown on as recorded from there, late or early by what the detour cost. Everyone
else flew as recorded. Both columns are measured on the traffic as flown, with the same detection and the same
complexity graph.</p>
<h2>Before and after</h2>{_table(shown, ROWS)}
<h2>The resolved aircraft</h2>{_table(aircraft, {})}
<p>Extra track: flown from hand-over to rejoining, minus the recorded route over the same part. Delay: late at the
rejoin point (negative: early). Fuel: OpenAP cruise fuel flow (level, 0.8 MTOW) over the flown part minus the recorded
part. Tables: <a href="comparison.csv">comparison.csv</a>, <a href="resolutions.csv">resolutions.csv</a> (a row per
resolved aircraft), <a href="sector_before.csv">sector_before.csv</a>, <a href="sector_after.csv">sector_after.csv</a>,
<a href="flown.parquet">flown.parquet</a> (the traffic as flown, a trajectory table).</p>
{imgs}
<h2>Configuration</h2><table class="t">{conf}</table>
</body></html>"""
    return write_text(page, out / "index.html")
