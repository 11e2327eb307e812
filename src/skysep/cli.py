"""``skysep <command>``: parses options into config dataclasses and calls the layers.

Bad input ends in one line ``error: ...`` naming the file, row or field, exit status 2
(``SKYSEP_DEBUG=1`` shows the traceback instead).
"""

from __future__ import annotations

import functools
import math
import os
import sys
import time
from pathlib import Path

import click

from skysep import __version__
from skysep.errors import InputError


class _Finite(click.ParamType):
    """A finite float with |x| <= 1e9 (so no unit conversion overflows); nan and inf are refused."""

    name = "number"

    def convert(self, value, param, ctx):
        if isinstance(value, float):
            v = value
        else:
            try:
                v = float(value)
            except (TypeError, ValueError):
                self.fail(f"{value!r} is not a number", param, ctx)
        if not math.isfinite(v) or abs(v) > 1e9:
            self.fail(f"{value!r}: expected a finite number of magnitude at most 1e9", param, ctx)
        return v


FINITE = _Finite()
"""Every float option of every command: validated here, at the edge, in one place."""
MAX_SCENARIOS = 1_000_000
"""Largest --count of one `skysep generate` (memory: ~1 kB per UAV scenario, ~30 kB en-route)."""
CPA_SIDES = ("fixed", "random")
"""``skysep.scenarios.uav.CPA_SIDES`` (not imported: the CLI starts without numpy; a test keeps them equal)."""
MAX_UAV_AGENTS = 64
"""Largest --agents of Algorithm 2 in one run."""
SEED = click.IntRange(0, 2**32 - 1)
"""Every --seed: a non-negative 32-bit integer (numpy's SeedSequence refuses negatives)."""


def _count(n: int, noun: str) -> str:
    """``1 conflict``, ``10,556 conflicts``: counts with thousands separators and the right number."""
    return f"{n:,} {noun}{'' if n == 1 else 's'}"


def _fail_cleanly(fn):
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except (InputError, ValueError) as exc:  # validation errors name the file, row or field
            if os.environ.get("SKYSEP_DEBUG"):
                raise
            click.echo(f"error: {exc}", err=True)
            sys.exit(2)
        except ModuleNotFoundError as exc:  # the core install lacks an extra: say which, in one line
            from skysep.extras import missing_extra_message

            ctx = click.get_current_context(silent=True)
            line = missing_extra_message(exc, f"skysep {ctx.command_path.split(' ', 1)[-1]}" if ctx else "skysep")
            if line is None or os.environ.get("SKYSEP_DEBUG"):
                raise
            click.echo(f"error: {line}", err=True)
            sys.exit(2)

    return wrapper


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(__version__, prog_name="skysep")
def main() -> None:
    """skysep: exact, fast air traffic separation research (detection, complexity, scenarios, MARL)."""


def _minima(preset: str, rpz_nm: float | None, hpz_ft: float | None, lookahead_s: float | None):
    from skysep.conflicts.minima import SeparationMinima
    from skysep.units import FT, NM

    overrides = {}
    for name, value, factor, key in (
        ("--rpz-nm", rpz_nm, NM, "horizontal_m"),
        ("--hpz-ft", hpz_ft, FT, "vertical_m"),
        ("--lookahead-s", lookahead_s, 1.0, "lookahead_s"),
    ):
        if value is not None:
            if not value > 0:
                raise InputError(f"{name} must be > 0, got {value:g}")
            overrides[key] = value * factor
    return SeparationMinima.preset(preset, **overrides)


def _timed_detect(state, minima, method):
    """Detection with the compiled kernels' load (from numba's cache) kept out of the reported time."""
    from skysep.conflicts.detection import detect, warm_up

    t0 = time.perf_counter()
    warm_up()
    t1 = time.perf_counter()
    conflicts = detect(state, minima, method=method)
    t2 = time.perf_counter()
    return conflicts, (t2 - t1) * 1e3, (t1 - t0) * 1e3


def _print_conflicts(df, limit: int) -> None:
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    console = Console()
    shown = df.sort_values(["t_in_s", "flight_id_1", "flight_id_2"]).head(limit)
    table = Table(title=f"conflicts (most urgent first, {len(shown)} of {len(df)})", header_style="bold")
    for col in df.columns:
        table.add_column(col, justify="left" if col.startswith("flight") else "right")
    for row in shown.itertuples(index=False):
        cells = []
        for col, v in zip(df.columns, row):
            if isinstance(v, float):
                cells.append(f"{v:.2f}" if col == "dcpa_nm" else f"{v:.1f}")
            elif isinstance(v, (bool,)) or type(v).__name__ == "bool_":
                cells.append("yes" if v else "")
            else:
                cells.append(escape(str(v)))  # flight ids are user text, never markup
        table.add_row(*cells)
    console.print(table)


@main.command(short_help="Conflicts in a traffic snapshot (CSV/Parquet), exact and fast.")
@click.argument("snapshot", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--time", "time_", default=None, help="Instant of a trajectory table (seconds or ISO-8601).")
@click.option(
    "--preset",
    type=click.Choice(["enroute", "uav"]),
    default="enroute",
    show_default=True,
    help="Separation minima preset.",
)
@click.option("--rpz-nm", type=FINITE, default=None, help="Protected zone radius [NM] (overrides the preset).")
@click.option("--hpz-ft", type=FINITE, default=None, help="Protected zone half height [ft] (overrides the preset).")
@click.option("--lookahead-s", type=FINITE, default=None, help="Look-ahead time [s] (overrides the preset).")
@click.option("--method", type=click.Choice(["auto", "brute", "pruned"]), default="auto", show_default=True)
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Write the conflicts to FILE (.csv or .parquet) instead of a table on the terminal.",
)
@click.option("--limit", type=click.IntRange(min=0), default=30, show_default=True, help="Rows shown on the terminal.")
@_fail_cleanly
def detect(snapshot, time_, preset, rpz_nm, hpz_ft, lookahead_s, method, out, limit):
    """State-based conflict detection on a traffic SNAPSHOT table (CSV or Parquet).

    Columns: flight_id, lat, lon, alt_ft, gs_kt, trk_deg and optionally vs_fpm, type, time.
    Output: flight_id_1 < flight_id_2, tcpa_s, dcpa_nm, t_in_s, t_out_s, los, nmac.
    """
    from skysep.conflicts.table import conflicts_frame
    from skysep.files import check_output, table_format, write_table
    from skysep.traffic.tables import format_instant, read_snapshot

    minima = _minima(preset, rpz_nm, hpz_ft, lookahead_s)
    if out is not None:
        table_format(out)  # reject a bad extension before any work
        check_output(out)
        if Path(out).resolve() == Path(snapshot).resolve():
            raise InputError(f"--out {out}: is the input table; write the conflicts elsewhere")
    snap = read_snapshot(snapshot, time_)
    conflicts, ms, jit_ms = _timed_detect(snap.state, minima, method)
    df = conflicts_frame(conflicts, snap.state)
    at = f" at t={format_instant(snap.time, snap.time_kind)}" if snap.time is not None else ""
    excluded = f" ({snap.n_excluded:,} flights not airborne then)" if snap.n_excluded else ""
    summary = (
        f"{snap.state.n:,} aircraft{at}{excluded}: {_count(len(df), 'conflict')}, {int(df['los'].sum()):,} in LoS, "
        f"{int(df['nmac'].sum()):,} NMAC; detection {ms:.1f} ms (+{jit_ms:.0f} ms loading the compiled kernels)"
    )
    if out is not None:
        write_table(df, out)
        click.echo(f"{summary}\nwrote {out}", err=True)
    else:
        click.echo(summary, err=True)
        if len(df):
            _print_conflicts(df, limit)


