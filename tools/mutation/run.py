#!/usr/bin/env python3
"""The mutation check of skysep (not CI: hours on 2 cores): ``python3 dev.py mutate [MODULE ...]
[--survivors|--rerun]`` sets up ``.venv`` with the ``test,mutate`` extras and runs this file in it.

mutmut 3.8.1 mutates the numeric core (``[tool.mutmut]`` in pyproject.toml); the numba kernels,
which mutmut leaves alone, go through :mod:`kernels` (``tools/mutation/kernels.py``). Verdicts are
a cache in ``.mutation/`` (ignored by git): a stopped run continues in the same checkout, a new
checkout starts over. The scores and every survivor's reason are the documents
``docs/mutation-scores.md`` and ``docs/mutation-equivalents.md``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
VENV = ROOT / ".venv"


def _bin(name: str) -> Path:
    sub = "Scripts" if os.name == "nt" else "bin"
    return VENV / sub / (name + (".exe" if os.name == "nt" else ""))


MUTATE_SCOPE = (
    "conflicts",
    "complexity",
    "scenarios/creconf.py",
    "scenarios/uav.py",
    "scenarios/io.py",
    "scenarios/scn.py",
    "traffic",
)
"""What ``dev.py mutate`` mutates by default (``[tool.mutmut] only_mutate`` says the same)."""


def _mutant_pattern(module: str) -> str:
    """``conflicts/detection.py``, ``src/skysep/conflicts/detection.py`` or ``skysep.conflicts.detection``
    -> mutmut's mutant-name pattern ``skysep.conflicts.detection.*``."""
    m = module.strip().removeprefix("src/").removeprefix("skysep/").removeprefix("skysep.").removesuffix(".py")
    return "skysep." + m.strip("/").replace("/", ".") + ".*"


HEADER = """# Mutation scores

The table of the latest `python3 dev.py mutate` run (written by `tools/mutation/run.py` from its
verdict cache, `.mutation/`). Killed counts timeouts and crashes; every survivor's reason is in
`mutation-equivalents.md`; how to run the check: `mutation.md`.

"""

RECORDS = ROOT / ".mutation"
"""The verdict cache (ignored by git): copies of mutmut's result files (``.mutation/mutmut/**/*.py.meta``,
of ``mutants/**/*.py.meta``, which mutmut may regenerate) and ``kernels.py``'s records
(``.mutation/kernels-*.json``, ``functions-*.json``). The copies are put back before mutmut runs; mutmut
keeps the verdict of every mutant whose function's source is unchanged (it compares the function
hashes that the file holds)."""


def restore_records() -> int:
    """Put the tracked copies of mutmut's result files where mutmut looks (only those missing there)."""
    import shutil

    n = 0
    for kept in sorted((RECORDS / "mutmut").rglob("*.py.meta")):
        target = ROOT / "mutants" / kept.relative_to(RECORDS / "mutmut")
        if not target.exists():
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(kept, target)
            n += 1
    return n


def save_records() -> int:
    """Copy mutmut's result files into ``.mutation/mutmut/`` (each atomically: written beside, then renamed)."""
    n = 0
    for meta in sorted((ROOT / "mutants" / "src").rglob("*.py.meta")):
        target = RECORDS / "mutmut" / meta.relative_to(ROOT / "mutants")
        data = meta.read_bytes()
        if target.is_file() and target.read_bytes() == data:
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(target.name + ".tmp")
        tmp.write_bytes(data)
        os.replace(tmp, target)
        n += 1
    return n


def mutation_scores() -> list[tuple[str, dict[str, int]]]:
    """Per module: mutmut's verdicts counted from its result files (``.mutation/mutmut/**/*.py.meta``,
    the tracked copies of ``mutants/**/*.py.meta``)."""
    import json

    names = {
        1: "killed",
        0: "survived",
        33: "no tests",
        5: "no tests",
        34: "skipped",
        35: "suspicious",
        36: "timeout",
        24: "timeout",
        -24: "timeout",
        152: "timeout",
        255: "timeout",
        -11: "crashed",
        -9: "crashed",
        None: "not checked",
    }
    rows = []
    for meta in sorted((RECORDS / "mutmut" / "src").rglob("*.py.meta")):
        codes = json.loads(meta.read_text())["exit_code_by_key"].values()
        if not codes:
            continue
        count: dict[str, int] = {}
        for c in codes:
            k = names.get(c, f"exit {c}")
            count[k] = count.get(k, 0) + 1
        rows.append((str(meta.relative_to(RECORDS / "mutmut" / "src")).removesuffix(".meta"), count))
    return rows


