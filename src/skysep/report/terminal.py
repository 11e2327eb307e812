"""Summary tables on the terminal (rich), from the summary tables only.

Policy names are never cut: at 80 columns ``maddpg-enroute`` and ``maddpg-enroute+shield`` both
printed as ``maddpg…``; a name longer than the policy column (a run folder's path) folds onto more
lines. No number wraps or is squeezed; the headers break where they are written, and the columns
shown are the ones that fit 80 columns (the pages and ``summary.csv`` have the rest).
"""

from __future__ import annotations

import math

COLUMNS = (
    ("policy", "policy", "{}"),
    ("episodes", "n", "{:,d}"),
    ("solved_pct", "solved\n%", "{:.1f}"),
    ("los_per_episode", "LoS /\nepisode", "{:.3f}"),
    ("nmac_per_episode", "NMAC /\nepisode", "{:.3f}"),
    ("episodes_with_new_conflicts_pct", "induced\nconfl. %", "{:.1f}"),
    ("track_dist_within_1nm_pct", "≤ 1 NM\ntrack %", "{:.1f}"),
)
"""(summary column, header, format) of the figures shown, in order: what fits 80 columns with the
longest policy name (``n``: episodes; the pages and summary.csv have every column)."""


POLICY_WIDTH = 24
"""Widest policy column (``maddpg-enroute+shield`` fits); longer names fold onto more lines."""


def _cell(value, fmt: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    return fmt.format(value)


def summary_table(summary, title: str | None = None, columns=COLUMNS):
    """A rich Table of one summary table: no cell wraps, headers break where written."""
    from rich import box
    from rich.markup import escape
    from rich.table import Table

    present = [c for c in columns if c[0] in summary.columns]
    t = Table(
        title=title,
        header_style="bold",
        title_justify="left",
        box=box.SIMPLE_HEAD,
        pad_edge=False,
        collapse_padding=True,
    )
    for key, label, _ in present:
        if key == "policy":  # a long name (a run folder's path) folds onto more lines; it is never cut
            t.add_column(label, justify="left", overflow="fold", max_width=POLICY_WIDTH)
        else:  # a number is never squeezed: its column is as wide as its header's longest line
            t.add_column(label, justify="right", no_wrap=True, min_width=max(map(len, label.split("\n"))))
    for _, row in summary.iterrows():
        t.add_row(*[escape(_cell(row.get(key), fmt)) for key, _, fmt in present])
    return t


def print_summary(groups, title: str | None = None, console=None) -> None:
    """Print one table per (label, summary frame) of ``groups`` (a single frame: one table,
    titled ``title``), each headed by its label."""
    from rich.console import Console

    console = console or Console()
    if not isinstance(groups, list):
        groups = [(title or "", groups)]
    elif title:
        console.print(title, style="bold")
    for label, g in groups:
        console.print(summary_table(g, title=label or None))