@main.command(short_help="Airspace complexity over time: graph indicators and occupancy.")
@click.argument("trajectories", required=False, type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--out", type=click.Path(file_okay=False, path_type=Path), default=Path("skysep-complexity"), show_default=True
)
@click.option(
    "--sample",
    type=click.Choice(["switzerland", "quickstart"]),
    default=None,
    help="A traffic-library sample instead of a file (needs: pip install 'skysep[traffic]').",
)
@click.option("--step-s", type=FINITE, default=10.0, show_default=True, help="Analysis time step [s].")
@click.option("--h-nm", type=FINITE, default=5.0, show_default=True, help="H: full horizontal weight at or below [NM].")
@click.option(
    "--v-ft", type=FINITE, default=1000.0, show_default=True, help="V: full vertical weight at or below [ft]."
)
@click.option("--thresh-h-nm", type=FINITE, default=30.0, show_default=True, help="No interdependency beyond [NM].")
@click.option("--thresh-v-ft", type=FINITE, default=3000.0, show_default=True, help="No interdependency beyond [ft].")
@click.option("--fl-min", type=FINITE, default=250.0, show_default=True, help="Lowest flight level kept (-1: none).")
@click.option("--fl-max", type=FINITE, default=None, help="Highest flight level kept.")
@click.option("--sector", type=click.Path(dir_okay=False), default=None, help="GeoJSON sector polygon.")
@click.option("--floor-ft", type=FINITE, default=None, help="Sector floor [ft].")
@click.option("--ceiling-ft", type=FINITE, default=None, help="Sector ceiling [ft].")
@click.option(
    "--max-gap-s", type=FINITE, default=600.0, show_default=True, help="No interpolation across longer gaps [s]."
)
@click.option(
    "--communities-every-s", type=FINITE, default=60.0, show_default=True, help="Communities every [s] (0: none)."
)
@click.option("--seed", type=SEED, default=0, show_default=True)
@click.option("--force", is_flag=True, help="Replace --out even if it is a non-empty folder skysep did not write.")
@click.option(
    "--window-s",
    type=FINITE,
    default=3600.0,
    show_default=True,
    help="Work item: this much of the period (whole steps; results do not depend on it).",
)
@click.option(
    "--engine",
    type=click.Choice(["local", "process", "ray"]),
    default="local",
    show_default=True,
    help="Where the windows run (same results on every engine).",
)
@click.option("--workers", type=click.IntRange(1, 4096), default=None, help="Workers of process/ray (default: cores).")
@click.option(
    "--conflicts/--no-conflicts",
    default=True,
    show_default=True,
    help="Detect conflicts at every step and correlate the indicators with them.",
)
@click.option("--rpz-nm", type=FINITE, default=5.0, show_default=True, help="Conflicts: protected radius [NM].")
@click.option("--hpz-ft", type=FINITE, default=1000.0, show_default=True, help="Conflicts: protected half height [ft].")
@click.option("--lookahead-s", type=FINITE, default=300.0, show_default=True, help="Conflicts: look-ahead [s].")
@click.option(
    "--correlation-window-s",
    type=FINITE,
    default=600.0,
    show_default=True,
    help="Per-window correlation of indicators and conflicts: window [s].",
)
@_fail_cleanly
def complexity(
    trajectories,
    out,
    sample,
    step_s,
    h_nm,
    v_ft,
    thresh_h_nm,
    thresh_v_ft,
    fl_min,
    fl_max,
    sector,
    floor_ft,
    ceiling_ft,
    max_gap_s,
    communities_every_s,
    seed,
    force,
    window_s,
    engine,
    workers,
    conflicts,
    rpz_nm,
    hpz_ft,
    lookahead_s,
    correlation_window_s,
):
    """Airspace complexity of TRAJECTORIES (CSV/Parquet: flight_id, time, lat, lon, alt_ft, ...):
    the interdependency graph of every step and its indicators -- edge density, strength,
    clustering, nearest-neighbour degree -- beside occupancy. Writes tables, figures and
    index.html to --out. With no input: one hour of synthetic crossing-route sector traffic."""
    from skysep.files import check_output
    from skysep.jobs.complexity import ComplexityConfig, run_complexity
    from skysep.progress import Progress

    check_output(out)
    if trajectories is not None and sample is not None:
        raise InputError("give TRAJECTORIES or --sample, not both")
    for name, v in (("--step-s", step_s), ("--max-gap-s", max_gap_s), ("--window-s", window_s)):
        if not v > 0:
            raise InputError(f"{name} must be > 0, got {v:g}")
    if not (0 < h_nm < thresh_h_nm and 0 < v_ft < thresh_v_ft):
        raise InputError("need 0 < --h-nm < --thresh-h-nm and 0 < --v-ft < --thresh-v-ft")
    for name, v in (("--rpz-nm", rpz_nm), ("--hpz-ft", hpz_ft), ("--lookahead-s", lookahead_s)):
        if not v > 0:
            raise InputError(f"{name} must be > 0, got {v:g}")
    if not correlation_window_s >= step_s:
        raise InputError(f"--correlation-window-s must be >= --step-s ({step_s:g}), got {correlation_window_s:g}")
    source = str(trajectories) if trajectories is not None else (f"sample:{sample}" if sample else "synthetic")
    cfg = ComplexityConfig(
        source=source,
        out=str(out),
        step_s=step_s,
        h_nm=h_nm,
        v_ft=v_ft,
        thresh_h_nm=thresh_h_nm,
        thresh_v_ft=thresh_v_ft,
        fl_min=None if fl_min is not None and fl_min < 0 else fl_min,
        fl_max=fl_max,
        sector=sector,
        floor_ft=floor_ft,
        ceiling_ft=ceiling_ft,
        max_gap_s=max_gap_s,
        communities_every_s=communities_every_s,
        seed=seed,
        window_s=window_s,
        conflicts=conflicts,
        rpz_nm=rpz_nm,
        hpz_ft=hpz_ft,
        lookahead_s=lookahead_s,
        correlation_window_s=correlation_window_s,
    )
    with Progress("skysep complexity") as bar:
        res = run_complexity(
            cfg, progress=lambda stage: bar.update(description=stage), force=force, engine=engine, workers=workers
        )
    click.echo(
        f"{res['n_flights']:,} flights, {res['n_steps']:,} steps of {step_s:g} s, up to {res['max_aircraft']:,} "
        f"aircraft, {res['n_edges']:,} edges; graph + indicators {res['compute_s']:.2f} s, total {res['total_s']:.1f} s"
    )
    from skysep.report.complexity import when
    from skysep.report.labels import INDICATORS

    s = res["summary"]
    width = max(len(name) for name, _ in INDICATORS.values())
    for ind, (name, _) in INDICATORS.items():
        r = s.loc[ind]
        click.echo(
            f"  {name:<{width}}  mean {r['mean']:.4g}, max {r['max']:.4g} at {when(r['time_of_max'], res['start'])}, "
            f"correlation with occupancy {r['corr_with_occupancy']:+.2f}"
        )
    corr = res["correlation"]
    if corr is not None:
        minutes = correlation_window_s / 60.0
        click.echo(
            f"{res['conflicts']:,} conflicts began over the period; correlation with conflicts "
            f"(Spearman, per step / per {minutes:g}-min window):"
        )
        names = {"n_aircraft": "Occupancy", **{k: name for k, (name, _) in INDICATORS.items()}}
        for key, r in corr.iterrows():
            click.echo(f"  {names[key]:<{width}}  {r['per_step_spearman']:+.2f} / {r['per_window_spearman']:+.2f}")
    comm = ", communities.csv" if communities_every_s > 0 else ""
    comm += ", correlation.csv" if conflicts else ""
    figures = ", figures" if res["figures"] else ""
    click.echo(f"wrote {out}/index.html (and sector.csv, aircraft.parquet{comm}{figures}, config.json)")
    if not res["figures"]:
        click.echo("figures skipped: matplotlib is not installed (pip install 'skysep[report]')")


