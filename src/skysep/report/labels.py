"""Plain names, with units, for the columns of skysep's tables: the one place where a page, a
figure or the terminal turns ``los_per_episode`` into "LoS per episode". Plain data, no imports,
so the CLI can use it without loading numpy.
"""

from __future__ import annotations

INDICATORS = {
    "edge_density": ("Edge density", "share of aircraft pairs that interact, 0-1"),
    "strength": ("Strength", "summed interaction weight per aircraft, 0-1 per neighbour"),
    "clustering": ("Clustering coefficient (Barrat)", "0-1"),
    "nnd": ("Nearest-neighbour degree", "mean neighbours of an aircraft's neighbours"),
}
"""Complexity indicator -> (name, unit or range), the report's §7 indicators."""

ENV_NAMES = {"enroute_pair": "en-route pairs", "uav_compound": "multi-UAV compound conflicts"}
"""Plain names of the env kinds."""

SUMMARY = {
    "policy": "Policy",
    "method": "Method",
    "episodes": "Episodes",
    "solved_pct": "Solved (%)",
    "los_per_episode": "LoS per episode",
    "nmac_per_episode": "NMAC per episode",
    "los_s_per_episode": "Time in LoS per episode (s)",
    "los_severity_mean": "LoS severity (mean, 0-1)",
    "return": "Return (team, per episode)",
    "solved_in_0_pct": "Solved with no action needed (%)",
    "episodes_with_new_conflicts_pct": "Episodes with induced conflicts (%)",
    "track_dist_at_resolution_nm_mean": "Distance from track at resolution (NM, mean)",
    "track_dist_within_0.5nm_pct": "Within 0.5 NM of track at resolution (%)",
    "track_dist_within_1nm_pct": "Within 1 NM of track at resolution (%)",
    "max_heading_change_deg_mean": "Largest heading change (°, mean)",
    "speed_change_pct_mean": "Speed change at resolution (%, mean)",
    "extra_track_nm_per_episode": "Extra track per episode (NM)",
    "extra_fuel_kg_per_episode": "Extra fuel per episode (kg)",
    "corr_steps_vs_track_dist": "Correlation: decisions to solve vs distance from track",
    "ms_per_decision": "Compute per scenario-decision (ms)",
    "family": "Family",
    "min_dist_nm_mean": "Closest approach (NM, mean)",
}
"""Summary-table column -> plain header; a column not listed is shown by :func:`plain`."""

SUMMARY_UNITS = {"solved_in_": "Solved in {} decisions (%)"}


def plain(column: str) -> str:
    """The plain header of a summary column: the table above, else the code name made readable
    (``solved_in_2-5_pct`` -> "Solved in 2-5 decisions (%)", ``foo_bar_pct`` -> "Foo bar (%)")."""
    if column in SUMMARY:
        return SUMMARY[column]
    if column.startswith("solved_in_") and column.endswith("_pct"):
        bins = column[len("solved_in_") : -len("_pct")]
        if bins == "1":
            return "Solved in 1 decision (%)"
        return SUMMARY_UNITS["solved_in_"].format(f"more than {bins[1:]}" if bins.startswith(">") else bins)
    name, unit = column, ""
    for suffix, u in (("_pct", "%"), ("_nm", "NM"), ("_ft", "ft"), ("_deg", "°"), ("_kg", "kg"), ("_s", "s")):
        if name.endswith(suffix):
            name, unit = name[: -len(suffix)], u
            break
    text = name.replace("_", " ").strip()
    text = text[:1].upper() + text[1:]
    for code, word in (("Los", "LoS"), ("los", "LoS"), ("nmac", "NMAC"), ("Nmac", "NMAC")):
        text = " ".join(word if w == code else w for w in text.split(" "))
    return f"{text} ({unit})" if unit else text
