"""``skysep distil``: a DAgger run folder (:mod:`skysep.imitation` has the loop) -- started,
resumed after a kill from its last completed iteration, the same numbers either way.

The folder: ``config.json`` (the resolved configuration), ``metrics.csv`` (a row per iteration:
states labelled, the student's agreement with the teacher on the new states before fitting, the
rollout policy's LoS per episode on the iteration's fresh scenarios, the fit's loss and agreement,
seconds), ``checkpoint.pt`` (after every iteration, atomically: the network, its optimiser, the
data set and the metrics; read back weights-only), ``policy.pt`` (a DGN policy: ``skysep
evaluate``, ``skysep benchmark``, ``skysep train dgn --init-from``) and ``summary.json``.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from skysep.agents import checkpoint
from skysep.errors import InputError
from skysep.files import write_table, write_text
from skysep.imitation import DistilConfig, Distiller
from skysep.jobs.train import Interrupted, check_new_run_folder
from skysep.training import jsonable


def distil(cfg: DistilConfig, out: str | Path, resume: bool = False, force: bool = False, progress=None) -> dict:
    """Run (or resume) a DAgger run in ``out``; returns the summary. ``progress(iteration, total,
    row)`` after each iteration."""
    out = Path(out)
    check_new_run_folder(out, resume, force)
    ck_path = out / "checkpoint.pt"
    if resume and not ck_path.exists():
        raise InputError(f"{out}: nothing to resume (no checkpoint.pt)")
    saved_cfg = {"distil": jsonable(asdict(cfg))}
    d = Distiller(cfg)
    rows: list[dict] = []
    if resume:
        if json.loads((out / "config.json").read_text(encoding="utf-8")) != saved_cfg:
            raise InputError(
                f"{out}/config.json: the run was started with another configuration; resume it with the same options"
            )
        tensors, meta = checkpoint.load(ck_path)
        d.student.load_train_tensors(tensors, str(ck_path))
        d.data = {k: [tensors[f"data.{k}"].numpy()] for k in d.data}
        torch.set_rng_state(tensors["torch_rng"])
        d.iteration, rows = meta["iteration"], meta["metrics"]
    else:
        out.mkdir(parents=True, exist_ok=True)
        write_text(json.dumps(saved_cfg, indent=1) + "\n", out / "config.json")
    t0 = time.perf_counter()
    try:
        while d.iteration < cfg.iterations:
            rows.append(jsonable(d.step()))
            write_table(pd.DataFrame(rows), out / "metrics.csv")
            data = d.arrays()
            tensors = {
                **d.student.train_tensors(),
                **{f"data.{k}": torch.from_numpy(np.ascontiguousarray(v)) for k, v in data.items()},
                "torch_rng": torch.get_rng_state(),
            }
            checkpoint.save(ck_path, tensors, jsonable({"iteration": d.iteration, "metrics": rows, **d.policy_meta()}))
            if progress is not None:
                progress(d.iteration, cfg.iterations, rows[-1])
    except KeyboardInterrupt:
        done = rows[-1]["iteration"] + 1 if rows else None  # iterations the checkpoint holds
        raise Interrupted(out, "distil", d.iteration, done, unit="iteration") from None
    summary = {
        "algo": "dgn",
        "teacher": "search",
        "iterations": cfg.iterations,
        "states": int(sum(r["states"] for r in rows)),
        "final": {k: rows[-1][k] for k in ("agreement", "rollout_los", "ce", "fit_agreement")},
        "wall_s_this_session": round(time.perf_counter() - t0, 1),
        "wall_s": round(sum(r["collect_s"] + r["fit_s"] for r in rows), 1),
    }
    checkpoint.save(
        out / "policy.pt",
        d.student.policy_tensors(),
        jsonable({**d.policy_meta(), "summary": summary, "distil_config": asdict(cfg), "metrics": rows}),
    )
    write_text(json.dumps(summary, indent=1) + "\n", out / "summary.json")
    return summary
