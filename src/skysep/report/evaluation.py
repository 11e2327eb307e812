"""Figures and the HTML report of ``skysep evaluate`` (the report's figures 7-14), from tables only.

Inputs: the episode table (one row per episode and agent, every policy), the summary table (one
row per policy), and each learned policy's training metrics (``metrics.csv`` rows). Each figure
is one PNG; ``index.html`` embeds them (a single self-contained file) beside the tables.

=====================  ===========================================================================
report figure          file
=====================  ===========================================================================
7 steps to solve       ``fig07_decisions_to_solve.png``: share of episodes solved in 1, 2-5, 6-10, > 10 decisions
8 distance from track  ``fig08_track_distance.png``: per agent, at resolution (en-route)
9 heading changes      ``fig09_heading_change.png``: box plots per agent (en-route)
10 speed changes       ``fig10_speed_change.png``: box plots per agent (en-route)
11 cumulative reward   ``fig11_training_return.png``: return per episode over training (each stage)
12 LoS per episode     ``fig12_los.png``: over training (held-out), against the unmitigated case
13, 14 actions         ``fig13_14_actions.png``: action frequencies per agent, last 200 episodes
=====================  ===========================================================================
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

import numpy as np
import pandas as pd

from skysep.files import atomic_path, write_text

FIGURES = {
    "fig07_decisions_to_solve.png": "Fig. 7 — decisions (15 s en-route, 3 s UAV) until the conflicts were clear, solved episodes",
    "fig08_track_distance.png": "Fig. 8 — distance from the nominal track at resolution, per agent",
    "fig09_heading_change.png": "Fig. 9 — largest heading change from the nominal track, per agent",
    "fig10_speed_change.png": "Fig. 10 — speed change from nominal at resolution, per agent",
    "fig11_training_return.png": "Fig. 11 — return per episode over training",
    "fig12_los.png": "Fig. 12 — LoS per episode: held-out evaluation over training and on this set, against no action",
    "fig13_14_actions.png": "Figs. 13-14 — action frequencies per agent over the last 200 episodes",
}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    _plt().close(fig)
    return path


def figures(episodes: pd.DataFrame, summary: pd.DataFrame, training: dict[str, list[dict]], out: Path) -> list[Path]:
    """Write the figures that the tables support (see the module docstring); returns their paths."""
    plt = _plt()
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    policies = list(summary["policy"])
    colors = {p: plt.cm.tab10(k % 10) for k, p in enumerate(policies)}
    ep0 = episodes[episodes["agent"] == 0]
    # fig 7: decisions to solve
    bins = [c for c in summary.columns if c.startswith("solved_in_") and c.endswith("_pct")]
    fig, ax = plt.subplots(figsize=(8, 3.6), dpi=110)
    w = 0.8 / max(1, len(policies))
    for k, p in enumerate(policies):
        row = summary.loc[summary["policy"] == p].iloc[0]
        vals = row[bins].to_numpy(float)
        err = np.vstack(
            [vals - row[[b + "_ci95_lo" for b in bins]].to_numpy(float), row[[b + "_ci95_hi" for b in bins]] - vals]
        ).astype(float)
        ax.bar(np.arange(len(bins)) + k * w, vals, w, yerr=err, capsize=2, label=p, color=colors[p])
    ax.set_xticks(np.arange(len(bins)) + w * (len(policies) - 1) / 2)
    ax.set_xticklabels([b[len("solved_in_") : -len("_pct")] + " decisions" for b in bins])
    ax.set_ylabel("episodes (%)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    ax.set_title("Decisions until clear (solved episodes, % of all; Wilson 95 % CI)")
    fig.tight_layout()
    paths.append(_save(fig, out / "fig07_decisions_to_solve.png"))
    solved = episodes[episodes["solved"]]
    agents = sorted(episodes["agent"].unique())
    if "cross_track_nm" in episodes and solved["cross_track_nm"].notna().any():
        fig, axs = plt.subplots(1, len(agents), figsize=(4.5 * len(agents), 3.4), dpi=110, squeeze=False)
        for a, ax in zip(agents, axs[0]):
            for p in policies:
                d = solved[(solved["policy"] == p) & (solved["agent"] == a)]["cross_track_nm"].abs()
                if len(d):
                    ax.hist(d, bins=np.linspace(0, max(5.0, float(d.max())), 26), alpha=0.5, label=p, color=colors[p])
            ax.axvline(1.0, color="k", lw=0.8, ls=":")
            ax.set_xlabel(f"agent {a}: |cross-track| at resolution (NM)")
            ax.set_ylabel("episodes")
            ax.legend(fontsize=8)
        fig.tight_layout()
        paths.append(_save(fig, out / "fig08_track_distance.png"))
        for col, name, label, scale in (
            ("max_heading_change_deg", "fig09_heading_change.png", "largest heading change (deg)", 1.0),
            ("speed_change", "fig10_speed_change.png", "speed change at resolution (%)", 100.0),
        ):
            fig, ax = plt.subplots(figsize=(8, 3.6), dpi=110)
            data, labels = [], []
            for p in policies:
                for a in agents:
                    d = solved[(solved["policy"] == p) & (solved["agent"] == a)][col].dropna() * scale
                    if len(d):
                        data.append(d.to_numpy())
                        labels.append(f"{p}\nagent {a}")
            if data:
                ax.boxplot(data, tick_labels=labels, showfliers=False)
            ax.set_ylabel(label)
            ax.grid(alpha=0.3, axis="y")
            fig.tight_layout()
            paths.append(_save(fig, out / name))
    if training:
        fig, ax = plt.subplots(figsize=(8, 3.6), dpi=110)
        for p, stages in training.items():
            off = 0
            for k, rows in enumerate(stages):
                m = pd.DataFrame(rows)
                if len(m) and "return" in m:
                    ax.plot(off + m["env_steps"], m["return"], label=f"{p} stage {k + 1}" if len(stages) > 1 else p)
                    off += int(m["env_steps"].max())
        ax.set_xlabel("env-steps of training (stages one after the other)")
        ax.set_ylabel("return per episode (team)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        paths.append(_save(fig, out / "fig11_training_return.png"))
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 3.6), dpi=110, gridspec_kw={"width_ratios": [3, 2]})
    for p, stages in (training or {}).items():
        off = 0
        for k, rows in enumerate(stages):
            m = pd.DataFrame(rows)
            if len(m) and "eval_los" in m:
                e = m.dropna(subset=["eval_los"])
                ax1.plot(
                    off + e["env_steps"],
                    e["eval_los"],
                    marker="o",
                    ms=3,
                    label=f"{p} stage {k + 1}" if len(stages) > 1 else p,
                )
                off += int(m["env_steps"].max())
    none = ep0[ep0["policy"] == "none"]["los"]
    if len(none):
        ax1.axhline(none.mean(), color="k", ls="--", lw=1, label="no action (this set)")
    ax1.set_xlabel("env-steps of training")
    ax1.set_ylabel("LoS per episode (held-out)")
    ax1.grid(alpha=0.3)
    ax1.legend(fontsize=8)
    per = summary.set_index("policy")["los_per_episode"]
    ax2.bar(range(len(per)), per.to_numpy(), color=[colors[p] for p in per.index])
    ax2.set_xticks(range(len(per)))
    ax2.set_xticklabels(per.index, rotation=20, fontsize=8)
    ax2.set_ylabel("LoS per episode (this set)")
    ax2.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    paths.append(_save(fig, out / "fig12_los.png"))
    act_cols = [c for c in episodes.columns if c.startswith("action_")]
    if act_cols:
        disc = episodes.dropna(subset=act_cols)
        disc = disc[disc[act_cols].sum(axis=1) > 0]
        pols = list(dict.fromkeys(disc["policy"]))
        if pols:
            fig, axs = plt.subplots(1, len(pols), figsize=(4.5 * len(pols), 3.4), dpi=110, squeeze=False)
            for p, ax in zip(pols, axs[0]):
                d = disc[disc["policy"] == p]
                last = d[d["scenario"].isin(list(dict.fromkeys(d["scenario"]))[-200:])]
                freq = last.groupby("agent")[act_cols].sum()
                freq = freq.div(freq.sum(axis=1), axis=0) * 100
                x = np.arange(len(act_cols))
                for k, (a, row) in enumerate(freq.iterrows()):
                    ax.bar(x + k * 0.8 / len(freq), row.to_numpy(), 0.8 / len(freq), label=f"agent {a}")
                ax.set_xticks(x + 0.4 - 0.4 / len(freq))
                ax.set_xticklabels([c[len("action_") :] for c in act_cols])
                ax.set_ylabel("share of decisions (%)")
                ax.set_title(p)
                ax.legend(fontsize=7)
            fig.tight_layout()
            paths.append(_save(fig, out / "fig13_14_actions.png"))
    return paths


def _img(path: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    cap = FIGURES.get(path.name, path.stem)
    return (
        f'<figure id="{path.stem}"><img src="data:image/png;base64,{data}" alt="{html.escape(cap)}">'
        f"<figcaption>{html.escape(cap)} (<code>{path.name}</code>)</figcaption></figure>"
    )


CI_SUFFIX = " [95 % CI]"


def fold_intervals(frame: pd.DataFrame, digits: int = 4) -> pd.DataFrame:
    """``frame`` as shown: each column ``c`` that has ``c_ci95_lo`` / ``c_ci95_hi`` becomes one
    column ``c [95 % CI]`` of "value [lo, hi]" cells (``digits`` significant digits; "–" for none),
    the bounds' own columns dropped; every other column as it was."""
    out = {}
    for col in frame.columns:
        if col.endswith(("_ci95_lo", "_ci95_hi")):
            continue
        if f"{col}_ci95_lo" in frame and f"{col}_ci95_hi" in frame:
            f = lambda v: "–" if pd.isna(v) else f"{v:.{digits}g}"  # noqa: E731
            out[col + CI_SUFFIX] = [
                f(v) if pd.isna(v) else f"{f(v)} [{f(a)}, {f(b)}]"
                for v, a, b in zip(frame[col], frame[f"{col}_ci95_lo"], frame[f"{col}_ci95_hi"])
            ]
        else:
            out[col] = frame[col].to_numpy()
    return pd.DataFrame(out)


