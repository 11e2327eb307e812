"""Does ``csv_record_line`` count lines the same when its file is opened with ``newline=None``?

``traffic/tables.py::csv_record_line`` opens a CSV with ``newline=""`` (the csv module's rule) and
counts the file line each record starts on. mutmut's ``csv_record_line`` 2 and 5 open it with
universal-newline translation instead (issue #13's mutation check: they survive). Both modes split
lines at ``\\n``, ``\\r`` and ``\\r\\n``; only the translation of the terminators differs, and the
count reads only where records start. This script compares the real function with the variant on
random files built from every terminator and its pairings, quoted fields holding each, empty
fields, blank lines and a BOM, and prints how many files gave a different answer (0 means the
search found no input that tells the variant from the real one; a search, not a proof).

    .venv/bin/python tools/mutation/csv_line_newline.py [--files 20000] [--seed 1]
"""

from __future__ import annotations

import argparse
import inspect
import random
import sys
import tempfile
import textwrap
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "src"))

from skysep.traffic import tables  # noqa: E402

PIECES = ["a", "b,c", '"q\rq"', '"q\r\nq"', '"q\nq"', '"\r"', '"\n\n"', "", 'x"y', '"a,b"', " "]
ENDS = ["\n", "\r", "\r\n", "\n\r", "\r\r\n", "\n\n"]


def variant():
    """``csv_record_line`` with its file opened ``newline=None`` (the function's own source, changed)."""
    src = textwrap.dedent(inspect.getsource(tables.csv_record_line))
    old = 'open(path, newline="", encoding="utf-8-sig")'
    assert src.count(old) == 1, "csv_record_line's open() changed: update this script"
    scope: dict = {}
    exec(compile(src.replace(old, 'open(path, newline=None, encoding="utf-8-sig")'), "<variant>", "exec"), scope)
    return scope["csv_record_line"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--files", type=int, default=20000)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    rng = random.Random(args.seed)
    other = variant()
    differ = 0
    with tempfile.TemporaryDirectory() as d:
        path = str(Path(d) / "t.csv")
        for _ in range(args.files):
            rows = [rng.choice(PIECES) + rng.choice(ENDS) for _ in range(rng.randint(1, 7))]
            text = rng.choice(["", "\ufeff"]) + "h1,h2" + rng.choice(ENDS) + "".join(rows)
            Path(path).write_bytes(text.encode("utf-8"))
            for record in range(len(rows) + 1):
                if tables.csv_record_line(path, record) != other(path, record):
                    differ += 1
                    if differ <= 3:
                        print(f"differs: {text!r} record {record}")
    print(f"{args.files} files: {differ} answers differ between newline='' and newline=None")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
