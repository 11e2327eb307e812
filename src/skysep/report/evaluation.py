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
from pathlib import Path

import numpy as np
import pandas as pd

from skysep.files import atomic_path, write_text
from skysep.report.labels import plain

FIGURES = {
    "fig07_decisions_to_solve.png": "How quickly each policy clears the conflicts: the share of all episodes solved "
    "within 1, 2-5, 6-10 or more decisions (a decision every 15 s en-route, 3 s for UAVs); bars with their 95 % "
    "interval (report fig. 7)",
    "fig08_track_distance.png": "How far each aircraft is from its planned track when the conflict is solved, per "
    "agent; the dotted line is 1 NM (report fig. 8)",
    "fig09_heading_change.png": "The largest heading change each aircraft was given, per agent (report fig. 9)",
    "fig10_speed_change.png": "The speed change from the planned speed when the conflict is solved, per agent "
    "(report fig. 10)",
    "fig11_training_return.png": "Learning: the team's return per episode over training, each curriculum stage "
    "after the one before (report fig. 11)",
    "fig12_los.png": "Losses of separation per episode: on the held-out scenarios during training (left) and on "
    "this set (right), against no action (report fig. 12)",
    "fig13_14_actions.png": "Which manoeuvres the policy chooses: the share of decisions per action and agent over "
    "the last 200 episodes (report figs. 13-14)",
}
"""Caption of each figure, in plain words (the report's figure number last)."""

AGENT_COLORS = ["#4d4d4d", "#a6a6a6", "#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02"]
"""Agents' colours (greys first, then Dark2): never the policies' tab10 colours, so a bar of an
agent is not read as a policy."""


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


def _bin_label(col: str) -> str:
    b = col[len("solved_in_") : -len("_pct")]
    return {"0": "no action needed", "1": "1 decision"}.get(
        b, f"more than {b[1:]} decisions" if b[0] == ">" else f"{b} decisions"
    )


def _stages(stages) -> list[tuple[str, list]]:
    """A policy's training stages as (label, metrics rows); bare row lists get "stage k" labels."""
    out = []
    for k, st in enumerate(stages):
        if isinstance(st, tuple):
            out.append(st)
        else:
            out.append((f"stage {k + 1}" if len(stages) > 1 else "", st))
    return out


