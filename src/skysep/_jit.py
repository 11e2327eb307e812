"""numba's ``njit`` with an on-disk cache where one can be written, and without one otherwise.

``cache=True`` makes numba look for a cache folder beside the source (or in the user's cache
directory) when a function is decorated; in a read-only install used by another user with no
writable home it finds none and raises at import. Then the function is compiled per process
instead (slower first call, same results). numba has no such fallback of its own.

Sharing a machine. numba's threading layer here is GNU OpenMP (TBB is not installed), whose
threads spin between parallel regions by default: beside other busy processes (pytest-xdist, the
process engine's or Ray's workers, a shared server) each launch then waits for spinning threads
that the scheduler has descheduled -- a UAV env step took 204 ms instead of 2.2 ms (issue 27).
``OMP_WAIT_POLICY=PASSIVE`` makes them sleep instead; idle, the step and detection are as fast
(``benchmarks/envs.py --busy``). libgomp reads the variable once, when numba first loads it (the
first parallel call), so it is set here, before any kernel can run -- the one environment write
the package makes, and only where the user has not chosen a policy (or another threading layer:
numba's own ``workqueue`` measured 15-60 % slower idle on small batches).
"""

from __future__ import annotations

import os

import numba

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def njit(**options):
    """``numba.njit(cache=True, **options)``, or without the cache when no cache folder is writable."""

    def decorate(fn):
        try:
            return numba.njit(cache=True, **options)(fn)
        except RuntimeError as exc:
            if "no locator available" not in str(exc):
                raise
            return numba.njit(cache=False, **options)(fn)

    return decorate


def one_thread(kernel, work: int, limit: int, *args):
    """``kernel(*args)`` -- a ``parallel=True`` kernel -- on the calling thread alone when ``work``
    (the caller's measure of it) is below ``limit``: waking the thread team for a parallel region
    costs 10-80 us here, more than a small batch's whole work (a UAV env step at B = 1 took 0.60 ms
    on two threads and 0.25 ms on one; ``benchmarks/envs.py --threads``). numba's thread count is per
    calling thread and restored afterwards; the results are the same either way (every row or
    chunk is computed by the same code whichever thread runs it)."""
    if work >= limit:
        return kernel(*args)
    prev = numba.get_num_threads()
    if prev == 1:
        return kernel(*args)
    numba.set_num_threads(1)
    try:
        return kernel(*args)
    finally:
        numba.set_num_threads(prev)


def map_threads(fn, items) -> list:
    """``[fn(x) for x in items]`` on as many Python threads as numba has threads, each running its
    kernels on one numba thread: for many independent calls each too small to use the team well
    (the complexity job's per-step detections of a few thousand aircraft, 2-3 ms each). The kernels
    release the GIL (``nogil=True``), so the threads overlap where the calls' work is; the results
    are in the items' order and the same as the plain loop's (each call is independent)."""
    items = list(items)
    threads = numba.get_num_threads()
    if threads == 1 or len(items) < 2:
        return [fn(x) for x in items]
    from concurrent.futures import ThreadPoolExecutor

    def one(x):
        if numba.get_num_threads() != 1:  # per calling thread: set once in each pool thread
            numba.set_num_threads(1)
        return fn(x)

    with ThreadPoolExecutor(max_workers=threads) as pool:
        return list(pool.map(one, items))
