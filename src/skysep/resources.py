"""Work and memory estimates made *before* allocating, so a request too large for this machine is
one clear error instead of a swap storm or an out-of-memory kill minutes in.

The memory an estimate is held against is the least of: the machine's physical memory, what the
process may still map under its address-space and data limits (``ulimit -v`` / ``-d``: the limit less
what it has mapped already), and what its memory cgroup (v2 ``memory.max``, v1
``memory.limit_in_bytes``, the tightest of the cgroup and its ancestors) has left. A job in a
container or under a batch system's limit is refused up front like one on a small machine, instead
of dying in numpy when the kernel says no.
"""

from __future__ import annotations

import os
from pathlib import Path

MEMORY_FRACTION = 0.75
"""An estimate above this share of the memory it may use is refused."""

_UNLIMITED = 1 << 60
"""Larger than any memory: a cgroup's "max" (v1 writes 2^63 rounded to a page)."""


def physical_memory_bytes() -> int:
    """This machine's physical memory [bytes] (``os.sysconf``; 64 GiB assumed where unknown)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # not POSIX: do not refuse on a guess
        return 64 << 30


def _read_int(path: Path) -> int | None:
    """An integer file of the kernel's (``max`` -> unlimited); None when absent or unreadable."""
    try:
        text = path.read_text().strip()
    except OSError:
        return None
    if text == "max":
        return _UNLIMITED
    try:
        return int(text)
    except ValueError:
        return None


def _status_kib(field: str, proc: Path) -> int:
    """A ``VmSize``-style field of ``/proc/self/status`` [bytes]; 0 where unknown."""
    try:
        for line in (proc / "self" / "status").read_text().splitlines():
            if line.startswith(field + ":"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return 0


def rlimit_headroom(proc: Path = Path("/proc")) -> list[tuple[int, str]]:
    """(bytes the process may still map, which limit) for its address-space and data limits that
    are set (soft limits: what the kernel enforces)."""
    try:
        import resource
    except ImportError:  # not POSIX
        return []
    out = []
    for name, field, shell in (("RLIMIT_AS", "VmSize", "-v"), ("RLIMIT_DATA", "VmData", "-d")):
        which = getattr(resource, name, None)
        if which is None:
            continue
        soft, _hard = resource.getrlimit(which)
        if soft == resource.RLIM_INFINITY or soft < 0:
            continue
        used = _status_kib(field, proc)
        kind = "address-space" if shell == "-v" else "data"
        out.append((max(0, soft - used), f"its {kind} limit (ulimit {shell})"))
    return out


def cgroup_headroom(proc: Path = Path("/proc"), sysfs: Path = Path("/sys/fs/cgroup")) -> tuple[int, str] | None:
    """(bytes the process's memory cgroup has left, what it is) or None when no limit is set: the
    tightest limit less usage over the cgroup and its ancestors, v2 and v1 hierarchies alike."""
    try:
        lines = (proc / "self" / "cgroup").read_text().splitlines()
    except OSError:
        return None
    best: tuple[int, str] | None = None
    for line in lines:
        parts = line.split(":", 2)
        if len(parts) != 3:
            continue
        _, controllers, rel = parts
        if controllers == "":  # v2: the unified hierarchy (or its hybrid mount)
            mounts = [sysfs, sysfs / "unified"]
            limit_file, usage_file = "memory.max", "memory.current"
        elif "memory" in controllers.split(","):
            mounts = [sysfs / "memory"]
            limit_file, usage_file = "memory.limit_in_bytes", "memory.usage_in_bytes"
        else:
            continue
        for mount in mounts:
            if not (mount / limit_file).exists() and not (mount / rel.lstrip("/")).is_dir():
                continue
            # the cgroup's own folder and each ancestor's, up to the mount (a namespaced mount
            # shows the process's cgroup at its root: the path does not exist there, the root does)
            folder = mount / rel.lstrip("/")
            chain = [folder, *folder.parents]
            for d in chain:
                if d != mount and mount not in d.parents:
                    break
                limit = _read_int(d / limit_file)
                if limit is None or limit >= _UNLIMITED:
                    continue
                used = _read_int(d / usage_file) or 0
                room = max(0, limit - used)
                if best is None or room < best[0]:
                    best = (room, f"its memory cgroup's limit ({d / limit_file})")
    return best


def memory_budget() -> tuple[int, str]:
    """(bytes an allocation may use, what bounds it): the least of physical memory and the
    process's limits (:func:`rlimit_headroom`, :func:`cgroup_headroom`)."""
    memory = physical_memory_bytes()
    best = (memory, f"this machine's {memory / 2**30:,.1f} GiB of memory")
    limits = rlimit_headroom()
    cg = cgroup_headroom()
    if cg is not None:
        limits.append(cg)
    for room, what in limits:
        if room < best[0]:
            best = (room, f"the {room / 2**30:,.1f} GiB this process may still allocate under {what}")
    return best


def check_memory(what: str, estimate_bytes: float, hint: str) -> None:
    """Raise one ValueError when ``estimate_bytes`` exceeds :data:`MEMORY_FRACTION` of the memory
    this process may use (:func:`memory_budget`)."""
    budget, bound = memory_budget()
    if estimate_bytes > MEMORY_FRACTION * budget:
        raise ValueError(
            f"{what} needs about {estimate_bytes / 2**30:,.1f} GiB, more than {MEMORY_FRACTION:.0%} of {bound}: {hint}"
        )
