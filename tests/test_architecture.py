"""The package keeps its shape (docs/architecture.md): every import, at module level or inside a
function, points down the layers; agents never import envs; report computes nothing of its own
(it imports no layer that simulates or learns); no private name is imported across modules; and
the jobs are the only modules that write an output folder as a unit. Read from the source with
``ast``, so a wrong import fails here before it tangles the layers."""

from __future__ import annotations

import ast
from pathlib import Path

import skysep

PACKAGE = Path(skysep.__file__).parent

LAYERS = [
    {"units", "geo", "atmosphere"},
    {"traffic"},
    {"conflicts"},
    {"complexity"},
    {"scenarios"},
    {"envs"},
    {"agents"},
    {"evaluation"},
    {"training", "imitation"},
    {"report"},
    {"interop"},
    {"jobs"},
    {"cli"},
]
"""Layers from the bottom up; a module imports only from its own layer or those before it."""

INFRASTRUCTURE = {
    "parallel",
    "files",
    "resources",
    "config",
    "errors",
    "extras",
    "_jit",
    "progress",
    "policies",
    "__init__",
}
"""Used by every layer, importing none of them."""

FORBIDDEN = {
    "agents": {"envs"},  # agents see spaces, arrays and tensors only
    "report": {"envs", "agents", "training", "evaluation", "scenarios", "conflicts", "complexity"},  # plots from tables
}


def _unit(module: str) -> str:
    """``skysep.envs.core`` -> ``envs``; ``skysep.training`` -> ``training``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _layer(unit: str) -> int | None:
    return next((k for k, layer in enumerate(LAYERS) if unit in layer), None)


def _imports():
    """(importing module, imported module, imported names, line) for every skysep import in the package."""
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        me = ".".join(rel.parts).removesuffix(".__init__")
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module == "skysep":  # from skysep import units, ...
                for a in node.names:
                    yield me, "skysep" if a.name.startswith("__") else f"skysep.{a.name}", [], node.lineno
            elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("skysep"):
                yield me, node.module, [a.name for a in node.names], node.lineno
            elif isinstance(node, ast.Import):
                for a in node.names:
                    if a.name.startswith("skysep"):
                        yield me, a.name, [], node.lineno


def test_the_map_knows_every_module():
    units = {_unit(".".join(p.relative_to(PACKAGE.parent).with_suffix("").parts)) for p in PACKAGE.rglob("*.py")}
    unknown = sorted(u for u in units if _layer(u) is None and u not in INFRASTRUCTURE)
    assert not unknown, f"modules outside the map (add them to a layer): {unknown}"


def test_every_import_points_down_the_layers():
    upward = []
    for me, target, _, line in _imports():
        a, b = _unit(me), _unit(target)
        if a == b or (b in INFRASTRUCTURE and b != "__init__") or target == "skysep":  # skysep.__version__
            continue
        if a in INFRASTRUCTURE and a != "__init__":
            upward.append(f"{me}:{line} (infrastructure) imports {target}")
            continue
        if a == "__init__":  # the package's front door re-exports the core API
            assert b in ("units", "traffic", "conflicts"), f"skysep/__init__.py imports {target}"
            continue
        la, lb = _layer(a), _layer(b)
        if lb is None or la is None or lb > la:
            upward.append(f"{me}:{line} imports {target}")
    assert not upward, "imports against the layers:\n" + "\n".join(upward)


def test_agents_never_import_envs_and_report_computes_nothing():
    bad = [
        f"{me}:{line} imports {target}"
        for me, target, _, line in _imports()
        if _unit(target) in FORBIDDEN.get(_unit(me), ())
    ]
    assert not bad, "\n".join(bad)


def test_no_private_name_is_imported_across_modules():
    bad = [
        f"{me}:{line} imports {n} from {target}"
        for me, target, names, line in _imports()
        for n in names
        if n.startswith("_") and target != me
    ]
    assert not bad, "\n".join(bad)


def test_the_checker_sees_a_wrong_import():
    """The walk above really finds imports: the CLI imports the jobs, the jobs the layers below."""
    found = {(me, target) for me, target, _, _ in _imports()}
    assert ("skysep.jobs.evaluate", "skysep.envs.registry") in found
    assert ("skysep.training", "skysep.agents.learner") in found
    assert any(me == "skysep.cli" and target.startswith("skysep.jobs.") for me, target in found)
    assert _layer("agents") > _layer("envs") and "envs" in FORBIDDEN["agents"]


def test_only_the_jobs_write_an_output_folder():
    """Every ``atomic_dir`` (an output folder written as one unit) is opened by a job."""
    writers = set()
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "atomic_dir":
                writers.add(path.relative_to(PACKAGE).parts[0])
    assert writers == {"jobs"}, writers