KERNEL_MODULES = ("conflicts/sweep.py", "conflicts/pairs.py", "traffic/kinematics.py")
"""Modules of the mutation scope with numba kernels (``tools/mutation/kernels.py`` also takes
``envs/core.py``, outside mutmut's scope)."""


def _mutmut_targets(module: str, rerun: bool = False, survivors: bool = False) -> list[str]:
    """What to hand ``mutmut run`` for ``module``: mutmut re-checks every mutant it is *named*, so a
    module it has mutated before gets only the names without a verdict (and, with ``survivors``,
    the survivors and those no test reached: after new tests); a new one (or ``rerun``) gets the
    pattern (all its mutants).
    mutmut drops the verdicts of functions whose source changed when it regenerates, at the start
    of a run: :func:`mutate` asks again after each run, and names one killed mutant of a module
    whose source is newer than mutmut's record so that a run happens."""
    import json

    pattern = _mutant_pattern(module)
    rel = pattern.removesuffix(".*").replace(".", "/")
    sources = (
        [ROOT / "src" / (rel + ".py")]
        if (ROOT / "src" / (rel + ".py")).is_file()
        else sorted((ROOT / "src" / rel).rglob("*.py"))
    )
    names, stale = [], []
    for source in sources:
        meta = ROOT / "mutants" / source.relative_to(ROOT).with_name(source.name + ".meta")
        if rerun or not meta.is_file():
            return [pattern]
        codes = json.loads(meta.read_text())["exit_code_by_key"]
        names += [k for k, v in codes.items() if v is None or (survivors and v in (0, 5, 33))]  # 5, 33: no tests
        if meta.stat().st_mtime < source.stat().st_mtime:
            stale += [k for k, v in codes.items() if v == 1][:1]
    return names or stale


def score_table() -> str:
    """The per-module scores (mutmut's records and kernels.py's) as a Markdown table,
    also written to ``docs/mutation-scores.md``."""
    import json

    lines = ["| module | mutants | killed | survived | no tests | score |", "|---|---|---|---|---|---|"]
    for module, c in mutation_scores():
        total = sum(c.values()) - c.get("not checked", 0)
        if total == 0:
            continue
        killed = c.get("killed", 0) + c.get("timeout", 0) + c.get("crashed", 0)
        lines.append(
            f"| {module} | {total} | {killed} | {c.get('survived', 0)} | {c.get('no tests', 0)} | "
            f"{killed / total:.1%} |"
        )
    for kfile in sorted(RECORDS.glob("[kf]*-*.json")):  # kernels.py's records
        if not kfile.stem.startswith(("kernels-", "functions-")):
            continue
        verdicts = [r["verdict"] for r in json.loads(kfile.read_text()).get("mutants", {}).values()]
        if verdicts:
            killed = sum(v in ("killed", "timeout") or v.startswith("error -") for v in verdicts)  # -N: a signal
            what = "numba kernels" if kfile.stem.startswith("kernels-") else "functions"
            lines.append(
                f"| {kfile.stem} ({what}) | {len(verdicts)} | {killed} | "
                f"{verdicts.count('survived')} | 0 | {killed / len(verdicts):.1%} |"
            )
    for nfile in sorted(RECORDS.glob("named-*.json")):  # named.py's written-out bugs
        sys.path.insert(0, str(Path(__file__).parent))
        import named

        rec = json.loads(nfile.read_text())
        verdicts = [rec[m[0]]["verdict"] for m in named.MUTANTS if m[0] in rec]
        if verdicts:
            killed = sum(v in ("killed", "timeout") for v in verdicts)
            lines.append(
                f"| {nfile.stem} (written-out bugs, {nfile.stem.split('-', 1)[1]} tests) | {len(verdicts)} | {killed} | "
                f"{verdicts.count('survived')} | 0 | {killed / len(verdicts):.1%} |"
            )
    text = "\n".join(lines)
    if len(lines) == 2:  # no verdicts in this checkout's cache: keep the document as it is
        return text
    doc = ROOT / "docs" / "mutation-scores.md"
    tmp = doc.with_name(doc.name + ".tmp")
    tmp.write_text(HEADER + text + "\n")
    os.replace(tmp, doc)
    return text


