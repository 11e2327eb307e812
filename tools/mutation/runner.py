"""How a mutant's tests are run, shared by ``kernels.py`` and ``named.py``.

Two ways:

- :func:`pytest_subprocess` -- the mutated module written into a scratch copy of the package and the
  tests run in a fresh ``pytest`` process. Any mutant works (a numba kernel is recompiled from the
  mutated file), at the price of the imports (torch, numba, skysep: ~3 s here) and numba's cache
  loads (seconds) on every mutant.
- :class:`ForkRunner` -- for mutants of *plain* functions: one process imports everything and runs
  the tests once (numba's kernels compiled, test modules collected), then forks a child per mutant;
  the child swaps the mutated function's code object into the live function (so every module and
  test that holds a reference to it runs the mutant) and runs the tests with ``pytest.main``.
  About 3x faster per mutant (tests/envs/test_env_logic.py: 3.5 s a child against 10.5 s a fresh
  process). numba runs on its ``workqueue`` layer there: GNU OpenMP terminates a forked child
  ("fork() called from a process already using GNU OpenMP").

  A fork verdict of "survived" is not final: a function whose result the parent cached (an
  ``lru_cache``, a table built at import) would hide the mutant. Callers confirm every fork survivor
  with :func:`pytest_subprocess` (``kernels.py`` does), so the survivors are those of the plain way
  over the same tests and the kills are kills of live mutated code (the patch is checked to have changed a
  function, the unmutated child must pass first).

  Given the mutated module's file, :meth:`ForkRunner.warm` runs the tests under ``coverage`` with
  one dynamic context per test, and :meth:`ForkRunner.select` gives a mutant only the tests that
  executed its lines (those of its function when no test executed the lines themselves: a default
  value, a statement's continuation line) -- mutmut's and cosmic-ray's coverage rule. A test that
  never runs the mutated code cannot kill it; what the warm-up cannot see (code run in a worker
  process) can make a fork survivor, which the fresh-process confirmation over every test decides.
"""

from __future__ import annotations