def figures(episodes: pd.DataFrame, summary: pd.DataFrame, training: dict[str, list], out: Path) -> list[Path]:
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
    with_bars = [p for p in policies if np.nansum(summary.loc[summary["policy"] == p, bins].to_numpy(float)) > 0]
    w = 0.8 / max(1, len(with_bars))
    for k, p in enumerate(with_bars):
        row = summary.loc[summary["policy"] == p].iloc[0]
        vals = row[bins].to_numpy(float)
        err = np.vstack(
            [vals - row[[b + "_ci95_lo" for b in bins]].to_numpy(float), row[[b + "_ci95_hi" for b in bins]] - vals]
        ).astype(float)
        ax.bar(np.arange(len(bins)) + k * w, vals, w, yerr=err, capsize=2, label=p, color=colors[p])
    ax.set_xticks(np.arange(len(bins)) + w * (len(with_bars) - 1) / 2)
    ax.set_xticklabels([_bin_label(b) for b in bins])
    ax.set_ylabel("share of all episodes (%)")
    if with_bars:
        ax.legend(fontsize=8, title="policy", title_fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    none_solved = [p for p in policies if p not in with_bars]
    ax.set_title(
        "Decisions until the conflicts were clear (solved episodes; 95 % intervals)"
        + (f"\nno episode solved: {', '.join(none_solved)}" if none_solved else ""),
        fontsize=10,
    )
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
            ax.set_xlabel(f"agent {a}: distance from the planned track at resolution (NM)")
            ax.set_ylabel("episodes")
            ax.legend(fontsize=8, title="policy", title_fontsize=8)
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
            st = _stages(stages)
            for k, (label, rows) in enumerate(st):
                m = pd.DataFrame(rows)
                if len(m) and "return" in m:
                    ax.plot(
                        off + m["env_steps"],
                        m["return"],
                        label=f"{p}, {label}" if label else p,
                        color=colors.get(p),
                        ls="-" if k == len(st) - 1 else "--",  # a policy keeps its colour; earlier stages dashed
                    )
                    off += int(m["env_steps"].max())
        ax.set_xlabel("scenario decisions of training (env-steps; stages one after the other)")
        ax.set_ylabel("return per episode (team)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        paths.append(_save(fig, out / "fig11_training_return.png"))
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 3.6), dpi=110, gridspec_kw={"width_ratios": [3, 2]})
    for p, stages in (training or {}).items():
        off = 0
        st = _stages(stages)
        for k, (label, rows) in enumerate(st):
            m = pd.DataFrame(rows)
            if len(m) and "eval_los" in m:
                e = m.dropna(subset=["eval_los"])
                ax1.plot(
                    off + e["env_steps"],
                    e["eval_los"],
                    marker="o",
                    ms=3,
                    label=f"{p}, {label}" if label else p,
                    color=colors.get(p),
                    ls="-" if k == len(st) - 1 else "--",
                )
                off += int(m["env_steps"].max())
    none = ep0[ep0["policy"] == "none"]["los"]
    if len(none):
        ax1.axhline(none.mean(), color="k", ls="--", lw=1, label="no action (this set)")
    ax1.set_xlabel("scenario decisions of training (env-steps)")
    ax1.set_ylabel("LoS per episode (held-out)")
    ax1.grid(alpha=0.3)
    if ax1.get_legend_handles_labels()[0]:
        ax1.legend(fontsize=8)
    else:
        ax1.text(0.5, 0.5, "no learned policy", transform=ax1.transAxes, ha="center", color="#777")
    per = summary.set_index("policy")["los_per_episode"]
    bars = ax2.bar(range(len(per)), per.to_numpy(), color=[colors[p] for p in per.index])
    ax2.bar_label(bars, labels=[f"{v:.2f}" for v in per.to_numpy()], fontsize=8, padding=2)  # a zero bar shows "0.00"
    ax2.set_ylim(0, max(0.1, float(np.nanmax(per.to_numpy(float)) if len(per) else 0.0)) * 1.18)
    ax2.set_xticks(range(len(per)))
    ax2.set_xticklabels(per.index, rotation=20, fontsize=8, ha="right")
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
                    ax.bar(
                        x + k * 0.8 / len(freq),
                        row.to_numpy(),
                        0.8 / len(freq),
                        label=f"agent {a}",
                        color=AGENT_COLORS[k % len(AGENT_COLORS)],
                    )
                ax.set_xticks(x + 0.4 - 0.4 / len(freq))
                ax.set_xticklabels([c[len("action_") :].replace("_", " ") for c in act_cols])
                ax.set_ylabel("share of decisions (%)")
                ax.set_title(f"policy {p}")
                ax.legend(fontsize=7, ncol=2)
            fig.tight_layout()
            paths.append(_save(fig, out / "fig13_14_actions.png"))
    return paths