def _key_values(items, option: str) -> dict:
    """KEY=VALUE strings -> dict, each VALUE read as JSON (numbers, true/false, lists) or else a string."""
    import json

    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise InputError(f"{option} {item!r}: expected KEY=VALUE")
        try:
            out[key.strip()] = json.loads(value)
        except ValueError:
            out[key.strip()] = value
    return out


def _agent_range(text: str) -> tuple[int, int]:
    """``N`` -> (N, 0); ``LO-HI`` -> (LO, HI) (a mixed-N set); anything else one clear error."""
    lo, sep, hi = str(text).strip().partition("-")
    try:
        a, b = int(lo), (int(hi) if sep else 0)
    except ValueError:
        raise InputError(f"--agents must be a count N or a range LO-HI (e.g. 2-12), got {text!r}") from None
    if sep and b < a:
        raise InputError(f"--agents range {text!r}: HI must be >= LO")
    return a, (b if b > a else 0)


def _generate_from_traffic(
    kind, traffic, sample, count, seed, test_fraction, scn, out, force, cpa_side,
    snapshot_s, radius_nm, fl_min, fl_max, split_block_s,
):  # fmt: skip
    """``skysep generate enroute --traffic FILE | --sample NAME``."""
    from skysep.jobs.generate import generate_from_traffic
    from skysep.jobs.sources import load_samples
    from skysep.progress import Progress
    from skysep.traffic.trajectories import Filters

    if kind != "enroute":
        raise InputError("--traffic and --sample make en-route scenarios (Algorithm 1): use 'generate enroute'")
    if traffic is not None and sample is not None:
        raise InputError("give --traffic or --sample, not both")
    if not 1 <= count <= MAX_SCENARIOS:
        raise InputError(f"--count must be in [1, {MAX_SCENARIOS:,}], got {count}")
    if not 0 <= test_fraction < 1:
        raise InputError(f"--test-fraction must be in [0, 1), got {test_fraction:g}")
    for name, v in (("--snapshot-s", snapshot_s), ("--radius-nm", radius_nm), ("--split-block-s", split_block_s)):
        if not v > 0:
            raise InputError(f"{name} must be > 0, got {v:g}")
    source = str(traffic) if traffic is not None else f"sample:{sample}"
    with Progress("skysep generate enroute (recorded traffic)", total=count) as bar:
        bar.update(description="reading and finding conflict pairs")
        samples = load_samples(source)
        manifest = generate_from_traffic(
            out,
            samples,
            source,
            count,
            seed,
            test_fraction,
            scn,
            force,
            snapshot_s=snapshot_s,
            radius_nm=radius_nm,
            filters=Filters(None if fl_min < 0 else fl_min, fl_max),
            block_s=split_block_s,
            cpa_side=cpa_side,
            progress=lambda n: bar.update(completed=n, description="Algorithm 1"),
        )
    tr = manifest["traffic"]
    n_test = len(manifest["split"]["test"])
    click.echo(
        f"{tr['flights']:,} flights: {tr['bases_found']:,} conflict pairs clear of other conflicts, "
        f"{manifest['params']['n_base']:,} used as bases"
    )
    click.echo(
        f"wrote {manifest['count']:,} en-route scenarios to {out} ({manifest['count'] - n_test:,} train, {n_test:,} test; "
        f"test blocks of the day: {', '.join(str(b) for b in tr['test_blocks']) or 'none'}; "
        "manifest.json, geometry.csv, scenarios.jsonl)"
    )


