"""Make skysep's offline basemap (``src/skysep/report/data/countries-10m.json.gz``) from the
npm package ``world-atlas`` 2.0.2 (Natural Earth 4.1.0 Admin 0 countries, 1:10m, as TopoJSON; ISC
licence, Natural Earth itself is public domain):

    npm pack world-atlas@2.0.2 && tar xzf world-atlas-2.0.2.tgz
    python3 tools/basemap.py package/countries-10m.json

Kept: the topology's quantisation transform, its arcs (delta-encoded integers, as published) and
which arcs are coastline (those of the ``land`` object) -- every other arc is a land border.
"""

import gzip
import json
import sys
from pathlib import Path

OUT = Path(__file__).resolve().parents[1] / "src/skysep/report/data/countries-10m.json.gz"


def _arc_ids(geometry, out: set) -> None:
    arcs = geometry.get("arcs", [])
    stack = [arcs]
    while stack:
        a = stack.pop()
        if isinstance(a, int):
            out.add(a if a >= 0 else ~a)
        else:
            stack.extend(a)


def main(src: str) -> None:
    topo = json.loads(Path(src).read_text(encoding="utf-8"))
    coast: set = set()
    for g in topo["objects"]["land"]["geometries"]:
        _arc_ids(g, coast)
    data = {
        "source": "Natural Earth 4.1.0 Admin 0 countries 1:10m, via world-atlas 2.0.2 (TopoJSON)",
        "transform": topo["transform"],
        "arcs": topo["arcs"],
        "coast": sorted(coast),
    }
    raw = json.dumps(data, separators=(",", ":")).encode()
    OUT.write_bytes(gzip.compress(raw, 9, mtime=0))
    print(f"wrote {OUT}: {len(topo['arcs'])} arcs ({len(coast)} coastline), {OUT.stat().st_size:,} bytes")


if __name__ == "__main__":
    main(sys.argv[1])