def write_page(
    out: Path,
    title: str,
    summaries: list[tuple[str, pd.DataFrame]],
    images: list[Path],
    replays: list[tuple[str, str]],
    config: dict,
    notes: str = "",
) -> Path:
    """``index.html``: the summary tables, the figures (embedded), links to the tables and replays."""
    tables = "\n".join(
        f"<h2>{html.escape(name)}</h2>"
        + t.to_html(index=False, border=0, classes="t", na_rep="–", float_format=lambda v: f"{v:.4g}")
        for name, t in summaries
    )
    reps = "".join(f'<li><a href="{html.escape(href)}">{html.escape(label)}</a></li>' for label, href in replays)
    page = f"""<!doctype html><html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body{{font-family:system-ui,sans-serif;margin:2em auto;max-width:1150px;padding:0 1em;color:#222}}
img{{max-width:100%}} figure{{margin:1.5em 0}} figcaption{{color:#555;font-size:14px}}
table.t{{border-collapse:collapse;font-size:13px}} table.t td,table.t th{{padding:3px 7px;border-bottom:1px solid #ddd;text-align:right}}
table.t th{{background:#f3f3f3}} pre{{background:#f6f6f6;padding:1em;font-size:12px;overflow:auto}}</style></head><body>
<h1>{html.escape(title)}</h1>
<p>Every policy played every scenario of the set once, on the same batched simulator (report §8). "Solved": the
conflicts were cleared and stayed clear once the aircraft flew back to their route, with no loss of
separation (LoS) in the episode. LoS and NMAC are counted per pair and episode. {notes}</p>
<p>Rates carry their 95 % confidence interval in brackets: Wilson for shares (%), a seeded bootstrap of the
episodes for per-episode means. Tables: <a href="summary.csv">summary.csv</a> (the bounds as
<code>_ci95_lo</code> / <code>_ci95_hi</code> columns), <a href="episodes.csv">episodes.csv</a> (one row per episode and agent).</p>
{tables}
<h2>Replays</h2><ul>{reps or "<li>none</li>"}</ul>
{"".join(_img(p) for p in images)}
<h2>Configuration</h2><pre>{html.escape(json.dumps(config, indent=1, default=str))}</pre>
</body></html>"""
    return write_text(page, out / "index.html")