def _run_mutmut(modules: list[str], rerun: bool, survivors: bool) -> tuple[int, set[str]]:
    rc, tried = 0, set()
    for _ in range(3):  # a run may reset the verdicts of changed functions: take those next
        targets = [
            t
            for m in (modules or MUTATE_SCOPE)
            for t in _mutmut_targets(m, rerun and not tried, survivors and not tried)
        ]
        targets = [t for t in targets if t not in tried]
        if not targets:
            break
        tried.update(targets)
        rc = subprocess.run([str(_bin("mutmut")), "run", *targets], cwd=ROOT).returncode
        if rc != 0:
            # "failed to collect stats": a test fails with mutmut's trampolines in place (one that
            # inspects call frames, say; mark it mutation_slow). This runs the selection that way:
            print(
                "mutmut stopped; to see a test that fails under its trampolines: cd mutants && "
                "MUTANT_UNDER_TEST= PYTHONPATH=src ../.venv/bin/python -m pytest -m 'not mutation_slow' "
                "<the files of [tool.mutmut] pytest_add_cli_args_test_selection>",
                flush=True,
            )
            break
    return rc, tried


LEARNING_SCOPE = (
    "envs/shield.py",
    "envs/observations.py",
    "envs/core.py",
    "envs/uav_compound.py",
    "envs/enroute_pair.py",
    "training.py",
    "evaluation/rollout.py",
    "evaluation/episodes.py",
)
"""The learning half (issue 30): mutmut's operators on every plain function of these modules,
each mutant against the module's focused tests (``kernels.py --functions all``, its
``FUNCTION_TESTS``), and ``named.py``'s written-out bugs; ``dev.py mutate learning`` runs them all,
``dev.py mutate envs/shield.py`` one. Not part of the default (numeric core) run: hours."""


def _learning(modules: list[str], extra: list[str]) -> int:
    """``kernels.py --functions all`` on each learning module asked, then the named mutants."""
    rc = 0
    for module in modules:
        cmd = [
            str(_bin("python")),
            str(Path(__file__).with_name("kernels.py")),
            "--module",
            module,
            "--functions",
            "all",
        ]
        rc = subprocess.run([*cmd, *extra], cwd=ROOT).returncode or rc
    if "learning" in sys.argv or not modules:
        rc = subprocess.run([str(_bin("python")), str(Path(__file__).with_name("named.py"))], cwd=ROOT).returncode or rc
    return rc


def mutate(modules: list[str]) -> int:
    """Run mutmut on ``modules`` (default: the numeric core), then print the score per module.
    A crashed (signal) or timed-out mutant counts as killed: the tests did not pass with it.
    ``learning`` or a module of :data:`LEARNING_SCOPE`: the learning half's check instead."""
    rerun, survivors = "--rerun" in modules, "--survivors" in modules
    modules = [m for m in modules if m not in ("--rerun", "--survivors")]
    learning = [
        m for m in modules if m == "learning" or m.removeprefix("src/").removeprefix("skysep/") in LEARNING_SCOPE
    ]
    if learning:
        asked = (
            LEARNING_SCOPE
            if "learning" in learning
            else [m.removeprefix("src/").removeprefix("skysep/") for m in learning]
        )
        rc = _learning(list(asked), ["--rerun"] if rerun else (["--survivors"] if survivors else []))
        print(score_table())
        return rc
    restored = restore_records()
    if restored:
        print(f"{restored} result files of mutmut put back from {RECORDS.relative_to(ROOT)}/", flush=True)
    try:
        rc, tried = _run_mutmut(modules, rerun, survivors)
    finally:  # an interrupted run keeps what it checked
        save_records()
    if not tried:
        print("every mutant of these modules has a verdict already (--rerun checks them again)")
    # mutmut leaves decorated functions alone: the numba kernels go through tools/mutate_kernels.py
    asked = [_mutant_pattern(m).removesuffix(".*") for m in (modules or MUTATE_SCOPE)]
    for kernel_module in KERNEL_MODULES:
        dotted = _mutant_pattern(kernel_module).removesuffix(".*")
        if any(dotted == a or dotted.startswith(a + ".") for a in asked):
            extra = ["--rerun"] if rerun else (["--survivors"] if survivors else [])
            rc = (
                subprocess.run(
                    [
                        str(_bin("python")),
                        str(Path(__file__).with_name("kernels.py")),
                        "--module",
                        kernel_module,
                        *extra,
                    ],
                    cwd=ROOT,
                ).returncode
                or rc
            )
    print(score_table())
    print("survivors: .venv/bin/mutmut results; one: .venv/bin/mutmut show NAME; kernels: .mutation/kernels-*.json")
    return rc


if __name__ == "__main__":
    sys.exit(mutate(sys.argv[1:]))
