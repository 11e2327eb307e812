#!/usr/bin/env python3
"""One entry point for a fresh machine with only Python (>= 3.11) and pip.

    python3 dev.py demo [options]   # set up ./.venv (skysep[all]) if needed, then run `skysep demo`
    python3 dev.py test [pytest options]   # set up ./.venv with the test extras, then ruff and the tests
                                    # (two xdist workers, single-threaded kernels; -p no:xdist: serial)
    python3 dev.py skysep ARGS...   # any skysep command inside the environment
    python3 dev.py mutate [MODULE ...] [--survivors|--rerun]   # the mutation check (not CI; hours):
                                    # tools/mutation/run.py in the venv, docs/mutation-scores.md

The virtual environment is created once and reused; it is reinstalled only when
pyproject.toml changes. torch is installed first and pinned (torch==2.13.0) so that pip never
resolves the project's torch range to a multi-GB CUDA build.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
TORCH = "torch==2.13.0"


def _bin(name: str) -> Path:
    sub = "Scripts" if os.name == "nt" else "bin"
    exe = name + (".exe" if os.name == "nt" else "")
    return VENV / sub / exe


def _run(cmd: list[str | os.PathLike]) -> None:
    print("+", " ".join(str(c) for c in cmd), flush=True)
    subprocess.run([str(c) for c in cmd], check=True, cwd=ROOT)


def ensure_env(extras: str) -> None:
    """Create ./.venv and install skysep[extras] into it, unless that is already done."""
    if sys.version_info < (3, 11):
        sys.exit(f"skysep needs Python >= 3.11; this is {sys.version.split()[0]}")
    stamp = VENV / f".skysep-installed-{extras or 'base'}"
    digest = hashlib.sha256((ROOT / "pyproject.toml").read_bytes() + TORCH.encode()).hexdigest()
    if stamp.is_file() and stamp.read_text() == digest and _bin("python").exists():
        return
    if not _bin("python").exists():
        print(f"creating virtual environment {VENV}", flush=True)
        venv.EnvBuilder(with_pip=True).create(VENV)
    py = _bin("python")
    have_torch = subprocess.run([str(py), "-m", "pip", "show", "-q", "torch"], capture_output=True).returncode == 0
    if not have_torch:
        _run([py, "-m", "pip", "install", "--disable-pip-version-check", TORCH])
    spec = f"{ROOT}[{extras}]" if extras else str(ROOT)
    _run([py, "-m", "pip", "install", "--disable-pip-version-check", "-e", spec])
    stamp.write_text(digest)


def _serial(rest: list[str]) -> bool:
    """True when the pytest options choose the process count themselves (or turn xdist off)."""
    return any(a in ("-n", "--numprocesses", "no:xdist") or a.startswith(("-n", "--numprocesses=")) for a in rest)


def _parallel(rest: list[str]) -> list[str]:
    """The suite on two pytest-xdist workers unless told otherwise (measured on 2 cores: 7 min 22 s
    against 10 min 47 s serial), each worker's numba and BLAS single-threaded (``_test_env``) so the
    two share the cores instead of spinning against each other."""
    if _serial(rest) or (os.cpu_count() or 1) < 2:
        return rest
    return ["-n", "2", *rest]


def _test_env(rest: list[str]) -> dict:
    env = dict(os.environ)
    if not _serial(rest) and (os.cpu_count() or 1) >= 2:
        for var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            env.setdefault(var, "1")
    return env


def main(argv: list[str]) -> int:
    if not argv or argv[0] not in ("demo", "test", "skysep", "mutate"):
        print(__doc__)
        return 2
    cmd, rest = argv[0], argv[1:]
    if cmd == "mutate":  # the mutation check lives with its tools
        ensure_env("test,mutate")
        return subprocess.run(
            [str(_bin("python")), str(ROOT / "tools" / "mutation" / "run.py"), *rest], cwd=ROOT
        ).returncode
    if cmd == "test":
        ensure_env("test")
        for lint in (["check", "."], ["format", "--check", "."]):  # lint and format first: CI runs this command
            rc = subprocess.run([str(_bin("ruff")), *lint], cwd=ROOT).returncode
            if rc:
                print(
                    f"ruff {' '.join(lint)} failed; `.venv/bin/ruff check --fix . && .venv/bin/ruff format .` "
                    "fixes most of it",
                    flush=True,
                )
                return rc
        return subprocess.run(
            [str(_bin("python")), "-m", "pytest", *_parallel(rest)], cwd=ROOT, env=_test_env(rest)
        ).returncode
    ensure_env("all")  # the core install is lighter; the demo and every command here use the extras
    args = ["demo", *rest] if cmd == "demo" else rest
    return subprocess.run([str(_bin("skysep")), *args], cwd=ROOT).returncode


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
