"""Print the diff of named mutants of a module (the survivors a run lists), to read them.

.venv/bin/python tools/mutation/show.py envs/gymnasium.py NAME [NAME ...]
.venv/bin/python tools/mutation/show.py envs/gymnasium.py --survivors   # every recorded survivor
"""

from __future__ import annotations

import difflib
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from kernels import _plain_functions, kernel_mutants  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def main(argv: list[str]) -> int:
    module, names = argv[0], argv[1:]
    path = ROOT / "src" / "skysep" / module
    if names == ["--survivors"]:
        record = ROOT / ".mutation" / f"functions-{module.removesuffix('.py').replace('/', '-')}.json"
        data = json.loads(record.read_text())["mutants"]
        names = [k for k, v in data.items() if v.get("verdict") == "survived"]
    source = path.read_text().splitlines(keepends=True)
    mutants = {m.name: m for m in kernel_mutants(path, functions=frozenset(_plain_functions(path)))}
    for name in names:
        m = mutants.get(name)
        if m is None:
            print(f"{name}: no such mutant")
            continue
        diff = difflib.unified_diff(source, m.code.splitlines(keepends=True), n=0, lineterm="")
        print(f"== {name}")
        print("".join(line for line in list(diff)[2:] if not line.startswith("@@")).rstrip())
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
