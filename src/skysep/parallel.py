"""One executor interface for work that splits into independent items: in-process by default, a
process pool, or Ray when one machine is not enough (report §9: large-scale scenarios).

:func:`executor` returns a standard :class:`concurrent.futures.Executor` for ``engine``:

* ``local``: runs each item in this process when submitted (no overhead, the default);
* ``process``: a ``spawn`` process pool, one worker per core;
* ``ray``: Ray tasks (``pip install 'skysep[ray]'``), on the cluster at ``RAY_ADDRESS`` or a local
  Ray started here (no dashboard, no usage stats), shut down when the executor is.

Workers pin one thread each (OpenMP/BLAS, numba, torch) so that N workers use N cores. Results
are identical across engines: every item carries its own seed (derived from the run's seed and
the item's index, never from which worker runs it), and :func:`map_ordered` returns results in
item order.
"""

from __future__ import annotations

import concurrent.futures as cf
import os
from collections.abc import Callable, Iterable

ENGINES = ("local", "process", "ray")
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


def pin_threads() -> None:
    """Worker initialiser: one thread for BLAS, numba and torch."""
    for k in THREAD_VARS:
        os.environ[k] = "1"
    try:
        import numba

        numba.set_num_threads(1)
    except Exception:  # numba's pool may be fixed once started; one thread is then already set by the env
        pass
    import torch

    torch.set_num_threads(1)


class LocalExecutor(cf.Executor):
    """Runs each submitted call at once in this process; a completed future comes back."""

    def submit(self, fn, /, *args, **kwargs):
        f: cf.Future = cf.Future()
        try:
            f.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # handed to the caller through the future, as any executor does
            f.set_exception(exc)
        return f


def _call(fn, args, kwargs):
    return fn(*args, **kwargs)


class RayExecutor(cf.Executor):
    """Ray tasks behind the ``Executor`` interface (``ObjectRef.future()``)."""

    def __init__(self, workers: int | None = None):
        try:
            import ray
        except ImportError:
            from skysep.errors import InputError

            raise InputError("--engine ray needs Ray: pip install 'skysep[ray]'") from None
        self._ray = ray
        self._started = False
        if not ray.is_initialized():
            env = {k: "1" for k in THREAD_VARS}
            address = os.environ.get("RAY_ADDRESS")
            opts = dict(include_dashboard=False, log_to_driver=False, runtime_env={"env_vars": env})
            if address:
                ray.init(address=address, **opts)
            else:
                ray.init(num_cpus=workers or os.cpu_count(), **opts)
            self._started = True
        self._remote = ray.remote(num_cpus=1)(_call)

    def submit(self, fn, /, *args, **kwargs):
        return self._remote.remote(fn, args, kwargs).future()

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        if self._started and self._ray.is_initialized():
            self._ray.shutdown()
        self._started = False


def executor(engine: str = "local", workers: int | None = None) -> cf.Executor:
    """The executor of ``engine`` (see the module docstring)."""
    if engine == "local":
        return LocalExecutor()
    if engine == "process":
        import multiprocessing as mp

        return cf.ProcessPoolExecutor(
            max_workers=workers or os.cpu_count(), mp_context=mp.get_context("spawn"), initializer=pin_threads
        )
    if engine == "ray":
        return RayExecutor(workers)
    from skysep.errors import InputError

    raise InputError(f"--engine must be one of {', '.join(ENGINES)}, got {engine!r}")


def map_ordered(ex: cf.Executor, fn: Callable, items: Iterable, progress: Callable[[int], None] | None = None) -> list:
    """``[fn(*item) for item in items]`` on ``ex``, results in item order."""
    futures = [ex.submit(fn, *item) for item in items]
    out = []
    for k, f in enumerate(futures):
        out.append(f.result())
        if progress is not None:
            progress(k + 1)
    return out


def imap_ordered(
    ex: cf.Executor,
    fn: Callable,
    items: Iterable,
    in_flight: int | None = None,
    progress: Callable[[int], None] | None = None,
):
    """``fn(*item)`` for each item on ``ex``, yielded in item order, with at most ``in_flight``
    submitted and not yet consumed (default: twice the CPU count): the items are made and the
    results dropped as they go, so a long stream holds a few of each (memory), where
    :func:`map_ordered` holds them all."""
    import collections

    limit = max(1, in_flight or 2 * (os.cpu_count() or 1))
    pending: collections.deque = collections.deque()
    done = 0
    for item in items:
        pending.append(ex.submit(fn, *item))
        if len(pending) >= limit:
            yield pending.popleft().result()
            done += 1
            if progress is not None:
                progress(done)
    while pending:
        yield pending.popleft().result()
        done += 1
        if progress is not None:
            progress(done)


# -- stateful workers (actors): one object per worker, method calls return futures ----------------
_ACTOR = None
"""The object a process-engine actor's worker process holds."""


def _actor_init(cls, args):
    global _ACTOR
    pin_threads()
    _ACTOR = cls(*args)


def _actor_call(method, args):
    return getattr(_ACTOR, method)(*args)


class ActorHandle:
    """``call(method, *args) -> Future`` on one object living in this process (local), in its own
    single-worker process (process) or in a Ray actor (ray)."""

    def __init__(self, engine: str, cls, args: tuple, ray_executor: RayExecutor | None = None):
        self.engine = engine
        if engine == "local":
            self._obj = cls(*args)
        elif engine == "process":
            import multiprocessing as mp

            self._pool = cf.ProcessPoolExecutor(
                max_workers=1, mp_context=mp.get_context("spawn"), initializer=_actor_init, initargs=(cls, args)
            )
        elif engine == "ray":
            assert ray_executor is not None
            self._ray_actor = ray_executor._ray.remote(num_cpus=1)(cls).remote(*args)
        else:
            from skysep.errors import InputError

            raise InputError(f"--engine must be one of {', '.join(ENGINES)}, got {engine!r}")

    def call(self, method: str, *args) -> cf.Future:
        if self.engine == "local":
            return LocalExecutor().submit(getattr(self._obj, method), *args)
        if self.engine == "process":
            return self._pool.submit(_actor_call, method, args)
        return getattr(self._ray_actor, method).remote(*args).future()

    def close(self) -> None:
        if self.engine == "process":
            self._pool.shutdown()


class ActorGroup:
    """``n`` actors ``cls(*args_k)`` on ``engine`` (context manager; Ray started and stopped as by
    :class:`RayExecutor`)."""

    def __init__(self, engine: str, cls, args_list: list[tuple], workers: int | None = None):
        self._ray = RayExecutor(workers or len(args_list)) if engine == "ray" else None
        self.actors = [ActorHandle(engine, cls, a, self._ray) for a in args_list]

    def call_all(self, method: str, args_list: list[tuple]) -> list[cf.Future]:
        return [a.call(method, *args) for a, args in zip(self.actors, args_list)]

    def close(self) -> None:
        for a in self.actors:
            a.close()
        if self._ray is not None:
            self._ray.shutdown()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