@main.command(short_help="Conflict scenarios: Algorithm 1 (en-route) or 2 (multi-UAV).")
@click.argument("kind", type=click.Choice(["enroute", "uav"]))
@click.option("--count", type=int, default=1000, show_default=True, help="Scenarios to generate.")
@click.option(
    "--agents",
    default="3",
    show_default=True,
    help="UAVs per scenario (uav): N, or LO-HI for a mixed-N set (each scenario's count drawn in it).",
)
@click.option(
    "--clusters",
    type=click.IntRange(1, 64),
    default=1,
    show_default=True,
    help="Dense shared airspace (uav): compound conflicts of --agents UAVs per scenario, spread over one area.",
)
@click.option(
    "--density",
    type=FINITE,
    default=4.0,
    show_default=True,
    help="UAVs per km^2 of the area the --clusters are spread over (uav).",
)
@click.option("--seed", type=SEED, default=0, show_default=True)
@click.option("--test-fraction", type=FINITE, default=0.2, show_default=True, help="Held-out share (by base scenario).")
@click.option("--scn", is_flag=True, help="Also write one BlueSky .scn file per scenario.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True)
@click.option("--force", is_flag=True, help="Replace --out even if it is a non-empty folder skysep did not write.")
@click.option(
    "--engine",
    type=click.Choice(["local", "process", "ray"]),
    default="local",
    show_default=True,
    help="Where the chunks of 1,000 scenarios run (same files on every engine).",
)
@click.option("--workers", type=click.IntRange(1, 4096), default=None, help="Workers of process/ray (default: cores).")
@click.option(
    "--cpa-side",
    type=click.Choice(CPA_SIDES),
    default="fixed",
    show_default=True,
    help="Each intruder on CRECONF's side of its target (the report's) or either side at random.",
)
@click.option(
    "--traffic",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="enroute: base scenarios from this trajectory table (CSV/Parquet; skysep's or the traffic library's columns).",
)
@click.option(
    "--sample",
    type=click.Choice(["switzerland", "quickstart"]),
    default=None,
    help="enroute: base scenarios from a traffic-library sample (needs: pip install 'skysep[traffic]').",
)
@click.option("--snapshot-s", type=FINITE, default=60.0, show_default=True, help="--traffic: a snapshot every [s].")
@click.option(
    "--radius-nm", type=FINITE, default=100.0, show_default=True, help="--traffic: surrounding traffic within [NM]."
)
@click.option("--fl-min", type=FINITE, default=250.0, show_default=True, help="--traffic: lowest flight level kept.")
@click.option("--fl-max", type=FINITE, default=None, help="--traffic: highest flight level kept.")
@click.option(
    "--split-block-s",
    type=FINITE,
    default=3600.0,
    show_default=True,
    help="--traffic: test and train conflicts never share a block of the time of day this long [s].",
)
@_fail_cleanly
def generate(
    kind, count, agents, clusters, density, seed, test_fraction, scn, out, force, engine, workers, cpa_side,
    traffic, sample, snapshot_s, radius_nm, fl_min, fl_max, split_block_s,
):  # fmt: skip
    """Generate conflict scenarios: enroute (Algorithm 1, pairwise augmentation) or uav
    (Algorithm 2, compound conflicts). Writes scenarios.jsonl, manifest.json, geometry.csv.
    En-route bases are synthetic, or found in recorded traffic with --traffic FILE or --sample NAME
    (split by base and by time of day)."""
    from skysep.files import check_output
    from skysep.jobs.generate import generate_set
    from skysep.progress import Progress

    check_output(out)
    if traffic is not None or sample is not None:
        return _generate_from_traffic(
            kind, traffic, sample, count, seed, test_fraction, scn, out, force, cpa_side,
            snapshot_s, radius_nm, fl_min, fl_max, split_block_s,
        )  # fmt: skip
    if not 1 <= count <= MAX_SCENARIOS:
        raise InputError(
            f"--count must be in [1, {MAX_SCENARIOS:,}], got {count}; generate larger sets in parts "
            "with different --seed"
        )
    agents, agents_max = _agent_range(agents)
    if not (2 <= agents <= MAX_UAV_AGENTS and agents_max <= MAX_UAV_AGENTS):
        raise InputError(
            f"--agents must be in [2, {MAX_UAV_AGENTS}], got {agents if not agents_max else f'{agents}-{agents_max}'} "
            "(Algorithm 2's rejection sampling grows steeply with the agent count)"
        )
    if clusters > 1 and agents_max:
        raise InputError("--clusters takes one --agents count, not a range")
    if clusters * max(agents, agents_max) > 4 * MAX_UAV_AGENTS:
        raise InputError(f"--clusters x --agents must be at most {4 * MAX_UAV_AGENTS} UAVs per scenario")
    if not 0 < density <= 1e4:
        raise InputError(f"--density must be in (0, 10000] UAVs per km^2, got {density:g}")
    if not 0 <= test_fraction < 1:
        raise InputError(f"--test-fraction must be in [0, 1), got {test_fraction:g}")
    with Progress(f"skysep generate {kind}", total=count) as bar:
        manifest = generate_set(
            kind,
            out,
            count,
            agents,
            seed,
            test_fraction,
            scn,
            progress=lambda n: bar.update(completed=n),
            force=force,
            engine=engine,
            workers=workers,
            cpa_side=cpa_side,
            agents_max=agents_max,
            clusters=clusters,
            density_per_km2=density,
        )
    n_test = len(manifest["split"]["test"])
    click.echo(
        f"wrote {manifest['count']:,} {kind} scenarios to {out} ({manifest['count'] - n_test:,} train, "
        f"{n_test:,} test; manifest.json, geometry.csv, scenarios.jsonl)"
    )
    prefix = "only_intended_conflicts_fraction_lookahead_"
    shares = [(k[len(prefix) : -1], v) for k, v in manifest["stats"].items() if k.startswith(prefix)]
    if shares:
        click.echo(
            "scenarios whose only conflicts are the intended ones (each intruder with its target): "
            + ", ".join(f"{100 * v:.1f} % with {la} s of look-ahead" for la, v in shares)
            + " (longer look-ahead sees more incidental conflicts)"
        )


@main.command(short_help="Policies and baselines side by side on one scenario set.")
@click.argument("policies", nargs=-1, required=True)
@click.option(
    "--scenarios",
    type=click.Path(path_type=Path),
    required=True,
    help="A skysep generate folder or scenarios.jsonl (en-route or UAV).",
)
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True, help="Output folder.")
@click.option("--seed", type=SEED, default=0, show_default=True, help="Seed of the random baseline and the episodes.")
@click.option(
    "--replays",
    type=click.IntRange(0, 20),
    default=1,
    show_default=True,
    help="Learned policies whose most telling episode gets a replay page.",
)
@click.option("--force", is_flag=True, help="Replace --out even if it is a non-empty folder skysep did not write.")
@click.option(
    "--engine",
    type=click.Choice(["local", "process", "ray"]),
    default="local",
    show_default=True,
    help="Where the (policy, scenario chunk) items run; ray: RAY_ADDRESS or a local Ray.",
)
@click.option("--workers", type=click.IntRange(1, 4096), default=None, help="Workers of process/ray (default: cores).")
@click.option(
    "--split",
    type=click.Choice(["all", "train", "test"]),
    default="all",
    show_default=True,
    help="Which scenarios of a generate folder: its held-out 'test' split, 'train', or all.",
)
@_fail_cleanly
def evaluate(policies, scenarios, out, seed, replays, force, engine, workers, split):
    """Evaluate POLICIES side by side on one scenario set: episodes.csv, summary.csv, figures,
    index.html, replay pages.

    \b
    POLICIES:
      baselines   none, random, mvp, turn-right, turn-left, vo, search
      shipped     maddpg-enroute, dgn-uav, dgn-uav-sides
      your own    a policy.pt file or a skysep train run folder
      NAME+shield an en-route policy behind the safety shield"""
    from skysep.files import check_output
    from skysep.jobs.evaluate import evaluate as run_evaluate
    from skysep.progress import Progress

    check_output(out)
    with Progress("skysep evaluate") as bar:
        r = run_evaluate(
            list(policies),
            scenarios,
            out,
            seed=seed,
            replays=replays,
            progress=lambda k, n: bar.update(completed=k, total=n),
            force=force,
            engine=engine,
            workers=workers,
            split=split,
        )
    from skysep.report.terminal import print_summary

    print_summary(r["summary"])
    click.echo(
        f"wrote {out}/index.html (and summary.csv, episodes.csv, figures, {_count(len(r['replays']), 'replay page')})"
    )


