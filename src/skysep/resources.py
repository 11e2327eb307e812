"""Work and memory estimates made *before* allocating, so a request too large for this machine is
one clear error instead of a swap storm or an out-of-memory kill minutes in."""

from __future__ import annotations

import os

MEMORY_FRACTION = 0.75
"""An estimate above this share of the machine's physical memory is refused."""


def physical_memory_bytes() -> int:
    """This machine's physical memory [bytes] (``os.sysconf``; 64 GiB assumed where unknown)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # not POSIX: do not refuse on a guess
        return 64 << 30


def check_memory(what: str, estimate_bytes: float, hint: str) -> None:
    """Raise one ValueError when ``estimate_bytes`` exceeds :data:`MEMORY_FRACTION` of memory."""
    memory = physical_memory_bytes()
    if estimate_bytes > MEMORY_FRACTION * memory:
        raise ValueError(
            f"{what} needs about {estimate_bytes / 2**30:,.1f} GiB, more than "
            f"{MEMORY_FRACTION:.0%} of this machine's {memory / 2**30:,.1f} GiB of "
            f"memory: {hint}"
        )
