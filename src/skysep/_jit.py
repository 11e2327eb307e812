"""numba's ``njit`` with an on-disk cache where one can be written, and without one otherwise.

``cache=True`` makes numba look for a cache folder beside the source (or in the user's cache
directory) when a function is decorated; in a read-only install used by another user with no
writable home it finds none and raises at import. Then the function is compiled per process
instead (slower first call, same results). numba has no such fallback of its own.
"""

from __future__ import annotations

import numba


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