@main.command(short_help="Recorded traffic flown again with a resolver: before and after.")
@click.argument("trajectories", required=False, type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--sample", type=click.Choice(["switzerland", "quickstart"]), default=None, help="A traffic-library sample."
)
@click.option(
    "--policy",
    default="maddpg-enroute+shield",
    show_default=True,
    help="Who resolves: an en-route policy (shipped name, policy.pt, run folder; +shield) or a baseline (mvp, vo, ...).",
)
@click.option("--period", nargs=2, default=None, metavar="START END", help="Only this part (seconds or ISO-8601).")
@click.option("--rpz-nm", type=FINITE, default=5.0, show_default=True, help="Hand-over: protected radius [NM].")
@click.option("--hpz-ft", type=FINITE, default=1000.0, show_default=True, help="Hand-over: protected half height [ft].")
@click.option("--lookahead-s", type=FINITE, default=300.0, show_default=True, help="Hand-over: look-ahead [s].")
@click.option(
    "--radius-nm", type=FINITE, default=100.0, show_default=True, help="Episode: surrounding traffic within [NM]."
)
@click.option(
    "--rejoin-s", type=FINITE, default=300.0, show_default=True, help="Rejoin the recorded route this far ahead [s]."
)
@click.option("--fl-min", type=FINITE, default=250.0, show_default=True, help="Lowest flight level kept (-1: none).")
@click.option("--fl-max", type=FINITE, default=None, help="Highest flight level kept.")
@click.option("--seed", type=SEED, default=0, show_default=True)
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True)
@click.option("--force", is_flag=True, help="Replace --out even if it is a non-empty folder skysep did not write.")
@_fail_cleanly
def whatif(
    trajectories, sample, policy, period, rpz_nm, hpz_ft, lookahead_s, radius_nm, rejoin_s, fl_min, fl_max, seed,
    out, force,
):  # fmt: skip
    """Fly the recorded TRAJECTORIES again: whenever the engine predicts a conflict, the pair is
    handed to --policy, steered until clear and sent back to its recorded route; everyone else
    flies as recorded. Writes conflicts, LoS and NMAC before/after, each resolved aircraft's extra
    track, delay and fuel, the four complexity indicators and occupancy before/after, and
    index.html to --out."""
    from skysep.evaluation.whatif import WhatIfConfig
    from skysep.files import check_output
    from skysep.jobs.whatif import run_whatif_job
    from skysep.progress import Progress

    check_output(out)
    if (trajectories is None) == (sample is None):
        raise InputError("give TRAJECTORIES or --sample (one of them)")
    source = str(trajectories) if trajectories is not None else f"sample:{sample}"
    cfg = WhatIfConfig(
        policy=policy, rpz_nm=rpz_nm, hpz_ft=hpz_ft, lookahead_s=lookahead_s, radius_nm=radius_nm,
        rejoin_s=rejoin_s, fl_min=None if fl_min < 0 else fl_min, fl_max=fl_max, seed=seed,
    )  # fmt: skip
    span = None
    if period is not None:
        from skysep.jobs.sources import load_samples
        from skysep.traffic.tables import parse_instant

        kind = load_samples(source, seed).time_kind
        try:
            span = tuple(parse_instant(v, kind) for v in period)
        except InputError as exc:
            raise InputError(str(exc).replace("--time", "--period")) from None
        if not span[0] < span[1]:
            raise InputError(f"--period {period[0]} {period[1]}: START must be before END")
    with Progress("skysep whatif") as bar:
        r = run_whatif_job(source, out, cfg, span, force=force, progress=lambda k, n: bar.update(completed=k, total=n))
    comp, pl = r["comparison"], r["aircraft"]["value"]
    click.echo(
        f"{int(pl['resolved aircraft']):,} aircraft resolved by {policy} ({int(pl['pairs handed to the policy']):,} "
        f"pairs; episodes solved {pl['episodes solved (%)']:.1f} %); per aircraft: extra track "
        f"{pl['extra track per aircraft, mean (NM)']:.2f} NM, delay {pl['delay per aircraft, mean (s)']:.0f} s, "
        f"fuel {pl['extra fuel per aircraft, mean (kg)']:.1f} kg"
    )
    for key, name in (("conflicts_began", "conflicts"), ("los", "losses of separation"), ("nmac", "NMAC")):
        click.echo(
            f"  {name}: {int(comp.loc[key, 'before']):,} as recorded -> {int(comp.loc[key, 'after']):,} resolved"
        )
    from skysep.report.labels import INDICATORS

    for key, (name, _) in INDICATORS.items():
        b, a = comp.loc[f"{key}_mean", "before"], comp.loc[f"{key}_mean", "after"]
        click.echo(f"  {name}, mean: {b:.4g} -> {a:.4g} ({a - b:+.3g})")
    click.echo(
        f"wrote {out}/index.html (and comparison.csv, resolutions.csv, sector_*.csv, flown.parquet) in {r['total_s']:.0f} s"
    )


@main.command(short_help="The benchmark card: every family x every method, after fly-out.")
@click.option(
    "--suite", type=click.Choice(["default"]), default="default", show_default=True, help="Named set of families."
)
@click.option(
    "--size",
    type=click.Choice(["small", "default", "full"]),
    default="default",
    show_default=True,
    help="Scenarios per family: 50, 150 (default; minutes on 2 cores) or 1000 (for papers).",
)
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True, help="Output folder.")
@click.option("--force", is_flag=True, help="Replace --out even if it is a non-empty folder skysep did not write.")
@_fail_cleanly
def benchmark(suite, size, out, force):
    """The benchmark card: every scenario family x every baseline and shipped policy on fixed seeds,
    judged after the fly-out; card.csv, one table per family (95 % intervals, compute per decision),
    card.png, index.html."""
    from skysep.files import check_output
    from skysep.jobs.benchmark import run_benchmark
    from skysep.progress import Progress

    check_output(out)
    with Progress("skysep benchmark") as bar:
        r = run_benchmark(
            out,
            suite,
            size,
            force,
            progress=lambda k, n, what: bar.update(completed=k, total=n, description=what),
        )
    from skysep.report.terminal import print_summary

    print_summary([(str(fam), t) for fam, t in r["card"].groupby("family", sort=False)])
    click.echo(f"wrote {out}/index.html (and card.csv, one family-*.csv per family, card.png)")


@main.command(short_help="The replay page of one episode of an evaluation.")
@click.argument("run", type=click.Path(file_okay=False, path_type=Path))
@click.option(
    "--episode",
    required=True,
    help="The scenario id as in episodes.csv (uav-008), or K: the K-th scenario of the set, from 1 (as the ids).",
)
@click.option("--policy", default=None, help="Which of the run's policies (default: its first).")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=None, help="Page to write.")
@click.option(
    "--gif",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Also write the episode as an animated GIF (for slides).",
)
@_fail_cleanly
def replay(run, episode, policy, out, gif):
    """Write the replay page of one episode of a skysep evaluate folder (re-simulated exactly): a
    radar view with basemap, data blocks, R/2 circles and a separation timeline."""
    from skysep.files import check_output
    from skysep.jobs.evaluate import replay_from_run

    if gif is not None:
        check_output(gif, "--gif")
        if gif.suffix.lower() != ".gif":
            raise InputError(f"--gif {gif}: expected a .gif file name")
    page = replay_from_run(run, episode, policy, out, gif)
    click.echo(f"wrote {page}" + (f" and {gif}" if gif is not None else ""))