import concurrent.futures as cf
import importlib
import inspect
import json
import os
import queue
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SINGLE_THREAD = {"OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
"""Each mutant's tests on one thread: workers beside each other share the machine evenly."""


def make_scratches(n: int, prefix: str) -> list[Path]:
    """``n`` scratch copies of the package (``<dir>/src/skysep``) and of the tests as they are now
    (``tests/``, ``pyproject.toml``), one per worker; the rest of the checkout linked. A run's
    verdicts then hold for the tests it started with, whatever is edited meanwhile (a test being
    written that fails would make false kills)."""
    out = []
    skip = shutil.ignore_patterns("__pycache__", ".hypothesis")
    for k in range(n):
        d = Path(tempfile.mkdtemp(prefix=f"{prefix}-{k}-"))
        shutil.copytree(ROOT / "src" / "skysep", d / "src" / "skysep", ignore=skip)
        shutil.copytree(ROOT / "tests", d / "tests", ignore=skip)
        shutil.copy2(ROOT / "pyproject.toml", d / "pyproject.toml")
        for entry in ROOT.iterdir():
            if not (d / entry.name).exists() and entry.name not in (".git", ".mutation", ".pytest_cache"):
                (d / entry.name).symlink_to(entry)
        out.append(d)
    return out


def map_on_scratches(fn, items, scratches):
    """``fn(item, scratch)`` for each item, in order, each scratch copy serving one item at a time
    (as many at once as there are copies); threads only wait on pytest processes."""
    free: queue.Queue = queue.Queue()
    for d in scratches:
        free.put(d)

    def one(item):
        scratch = free.get()
        try:
            return fn(item, scratch)
        finally:
            free.put(scratch)

    with cf.ThreadPoolExecutor(len(scratches)) as pool:
        yield from pool.map(one, items)


def _verdict(returncode: int) -> str:
    return "survived" if returncode == 0 else ("killed" if returncode == 1 else f"error {returncode}")


def pytest_subprocess(
    scratch: Path, module: str, code: str, tests: list[str], timeout: float, before=None
) -> tuple[str, str, float]:
    """Write ``code`` as ``module`` (a path under ``src/skysep``) of the scratch copy, run ``tests``
    in a fresh pytest process and put the module back. (verdict, first failing test, seconds);
    ``before(scratch)`` runs after the write (``kernels.py`` drops stale numba caches there)."""
    target = Path(scratch) / "src" / "skysep" / module
    original = target.read_text()  # the scratch's own copy, put back after every mutant
    target.write_text(code)
    if before is not None:
        before(Path(scratch))
    env = {
        **os.environ,
        **SINGLE_THREAD,
        "PYTHONPATH": str(Path(scratch) / "src"),
        "NUMBA_CACHE_DIR": str(Path(scratch) / "numba"),
    }
    t0 = time.perf_counter()
    try:
        r = subprocess.run(
            [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-p", "no:xdist", *tests],
            cwd=scratch,
            env=env,
            capture_output=True,
            text=True,
            timeout=timeout,
        )
        verdict = _verdict(r.returncode)
        killer = next((ln.split(" ")[1] for ln in r.stdout.splitlines() if ln.startswith("FAILED ")), "")
    except subprocess.TimeoutExpired:
        verdict, killer = "timeout", ""
    finally:
        target.write_text(original)
    return verdict, killer, time.perf_counter() - t0


# -- the fork runner -----------------------------------------------------------------------------


def _functions_of(namespace: dict, module_name: str, name: str):
    """(qualified name, function) for every function called ``name`` defined in a module's
    namespace: top-level functions and the methods, static and class methods and property
    accessors of its classes, decorators unwrapped."""
    for attr, obj in namespace.items():
        if inspect.isfunction(obj) and getattr(obj, "__module__", None) == module_name:
            fn = inspect.unwrap(obj)
            if fn.__code__.co_name == name:
                yield attr, fn
        elif inspect.isclass(obj) and obj.__module__ == module_name:
            for member, raw in vars(obj).items():
                parts = (
                    [raw.fget, raw.fset, raw.fdel]
                    if isinstance(raw, property)
                    else [getattr(raw, "__func__", None) or getattr(raw, "func", None) or raw]
                )
                for k, part in enumerate(parts):
                    if inspect.isfunction(part):
                        fn = inspect.unwrap(part)
                        if fn.__code__.co_name == name:
                            yield f"{attr}.{member}.{k}", fn


def apply_mutant(module_name: str, code: str, function: str) -> int:
    """Swap the code (and defaults) of the live function(s) ``function`` of ``module_name`` for
    those of the same function in ``code`` (the whole mutated module, executed in a fresh namespace
    beside the real one). Returns how many functions changed; 0 means the mutation did not reach a
    live function (a verdict would be meaningless)."""
    mod = importlib.import_module(module_name)
    ns = {"__name__": module_name, "__package__": mod.__package__, "__file__": mod.__file__}
    exec(compile(code, mod.__file__, "exec"), ns)  # noqa: S102 -- our own mutated source, a tool
    new = dict(_functions_of(ns, module_name, function))
    changed = 0
    for qual, old in _functions_of(mod.__dict__, module_name, function):
        fresh = new.get(qual)
        if fresh is None:
            continue
        same = (
            fresh.__code__.co_code == old.__code__.co_code
            and fresh.__code__.co_consts == old.__code__.co_consts
            and fresh.__code__.co_names == old.__code__.co_names
            and fresh.__defaults__ == old.__defaults__
            and fresh.__kwdefaults__ == old.__kwdefaults__
        )
        if same:
            continue
        old.__code__ = fresh.__code__  # every holder of the function object now runs the mutant
        old.__defaults__, old.__kwdefaults__ = fresh.__defaults__, fresh.__kwdefaults__
        changed += 1
    for obj in vars(mod).values():  # a cache filled by the warm-up run would hide the mutant
        if hasattr(obj, "cache_clear") and getattr(obj, "__module__", None) == module_name:
            obj.cache_clear()
    return changed


class _FirstFailure:
    """A pytest plugin that remembers the first failing test's id."""

    def __init__(self):
        self.nodeid = ""

    def pytest_runtest_logreport(self, report):
        if report.failed and not self.nodeid:
            self.nodeid = report.nodeid


class _Contexts:
    """A pytest plugin that gives every test its own coverage context (its node id)."""

    def __init__(self, cov):
        self.cov = cov
        self.order: dict[str, int] = {}  # node id -> its place in the run

    def pytest_runtest_setup(self, item):
        self.order.setdefault(item.nodeid, len(self.order))
        self.cov.switch_context(item.nodeid)

    def pytest_runtest_teardown(self, item):
        self.cov.switch_context("")


class ForkRunner:
    """Run plain-function mutants of one module against ``tests`` by forking a warmed process.

    Build it before anything starts threads (it sets numba's threading layer); :meth:`warm` runs the
    tests once in this process (they must pass) and then once in a child with no mutant."""

    def __init__(self, tests: list[str], timeout: float = 300.0, log_dir: Path | None = None):
        os.environ.update(SINGLE_THREAD)
        os.environ["NUMBA_THREADING_LAYER"] = "workqueue"
        self.options = ["-x", "-q", "-p", "no:cacheprovider", "-p", "no:xdist"]
        self.tests = [*self.options, *tests]
        self.timeout = timeout
        self.log_dir = Path(log_dir or tempfile.mkdtemp(prefix="skysep-fork-"))
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.by_line: dict[int, set[str]] = {}  # line of the module -> node ids of the tests that ran it
        self.order: dict[str, int] = {}  # node id -> its place in the warm-up run

    def warm(self, module_file: Path | None = None) -> float:
        """Run the tests in this process (under coverage of ``module_file`` when given, for
        :meth:`select`), then in a child with no mutant; return the child's seconds."""
        import pytest

        src = str(ROOT / "src")
        if src not in sys.path:
            sys.path.insert(0, src)
        t0 = time.perf_counter()
        cov = contexts = None
        if module_file is not None:
            import coverage  # mutmut's own dependency

            cov = coverage.Coverage(data_file=None, include=[str(module_file)], config_file=False)
            cov.start()
            contexts = _Contexts(cov)
        try:
            code = pytest.main(self.tests, plugins=[contexts] if contexts else [])
        finally:
            if cov is not None:
                cov.stop()
        if code != 0:
            raise SystemExit(f"the tests do not pass unmutated in the fork runner's parent (pytest exit {code})")
        warm = time.perf_counter() - t0
        if cov is not None:
            data = cov.get_data()
            for f in data.measured_files():
                for line, ids in data.contexts_by_lineno(f).items():
                    self.by_line.setdefault(line, set()).update(c for c in ids if c)
            mapped = set().union(*self.by_line.values())
            self.order = {n: k for n, k in contexts.order.items() if n in mapped}
        everything = sorted(self.order, key=self.order.get) or None  # every node id resolves, and passes
        [(_, verdict, killer, dt)] = list(self.run([("unmutated", None, None, None, everything)], workers=1))
        if verdict != "survived":
            raise SystemExit(f"the tests do not pass in a forked child without a mutant ({verdict} {killer})")
        print(
            f"fork runner: warm-up {warm:.1f} s, an unmutated child {dt:.1f} s"
            + (f", {len(self.order)} tests mapped to {len(self.by_line)} lines" if self.order else ""),
            flush=True,
        )
        return dt

    def select(self, lines: range, function_lines: range) -> list[str] | None:
        """The node ids of the tests that ran ``lines`` (else any line of ``function_lines``), in
        the warm-up's order; None (every test) when nothing was mapped or none ran the function."""
        if not self.order:
            return None
        for span in (lines, function_lines):
            ids = set().union(*(self.by_line.get(n, ()) for n in span))
            if ids:
                return sorted(ids, key=self.order.get)
        return None

    def _child(self, slot: int, module_name, code, function, selected) -> None:
        import pytest

        log = os.open(self.log_dir / f"slot-{slot}.log", os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.dup2(log, 1)
        os.dup2(log, 2)
        result = {"verdict": "error", "killer": ""}
        try:
            if module_name is not None:
                try:
                    changed = apply_mutant(module_name, code, function)
                except Exception as exc:  # the mutated module does not even execute: a crash kill
                    changed, result = -1, {"verdict": "error exec", "killer": f"{type(exc).__name__}: {exc}"[:200]}
                if changed == 0:
                    result = {"verdict": "error unapplied", "killer": ""}
                if changed <= 0:
                    raise SystemExit
            plugin = _FirstFailure()
            tests = self.tests if selected is None else [*self.options, *selected]
            rc = int(pytest.main(tests, plugins=[plugin]))
            result = {"verdict": _verdict(rc), "killer": plugin.nodeid}
        except BaseException:  # noqa: BLE001 -- whatever happens, the parent gets a verdict file
            pass
        finally:
            (self.log_dir / f"slot-{slot}.json").write_text(json.dumps(result))
            os._exit(0)

    def run(self, jobs, workers: int = 1):
        """Yield (name, verdict, first failing test, seconds) for each job (name, dotted module,
        mutated source, function name, the node ids to run or None for every test), up to
        ``workers`` children at once, in completion order."""
        pending = list(jobs)[::-1]
        running: dict[int, tuple] = {}  # pid -> (slot, name, start)
        free = list(range(workers))
        while pending or running:
            while pending and free:
                name, module_name, code, function, selected = pending.pop()
                slot = free.pop()
                (self.log_dir / f"slot-{slot}.json").unlink(missing_ok=True)
                pid = os.fork()
                if pid == 0:
                    self._child(slot, module_name, code, function, selected)
                running[pid] = (slot, name, time.perf_counter())
            time.sleep(0.05)
            for pid, (slot, name, t0) in list(running.items()):
                done, status = os.waitpid(pid, os.WNOHANG)
                dt = time.perf_counter() - t0
                if done == 0 and dt <= self.timeout:
                    continue
                if done == 0:  # past its time: killed by the clock
                    os.kill(pid, signal.SIGKILL)
                    os.waitpid(pid, 0)
                    verdict, killer = "timeout", ""
                else:
                    f = self.log_dir / f"slot-{slot}.json"
                    r = (
                        json.loads(f.read_text())
                        if f.is_file()
                        else {"verdict": f"error status {status}", "killer": ""}
                    )
                    verdict, killer = r["verdict"], r["killer"]
                del running[pid]
                free.append(slot)
                yield name, verdict, killer, dt
