"""``skysep bluesky install`` and ``skysep bluesky evaluate``: skysep's resolvers in BlueSky.

``evaluate`` flies one scenario set in BlueSky (headless, in BlueSky's own Python, which needs
numpy < 2.4 and skysep installed: :mod:`skysep.interop.bluesky.fly`) and in skysep's own
simulator (the evaluation of ``skysep evaluate``) with the same resolvers, and writes one folder
(as one unit): ``scenarios.jsonl`` (the set flown), ``episodes.csv`` (one row per scenario, method
and simulator: ``sim`` = ``bluesky`` / ``skysep``), ``summary.csv`` (per method and simulator: share
solved and LoS / NMAC / LoS seconds per episode with 95 % intervals, closest approach, largest
track change) and ``config.json``. BlueSky's own methods (``bluesky-mvp``, ``bluesky-off``) fly in
BlueSky only.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from skysep.envs.registry import scenario_kind
from skysep.errors import InputError
from skysep.evaluation.baselines import resolve_policy
from skysep.evaluation.intervals import bootstrap_mean, wilson
from skysep.files import atomic_dir, write_table, write_text
from skysep.interop.bluesky.fly import BLUESKY_METHODS
from skysep.jobs.evaluate import table_chunk
from skysep.scenarios.io import load_scenario_set, write_scenarios

PYTHON_ENV = "SKYSEP_BLUESKY_PYTHON"
"""Environment variable naming BlueSky's Python (the default of ``--bluesky-python``)."""
COLUMNS = ("solved", "los", "nmac", "los_s", "min_dist_nm", "max_heading_change_deg")


def bluesky_python(python: str | os.PathLike | None) -> str:
    """The Python that runs BlueSky: ``python``, else ``$SKYSEP_BLUESKY_PYTHON``; checked to import
    BlueSky and skysep (one clear error otherwise)."""
    py = str(python or os.environ.get(PYTHON_ENV, ""))
    if not py:
        raise InputError(
            f"no BlueSky Python: pass --bluesky-python PATH or set {PYTHON_ENV} (a Python with "
            "bluesky-simulator==1.1.1, numpy<2.4 and skysep installed)"
        )
    probe = "import bluesky, skysep.interop.bluesky.fly; print(bluesky.__file__)"
    try:
        r = subprocess.run([py, "-c", probe], capture_output=True, text=True, timeout=300)
    except OSError as exc:
        raise InputError(f"--bluesky-python {py}: cannot run it ({exc})") from None
    if r.returncode != 0:
        last = (r.stderr.strip().splitlines() or ["no output"])[-1]
        raise InputError(
            f"--bluesky-python {py}: cannot import BlueSky and skysep there ({last}); install them with "
            f"{py} -m pip install 'bluesky-simulator==1.1.1' 'numpy<2.4' skysep"
        )
    return py


def _check_methods(methods: list[str], kind: str) -> None:
    for m in methods:
        if m in BLUESKY_METHODS:
            continue
        _, meta = resolve_policy(m)
        if meta is not None and meta["env"]["kind"] != kind:
            raise InputError(f"method {m!r} was trained on {meta['env']['kind']} scenarios, these are {kind}")


def fly_in_bluesky(
    python: str,
    scenarios: Path,
    method: str,
    out: Path,
    dt: float | None = None,
    workdir: Path | None = None,
    lookahead_s: float | None = None,
) -> list[dict]:
    """Rows of :mod:`skysep.interop.bluesky.fly` for ``method`` (a subprocess in BlueSky's Python;
    ``workdir``: BlueSky's working folder, shared so that its navigation cache is built once)."""
    cmd = [python, "-m", "skysep.interop.bluesky.fly", "--scenarios", str(scenarios), "--method", method]
    cmd += ["--out", str(out)] + (["--dt", str(dt)] if dt is not None else [])
    cmd += ["--workdir", str(workdir)] if workdir is not None else []
    cmd += ["--lookahead-s", str(lookahead_s)] if lookahead_s is not None else []
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        tail = "\n".join(r.stderr.strip().splitlines()[-3:])
        raise InputError(f"BlueSky ({python}) failed flying {method!r}:\n{tail}")
    return [json.loads(line) for line in out.read_text(encoding="utf-8").splitlines() if line.strip()]


