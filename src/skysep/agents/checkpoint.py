"""Checkpoint and policy files: one ``torch.save`` of plain tensors and JSON-able metadata,
written atomically (:func:`skysep.files.atomic_path`: temporary file, rename) and read back with
``torch.load(weights_only=True)`` -- no pickle of arbitrary objects, so a file a user hands in
cannot run code. Version 2 files carry a SHA-256 digest of the metadata and every tensor (name,
dtype, shape, bytes), checked on load, and every floating-point tensor must be finite: a file
changed after it was written, or holding NaN weights, is refused with one line, never used."""

from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path

import numpy as np
import torch

from skysep.files import atomic_path

FORMAT = "skysep.checkpoint"
VERSION = 2
READS = (1, 2)
"""Versions this skysep reads (1: no digest, so no integrity check)."""


def digest(meta_text: str, tensors: dict[str, torch.Tensor]) -> str:
    """SHA-256 of the metadata text and every tensor's name, dtype, shape and bytes, in name order."""
    h = hashlib.sha256(meta_text.encode())  # str.encode is UTF-8
    for k in sorted(tensors):
        t = tensors[k].detach().cpu().contiguous()
        h.update(f"\0{k}\0{t.dtype}\0{tuple(t.shape)}\0".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy())  # an empty tensor adds no bytes
    return h.hexdigest()


def save(path: str | Path, tensors: dict[str, torch.Tensor | np.ndarray], meta: dict) -> Path:
    """Write ``{"format", "version", "meta" (JSON text), "tensors", "digest"}`` to ``path`` atomically."""
    path = Path(path)
    plain = {
        k: (torch.from_numpy(np.ascontiguousarray(v)) if isinstance(v, np.ndarray) else v.detach().cpu())
        for k, v in tensors.items()
    }
    text = json.dumps(meta)
    payload = {"format": FORMAT, "version": VERSION, "meta": text, "tensors": plain, "digest": digest(text, plain)}
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            torch.save(payload, f)
    return path


def load(path: str | Path) -> tuple[dict[str, torch.Tensor], dict]:
    """(tensors, meta) of a file written by :func:`save`; ValueError naming the file otherwise."""
    path = Path(path)
    try:
        with warnings.catch_warnings():  # torch's notes on foreign pickles: the error below says it in one line
            warnings.simplefilter("ignore", UserWarning)
            payload = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    except Exception as exc:  # unpickling errors, truncated files, foreign formats: torch's first line only
        first = (str(exc).strip().splitlines() or [""])[0][:200]
        raise ValueError(f"{path}: not a skysep checkpoint or policy file ({type(exc).__name__}: {first})") from None
    if not (isinstance(payload, dict) and payload.get("format") == FORMAT and isinstance(payload.get("tensors"), dict)):
        raise ValueError(f"{path}: not a skysep checkpoint or policy file (no {FORMAT!r} header)")
    version = payload.get("version")
    if version not in READS or isinstance(version, bool):
        raise ValueError(f"{path}: checkpoint version {version!r}, this skysep reads {', '.join(map(str, READS))}")
    tensors = payload["tensors"]
    bad = next((k for k, v in tensors.items() if not (isinstance(k, str) and torch.is_tensor(v))), None)
    if bad is not None:
        raise ValueError(f"{path}: entry {bad!r} is not a tensor (a damaged or hand-edited file)")
    if not isinstance(payload.get("meta"), str):
        raise ValueError(f"{path}: unreadable metadata (not JSON text)")
    if version >= 2 and payload.get("digest") != digest(payload["meta"], tensors):
        raise ValueError(
            f"{path}: corrupted: its tensors or metadata do not match the digest recorded when it was written"
        )
    try:
        meta = json.loads(payload["meta"])
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: unreadable metadata ({exc})") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{path}: unreadable metadata (a JSON {type(meta).__name__}, expected an object)")
    for k, v in tensors.items():
        if v.is_floating_point() and not bool(torch.isfinite(v).all()):
            raise ValueError(f"{path}: tensor {k!r} holds NaN or infinite values; refusing to use it")
    return tensors, meta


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
