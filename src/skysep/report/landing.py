"""The demo's landing page (``skysep demo``'s ``index.html``): the benchmark card of the shipped
policies (its figure and table, with where and how it was measured), this run's fresh test sets
side by side with links to their reports and replays, the complexity map and the detection
figures. From tables and summaries only.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path

import pandas as pd

from skysep.files import write_text
from skysep.report.benchmark import card_figure, card_pivot
from skysep.report.evaluation import fold_intervals, plain_tables

_STYLE = """body{font-family:system-ui,sans-serif;margin:2em auto;max-width:1150px;padding:0 1em;color:#222;line-height:1.4}
img{max-width:100%} .wide{overflow-x:auto} figure{margin:1em 0} figcaption{color:#444;font-size:14px}
table.t{border-collapse:collapse;font-size:13px} table.t td,table.t th{padding:3px 8px;border-bottom:1px solid #ddd;text-align:right}
table.t th{background:#f3f3f3;max-width:12em} table.t td:first-child,table.t th:first-child{text-align:left;white-space:nowrap}
nav a{margin-right:1em} .note{color:#555;font-size:14px}"""


def _png(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def write_landing(
    out: Path,
    sections: list[tuple[str, str, dict]],
    sets: dict,
    complexity: dict,
    detection: dict,
    wall_s: float,
    card: pd.DataFrame | None,
    card_meta: dict | None,
) -> Path:
    """``out/index.html`` (and ``out/card.png`` when a card is given). ``sections``: (folder,
    label, evaluate result) per fresh test set; ``sets``: each set's manifest; ``card_meta``: how
    the shipped card was measured (command, commit, date, machine)."""
    parts = []
    if card is not None:
        fig = card_figure(card, out / "card.png")
        meta = card_meta or {}
        parts.append(
            '<h2 id="card">The benchmark card of the shipped policies</h2>'
            f"<p>Every method on the same fresh scenario families, {html.escape(str(meta.get('size', '')))} size "
            "(150 scenarios each), judged after the fly-out: an episode counts as solved only when the traffic, flown "
            "on after the last decision, stays separated. Each cell: losses of separation (LoS) per episode, its 95 % "
            "interval, and the share of episodes solved. Lower LoS is better.</p>"
            f'<figure><img src="{_png(fig)}" alt="LoS per episode of every method in every family">'
            "<figcaption>LoS per episode with its 95 % bootstrap interval, per family and method.</figcaption></figure>"
            '<div class="wide">'
            + card_pivot(card).to_html(index=False, border=0, classes="t")
            + "</div>"
            + f'<p class="note">Measured {html.escape(str(meta.get("date", "?")))} at commit '
            f"<code>{html.escape(str(meta.get('commit', '?')))}</code> on {html.escape(str(meta.get('machine', '?')))}"
            f" with <code>{html.escape(str(meta.get('command', 'skysep benchmark')))}</code> "
            f"({html.escape(str(meta.get('wall', '?')))}); rerun it to get your machine's compute times.</p>"
        )
    for name, label, r in sections:
        reps = "".join(f'<li><a href="{name}/{html.escape(p)}">{html.escape(p)}</a></li>' for p in r["replays"])
        outcome = plain_tables(fold_intervals(r["summary"].dropna(axis=1, how="all"), digits=3))[0][1]
        parts.append(
            f'<h2 id="{name}">{html.escape(label)}</h2><p>{sets[name]["count"]:,} fresh scenarios · '
            f'<a href="{name}/index.html">full report</a> (figures of how quickly, how far off track, which '
            f"manoeuvres) · replays:</p><ul>{reps}</ul>"
            '<div class="wide">'
            + outcome.to_html(index=False, border=0, classes="t", na_rep="–", float_format=lambda v: f"{v:.4g}")
            + "</div>"
        )
    map_png = Path(out) / "complexity" / "map.png"
    links = ([("card", "benchmark card")] if card is not None else []) + [(n, lab) for n, lab, _ in sections]
    nav = "".join(f'<a href="#{n}">{html.escape(lab)}</a>' for n, lab in links + [("complexity", "complexity")])
    nav += '<a href="#detection">detection</a>'
    cmap = '<figure><a href="complexity/index.html"><img src="complexity/map.png" alt="traffic map"></a></figure>'
    page = f"""<!doctype html><html lang="en"><head><meta charset="utf-8"><title>skysep demo</title>
<style>{_STYLE}</style></head><body><h1>skysep demo</h1>
<p>Conflict detection, airspace complexity and conflict resolution by learned policies (MADDPG for en-route
pairs, DGN for multi-UAV compound conflicts) against classical methods, made in {wall_s:.0f} s on this
machine.</p>
<nav>{nav}</nav>
{"".join(parts)}
<h2 id="complexity">Airspace complexity</h2><p><a href="complexity/index.html">A synthetic sector hour</a>:
{complexity["n_flights"]:,} flights, {complexity["n_steps"]:,} steps of 10 s, {complexity["n_edges"]:,} interdependency
edges; the four indicators of the report over time, beside occupancy.</p>
{cmap if map_png.is_file() else ""}
<h2 id="detection">Conflict detection</h2><p>{detection["n_aircraft"]:,} aircraft in one snapshot:
{detection["n_conflicts"]:,} conflicts; the pruned path took {detection["pruned_ms"]:.1f} ms, brute force over every pair
{detection["brute_ms"]:,.0f} ms, with identical results: {"yes" if detection["paths_identical"] else "NO"}
(<a href="detect/summary.json">summary.json</a>).</p></body></html>"""
    return write_text(page, Path(out) / "index.html")