def _img(path: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    cap = FIGURES.get(path.name, path.stem)
    return (
        f'<figure id="{path.stem}"><img src="data:image/png;base64,{data}" alt="{html.escape(cap)}">'
        f'<figcaption>{html.escape(cap)}. <a href="{path.name}">{path.name}</a></figcaption></figure>'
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


GROUPS = (
    (
        "Outcome",
        ("solved_pct", "los_per_episode", "nmac_per_episode", "los_s_per_episode", "los_severity_mean", "return"),
    ),
    ("How quickly: decisions until the conflicts were clear", ("solved_in_",)),
    (
        "Manoeuvres (en-route)",
        (
            "episodes_with_new_conflicts_pct",
            "track_dist_",
            "max_heading_change",
            "speed_change",
            "extra_track",
            "extra_fuel",
            "corr_",
        ),
    ),
)
"""The summary's columns shown as one table per group (the first matching prefix wins), so no
table is wider than the page; the policy column leads every table."""


def plain_tables(frame: pd.DataFrame) -> list[tuple[str, pd.DataFrame]]:
    """A displayed summary (:func:`fold_intervals`) as (title, table) groups with plain headers
    (:func:`skysep.report.labels.plain`); empty groups left out, leftover columns in "Other"."""
    lead = [c for c in ("policy", "episodes") if c in frame]
    taken, out = set(lead), []
    for title, prefixes in (*GROUPS, ("Other", ("",))):
        cols = [
            c
            for c in frame.columns
            if c not in taken and any(c.removesuffix(CI_SUFFIX).startswith(p) for p in prefixes)
        ]
        taken |= set(cols)
        cols = [c for c in cols if frame[c].notna().any() and not (frame[c].astype(str) == "–").all()]
        if cols:
            t = frame[lead[:1] + cols] if title != "Outcome" else frame[lead + cols]
            names = {c: plain(c.removesuffix(CI_SUFFIX)) + (CI_SUFFIX if c.endswith(CI_SUFFIX) else "") for c in t}
            out.append((title, t.rename(columns=names)))
    return out


_CONFIG = {
    "policies": "Policies",
    "source": "Scenario set",
    "kind": "Scenarios of",
    "n_scenarios": "Scenarios",
    "seed": "Seed",
    "engine": "Engine",
}


def write_page(
    out: Path,
    title: str,
    summaries: list[tuple[str, pd.DataFrame]],
    images: list[Path],
    replays: list[tuple[str, str]],
    config: dict,
    notes: str = "",
) -> Path:
    """``index.html``: the summary tables (one per group of figures, plain names), the figures
    (embedded), links to the tables and replays, and the run's configuration."""
    fmt = lambda v: f"{v:.4g}"  # noqa: E731
    tables = "\n".join(
        f"<h2>{html.escape(name if len(summaries) == 1 else f'{label}: {name}')}</h2>"
        + '<div class="wide">'
        + t.to_html(index=False, border=0, classes="t", na_rep="–", float_format=fmt)
        + "</div>"
        for label, frame in summaries
        for name, t in plain_tables(frame)
    )
    reps = "".join(f'<li><a href="{html.escape(href)}">{html.escape(label)}</a></li>' for label, href in replays)
    conf = "".join(
        f"<tr><th>{html.escape(label)}</th><td>{html.escape(', '.join(map(str, v)) if isinstance(v, list) else str(v))}</td></tr>"
        for key, label in _CONFIG.items()
        if (v := config.get(key)) is not None
    )
    page = f"""<!doctype html><html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body{{font-family:system-ui,sans-serif;margin:2em auto;max-width:1150px;padding:0 1em;color:#222}}
img{{max-width:100%}} figure{{margin:1.5em 0}} figcaption{{color:#444;font-size:14px}} .wide{{overflow-x:auto}}
table.t{{border-collapse:collapse;font-size:13px}} table.t td,table.t th{{padding:3px 7px;border-bottom:1px solid #ddd;text-align:right}}
table.t th{{background:#f3f3f3;max-width:11em}} table.t td:first-child,table.t th:first-child{{text-align:left}}
table.c th{{text-align:left;padding-right:1em}}</style></head><body>
<h1>{html.escape(title)}</h1>
<p>Every policy played every scenario of the set once, on the same simulator. An episode is <b>solved</b> when its
conflicts were cleared and stayed clear once the aircraft flew on back to their route, with no loss of separation
(LoS: closer than the horizontal and vertical minima at once) anywhere in the episode. LoS and NMAC (near
mid-air collision) are counted per aircraft pair and episode. {notes}</p>
<p>Each rate has its 95 % confidence interval in brackets: Wilson for shares (%), a seeded bootstrap of the
episodes for per-episode means. Tables: <a href="summary.csv">summary.csv</a> (the bounds as
<code>_ci95_lo</code> / <code>_ci95_hi</code> columns), <a href="episodes.csv">episodes.csv</a> (one row per episode and agent).</p>
{tables}
<h2>Replays</h2><ul>{reps or "<li>none</li>"}</ul>
{"".join(_img(p) for p in images)}
<h2>Configuration</h2><table class="c">{conf}</table>
<p>Everything the run used: <a href="config.json">config.json</a>; the scenarios played: <a href="scenarios.jsonl">scenarios.jsonl</a>.</p>
</body></html>"""
    return write_text(page, out / "index.html")
