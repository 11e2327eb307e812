"""Mutation check of the numba kernels, which mutmut does not mutate.

mutmut 3 leaves decorated functions alone (its trampoline cannot sit inside a numba kernel), so
the pruned detection sweep (``@njit`` in ``conflicts/sweep.py``, ``conflicts/pairs.py``) would go unchecked. This
script takes mutmut's own mutants of those functions -- its parser and operators, applied to
the source with the decorators lifted and put back -- and runs each one the plain way: the
mutated file in a scratch copy of the package, the kernel tests in a fresh process (numba
compiles the mutant), a mutant killed when they fail or time out.

    .venv/bin/python tools/mutation/kernels.py [--module conflicts/sweep.py] [--workers 2] [--limit N]
                                             [--out .mutation/kernels-conflicts-detection.json] [--rerun]

Verdicts are saved after each mutant, in ``.mutation/`` (a cache, ignored by git; the scores and
every survivor's reason are kept in ``docs/mutation-scores.md`` and ``docs/mutation-equivalents.md``);
a second run skips the mutants already recorded with the same mutated source (and
starts over when the module's source changed).

``--module``: one of :data:`KERNEL_TESTS` (the detection sweep, the environments' fused decision
kernel, the per-aircraft kinematics step; and, with ``--functions``, the reward terms, DGN and
MADDPG), each with the tests that exercise it.
``python3 dev.py mutate`` (``tools/mutation/run.py``) runs it after mutmut for the asked modules
that have kernels; not part
of CI (about 10 s a killed mutant, up to a minute a survivor).
"""

from __future__ import annotations

import argparse
import difflib
import hashlib
import json
import os
import shutil
import sys
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import libcst as cst
from libcst.metadata import MetadataWrapper, PositionProvider
from mutmut.mutation.file_mutation import create_mutations

sys.path.insert(0, str(Path(__file__).resolve().parent))
from runner import ForkRunner, make_scratches, map_on_scratches, pytest_subprocess  # noqa: E402 -- the tools folder

