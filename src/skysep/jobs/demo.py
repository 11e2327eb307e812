"""``skysep demo``: the engine end to end on a fresh machine, with every number checked.

1. Make dense synthetic en-route traffic (``--aircraft`` in a 230 NM x 230 NM box, FL250-FL400)
   and write it as a snapshot table; read it back through ``skysep detect``'s own reader.
2. Detect conflicts on the pruned and the brute-force path: same pairs, same numbers, timings.
3. Fly the traffic straight for ``--fly-s`` seconds with the kinematics (1 s steps), detecting
   every step, and compare each predicted start of loss of separation with the one flown.

Writes snapshot.csv, conflicts.csv, flight_check.csv, summary.json and config.json.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from skysep.conflicts.detection import MAX_PAIR_WORK, detect, warm_up
from skysep.conflicts.minima import SeparationMinima
from skysep.conflicts.table import conflicts_frame
from skysep.errors import InputError
from skysep.files import write_table, write_text
from skysep.scenarios.synthetic import random_box
from skysep.traffic.kinematics import step
from skysep.traffic.tables import read_snapshot, snapshot_frame


@dataclass(frozen=True)
class DemoConfig:
    """Resolved configuration of one demo run (written to config.json)."""

    out: Path = Path("skysep-demo")
    """Output folder."""
    n_aircraft: int = 5000
    """Aircraft in the box."""
    box_nm: float = 230.0
    """Side of the square box [NM]."""
    fl_min: float = 250.0
    """Lowest flight level of the traffic."""
    fl_max: float = 400.0
    """Highest flight level of the traffic."""
    fly_s: float = 120.0
    """Seconds of straight flight used to check the predictions."""
    dt_s: float = 1.0
    """Time step of the flight check [s]."""
    seed: int = 0
    """Seed of the synthetic traffic."""


def _best_ms(fn, repeats: int = 3) -> tuple[float, object]:
    best, result = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, (time.perf_counter() - t0) * 1e3)
    return best, result


def run_demo(cfg: DemoConfig, force: bool = False) -> dict:
    """Run the demo, print a summary, write its files (the folder replaced as one unit); returns the summary dict."""
    from skysep.files import atomic_dir

    n = int(cfg.n_aircraft)
    if n * (n - 1) // 2 > MAX_PAIR_WORK:  # before the box, its CSV and the straight flight are made
        most = (1 + math.isqrt(1 + 8 * MAX_PAIR_WORK)) // 2
        raise InputError(
            f"--aircraft {n:,}: the demo checks the pruned path against the brute one, whose "
            f"{n * (n - 1) // 2:,} pairs exceed detection's limit of {MAX_PAIR_WORK:,} per call "
            f"(at most {most:,} aircraft); for larger traffic run `skysep detect` on a snapshot"
        )
    with atomic_dir(cfg.out, "demo detect", force) as out:
        return _run_demo(cfg, out)


def _run_demo(cfg: DemoConfig, out: Path) -> dict:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    minima = SeparationMinima.enroute()
    console.rule("[bold]skysep demo: exact, fast state-based conflict detection")

    made = random_box(cfg.n_aircraft, cfg.box_nm, fl_min=cfg.fl_min, fl_max=cfg.fl_max, seed=cfg.seed)
    snap_path = write_table(snapshot_frame(made), out / "snapshot.csv")
    state = read_snapshot(snap_path).state
    console.print(
        f"1. {state.n} aircraft in a {cfg.box_nm:g} NM box, FL{cfg.fl_min:g}-FL{cfg.fl_max:g} -> {Path(cfg.out) / 'snapshot.csv'}"
    )

    warm_up()
    pruned_ms, pruned = _best_ms(lambda: detect(state, minima, method="pruned"))
    brute_ms, brute = _best_ms(lambda: detect(state, minima, method="brute"), repeats=1)
    identical = pruned == brute
    df = conflicts_frame(pruned, state)
    write_table(df, out / "conflicts.csv")
    console.print(
        f"2. {len(pruned)} conflicts ({pruned.n_los} in LoS, {int(pruned.nmac.sum())} NMAC) "
        f"-> {Path(cfg.out) / 'conflicts.csv'}; pruned and brute paths identical: "
        f"{'[green]yes' if identical else '[red]NO'}"
    )

    # 3. fly straight and record when each pair is first seen in loss of separation
    n = state.n
    steps = int(round(cfg.fly_s / cfg.dt_s))
    seen = np.zeros(0, np.int64)
    first_t = np.zeros(0)
    s = state
    t0 = time.perf_counter()
    for k in range(1, steps + 1):
        s = step(s, None, cfg.dt_s)
        c = detect(s, minima)
        keys = c.i[c.los] * n + c.j[c.los]
        new = keys[~np.isin(keys, seen)]
        seen = np.concatenate([seen, new])
        first_t = np.concatenate([first_t, np.full(new.size, k * cfg.dt_s)])
    fly_ms = (time.perf_counter() - t0) * 1e3 / steps
    pred = (~pruned.los) & (pruned.t_in > 0) & (pruned.t_in <= steps * cfg.dt_s - cfg.dt_s)
    pkeys = pruned.i[pred] * n + pruned.j[pred]
    at0 = pruned.i[pruned.los] * n + pruned.j[pruned.los]
    order = np.argsort(seen)
    pos = np.searchsorted(seen[order], pkeys)
    pos = np.minimum(pos, max(seen.size - 1, 0))
    found = seen.size > 0
    hit = (seen[order][pos] == pkeys) if found else np.zeros(pkeys.size, bool)
    flown = np.where(hit, first_t[order][pos] if found else np.nan, np.nan)
    all_pred = pruned.i * n + pruned.j
    unpredicted = int((~np.isin(seen, all_pred) & ~np.isin(seen, at0)).sum())
    check = pd.DataFrame(
        {
            "flight_id_1": state.id[pruned.i[pred]],
            "flight_id_2": state.id[pruned.j[pred]],
            "predicted_t_in_s": pruned.t_in[pred],
            "flown_first_los_s": flown,
        }
    )
    n_pred = int(pred.sum())
    n_hit = int(hit.sum())
    # Sampled every dt, a LoS predicted over [t_in, t_out] is first seen at ceil(t_in/dt)*dt, unless
    # it ends before that sample (a short grazing LoS between two steps, not counted).
    expected = np.ceil(pruned.t_in[pred] / cfg.dt_s - 1e-9) * cfg.dt_s
    sampled = expected <= pruned.t_out[pred]
    step_err = np.round((flown - expected) / cfg.dt_s)
    exact = int((sampled & (step_err == 0)).sum())
    near = int((sampled & (np.abs(step_err) <= 1)).sum())
    worst_s = float(np.nanmax(np.abs(flown - pruned.t_in[pred]))) if n_hit else float("nan")
    check["expected_first_sample_s"] = expected
    write_table(check, out / "flight_check.csv")
    console.print(
        f"3. flew {cfg.fly_s:g} s in {cfg.dt_s:g} s steps ({fly_ms:.1f} ms per step with detection): "
        f"of {int(sampled.sum())} predicted losses of separation seen at a sample, {exact} were first "
        f"flown at the predicted step and {near} within one step (worst {worst_s:.2f} s: aircraft fly "
        f"great circles, the prediction is a straight line on the pair's equirectangular plane); "
        f"{n_pred - int(sampled.sum())} fell between samples; {unpredicted} LoS unpredicted"
    )

    table = Table(title="detection time per call (this machine)", header_style="bold")
    for col in ("aircraft", "pairs", "pruned [ms]", "brute [ms]", "brute / pruned", "BlueSky numpy (measured)"):
        table.add_column(col, justify="right")
    table.add_row(
        f"{n}",
        f"{n * (n - 1) // 2:,}",
        f"{pruned_ms:.1f}",
        f"{brute_ms:.0f}",
        f"{brute_ms / pruned_ms:.0f}x",
        "9.4-14 s at 5,000" if n == 5000 else "-",
    )
    console.print(table)

    summary = {
        "n_aircraft": n,
        "n_conflicts": len(pruned),
        "n_los": pruned.n_los,
        "n_nmac": int(pruned.nmac.sum()),
        "pruned_ms": pruned_ms,
        "brute_ms": brute_ms,
        "paths_identical": bool(identical),
        "fly_step_ms": fly_ms,
        "predicted_los": n_pred,
        "predicted_los_sampled": int(sampled.sum()),
        "predicted_los_flown": n_hit,
        "flown_at_predicted_step": exact,
        "flown_within_one_step": near,
        "worst_timing_error_s": worst_s,
        "unpredicted_los": unpredicted,
    }
    write_text(json.dumps(summary, indent=2) + "\n", out / "summary.json")
    write_text(
        json.dumps({k: str(v) if isinstance(v, Path) else v for k, v in asdict(cfg).items()}, indent=2) + "\n",
        out / "config.json",
    )
    console.print(f"wrote {cfg.out}/: snapshot.csv, conflicts.csv, flight_check.csv, summary.json, config.json")
    return summary


# -- the whole system ------------------------------------------------------------------------------
@dataclass(frozen=True)
class FullDemoConfig:
    """``skysep demo``: every layer on a fresh machine (written to config.json)."""

    out: Path = Path("skysep-demo")
    """Output folder (replaced as one unit)."""
    seed: int = 2026
    """Seed of the fresh test sets (the shipped policies were trained on seed 0's scenarios)."""
    enroute: int = 200
    """Fresh en-route pairs (Algorithm 1)."""
    uav: int = 300
    """Fresh UAV compound conflicts (Algorithm 2) with 3 and with 4 agents."""
    detect_aircraft: int = 5000
    """Aircraft of the detection section."""


PLAN = (
    ("enroute", "en-route pairs", "enroute", 2, "fixed", ("none", "mvp", "maddpg-enroute", "maddpg-enroute+shield")),
    ("uav3", "UAV, 3 agents", "uav", 3, "fixed", ("none", "mvp", "turn-right", "dgn-uav", "dgn-uav-sides")),
    ("uav4", "UAV, 4 agents", "uav", 4, "fixed", ("none", "mvp", "turn-right", "dgn-uav", "dgn-uav-sides")),
    (
        "uav4-sides",
        "UAV, 4 agents, intruders on either side",
        "uav",
        4,
        "random",
        ("none", "mvp", "turn-right", "dgn-uav", "dgn-uav-sides"),
    ),
)
"""The demo's test sets: (folder, label, kind, agents, cpa_side, policies)."""


def run_full_demo(cfg: FullDemoConfig, force: bool = False) -> dict:
    """Complexity of a synthetic sector hour, fresh en-route and UAV test sets, the shipped MADDPG
    and DGN policies against MVP and no action, detection on 5,000 aircraft; a summary table on the
    terminal and ``index.html`` in ``cfg.out`` linking the reports and replays."""
    import contextlib
    import io

    from rich.console import Console

    from skysep.files import atomic_dir
    from skysep.jobs.complexity import ComplexityConfig, run_complexity
    from skysep.jobs.evaluate import evaluate
    from skysep.jobs.generate import generate_set
    from skysep.progress import Progress
    from skysep.report.landing import write_landing
    from skysep.report.terminal import print_summary

    console = Console()
    console.rule("[bold]skysep demo: complexity, conflict scenarios, learned resolution, detection")
    t_start = time.perf_counter()
    sections = []
    results = {}
    with atomic_dir(cfg.out, "demo", force) as tmp, Progress("skysep demo", total=len(PLAN) + 3) as bar:
        bar.update(description="1/5 airspace complexity of a synthetic sector hour")
        comp = run_complexity(ComplexityConfig(source="synthetic", out=str(tmp / "complexity"), seed=cfg.seed))
        bar.update(advance=1, description="2/5 fresh test sets (Algorithms 1 and 2)")
        sets = {}
        for name, _label, kind, agents, side, _policies in PLAN:
            count = cfg.enroute if kind == "enroute" else cfg.uav
            sets[name] = generate_set(kind, tmp / "scenarios" / name, count, agents, cfg.seed, cpa_side=side)
        bar.update(advance=1)
        for name, label, _kind, _agents, _side, policies in PLAN:
            bar.update(description=f"3/5 evaluating on {label}")
            results[name] = evaluate(
                list(policies), tmp / "scenarios" / name, tmp / name, seed=cfg.seed, source=f"../scenarios/{name}"
            )
            sections.append((name, label, results[name]))
            bar.update(advance=1)
        bar.update(description=f"4/5 detection on {cfg.detect_aircraft:,} aircraft")
        with contextlib.redirect_stdout(io.StringIO()):
            det = run_demo(DemoConfig(out=tmp / "detect", n_aircraft=cfg.detect_aircraft, seed=cfg.seed))
        bar.update(advance=1, description="5/5 the report")
        wall = time.perf_counter() - t_start
        write_landing(tmp, sections, sets, comp, det, wall, *shipped_card())
        write_text(
            json.dumps({k: str(v) if isinstance(v, Path) else v for k, v in asdict(cfg).items()}, indent=2) + "\n",
            tmp / "config.json",
        )
    print_summary(
        [(label, r["summary"]) for _name, label, r in sections],
        title=f"skysep demo: fresh test sets (seed {cfg.seed}), every policy on the same scenarios, judged after the fly-out",
        console=console,
    )
    console.print(
        f"complexity: {comp['n_flights']:,} flights, {comp['n_steps']:,} steps, {comp['n_edges']:,} edges in "
        f"{comp['compute_s']:.2f} s;  detection: {det['n_aircraft']:,} aircraft, {det['n_conflicts']:,} conflicts, "
        f"{det['pruned_ms']:.1f} ms (pruned) vs {det['brute_ms']:,.0f} ms (brute), identical: {det['paths_identical']}"
    )
    console.print(
        f"[bold]wrote {cfg.out}/index.html[/] (reports, replays, tables) in {time.perf_counter() - t_start:.0f} s"
    )
    return {
        "wall_s": time.perf_counter() - t_start,
        "sections": {n: r["summary"] for n, _, r in sections},
        "complexity": comp,
        "detect": det,
    }


def shipped_card() -> tuple[pd.DataFrame | None, dict | None]:
    """The benchmark card shipped with the policies (``policies/card.csv`` and ``card.json``: how it
    was measured), or (None, None) when this install has none."""
    from importlib import resources

    root = resources.files("skysep.policies")
    if not root.joinpath("card.csv").is_file():
        return None, None
    with root.joinpath("card.csv").open("r", encoding="utf-8") as f:
        card = pd.read_csv(f)
    return card, json.loads(root.joinpath("card.json").read_text(encoding="utf-8"))
