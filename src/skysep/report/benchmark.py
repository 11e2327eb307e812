"""The benchmark card's figure and page, from the card table only (``skysep benchmark``)."""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

import numpy as np
import pandas as pd

from skysep.files import atomic_path, write_text
from skysep.report.evaluation import CI_SUFFIX, fold_intervals
from skysep.report.labels import plain

FAMILIES = {
    "uav-3-one-side": "3 UAVs, intruders on one side",
    "uav-4-one-side": "4 UAVs, one side",
    "uav-3-either-side": "3 UAVs, either side",
    "uav-4-either-side": "4 UAVs, either side",
    "uav-mixed-2-12": "2-12 UAVs in one set",
    "uav-dense-4x3": "dense: four 3-UAV conflicts",
    "uav-6-either-side": "6 UAVs, either side",
    "uav-10-either-side": "10 UAVs, either side",
    "uav-20-either-side": "20 UAVs, either side",
    "enroute-pairs": "en-route pairs, one side",
    "enroute-pairs-either-side": "en-route pairs, either side",
}
"""Plain names of the card's families."""


def family_name(name: str) -> str:
    return FAMILIES.get(name, name)


def card_pivot(card: pd.DataFrame) -> pd.DataFrame:
    """The card as one table: a row per policy, a column per family, each cell "LoS per episode
    [95 % interval] (solved %)"; "–" where a policy does not play a family."""
    fams = list(dict.fromkeys(card["family"]))
    rows = []
    for p in dict.fromkeys(card["policy"]):
        row = {"Policy": p}
        for f in fams:
            r = card[(card["family"] == f) & (card["policy"] == p)]
            if r.empty:
                row[family_name(f)] = "–"
            else:
                r = r.iloc[0]
                row[family_name(f)] = (
                    f"{r.los_per_episode:.2f} [{r.los_per_episode_ci95_lo:.2f}, {r.los_per_episode_ci95_hi:.2f}]"
                    f" ({r.solved_pct:.0f} %)"
                )
        rows.append(row)
    return pd.DataFrame(rows)


def card_figure(card: pd.DataFrame, path: Path) -> Path:
    """LoS per episode of every policy in every family, with its 95 % interval (bootstrap)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fams = list(dict.fromkeys(card["family"]))
    cols = min(4, len(fams))
    rows = -(-len(fams) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.4 * cols, 3.9 * rows), squeeze=False, sharey=False)
    for ax in axes.flat[len(fams) :]:
        ax.set_visible(False)
    for ax, fam in zip(axes.flat, fams):
        t = card[card["family"] == fam]
        y = t["los_per_episode"].to_numpy(float)
        err = np.vstack(
            [y - t["los_per_episode_ci95_lo"].to_numpy(float), t["los_per_episode_ci95_hi"].to_numpy(float) - y]
        )
        ax.barh(np.arange(len(t)), y, xerr=err, color="#4c72b0", ecolor="#222", capsize=2)
        ax.set_yticks(np.arange(len(t)))
        ax.set_yticklabels(t["policy"], fontsize=8)
        ax.invert_yaxis()
        ax.set_title(family_name(fam), fontsize=9)
        ax.set_xlabel("LoS per episode (95 % interval)")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return path


def _with_intervals(card: pd.DataFrame) -> pd.DataFrame:
    """The card as shown: each rate with its interval in brackets (:func:`fold_intervals`), plain
    column and family names."""
    card = card.assign(
        los_s_per_episode=card["los_s_per_episode"].round(1),
        ms_per_decision=card["ms_per_decision"],
        family=[family_name(f) for f in card["family"]],
    )
    shown = fold_intervals(card, digits=3)
    names = {c: plain(c.removesuffix(CI_SUFFIX)) + (CI_SUFFIX if c.endswith(CI_SUFFIX) else "") for c in shown}
    return shown.rename(columns=names)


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
<b>LoS severity</b>: per episode, 1 - the closest approach / R, clipped to [0, 1] (0 while separated, 1 at a
collision), averaged over episodes. Compute: wall time per scenario-decision on the machine that ran the
card. Families: the report's Algorithm 2 compound conflicts (3 and 4 UAVs, one side or either side), mixed N
(2 to 12 UAVs in one set; <code>family-uav-mixed-2-12-by-agents.csv</code> splits it by agent count), dense
shared airspace (four 3-UAV compound conflicts overlapping at 4 UAVs per km², staggered up to 30 s), and
Algorithm 1 en-route pairs among surrounding traffic (one side or either side).</p>
<p>Tables: <a href="card.csv">card.csv</a> and one <code>family-*.csv</code> per family (every summary column).</p>
{table}
<figure><img src="data:image/png;base64,{data}" alt="LoS per episode per family and policy"></figure>
<h2>Configuration</h2><pre>{html.escape(json.dumps(config, indent=1, default=str))}</pre>
</body></html>"""
    return write_text(page, out / "index.html")