def skysep_rows(kind: str, scen: list, method: str, seed: int) -> list[dict]:
    """The same numbers from skysep's own simulator (``skysep evaluate``'s episode table)."""
    t = table_chunk(kind, scen, method, seed, 0)
    rows = []
    for sid, g in t.groupby("scenario", sort=False):
        first = g.iloc[0]
        rows.append(
            {
                "scenario": sid,
                "method": method,
                "agents": int(first["agents"]),
                "solved": bool(first["solved"]),
                "los": float(first["los"]),
                "nmac": float(first["nmac"]),
                "los_s": float(first["los_s"]),
                "min_dist_nm": float(g["min_dist_nm"].min()) if "min_dist_nm" in g else math.nan,
                "max_heading_change_deg": float(g["max_heading_change_deg"].max())
                if "max_heading_change_deg" in g
                else math.nan,
            }
        )
    return rows


def summarise(episodes: pd.DataFrame, seed: int = 0) -> pd.DataFrame:
    """Per (method, sim): share solved (Wilson 95 %), LoS / NMAC / LoS seconds per episode
    (bootstrap 95 %), mean closest approach and largest track change."""
    out = []
    for (method, sim), g in episodes.groupby(["method", "sim"], sort=False):
        n = len(g)
        row = {"method": method, "sim": sim, "episodes": n}
        k = float(g["solved"].sum())
        lo, hi = wilson(k, n)
        row.update(solved_pct=100 * k / n, solved_pct_ci95_lo=100 * lo, solved_pct_ci95_hi=100 * hi)
        for col, name in (("los", "los_per_episode"), ("nmac", "nmac_per_episode"), ("los_s", "los_s_per_episode")):
            x = g[col].to_numpy(float)
            row[name] = float(x.mean())
            row[name + "_ci95_lo"], row[name + "_ci95_hi"] = bootstrap_mean(x, seed)
        d = g["min_dist_nm"].to_numpy(float)
        row["min_dist_nm_mean"] = float(np.mean(d[np.isfinite(d)])) if np.isfinite(d).any() else math.nan
        row["max_heading_change_deg_mean"] = float(g["max_heading_change_deg"].mean())
        if "wall_s" in g and g["wall_s"].notna().any():
            row["wall_s"] = float(g["wall_s"].sum())
        out.append(row)
    return pd.DataFrame(out)


def run_bluesky_evaluate(
    scenarios,
    methods: list[str],
    out: Path,
    python: str | None = None,
    seed: int = 0,
    dt: float | None = None,
    force: bool = False,
    progress=print,
    lookahead_s: float | None = None,
) -> pd.DataFrame:
    """Fly ``scenarios`` in BlueSky and in skysep with each method; write ``out``; return the summary."""
    scen, where = load_scenario_set(scenarios)
    kind = scenario_kind(scen, where)
    if not methods:
        raise InputError("no method: name at least one (e.g. mvp, vo, dgn-uav-sides, maddpg-enroute, bluesky-mvp)")
    _check_methods(methods, kind)
    py = bluesky_python(python)
    rows = []
    with (
        atomic_dir(out, "skysep bluesky evaluate", force=force) as tmp,
        tempfile.TemporaryDirectory(prefix="skysep-bluesky-") as work,
    ):
        tmp = Path(tmp)
        flown = write_scenarios(scen, tmp / "scenarios.jsonl")
        for k, m in enumerate(methods):
            t0 = time.perf_counter()
            got = fly_in_bluesky(py, flown, m, tmp / f".bluesky-{k}.jsonl", dt, Path(work), lookahead_s)
            (tmp / f".bluesky-{k}.jsonl").unlink()
            rows += [{**r, "sim": "bluesky"} for r in got]
            progress(f"{m}: {len(got)} scenarios flown in BlueSky in {time.perf_counter() - t0:.0f} s")
            if m not in BLUESKY_METHODS:
                rows += [{**r, "sim": "skysep"} for r in skysep_rows(kind, scen, m, seed)]
        cols = ["method", "sim", "scenario", "agents", *COLUMNS, "controlled_s", "flown_s", "steps", "wall_s"]
        episodes = pd.DataFrame(rows).reindex(columns=cols)
        summary = summarise(episodes, seed)
        write_table(episodes, tmp / "episodes.csv")
        write_table(summary, tmp / "summary.csv")
        cfg = {
            "command": "skysep bluesky evaluate",
            "scenarios": str(where),
            "kind": kind,
            "methods": methods,
            "bluesky_python": py,
            "dt": dt,
            "bluesky_lookahead_s": lookahead_s,
            "seed": seed,
            "skysep_python": sys.executable,
        }
        write_text(json.dumps(cfg, indent=1) + "\n", tmp / "config.json")
    return summary
