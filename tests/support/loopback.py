"""Run a Python script with Ray in a loopback-only network namespace (``unshare -n``, then
``ip link set lo up``): Ray binds the machine's own address by itself, and tests must talk on
loopback only. Shared by the Ray engine tests and the RLlib face's training test."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile

import pytest


def require_loopback_namespace() -> None:
    """Skip unless ``unshare -n`` can make a loopback-only namespace here."""
    if shutil.which("unshare") is None or subprocess.run(["unshare", "-n", "true"], capture_output=True).returncode:
        pytest.skip("needs unshare -n (a loopback-only network namespace) for Ray")


def run_in_loopback(script: str, args: list[str], home, timeout_s: float = 300) -> subprocess.CompletedProcess:
    """``python -c script *args`` in a fresh loopback-only namespace, Ray's files under ``home``
    and a short temporary folder (Ray's unix sockets need a path under 108 bytes)."""
    short = tempfile.mkdtemp(prefix="skr", dir="/tmp")
    env = {
        **os.environ,
        "HOME": str(home),
        "TMPDIR": short,
        "RAY_USAGE_STATS_ENABLED": "0",
        "RAY_DISABLE_DOCKER_CPU_WARNING": "1",
    }
    env.pop("RAY_ADDRESS", None)
    placeholders = " ".join(f'"${k + 1}"' for k in range(len(args) + 1))  # $1: the script
    cmd = [
        "unshare",
        "-n",
        "sh",
        "-c",
        f'ip link set lo up && exec "$0" -c {placeholders}',
        sys.executable,
        script,
        *args,
    ]
    try:
        return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout_s)
    finally:
        shutil.rmtree(short, ignore_errors=True)