ROOT = Path(__file__).resolve().parents[2]
DETECTION_TESTS = [  # the pruned-vs-brute comparisons kill most mutants within seconds
    "tests/conflicts/test_detection.py::test_pruned_identical_to_brute_planar",
    "tests/conflicts/test_detection.py::test_pruned_identical_to_brute_geodetic",
    "tests/conflicts/test_detection.py",
    "tests/test_boundaries.py",
    "tests/test_hostile.py::test_the_candidate_count_is_the_sweep_windows_antimeridian_included",
    # _pair_scalar is also the environments' fused kernel's pair test, called there without the
    # sweep's vertical pre-reject (a mutant of that reject is dead code for the sweep only)
    "tests/envs/test_envs.py::test_fused_decision_kernel_equals_the_composed_public_functions",
]
KERNEL_TESTS = {  # module (under src/skysep) -> its kernels' tests, the fastest killers first
    "conflicts/sweep.py": DETECTION_TESTS,  # the pruned sweep
    "conflicts/pairs.py": DETECTION_TESTS,  # the per-pair kernel the sweep and the env core share
    "envs/core.py": [
        "tests/envs/test_kernel_paths.py",  # issue #27: the settled tail and the one-thread path
        "tests/test_boundaries.py::test_env_core_every_level_pair_on_the_vertical_thresholds",
        "tests/test_boundaries.py::test_env_core_the_edges_of_the_tolerance_band_in_the_sampled_los_and_nmac",
        "tests/test_boundaries.py::test_env_core_horizontal_thresholds_antimeridian_and_padding",
        "tests/envs/test_envs.py::test_fused_decision_kernel_equals_the_composed_public_functions",
        "tests/envs/test_envs.py",
        "tests/envs/test_enroute_pair.py",
    ],
    "traffic/kinematics.py": [
        "tests/traffic/test_state_kinematics.py",
        "tests/envs/test_enroute_pair.py",
        "tests/scenarios/test_scenarios.py",
    ],
    # Outside mutmut's scope (the numeric core) but under the same standard (issue #13, point 3): the
    # report's reward terms and the learners' mechanics (the attention mask, the TD target, the
    # critic's joint input). No kernels: take them with --functions (methods by their name).
    "envs/rewards.py": ["tests/envs/test_envs.py", "tests/envs/test_enroute_pair.py"],
    "agents/dgn.py": ["tests/agents/test_agents.py"],
    "agents/maddpg.py": ["tests/agents/test_agents.py"],
}
ENV_LOGIC = "tests/envs/test_env_logic.py"
ENV_CONFIGS = "tests/envs/test_env_configs.py"
ENROUTE_SLOW = [  # minutes of a survivor's time for what the env-logic tests check faster
    "--deselect=tests/envs/test_enroute_pair.py::test_a_shielded_policy_induces_no_conflict_on_fresh_pairs",
]
ENV_TESTS = [
    ENV_CONFIGS,
    ENV_LOGIC,
    "tests/envs/test_uav_options.py",  # issue #25: the UAV env's learning options and its shield
    "tests/envs/test_envs.py",
    "tests/envs/test_enroute_pair.py",
    "tests/evaluation/test_evaluation_logic.py",
    *ENROUTE_SLOW,
]
LEARNING_LOGIC = "tests/agents/test_learning_logic.py"
EVALUATION_LOGIC = "tests/evaluation/test_evaluation_logic.py"
FUNCTION_TESTS = {  # --functions: the learning half's plain functions against its focused tests (issue 30)
    # the env modules against every env test: a forked mutant runs only those that execute its lines
    "envs/core.py": ENV_TESTS,
    "envs/uav_compound.py": ENV_TESTS,
    "envs/enroute_pair.py": ENV_TESTS,
    "envs/shield.py": [
        ENV_LOGIC + "::test_the_shield_picks_fewest_los_then_fewest_induced_then_nearest_the_proposal",
        "tests/envs/test_enroute_pair.py::test_the_shield_turns_less_to_avoid_an_induced_conflict_and_leaves_safe_actions",
    ],
    "envs/observations.py": [
        ENV_LOGIC,
        "tests/envs/test_envs.py::test_cpa_side_feature_is_the_side_each_intruder_was_placed_on",
    ],
    "training.py": [LEARNING_LOGIC, "tests/test_training.py"],
    "imitation.py": ["tests/test_imitation.py"],  # issue #25: DAgger
    "evaluation/rollout.py": [
        EVALUATION_LOGIC,
        "tests/envs/test_envs.py::test_decisions_to_resolve_run_from_the_first_predicted_conflict_to_the_last",
    ],
    "evaluation/episodes.py": [
        EVALUATION_LOGIC,
        "tests/evaluation/test_evaluation.py::test_episode_table_and_summary_are_consistent",
    ],
    # the rest of the learning half (issue 30's scope): the module's own test files, fastest first;
    # the fork runner (runner.ForkRunner) makes whole files affordable per mutant
    "envs/flyout.py": ENV_TESTS,
    "envs/pettingzoo.py": [
        "tests/envs/test_faces_logic.py",
        "tests/envs/test_faces.py",
        "tests/envs/test_envs.py",
        "tests/envs/test_enroute_pair.py",
        *ENROUTE_SLOW,
    ],
    # the RL libraries' faces (issue 28): their own tests compare each step with the batched env
    **{
        f"envs/{m}.py": ["tests/envs/test_faces_logic.py", "tests/envs/test_faces.py"]
        for m in ("gymnasium", "sb3", "torchrl", "rllib", "render", "spaces")
    },
    "envs/registry.py": [
        "tests/envs/test_registry.py",
        EVALUATION_LOGIC,
        "tests/evaluation/test_evaluation.py",
        "tests/test_architecture.py",
    ],
    "agents/buffers.py": [LEARNING_LOGIC, "tests/agents/test_agents.py", "tests/test_hostile.py"],
    "agents/checkpoint.py": [
        LEARNING_LOGIC,
        "tests/agents/test_checkpoint.py",
        "tests/agents/test_agents.py",
        "tests/test_hostile.py",
    ],
    "agents/learner.py": [LEARNING_LOGIC, "tests/agents/test_agents.py"],
    "agents/networks.py": [LEARNING_LOGIC, "tests/agents/test_agents.py", "tests/test_hostile.py"],
    "agents/policy.py": [LEARNING_LOGIC, "tests/agents/test_agents.py", "tests/test_hostile.py"],
    "evaluation/baselines.py": [
        EVALUATION_LOGIC,
        "tests/evaluation/test_evaluation.py",
        "tests/envs/test_enroute_pair.py",
    ],
    "evaluation/intervals.py": ["tests/evaluation/test_intervals.py", EVALUATION_LOGIC, "tests/jobs/test_benchmark.py"],
    "evaluation/replay.py": [
        EVALUATION_LOGIC,
        "tests/report/test_pages.py",
        "tests/evaluation/test_evaluation.py",
        "tests/test_hostile.py",
        "tests/report/test_replay_browser.py",
    ],
    "parallel.py": ["tests/test_parallel.py", "tests/test_threads.py"],
}
for _m in ("envs/core.py", "envs/rewards.py", "agents/dgn.py", "agents/maddpg.py"):  # their functions: the same
    FUNCTION_TESTS.setdefault(_m, [ENV_LOGIC if _m.startswith("envs") else LEARNING_LOGIC, *KERNEL_TESTS[_m]])
