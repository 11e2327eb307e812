"""Table files (CSV or Parquet, chosen by extension) with atomic writes.

Writes go to a temporary file in the destination folder, then ``os.replace``: a reader never
sees a half-written file and an interrupted run leaves the previous file intact.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from skysep.errors import InputError

TABLE_SUFFIXES = {".csv": "csv", ".parquet": "parquet", ".pq": "parquet"}


def table_format(path: str | os.PathLike) -> str:
    """'csv' or 'parquet' from the file extension, else an InputError."""
    suffix = Path(path).suffix.lower()
    if suffix not in TABLE_SUFFIXES:
        raise InputError(f"{path}: unsupported table extension {suffix!r}; expected .csv, .parquet or .pq")
    return TABLE_SUFFIXES[suffix]


def _umask() -> int:
    """The process umask (reading it means setting it; it is set straight back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike):
    """Yield a temporary path beside ``path``; on success it replaces ``path`` atomically, with the
    permissions a plain ``open`` would give (0666 less the umask; mkstemp's own are 0600)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _clean_stale(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


OUTPUT_MARKER = ".skysep-output"
"""File in every output folder a skysep command writes: what made it (JSON)."""


def check_output(path: str | os.PathLike, what: str = "--out") -> Path:
    """Refuse, before any work, an output path that cannot be written: one under an existing file,
    or whose nearest existing folder is not writable. Returns the path."""
    path = Path(path)
    probe = path
    try:
        while not probe.exists():
            if probe.parent == probe:
                break
            probe = probe.parent
    except PermissionError:
        raise InputError(f"{what} {path}: {probe.parent} cannot be entered (permission denied)") from None
    if probe.exists() and not probe.is_dir() and probe != path:
        raise InputError(f"{what} {path}: {probe} is a file, not a folder")
    folder = probe if probe.is_dir() else probe.parent
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputError(f"{what} {path}: {folder} is not writable")
    return path


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def _clean_stale(path: Path) -> None:
    """Remove the temporaries of runs into ``path`` that were killed: ``.<name>.<pid>.*.tmp`` whose
    process is gone, and any ``.<name>.*.old`` left by a swap that was interrupted (its old run is
    put back first if ``path`` itself is missing)."""
    import shutil

    for p in sorted(path.parent.glob(f".{path.name}.*")):
        if p.suffix == ".old" and not path.exists() and (p / "run").is_dir():
            os.replace(p / "run", path)
        parts = p.name[len(path.name) + 2 :].split(".")
        dead = p.suffix == ".tmp" and parts[0].isdigit() and not _alive(int(parts[0]))
        if dead or p.suffix == ".old":
            shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike, command: str = "skysep", force: bool = False):
    """Yield a fresh temporary folder beside ``path``; on success it replaces ``path`` as one unit
    (an old ``path`` is moved aside, the new one renamed in, the old one deleted). A killed or
    failed run leaves the old complete folder or the new one, never a mix; stale temporaries of
    killed runs are removed; the folder gets the permissions a plain ``mkdir`` would give. An
    existing non-empty folder that no skysep command wrote (no :data:`OUTPUT_MARKER`) is refused
    unless ``force``. (Between moving the old folder aside and renaming the new one in, two renames,
    ``path`` is briefly absent; a kill there leaves the old run in ``.<name>.*.old/run``.)"""
    import json
    import shutil

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.exists() and not path.is_dir():
        raise InputError(f"{path}: exists and is not a folder")
    if path.is_dir() and not force and any(path.iterdir()) and not (path / OUTPUT_MARKER).is_file():
        raise InputError(
            f"{path}: a non-empty folder that skysep did not write; choose another --out or pass --force "
            "(its content would be replaced)"
        )
    _clean_stale(path)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp", dir=path.parent))
    os.chmod(tmp, 0o777 & ~_umask())
    try:
        yield tmp
        write_text(json.dumps({"command": command}) + "\n", tmp / OUTPUT_MARKER)
        old = None
        if path.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".old", dir=path.parent))
            os.replace(path, old / "run")
        os.replace(tmp, path)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def write_table(df: pd.DataFrame, path: str | os.PathLike) -> Path:
    """Write a DataFrame as CSV or Parquet (by extension), atomically. Returns the path."""
    fmt = table_format(path)
    with atomic_path(path) as tmp:
        if fmt == "csv":
            df.to_csv(tmp, index=False)
        else:
            df.to_parquet(tmp, index=False)
    return Path(path)


def write_text(text: str, path: str | os.PathLike) -> Path:
    """Write a text file atomically."""
    with atomic_path(path) as tmp:
        Path(tmp).write_text(text, encoding="utf-8")
    return Path(path)


def read_text(path: str | os.PathLike) -> str:
    """A UTF-8 text file (an optional BOM dropped); an InputError names the file, the line and the
    column of the first byte that is not UTF-8, or says the file is missing."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a folder, expected a file") from None
    except PermissionError:
        raise InputError(f"{path}: cannot be read (permission denied)") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        col = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise InputError(f"{path}: line {line}, column {col}: not UTF-8 text (byte 0x{data[exc.start]:02x})") from None
    return text[1:] if text.startswith("\ufeff") else text


_NOT_UTF8 = object()


def _utf8(v):
    if not isinstance(v, bytes):
        return v
    try:
        return v.decode("utf-8")
    except UnicodeDecodeError:
        return _NOT_UTF8


def read_table(path: str | os.PathLike) -> pd.DataFrame:
    """Read a CSV or Parquet table; an unreadable file is one InputError naming it."""
    path = Path(path)
    fmt = table_format(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        if fmt == "csv":
            # everything as text first: numeric validation happens per column with row numbers
            return pd.read_csv(path, dtype=str, keep_default_na=False, skipinitialspace=True)
        df = pd.read_parquet(path)
        names = [n for n in df.index.names if n is not None and n not in df.columns]
        df = df.reset_index() if names else df  # a column saved as the index (df.set_index("flight_id"))
        for col in df.columns:  # binary columns: text only if every value decodes as UTF-8
            if df[col].dtype == object and df[col].map(lambda v: isinstance(v, bytes)).any():
                decoded = df[col].map(_utf8)
                bad = np.flatnonzero(decoded.map(lambda v: v is _NOT_UTF8).to_numpy())
                if bad.size:
                    raise InputError(f"{path}: row {bad[0] + 1}, column {col!r}: not UTF-8 text")
                df[col] = decoded
        return df
    except InputError:
        raise
    except Exception as exc:  # pandas/pyarrow raise many types; the user needs one line
        raise InputError(f"{path}: cannot read as {fmt.upper()}: {exc}".splitlines()[0]) from None