@main.group(short_help="skysep inside BlueSky: its plugin, and sets flown in BlueSky.")
def bluesky():
    """skysep inside the BlueSky simulator (1.1.1): its plugin, and scenario sets flown in BlueSky."""


@bluesky.command("install", short_help="Put the skysep plugin into BlueSky's plugins folder.")
@click.option(
    "--workdir",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="BlueSky's working folder (the one holding its plugins/ and settings.cfg).  [default: ~/bluesky]",
)
@_fail_cleanly
def bluesky_install(workdir):
    """Put skysep's plugin file into BlueSky's plugins folder. In BlueSky (whose Python must have
    skysep installed): PLUGIN LOAD SKYSEP, then CDMETHOD SKYSEP and RESO SKYSEP."""
    from skysep.interop.bluesky import install_plugin

    path = install_plugin(workdir)
    click.echo(f"wrote {path}")
    click.echo("in BlueSky: PLUGIN LOAD SKYSEP; CDMETHOD SKYSEP; RESO SKYSEP; SKYSEPRESO dgn-uav-sides")
    click.echo("(or add 'skysep' to enabled_plugins in settings.cfg to load it at every start)")


@bluesky.command("evaluate", short_help="Fly a scenario set in BlueSky and in skysep, side by side.")
@click.argument("methods", nargs=-1, required=True)
@click.option(
    "--scenarios", type=click.Path(exists=True, path_type=Path), required=True, help="A skysep scenario folder or file."
)
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True, help="Output folder.")
@click.option(
    "--bluesky-python",
    default=None,
    help="The Python of BlueSky's environment (bluesky-simulator 1.1.1, numpy < 2.4, skysep).  [default: $SKYSEP_BLUESKY_PYTHON]",
)
@click.option("--dt", type=FINITE, default=None, help="BlueSky's simulation step [s].  [default: BlueSky's, 0.05]")
@click.option(
    "--lookahead-s",
    type=FINITE,
    default=None,
    help="BlueSky's DTLOOK in the flights (when its detection engages the resolver).  [default: the scenario's]",
)
@click.option("--seed", type=SEED, default=0, show_default=True, help="Seed of the random baseline and intervals.")
@click.option("--force", is_flag=True, help="Replace --out even if it is a non-empty folder skysep did not write.")
@_fail_cleanly
def bluesky_evaluate(methods, scenarios, out, bluesky_python, dt, lookahead_s, seed, force):
    """Fly a scenario set in BlueSky and in skysep with each method (a skysep resolver: mvp, vo,
    dgn-uav-sides, maddpg-enroute, a policy.pt ...; or BlueSky's own bluesky-mvp, bluesky-off) and
    write episodes.csv and summary.csv side by side."""
    from rich.console import Console
    from rich.table import Table

    from skysep.files import check_output
    from skysep.jobs.bluesky import run_bluesky_evaluate

    check_output(out)
    for name, v in (("--dt", dt), ("--lookahead-s", lookahead_s)):
        if v is not None and not v > 0:
            raise InputError(f"{name} must be > 0, got {v:g}")
    summ = run_bluesky_evaluate(
        scenarios, list(methods), out, bluesky_python, seed, dt, force, progress=click.echo, lookahead_s=lookahead_s
    )
    t = Table()
    for label in ("method", "sim", "episodes", "solved %", "LoS/ep [95 %]", "NMAC/ep", "closest NM"):
        t.add_column(label, justify="right", no_wrap=label == "method", overflow="fold")
    for _, r in summ.iterrows():
        t.add_row(
            str(r["method"]),
            str(r["sim"]),
            f"{int(r['episodes'])}",
            f"{r['solved_pct']:.1f}",
            f"{r['los_per_episode']:.2f} [{r['los_per_episode_ci95_lo']:.2f}-{r['los_per_episode_ci95_hi']:.2f}]",
            f"{r['nmac_per_episode']:.2f}",
            f"{r['min_dist_nm_mean']:.3f}",
        )
    Console().print(t)
    click.echo(f"wrote {out}/episodes.csv, summary.csv")


@main.group(invoke_without_command=True, short_help="The whole system on a fresh machine, with a report.")
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("skysep-demo"),
    show_default=True,
    help="Folder for the demo's files (replaced as one unit).",
)
@click.option("--seed", type=SEED, default=2026, show_default=True, help="Seed of the fresh test sets.")
@click.option("--force", is_flag=True, help="Replace --out even if it is a non-empty folder skysep did not write.")
@click.pass_context
@_fail_cleanly
def demo(ctx, out, seed, force):
    """The whole system on a fresh machine: complexity of a synthetic sector hour, fresh en-route and
    UAV test sets, the shipped MADDPG and DGN policies against MVP and no action, detection on 5,000
    aircraft; a summary table here and an HTML report with replays in --out. "skysep demo detect"
    runs the detection section alone."""
    if ctx.invoked_subcommand is not None:
        return
    from skysep.files import check_output
    from skysep.jobs.demo import FullDemoConfig, run_full_demo

    check_output(out)
    run_full_demo(FullDemoConfig(out=out, seed=seed), force=force)


@demo.command("detect", short_help="Detection end to end on dense synthetic traffic.")
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("skysep-demo-detect"),
    show_default=True,
    help="Folder for the demo's files.",
)
@click.option("--aircraft", "n", type=int, default=5000, show_default=True, help="Aircraft in the dense box.")
@click.option("--fly-s", type=FINITE, default=120.0, show_default=True, help="Seconds of flight to check predictions.")
@click.option("--seed", type=SEED, default=0, show_default=True)
@click.option("--force", is_flag=True, help="Replace --out even if it is a non-empty folder skysep did not write.")
@_fail_cleanly
def demo_detect(out, n, fly_s, seed, force):
    """Detection end to end: synthetic dense traffic, detection on both paths, and the predictions
    checked by flying the traffic."""
    from skysep.jobs.demo import DemoConfig, run_demo

    if n < 2:
        raise InputError(f"--aircraft must be >= 2, got {n}")
    if not fly_s > 0:
        raise InputError(f"--fly-s must be > 0, got {fly_s:g}")
    run_demo(DemoConfig(out=out, n_aircraft=n, fly_s=fly_s, seed=seed), force=force)


