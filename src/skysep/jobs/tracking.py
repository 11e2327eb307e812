"""Experiment logging of a training run: one interface, fed every metrics row, that writes to
TensorBoard, Weights & Biases or MLflow, whichever the user asks for.

``metrics.csv`` is always written (it is the run's record and its resume point); a backend is an
extra view of the same rows: each numeric column a scalar at the row's ``env_steps``. A backend
whose package is not installed is refused before the run starts, in one line naming the package.
W&B and MLflow runs are created in the run folder (``wandb/``, ``mlruns/``) unless the user's own
environment points them elsewhere (``WANDB_DIR``, ``MLFLOW_TRACKING_URI``); each logs the run's
resolved configuration.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from pathlib import Path

from skysep.errors import InputError

BACKENDS = ("tensorboard", "wandb", "mlflow")
"""The backends ``skysep train --log`` takes."""

INSTALL = {
    "tensorboard": "pip install 'skysep[tensorboard]'",
    "wandb": "pip install wandb",
    "mlflow": "pip install mlflow",
}


@dataclass(frozen=True)
class LoggingConfig:
    """Where a run's metrics go besides ``metrics.csv``."""

    backends: tuple = ()
    """Any of :data:`BACKENDS`."""
    project: str = "skysep"
    """The W&B project / the MLflow experiment."""
    run_name: str = ""
    """The W&B / MLflow run name (empty: the run folder's name)."""

    def __post_init__(self) -> None:
        bad = [b for b in self.backends if b not in BACKENDS]
        if bad:
            raise InputError(f"logging: unknown backend(s) {bad}; expected any of {', '.join(BACKENDS)}")
        for name in ("project", "run_name"):
            if not isinstance(getattr(self, name), str):
                raise InputError(f"logging: {name} must be a string, got {getattr(self, name)!r}")


def scalars(row: dict) -> dict[str, float]:
    """The numeric columns of a metrics row that hold a value (booleans, the segment index and
    NaN -- a segment in which no episode ended has no return -- left out)."""
    return {
        k: float(v)
        for k, v in row.items()
        if isinstance(v, numbers.Real) and not isinstance(v, bool) and k != "segment" and v == v
    }


class _TensorBoard:
    def __init__(self, out: Path, cfg: LoggingConfig, config: dict):
        from torch.utils.tensorboard import SummaryWriter

        self.writer = SummaryWriter(str(out / "tensorboard"))

    def log(self, values: dict, step: int) -> None:
        for k, v in values.items():
            self.writer.add_scalar(k, v, step)
        self.writer.flush()

    def close(self) -> None:
        self.writer.close()


class _Wandb:
    def __init__(self, out: Path, cfg: LoggingConfig, config: dict):
        import wandb

        self.wandb = wandb
        self.run = wandb.init(project=cfg.project, name=cfg.run_name or out.name, dir=str(out), config=config)

    def log(self, values: dict, step: int) -> None:
        self.run.log(values, step=step)

    def close(self) -> None:
        self.run.finish()


class _Mlflow:
    def __init__(self, out: Path, cfg: LoggingConfig, config: dict):
        import os

        import mlflow

        self.mlflow = mlflow
        if not os.environ.get("MLFLOW_TRACKING_URI"):
            mlflow.set_tracking_uri((out / "mlruns").resolve().as_uri())
        mlflow.set_experiment(cfg.project)
        self.run = mlflow.start_run(run_name=cfg.run_name or out.name)
        mlflow.log_params({k: str(v)[:500] for k, v in _flat(config).items()})

    def log(self, values: dict, step: int) -> None:
        self.mlflow.log_metrics(values, step=step)

    def close(self) -> None:
        self.mlflow.end_run()


_CLASSES = {"tensorboard": _TensorBoard, "wandb": _Wandb, "mlflow": _Mlflow}
_MODULES = {"tensorboard": "tensorboard", "wandb": "wandb", "mlflow": "mlflow"}


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def check_backends(cfg: LoggingConfig) -> None:
    """Refuse, before any work, a backend whose package is not installed."""
    from skysep.extras import available

    for b in cfg.backends:
        if not available(_MODULES[b]):
            raise InputError(f"--log {b} needs the {_MODULES[b]} package, which is not installed: {INSTALL[b]}")


class RunLogger:
    """Every backend of ``cfg`` for the run in ``out``; ``log(row)`` sends a metrics row's scalars
    at its ``env_steps``; ``close()`` ends the backends' runs (also on an interrupt)."""

    def __init__(self, out: Path, cfg: LoggingConfig, config: dict):
        check_backends(cfg)
        self.backends = []
        try:
            for b in cfg.backends:
                self.backends.append(_CLASSES[b](Path(out), cfg, config))
        except BaseException:
            self.close()
            raise

    def log(self, row: dict) -> None:
        values = scalars(row)
        for b in self.backends:
            b.log(values, int(row["env_steps"]))

    def close(self) -> None:
        for b in self.backends:
            b.close()
        self.backends = []
