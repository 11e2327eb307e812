"""Summary tables on the terminal (rich), from the summary tables only.

Policy names are never cut: at 80 columns ``maddpg-enroute`` and ``maddpg-enroute+shield`` both
printed as ``maddpg…``. The name column keeps its width; the figures' headers wrap instead.
"""

from __future__ import annotations

import math

COLUMNS = (
    ("policy", "policy", "{}"),
    ("episodes", "episodes", "{:,d}"),
    ("solved_pct", "solved %", "{:.1f}"),
    ("los_per_episode", "LoS / episode", "{:.3f}"),
    ("nmac_per_episode", "NMAC / episode", "{:.3f}"),
    ("episodes_with_new_conflicts_pct", "induced conflicts %", "{:.1f}"),
    ("track_dist_within_1nm_pct", "within 1 NM of track %", "{:.1f}"),
    ("return", "return", "{:.2f}"),
)
"""(summary column, header, format) of the figures shown, in order."""


def _cell(value, fmt: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    return fmt.format(value)


def summary_table(groups, title: str | None = None, columns=COLUMNS):
    """A rich Table of one or more summary tables: ``groups`` is a list of (label, summary frame);
    with more than one group the label heads each block (a section line between blocks)."""
    from rich.markup import escape
    from rich.table import Table

    present = [c for c in columns if any(c[0] in g.columns for _, g in groups)]
    t = Table(title=title, header_style="bold", title_justify="left")
    for key, label, _ in present:
        if key == "policy":
            width = max([len(label)] + [len(str(p)) for _, g in groups for p in g["policy"]])
            t.add_column(label, justify="left", no_wrap=True, min_width=width)
        else:
            t.add_column(label, justify="right", overflow="fold")
    for k, (label, g) in enumerate(groups):
        if len(groups) > 1:
            if k:
                t.add_section()
            t.add_row(f"[bold]{escape(label)}[/]", *[""] * (len(present) - 1))
        for _, row in g.iterrows():
            t.add_row(*[escape(_cell(row.get(key), fmt)) for key, _, fmt in present])
    return t


def print_summary(groups, title: str | None = None, console=None) -> None:
    """Print :func:`summary_table` (a single frame is one unlabelled group)."""
    from rich.console import Console

    if not isinstance(groups, list):
        groups = [("", groups)]
    (console or Console()).print(summary_table(groups, title))
