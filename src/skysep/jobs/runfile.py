"""``skysep train --config run.toml``: every option of a training run in one TOML file, and the
resolved file a run folder keeps (``run.toml``: pass it back to ``--config`` to run it again).

Layout: the :class:`~skysep.training.TrainConfig` fields at the top level (``algo``, ``steps``,
``seed``, ``agents``, ...); ``[env]`` and ``[agent]`` tables for the env's and the learner's config
fields (``--agent-option``); ``[run]`` for how the run is carried out (``engine``, ``workers``,
``checkpoint_every_s``, ``init_from``); ``[logging]`` for :class:`~skysep.jobs.tracking.LoggingConfig`.
Options given on the command line override the file's. An unknown key, a wrong table or a file
that is not TOML is one error naming the file and the key.
"""

from __future__ import annotations

import dataclasses
import difflib
import tomllib
from pathlib import Path

from skysep.errors import InputError
from skysep.files import write_text
from skysep.jobs.tracking import LoggingConfig
from skysep.training import TrainConfig

TABLES = {"env": "env_overrides", "agent": "agent_overrides"}
"""TOML table -> TrainConfig field of free-form overrides."""
RUN_KEYS = ("engine", "workers", "checkpoint_every_s", "init_from")
"""Keys of ``[run]``: the job's options that change no number of the run."""


def _unknown(where: str, keys, known) -> None:
    bad = sorted(set(keys) - set(known))
    if bad:
        hints = [difflib.get_close_matches(k, known, 1) for k in bad]
        said = ", ".join(f"{k!r}" + (f" (did you mean {h[0]!r}?)" if h else "") for k, h in zip(bad, hints))
        raise InputError(f"{where}: unknown key(s) {said}; expected {', '.join(sorted(known))}")


def read_run_toml(path: str | Path) -> dict:
    """``{"train": {...TrainConfig fields}, "run": {...}, "logging": {...}}`` from a run file."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a UTF-8 text file (a TOML run file is expected)") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML ({exc})") from None
    fields = {f.name for f in dataclasses.fields(TrainConfig)} - set(TABLES.values())
    _unknown(str(path), data, fields | set(TABLES) | {"run", "logging"})
    train = {k: v for k, v in data.items() if k in fields}
    for table, field in TABLES.items():
        if table in data:
            if not isinstance(data[table], dict):
                raise InputError(f"{path}: [{table}] must be a table of {field.replace('_', ' ')}")
            train[field] = dict(data[table])
    if "scenarios" in train:
        if not isinstance(train["scenarios"], list) or not all(isinstance(p, str) for p in train["scenarios"]):
            raise InputError(f"{path}: scenarios must be a list of folder paths")
        base = path.parent
        train["scenarios"] = [str((base / p).resolve()) for p in train["scenarios"]]
    out = {"train": train}
    for table, known in (("run", RUN_KEYS), ("logging", [f.name for f in dataclasses.fields(LoggingConfig)])):
        value = data.get(table, {})
        if not isinstance(value, dict):
            raise InputError(f"{path}: [{table}] must be a table")
        _unknown(f"{path} [{table}]", value, known)
        out[table] = dict(value)
    if "backends" in out["logging"]:
        b = out["logging"]["backends"]
        if not isinstance(b, list) or not all(isinstance(x, str) for x in b):
            raise InputError(f"{path} [logging]: backends must be a list of names")
        out["logging"]["backends"] = tuple(b)
    return out


def run_toml_text(cfg: TrainConfig, run: dict, logging: LoggingConfig) -> str:
    """The TOML of a resolved run (``None`` values left out: TOML has no null)."""
    import tomli_w

    top = {
        k: list(v) if isinstance(v, tuple) else v
        for k, v in dataclasses.asdict(cfg).items()
        if k not in TABLES.values() and v is not None
    }
    doc = {
        **top,
        **{table: getattr(cfg, field) for table, field in TABLES.items()},
        "run": {k: v for k, v in run.items() if v is not None},
        "logging": {**dataclasses.asdict(logging), "backends": list(logging.backends)},
    }
    head = "# skysep train: this run's resolved options (`skysep train ALGO --config run.toml` runs it again)\n"
    return head + tomli_w.dumps(doc)


def write_run_toml(path: Path, cfg: TrainConfig, run: dict, logging: LoggingConfig) -> None:
    write_text(run_toml_text(cfg, run, logging), path)
