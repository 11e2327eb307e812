"""Checkpoint and policy files: one ``torch.save`` of plain tensors and JSON-able metadata,
written atomically (:func:`skysep.files.atomic_path`: temporary file, rename) and read back with
``torch.load(weights_only=True)`` -- no pickle of arbitrary objects, so a file a user hands in
cannot run code."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from skysep.files import atomic_path

FORMAT = "skysep.checkpoint"
VERSION = 1


def save(path: str | Path, tensors: dict[str, torch.Tensor | np.ndarray], meta: dict) -> Path:
    """Write ``{"format", "version", "meta" (JSON text), "tensors"}`` to ``path`` atomically."""
    path = Path(path)
    payload = {
        "format": FORMAT,
        "version": VERSION,
        "meta": json.dumps(meta),
        "tensors": {
            k: (torch.from_numpy(np.ascontiguousarray(v)) if isinstance(v, np.ndarray) else v.detach().cpu())
            for k, v in tensors.items()
        },
    }
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            torch.save(payload, f)
    return path


def load(path: str | Path) -> tuple[dict[str, torch.Tensor], dict]:
    """(tensors, meta) of a file written by :func:`save`; ValueError naming the file otherwise."""
    path = Path(path)
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    except Exception as exc:  # unpickling errors, truncated files, foreign formats
        raise ValueError(f"{path}: not a skysep checkpoint or policy file ({type(exc).__name__}: {exc})") from None
    if not (isinstance(payload, dict) and payload.get("format") == FORMAT and isinstance(payload.get("tensors"), dict)):
        raise ValueError(f"{path}: not a skysep checkpoint or policy file (no {FORMAT!r} header)")
    if payload.get("version") != VERSION:
        raise ValueError(f"{path}: checkpoint version {payload.get('version')!r}, this skysep reads {VERSION}")
    try:
        meta = json.loads(payload["meta"])
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: unreadable metadata ({exc})") from None
    return payload["tensors"], meta


def load_module_state(module: torch.nn.Module, tensors: dict[str, torch.Tensor], prefix: str, where: str) -> None:
    """Load ``module``'s parameters from the ``prefix``-ed entries of ``tensors``, with a clear error
    when a name or shape does not match (a policy of another architecture or size)."""
    want = module.state_dict()
    got = {k[len(prefix) :]: v for k, v in tensors.items() if k.startswith(prefix)}
    missing = sorted(set(want) - set(got))
    if missing:
        raise ValueError(f"{where}: no weights for {prefix}{missing[0]} (a different network?)")
    for k, v in want.items():
        if tuple(got[k].shape) != tuple(v.shape):
            raise ValueError(
                f"{where}: {prefix}{k} has shape {tuple(got[k].shape)}, the network needs {tuple(v.shape)} "
                "(trained with another observation size or architecture)"
            )
    module.load_state_dict({k: got[k] for k in want})


def module_tensors(module: torch.nn.Module, prefix: str) -> dict[str, torch.Tensor]:
    return {prefix + k: v for k, v in module.state_dict().items()}


def optimizer_tensors(opt: torch.optim.Optimizer, prefix: str) -> dict[str, torch.Tensor]:
    """Adam's moments and step counts as plain tensors (the param-group settings come from the config)."""
    out = {}
    for k, st in opt.state_dict()["state"].items():
        for field, v in st.items():
            out[f"{prefix}{k}.{field}"] = v if torch.is_tensor(v) else torch.tensor(v)
    return out


def load_optimizer(opt: torch.optim.Optimizer, t: dict, prefix: str, where: str) -> None:
    sd = opt.state_dict()
    state = {}
    n_params = len(sd["param_groups"][0]["params"])
    for k in range(n_params):
        fields_ = {key[len(f"{prefix}{k}.") :]: v for key, v in t.items() if key.startswith(f"{prefix}{k}.")}
        if fields_:
            state[k] = fields_
    if state and len(state) != n_params:
        raise ValueError(f"{where}: optimiser {prefix[:-1]} state does not match the network")
    sd["state"] = state
    opt.load_state_dict(sd)
