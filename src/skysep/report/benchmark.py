"""The benchmark card's figure and page, from the card table only (``skysep benchmark``)."""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

import numpy as np
import pandas as pd

from skysep.files import atomic_path, write_text

LABELS = {
    "family": "family",
    "policy": "policy",
    "episodes": "episodes",
    "solved_pct": "solved %",
    "los_per_episode": "LoS / episode",
    "nmac_per_episode": "NMAC / episode",
    "los_s_per_episode": "LoS seconds / episode",
    "ms_per_decision": "compute [ms / scenario-decision]",
}
"""Plain names of the card's columns (intervals are shown in brackets beside their rate)."""


def card_figure(card: pd.DataFrame, path: Path) -> Path:
    """LoS per episode of every policy in every family, with its 95 % interval (bootstrap)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fams = list(dict.fromkeys(card["family"]))
    fig, axes = plt.subplots(1, len(fams), figsize=(3.2 * len(fams), 4.2), squeeze=False, sharey=False)
    for ax, fam in zip(axes[0], fams):
        t = card[card["family"] == fam]
        y = t["los_per_episode"].to_numpy(float)
        err = np.vstack(
            [y - t["los_per_episode_ci95_lo"].to_numpy(float), t["los_per_episode_ci95_hi"].to_numpy(float) - y]
        )
        ax.barh(np.arange(len(t)), y, xerr=err, color="#4c72b0", ecolor="#222", capsize=2)
        ax.set_yticks(np.arange(len(t)))
        ax.set_yticklabels(t["policy"], fontsize=8)
        ax.invert_yaxis()
        ax.set_title(fam, fontsize=10)
        ax.set_xlabel("LoS per episode (95 % CI)")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return path


def _with_intervals(card: pd.DataFrame) -> pd.DataFrame:
    """The card as shown: each rate with its interval in brackets, plain column names."""
    shown = pd.DataFrame({"family": card["family"], "policy": card["policy"], "episodes": card["episodes"]})
    for col, fmt in (("solved_pct", "{:.1f}"), ("los_per_episode", "{:.3f}"), ("nmac_per_episode", "{:.3f}")):
        lo, hi = card[col + "_ci95_lo"], card[col + "_ci95_hi"]
        shown[LABELS[col] + " [95 % CI]"] = [
            f"{fmt.format(v)} [{fmt.format(a)}, {fmt.format(b)}]" for v, a, b in zip(card[col], lo, hi)
        ]
    shown[LABELS["los_s_per_episode"]] = card["los_s_per_episode"].round(1)
    shown[LABELS["ms_per_decision"]] = card["ms_per_decision"].round(3)
    return shown


def write_card_page(out: Path, title: str, card: pd.DataFrame, image: Path, config: dict) -> Path:
    """``index.html``: the card table, the figure (embedded) and the configuration."""
    table = _with_intervals(card).to_html(index=False, border=0, classes="t")
    data = base64.b64encode(image.read_bytes()).decode("ascii")
    page = f"""<!doctype html><html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body{{font-family:system-ui,sans-serif;margin:2em auto;max-width:1200px;padding:0 1em;color:#222}}
img{{max-width:100%}} table.t{{border-collapse:collapse;font-size:13px}}
table.t td,table.t th{{padding:3px 7px;border-bottom:1px solid #ddd;text-align:right}} table.t th{{background:#f3f3f3}}
pre{{background:#f6f6f6;padding:1em;font-size:12px;overflow:auto}}</style></head><body>
<h1>{html.escape(title)}</h1>
<p>Every policy plays every scenario of each family once. An episode is <b>solved</b> when its conflicts were
cleared and the traffic, flown on after the last decision (UAVs back to their reference track for 120 s;
en-route aircraft back to their route), lost no separation; the fly-out's losses of separation count in the
episode. Intervals: Wilson for the solved share, a seeded bootstrap of episodes for the per-episode means.
Compute: wall time per scenario-decision on the machine that ran the card.</p>
<p>Tables: <a href="card.csv">card.csv</a> and one <code>family-*.csv</code> per family (every summary column).</p>
{table}
<figure><img src="data:image/png;base64,{data}" alt="LoS per episode per family and policy"></figure>
<h2>Configuration</h2><pre>{html.escape(json.dumps(config, indent=1, default=str))}</pre>
</body></html>"""
    return write_text(page, out / "index.html")