@main.command(short_help="Train MADDPG (en-route pairs) or DGN (multi-UAV conflicts).")
@click.argument("algo", type=click.Choice(["maddpg", "dgn"]))
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True, help="Run folder.")
@click.option(
    "--steps",
    type=click.IntRange(1, 10**9),
    default=None,
    help="Env-steps (scenario decisions) to train.  [default: maddpg 400000, dgn 100000]",
)
@click.option("--agents", type=click.IntRange(2, 64), default=None, help="dgn only: UAVs per scenario.  [default: 3]")
@click.option("--seed", type=SEED, default=None, help="Seed of the networks, exploration and episodes.  [default: 0]")
@click.option(
    "--num-envs", type=click.IntRange(1, 4096), default=None, help="Scenarios stepped at once.  [default: 32]"
)
@click.option(
    "--obs",
    type=click.Choice(["report", "rich", "graph"]),
    default=None,
    help="Observation variant (graph: dgn only, what a UAV senses).  [default: rich]",
)
@click.option(
    "--pool-size",
    type=click.IntRange(10, 10**6),
    default=None,
    help="Scenarios generated (80/20 split).  [default: 2000]",
)
@click.option(
    "--log-every", type=click.IntRange(1, 10**9), default=None, help="Env-steps per metrics row.  [default: 4000]"
)
@click.option(
    "--eval-every", type=click.IntRange(1, 10**9), default=None, help="Env-steps between evaluations.  [default: 20000]"
)
@click.option(
    "--checkpoint-every",
    type=click.IntRange(1, 10**9),
    default=None,
    help="Env-steps between checkpoints.  [default: 20000]",
)
@click.option(
    "--checkpoint-every-s",
    type=FINITE,
    default=120.0,
    show_default=True,
    help="Also checkpoint at the first metrics row after this many seconds without one (0: by env-steps only).",
)
@click.option("--threads", type=click.IntRange(1, 256), default=None, help="torch threads.  [default: 1]")
@click.option(
    "--rollout-workers",
    type=click.IntRange(0, 1024),
    default=None,
    help="Rollout workers (actors) stepping num-envs / R scenarios each; 0: the env steps in the learner's loop.  [default: 0]",
)
@click.option(
    "--rollout-steps",
    type=click.IntRange(1, 10**6),
    default=None,
    help="Batched steps per worker round.  [default: 25]",
)
@click.option(
    "--cpa-side",
    type=click.Choice(CPA_SIDES),
    default=None,
    help="dgn: train on Algorithm 2 intruders on CRECONF's side (the report's) or either side.  [default: fixed]",
)
@click.option(
    "--agent-option",
    "agent_options",
    multiple=True,
    metavar="KEY=VALUE",
    help="A learner option (a field of MaddpgConfig / DgnConfig, e.g. lr=3e-5); repeatable.",
)
@click.option(
    "--engine",
    type=click.Choice(["local", "process", "ray"]),
    default="local",
    show_default=True,
    help="Where the rollout workers live (the same run on every engine).",
)
@click.option(
    "--workers", type=click.IntRange(1, 4096), default=None, help="CPUs for a local Ray (default: the workers)."
)
@click.option("--resume", is_flag=True, help="Continue the run in --out from its last checkpoint (its saved options).")
@click.option(
    "--init-from",
    type=click.Path(path_type=Path),
    default=None,
    help="Start from another run's policy (curriculum: DGN on 3 agents, then 4).",
)
@click.option("--no-progress", is_flag=True, help="No progress bar.")
@click.option("--force", is_flag=True, help="Start in a non-empty --out that holds no run (its content is replaced).")
@click.option(
    "--scenarios",
    "scenario_sets",
    multiple=True,
    type=click.Path(exists=True, path_type=Path),
    help="A generate folder mixed into the pool (its train split trains, its test split is held out); repeatable.",
)
@click.option(
    "--config",
    "config_file",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="A TOML file of the run's options (every option; [env], [agent], [run], [logging] tables; "
    "docs/training.md). Options given here override it. The run folder keeps the resolved run.toml.",
)
@click.option(
    "--log",
    "log_backends",
    multiple=True,
    type=click.Choice(["tensorboard", "wandb", "mlflow"]),
    help="Also send every metrics row to TensorBoard, Weights & Biases or MLflow; repeatable.",
)
@click.option("--log-project", default=None, help="W&B project / MLflow experiment.  [default: skysep]")
@_fail_cleanly
def train(
    algo,
    out,
    steps,
    agents,
    seed,
    num_envs,
    obs,
    pool_size,
    log_every,
    eval_every,
    checkpoint_every,
    checkpoint_every_s,
    threads,
    rollout_workers,
    rollout_steps,
    cpa_side,
    agent_options,
    engine,
    workers,
    resume,
    init_from,
    no_progress,
    force,
    scenario_sets,
    config_file,
    log_backends,
    log_project,
):
    """Train MADDPG on en-route pairs or DGN on multi-UAV compound conflicts; writes config.json,
    run.toml, metrics.csv, checkpoint.pt, policy.pt and summary.json to --out."""
    import dataclasses
    import json

    from click.core import ParameterSource

    from skysep.jobs.runfile import read_run_toml
    from skysep.jobs.tracking import LoggingConfig
    from skysep.jobs.train import Interrupted
    from skysep.jobs.train import train as run_train
    from skysep.training import TrainConfig

    ctx = click.get_current_context()
    on_line = {n for n in ctx.params if ctx.get_parameter_source(n) == ParameterSource.COMMANDLINE}
    file = read_run_toml(config_file) if config_file is not None else {"train": {}, "run": {}, "logging": {}}
    if file["train"].get("algo", algo) != algo:
        raise InputError(f"{config_file}: algo = {file['train']['algo']!r}, but the command trains {algo!r}")
    run_opts = file["run"]
    engine = engine if "engine" in on_line else run_opts.get("engine", engine)
    workers = workers if workers is not None else run_opts.get("workers")
    if "checkpoint_every_s" not in on_line and "checkpoint_every_s" in run_opts:
        checkpoint_every_s = run_opts["checkpoint_every_s"]
    if init_from is None and run_opts.get("init_from"):
        init_from = Path(run_opts["init_from"])
    if engine not in ("local", "process", "ray"):
        raise InputError(f"{config_file} [run]: engine must be local, process or ray, got {engine!r}")
    if not isinstance(checkpoint_every_s, (int, float)) or isinstance(checkpoint_every_s, bool):
        raise InputError(f"{config_file} [run]: checkpoint_every_s must be a number, got {checkpoint_every_s!r}")
    log_cfg = {**file["logging"]}
    if log_backends:
        log_cfg["backends"] = tuple(dict.fromkeys(log_backends))
    if log_project is not None:
        log_cfg["project"] = log_project
    try:
        logging = LoggingConfig(**log_cfg)
    except (TypeError, InputError) as exc:
        raise InputError(f"{config_file or 'train'} [logging]: {exc}") from None

    if algo == "maddpg" and agents is not None:
        raise InputError("--agents is a dgn option (UAVs per scenario); maddpg trains on en-route pairs (2 agents)")
    if checkpoint_every_s < 0:
        raise InputError(f"--checkpoint-every-s must be >= 0, got {checkpoint_every_s:g}")

    given = {**file["train"]}
    given.pop("algo", None)
    given |= {
        k: v
        for k, v in dict(
            steps=steps,
            agents=agents,
            seed=seed,
            num_envs=num_envs,
            obs=obs,
            pool_size=pool_size,
            log_every=log_every,
            eval_every=eval_every,
            checkpoint_every=checkpoint_every,
            threads=threads,
            rollout_workers=rollout_workers,
            rollout_steps=rollout_steps,
            cpa_side=cpa_side,
        ).items()
        if v is not None
    }
    if agent_options:
        given["agent_overrides"] = {**given.get("agent_overrides", {}), **_key_values(agent_options, "--agent-option")}
    if scenario_sets:
        given["scenarios"] = [str(p.resolve()) for p in scenario_sets]
    if resume:
        where = f"{out}/config.json"
        try:
            saved = json.loads((out / "config.json").read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise InputError(f"{where}: cannot resume ({type(exc).__name__}: {exc})") from None
        saved = saved.get("train") if isinstance(saved, dict) else None
        if not isinstance(saved, dict):
            raise InputError(f"{where}: cannot resume: not a skysep train run's config (no 'train' object)")
        if saved.get("algo") != algo:
            raise InputError(f"{out}: holds a {saved.get('algo')!r} run, not {algo!r}")
        clash = {k: v for k, v in given.items() if saved.get(k) != v}
        if clash:
            raise InputError(
                f"--resume continues with the run's own options; {sorted(clash)} differ from {out}/config.json"
            )
        known = {f.name for f in dataclasses.fields(TrainConfig)}
        unknown = sorted(set(saved) - known)
        if unknown:
            raise InputError(f"{where}: cannot resume: unknown option(s) {unknown} (written by another skysep?)")
        try:
            cfg = TrainConfig(**saved)
        except (TypeError, ValueError) as exc:
            raise InputError(f"{where}: cannot resume: {exc}") from None
    else:
        try:
            cfg = TrainConfig(algo=algo, **given)
        except (TypeError, InputError) as exc:  # a wrong value in the file: TrainConfig names the field
            if config_file is None and isinstance(exc, InputError):
                raise
            raise InputError(f"{config_file or 'train'}: {exc}") from None
    from skysep.files import check_output

    check_output(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: exists and is not a folder")
    try:
        summary = run_train(
            cfg,
            out,
            resume=resume,
            init_from=init_from,
            progress=not no_progress,
            engine=engine,
            workers=workers,
            force=force,
            checkpoint_every_s=checkpoint_every_s or None,
            logging=logging,
        )
    except Interrupted as stop:
        click.echo(f"\n{stop.message()}", err=True)
        sys.exit(130)
    ev = summary["final_eval"]
    resumed = summary["env_steps_this_session"] != summary["env_steps"]
    this = f"{summary['env_steps_this_session']:,} of them in this session, " if resumed else ""
    click.echo(
        f"trained {algo} for {summary['env_steps']:,} env-steps ({summary['episodes']:,} episodes, "
        f"{summary['updates']:,} updates; {this}{summary['wall_s_this_session']:.0f} s); held-out: "
        f"LoS/episode {ev.get('eval_los', float('nan')):.3f}, NMAC/episode {ev.get('eval_nmac', float('nan')):.3f}, "
        f"solved {100 * ev.get('eval_solved', float('nan')):.1f} %"
    )
    click.echo(f"wrote {out}/policy.pt (and metrics.csv, checkpoint.pt, config.json, run.toml, summary.json)")


@main.command(short_help="A DGN for any number of UAVs, learned from the search (DAgger).")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True, help="Run folder.")
@click.option("--seed", type=SEED, default=0, show_default=True, help="Seed of the network, scenarios and batches.")
@click.option("--iterations", type=click.IntRange(1, 1000), default=5, show_default=True, help="DAgger iterations.")
@click.option(
    "--states",
    type=click.IntRange(1, 10**7),
    default=8000,
    show_default=True,
    help="Scenario-decisions the teacher labels per iteration (over all groups).",
)
@click.option(
    "--group",
    "groups",
    multiple=True,
    help="A training group AGENTS:SIDE[:CLUSTERS], e.g. 4:random or 3:random:4 (repeat).  "
    "[default: 2-12 UAVs either side, 3 and 4 one side, dense 4 x 3]",
)
@click.option("--epochs", type=click.IntRange(1, 10**4), default=6, show_default=True, help="Passes per iteration.")
@click.option(
    "--final-epochs", type=click.IntRange(1, 10**4), default=12, show_default=True, help="Passes after the last one."
)
@click.option("--resume", is_flag=True, help="Continue the run in --out from its last completed iteration.")
@click.option("--force", is_flag=True, help="Start in a non-empty --out that holds no run (its content is replaced).")
@_fail_cleanly
def distil(out, seed, iterations, states, groups, epochs, final_epochs, resume, force):
    """DAgger: a DGN network (one for any number of UAVs, seeing only what a UAV senses) imitates
    the search planner on the states its own policy visits. Writes policy.pt (a dgn policy for
    evaluate, benchmark and train --init-from), metrics.csv (per iteration: agreement with the
    teacher and LoS per episode on fresh scenarios), checkpoint.pt, config.json, summary.json."""
    from skysep.files import check_output
    from skysep.imitation import DISTIL_GROUPS, DistilConfig
    from skysep.jobs.distil import distil as run_distil
    from skysep.jobs.train import Interrupted

    check_output(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: exists and is not a folder")
    parsed = []
    for g in groups:
        parts = g.split(":")
        try:
            if len(parts) not in (2, 3):
                raise ValueError
            parsed.append((int(parts[0]), parts[1], int(parts[2]) if len(parts) == 3 else 1))
        except ValueError:
            raise InputError(f"--group {g!r}: expected AGENTS:SIDE[:CLUSTERS], e.g. 4:random or 3:random:4") from None
    cfg = DistilConfig(
        seed=seed,
        iterations=iterations,
        states=states,
        groups=tuple(parsed) or DISTIL_GROUPS,
        epochs=epochs,
        final_epochs=final_epochs,
    )

    def note(i, n, row):
        agree = "" if row["agreement"] != row["agreement"] else f", agreement {100 * row['agreement']:.1f} %"
        click.echo(
            f"iteration {i}/{n}: {row['states']:,.0f} states labelled{agree}, {row['rollout']} LoS/episode "
            f"{row['rollout_los']:.3f}, data {row['data_states']:,} states, fit agreement "
            f"{100 * row['fit_agreement']:.1f} % ({row['collect_s'] + row['fit_s']:.0f} s)"
        )

    try:
        summary = run_distil(cfg, out, resume=resume, force=force, progress=note)
    except Interrupted as stop:
        click.echo(f"\n{stop.message()}", err=True)
        sys.exit(130)
    click.echo(f"distilled {summary['states']:,} states in {summary['wall_s']:.0f} s")
    click.echo(f"wrote {out}/policy.pt (and metrics.csv, checkpoint.pt, config.json, summary.json)")


if __name__ == "__main__":  # pragma: no cover
    main()
