"""Table files (CSV or Parquet, chosen by extension) with atomic writes.

Writes go to a temporary file in the destination folder, then ``os.replace``: a reader never
sees a half-written file and an interrupted run leaves the previous file intact.
"""

from __future__ import annotations

import contextlib
import io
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


def _files_in(folder: Path) -> list[str]:
    """Every file under ``folder``, as sorted POSIX paths relative to it."""
    return sorted(
        (Path(root) / f).relative_to(folder).as_posix() for root, _dirs, files in os.walk(folder) for f in files
    )


def _written(folder: Path) -> list[str]:
    """The files the skysep run in ``folder`` wrote (its marker's list); a marker from before the
    list existed, or one that cannot be read, counts every file present as skysep's."""
    import json

    try:
        files = json.loads((folder / OUTPUT_MARKER).read_text(encoding="utf-8")).get("files")
    except (OSError, ValueError, AttributeError):
        files = None
    return [f for f in files if isinstance(f, str)] if isinstance(files, list) else _files_in(folder)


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
    if path.is_dir() and not force and (path / OUTPUT_MARKER).is_file():
        added = sorted(set(_files_in(path)) - set(_written(path)) - {OUTPUT_MARKER})
        if added:
            names = ", ".join(added[:3]) + (f" and {len(added) - 3} more" if len(added) > 3 else "")
            raise InputError(
                f"{path}: holds {len(added)} file(s) that skysep did not write ({names}); replacing the folder "
                "would delete them: move them out, choose another --out, or pass --force"
            )
    _clean_stale(path)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp", dir=path.parent))
    os.chmod(tmp, 0o777 & ~_umask())
    try:
        yield tmp
        write_text(json.dumps({"command": command, "files": _files_in(tmp)}) + "\n", tmp / OUTPUT_MARKER)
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
_DELIMITERS = {";": "semicolon", "\t": "tab", "|": "vertical bar"}


def _check_csv_fields(path: Path, data: bytes, df: pd.DataFrame | None = None) -> None:
    """One InputError for a CSV whose rows do not match its header: another delimiter than the
    comma (the header read as one column), or the first line with more or fewer fields than the
    header has (pandas fills a short row with empty values, which later read as "not a number").
    Without quotes in the file the fields are counted with numpy; with quotes, by the csv module."""
    head = data.split(b"\n", 1)[0].decode("utf-8", "replace").lstrip("\ufeff").strip()
    if df is not None and len(df.columns) == 1:
        for d, name in _DELIMITERS.items():
            if d in head and "," not in head:
                raise InputError(
                    f"{path}: the header {head[:60]!r} is {name}-separated; skysep reads comma-separated CSV "
                    f"(convert it, e.g. pandas.read_csv(f, sep={d!r}).to_csv(out, index=False), or use Parquet)"
                )
    if b'"' in data:  # quoted fields may hold commas and newlines: the csv module counts them
        import csv

        rows = ((k + 1, len(r)) for k, r in enumerate(csv.reader(io.StringIO(data.decode("utf-8", "replace")))) if r)
        lines = np.array([(line, n) for line, n in rows], dtype=np.int64).reshape(-1, 2)
        line_no, counts = lines[:, 0], lines[:, 1]
    else:
        buf = np.frombuffer(data, np.uint8)
        ends = np.flatnonzero(buf == ord("\n"))
        starts = np.concatenate([[0], ends + 1])
        stops = np.concatenate([ends, [buf.size]])
        commas = np.flatnonzero(buf == ord(","))  # positions only: a few bytes per field, not per byte
        length = stops - starts - (stops > starts) * (buf[np.maximum(stops - 1, 0)] == ord("\r"))
        keep = length > 0  # pandas skips empty lines
        line_no = np.arange(1, starts.size + 1)[keep]
        counts = (np.searchsorted(commas, stops) - np.searchsorted(commas, starts) + 1)[keep]
    if counts.size < 2:
        return
    bad = np.flatnonzero(counts[1:] != counts[0])
    if bad.size:
        k = bad[0] + 1
        more = "more" if counts[k] > counts[0] else "fewer"
        raise InputError(
            f"{path}: line {line_no[k]} has {counts[k]} fields, {more} than the header's {counts[0]}"
            + (" (a comma inside a value needs double quotes)" if more == "more" else " (a value is missing)")
        )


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
            data = path.read_bytes()  # read once: pandas parses it, the field check counts it
            try:
                df = pd.read_csv(io.BytesIO(data), dtype=str, keep_default_na=False, skipinitialspace=True)
            except pd.errors.ParserError:
                _check_csv_fields(path, data)  # names the line; pandas' own text names its tokenizer
                raise
            _check_csv_fields(path, data, df)
            return df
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