"""``--functions`` tests of modules whose kernel tests (:data:`KERNEL_TESTS`) are not the right
ones for their plain functions, or that have no kernels; ``--functions all``: every function."""

MODULE = ROOT / "src" / "skysep" / "conflicts" / "sweep.py"
TESTS = KERNEL_TESTS["conflicts/sweep.py"]
DEPENDENTS: list[Path] = []
TIMEOUT_S = 300


class _Lift(cst.CSTTransformer):
    """Remove the decorators of top-level ``@njit`` functions (remembered by name)."""

    def __init__(self):
        self.decorators: dict[str, tuple[cst.Decorator, ...]] = {}

    def leave_FunctionDef(self, original, updated):
        names = {cst.Module([]).code_for_node(d.decorator) for d in original.decorators}
        if any(n.startswith("njit") for n in names):
            self.decorators[original.name.value] = tuple(original.decorators)
            return updated.with_changes(decorators=[])
        return updated


class _Restore(cst.CSTTransformer):
    def __init__(self, decorators):
        self.decorators = decorators

    def leave_FunctionDef(self, original, updated):
        if original.name.value in self.decorators:
            return updated.with_changes(decorators=list(self.decorators[original.name.value]))
        return updated


class Mutant(NamedTuple):
    name: str
    code: str  # the whole mutated module
    lines: range  # the mutated node's lines in the file
    function_lines: range  # its function's
    key: str  # the verdict's key: the function's own text in the file and its mutated form
    legacy_key: Callable[[], str]  # the key of records before the in-file key (libcst's rendering; slow)


def kernel_mutants(
    path: Path = MODULE, limit: int | None = None, functions: frozenset[str] = frozenset()
) -> list[Mutant]:
    """Every mutmut mutant inside an ``@njit`` function of ``path`` -- or, given ``functions``,
    inside those top-level functions and methods (plain ones too: mutmut checks those against every
    test that reaches them, minutes a survivor for the detector's entry points; here against the
    module's focused tests, a conservative verdict) -- the first ``limit``.

    A verdict's key is the function's text and its mutated form (mutmut's rule), so an edit
    elsewhere in the module keeps the verdicts of the functions it left alone."""
    lift = _Lift()
    source = path.read_text()
    lifted = cst.parse_module(source).visit(lift)
    # plain functions: mutmut's mutants of the source itself (mutmut skips the decorated kernels);
    # kernels: of the source with their decorators lifted, put back per mutant
    module, mutations, _, _ = create_mutations(str(path), source if functions else lifted.code)
    code = module.code
    positions = MetadataWrapper(module, unsafe_skip_copy=True).resolve(PositionProvider)
    line_start = [0]
    for line in code.splitlines(True):
        line_start.append(line_start[-1] + len(line))

    def offset(pos) -> int:
        return line_start[pos.line - 1] + pos.column

    out, count = [], {}
    for m in mutations:
        fn = m.contained_by_top_level_function
        if not isinstance(fn, cst.FunctionDef):
            continue
        if fn.name.value not in (functions or lift.decorators):
            continue
        if limit is not None and len(out) >= limit:
            break
        name = fn.name.value
        count[name] = count.get(name, 0) + 1
        old, new = module.code_for_node(m.original_node), module.code_for_node(m.mutated_node)
        at = offset(positions[m.original_node].start)  # the node's text may start a little before
        at = code.rfind(old, max(0, at - 40), at + len(old))  # its position (parentheses, whitespace)
        f0, f1 = offset(positions[fn].start), offset(positions[fn].end)
        if at < f0 or at + len(old) > f1:  # not found where it should be: libcst's way, slow
            spliced = module.deep_replace(m.original_node, m.mutated_node).code
            at, old, new = 0, code, spliced
        mutated = code[:at] + new + code[at + len(old) :]
        key = _sha("in-file\0" + code[f0:f1] + "\0" + mutated[f0 : f1 + len(new) - len(old)])
        if not functions:
            mutated = cst.parse_module(mutated).visit(_Restore(lift.decorators)).code

        def legacy(fn=fn, m=m) -> str:
            return _sha(
                module.code_for_node(fn) + "\0" + module.code_for_node(fn.deep_replace(m.original_node, m.mutated_node))
            )

        node, whole = positions[m.original_node], positions[fn]
        lines, function_lines = range(node.start.line, node.end.line + 1), range(whole.start.line, whole.end.line + 1)
        out.append(Mutant(f"{name}__kernel_{count[name]}", mutated, lines, function_lines, key, legacy))
    return out


def _plain_functions(path: Path) -> list[str]:
    """Names of the functions and methods of ``path`` that are not ``@njit`` kernels."""
    lift = _Lift()
    lifted = cst.parse_module(path.read_text()).visit(lift)
    _, mutations, _, _ = create_mutations(str(path), lifted.code)
    names = {
        m.contained_by_top_level_function.name.value
        for m in mutations
        if isinstance(m.contained_by_top_level_function, cst.FunctionDef)
    }
    return sorted(names - set(lift.decorators))


def _sha(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _dependent_kernel_modules(module: Path) -> list[Path]:
    """The other modules whose ``@njit`` code imports ``module`` (envs/core.py's fused kernel calls
    detection's ``_pair_scalar`` and kinematics' ``step_one``)."""
    dotted = ".".join(module.relative_to(ROOT / "src").with_suffix("").parts)
    parent, _, leaf = dotted.rpartition(".")
    out = []
    for other in sorted((ROOT / "src" / "skysep").rglob("*.py")):
        text = other.read_text()
        imports = "\n".join(ln for ln in text.splitlines() if ln.lstrip().startswith(("from ", "import ")))
        if other != module and "@njit" in text and (dotted in imports or f"from {parent} import {leaf}" in imports):
            out.append(other)
    return out


def _drop_stale_caches(scratch: Path) -> None:
    """numba's cache checks only a function's own file: a cached kernel of another module that calls
    the mutated one would run the code of whatever mutant was compiled into it first (a false
    survivor, or a false kill). Drop the dependents' cache entries before each mutant."""
    for dep in DEPENDENTS:
        for f in (scratch / "numba").glob(f"{dep.parent.name}_*/{dep.stem}.*"):
            f.unlink(missing_ok=True)


def _options(tests: list[str]) -> list[str]:
    """The pytest options (``--deselect=...``) among ``tests``."""
    return [t for t in tests if t.startswith("-")]


def _run_one(job, tests: list[str] | None = None):
    name, code, scratch = job
    verdict, _killer, dt = pytest_subprocess(
        Path(scratch),
        str(MODULE.relative_to(ROOT / "src" / "skysep")),
        code,
        TESTS if tests is None else tests,
        TIMEOUT_S,
        _drop_stale_caches,
    )
    return name, verdict, dt


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--module", default="conflicts/sweep.py", choices=sorted(set(KERNEL_TESTS) | set(FUNCTION_TESTS)))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--limit", type=int, default=None, help="Only the first N mutants (a smoke run).")
    ap.add_argument("--start", type=int, default=0, help="Skip the first K mutants (continue a --limit run).")
    ap.add_argument(
        "--out",
        type=Path,
        default=None,
        help="Results file (default .mutation/kernels-MODULE.json, a cache ignored by git). A mutant recorded there with the "
        "same mutated source is not run again: a stopped run continues where it stopped.",
    )
    ap.add_argument("--rerun", action="store_true", help="Run the mutants recorded in --out again.")
    ap.add_argument("--survivors", action="store_true", help="Run the recorded survivors again (after new tests).")
    ap.add_argument(
        "--names",
        default="",
        help="Comma-separated mutant names to run again (with their verdicts recorded), e.g. _pair_scalar__kernel_13.",
    )
    ap.add_argument("--only", action="store_true", help="Run only the --names mutants, nothing else unrecorded.")
    ap.add_argument(
        "--no-fork",
        action="store_true",
        help="With --functions: run every mutant in a fresh pytest process (the default forks a warmed one).",
    )
    ap.add_argument(
        "--confirm-all",
        action="store_true",
        help="Confirm fork survivors against every test (default: against the tests that executed the mutated lines).",
    )
    ap.add_argument(
        "--functions",
        default="",
        help="Comma-separated top-level functions to mutate instead of the "
        "kernels (e.g. _run,_brute: mutmut's slowest), against the same focused tests.",
    )
    args = ap.parse_args(argv)
    global MODULE, TESTS, DEPENDENTS
    functions = frozenset(f for f in args.functions.split(",") if f)
    MODULE = ROOT / "src" / "skysep" / args.module
    TESTS = FUNCTION_TESTS[args.module] if functions and args.module in FUNCTION_TESTS else KERNEL_TESTS[args.module]
    DEPENDENTS = _dependent_kernel_modules(MODULE)
    names = frozenset(n for n in args.names.split(",") if n)
    if functions == {"all"}:  # every top-level function and method that is not a numba kernel
        functions = frozenset(_plain_functions(MODULE))
    if not functions and "@njit" not in MODULE.read_text():
        ap.error(f"{args.module} has no @njit kernels: name its functions with --functions")
    stem = args.module.replace("/", "-").removesuffix(".py")
    out = args.out or ROOT / ".mutation" / (f"functions-{stem}.json" if functions else f"kernels-{stem}.json")
    mutants = kernel_mutants(MODULE, None if args.limit is None else args.start + args.limit, functions)[args.start :]
    original = MODULE.read_text()
    record = json.loads(out.read_text()) if out.is_file() else {}
    same_source = record.get("source_sha") == _sha(original)
    done = {} if args.rerun else record.get("mutants", {})  # name -> {"key", "sha", "verdict", "diff"}

    def recorded(mu: Mutant) -> bool:
        r = done.get(mu.name)
        if not r:
            return False
        if r.get("confirmed") is False:  # a fork survivor whose confirmation was cut short
            return False
        if r.get("key") == mu.key:  # unchanged function, same mutation
            return True
        if r.get("key") and not r.get("in_file"):  # a record keyed by libcst's rendering
            return r["key"] == mu.legacy_key()
        return "key" not in r and same_source and r.get("sha") == _sha(mu.code)  # the whole module's sha

    for mu in mutants:  # keep what still holds, under the current key
        if recorded(mu):
            done[mu.name].update(key=mu.key, in_file=True)
    current = {mu.name for mu in mutants}
    done = {n: r for n, r in done.items() if n not in current or r.get("in_file")}
    todo = [
        mu
        for mu in mutants
        if not recorded(mu) or (args.survivors and done[mu.name]["verdict"] == "survived") or mu.name in names
    ]
    if args.only:  # just these (a survivors' rerun in a module whose other mutants are not all run)
        todo = [t for t in todo if t.name in names]
    print(f"{len(mutants) - len(todo)} of {len(mutants)} already recorded in {out}", flush=True)
    mutants = todo
    # plain functions: a warmed process forks a child per mutant (runner.ForkRunner), its survivors
    # confirmed the plain way; kernels (recompiled from the mutated file): a fresh pytest each
    fork = bool(functions) and not args.no_fork
    logs = ROOT / ".mutation" / "fork-logs" / f"{stem}-{os.getpid()}"  # runs side by side keep apart
    runner = ForkRunner(TESTS, log_dir=logs) if fork and mutants else None
    scratches = [str(d) for d in make_scratches(args.workers, "skysep-kernels")]  # the tests as they are now

    def save():  # after every verdict, atomically: a killed run keeps what it checked
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_suffix(".tmp")
        tmp.write_text(json.dumps({"module": args.module, "source_sha": _sha(original), "mutants": done}, indent=1))
        os.replace(tmp, out)

    codes = {mu.name: mu.code for mu in mutants}
    keys = {mu.name: mu.key for mu in mutants}
    global TIMEOUT_S

    def record(n, v, dt, how="", confirmed=True):
        diff = "".join(difflib.unified_diff(original.splitlines(True), codes[n].splitlines(True), n=1))
        done[n] = {
            "key": keys[n],
            "in_file": True,
            "sha": _sha(codes[n]),
            "verdict": v,
            "diff": diff if v == "survived" else "",
        }
        if not confirmed:  # a fork survivor not yet run in a fresh process: a later run confirms it
            done[n]["confirmed"] = False
        save()
        print(f"{v:9s} {n} ({dt:.0f} s{how})", flush=True)

    try:
        if not mutants:
            pass
        elif runner is not None:
            dt = runner.warm(MODULE)
            TIMEOUT_S = max(300.0, 30.0 * dt)  # the confirmations' (a fresh process: imports, cache loads)
            dotted = "skysep." + ".".join(MODULE.relative_to(ROOT / "src" / "skysep").with_suffix("").parts)
            print(
                f"{len(mutants)} function mutants of {MODULE.relative_to(ROOT)}, forked, {args.workers} at once",
                flush=True,
            )
            runner.timeout = max(60.0, 8.0 * dt)
            jobs = [
                (mu.name, dotted, mu.code, mu.name.split("__kernel_")[0], runner.select(mu.lines, mu.function_lines))
                for mu in mutants
            ]
            unsure = []  # fork survivors (or mutants the fork could not apply): the plain way decides
            for n, v, _killer, dt in runner.run(jobs, workers=args.workers):
                if v in ("killed", "timeout"):
                    record(n, v, dt, ", forked")
                else:
                    unsure.append(n)
                    record(n, "survived", dt, f", forked: {v}; to confirm", confirmed=False)
            if unsure:
                print(f"confirming {len(unsure)} fork survivors in fresh processes", flush=True)
                # in a fresh process, against the tests the fork ran (those that executed the mutated
                # lines), or every test with --confirm-all (code run only in worker processes is
                # invisible to the warm-up's coverage: a survivor there may be a false one)
                chosen = {j[0]: j[4] for j in jobs}

                def confirm(n, scratch):
                    tests = None if args.confirm_all or chosen[n] is None else [*_options(TESTS), *chosen[n]]
                    return _run_one((n, codes[n], scratch), tests)

                for n, v, dt in map_on_scratches(confirm, unsure, scratches):
                    record(n, v, dt, ", confirmed in a fresh process")
        else:
            _, verdict, dt = _run_one(("baseline", original, scratches[0]))  # the tests pass on the copy itself
            if verdict != "survived":
                raise SystemExit(f"the kernel tests do not pass on the unmutated copy ({verdict}): fix that first")
            TIMEOUT_S = max(60.0, 4.0 * dt)  # a mutant that loops forever (a search bound moved) is killed by the clock
            print(f"baseline passes in {dt:.0f} s; a mutant's tests get {TIMEOUT_S:.0f} s", flush=True)
            print(
                f"{len(mutants)} {'function' if functions else 'kernel'} mutants of {MODULE.relative_to(ROOT)} to run, "
                f"{args.workers} workers",
                flush=True,
            )
            run = lambda mu, scratch: _run_one((mu.name, mu.code, scratch))  # noqa: E731
            for n, v, dt in map_on_scratches(run, mutants, scratches):
                record(n, v, dt)
    finally:
        for d in scratches:
            shutil.rmtree(d, ignore_errors=True)
        shutil.rmtree(logs, ignore_errors=True)
    save()
    print(json.dumps(Counter(r["verdict"] for r in done.values())), f"-> {out}")
    for name, r in done.items():
        if r["verdict"] == "survived":
            print(f"--- survived: {name}\n{r['diff']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
