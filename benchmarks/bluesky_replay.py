"""Fly skysep's exported .scn files in BlueSky itself and check that it does what they say.

Run by hand in a separate environment that holds BlueSky (it needs numpy < 2.4, so it is kept
out of skysep's own environment)::

    python3 -m venv /tmp/bsvenv && /tmp/bsvenv/bin/pip install "bluesky-simulator==1.1.1" "numpy<2.4"
    skysep generate uav --count 10 --agents 3 --seed 1 --out /tmp/uav --scn
    skysep generate enroute --count 20 --seed 1 --out /tmp/er --scn
    /tmp/bsvenv/bin/python benchmarks/bluesky_replay.py /tmp/uav /tmp/er

For every scenario of each folder (``scenarios.jsonl`` + ``scn/<id>.scn``) it loads the file
into headless BlueSky, compares the aircraft after the first step with the intended ones
(BlueSky's performance model alters aircraft outside their type's envelope: altitude, speed),
then flies it and records when BlueSky's own conflict detection first reports each intended
pair in loss of separation, against the intended t_los. This file imports nothing of skysep.
"""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

FT, KT = 0.3048, 1852.0 / 3600.0


def main(folders: list[str], tol_alt_ft: float = 5.0, tol_spd_kt: float = 1.0) -> int:
    os.chdir(tempfile.mkdtemp(prefix="bluesky-replay-"))  # BlueSky writes its output folders in cwd
    import bluesky as bs

    bs.init(mode="sim", detached=True)
    dt = bs.settings.simdt
    rows = []
    for folder in folders:
        folder = Path(folder)
        for line in (folder / "scenarios.jsonl").read_text(encoding="utf-8").split("\n"):
            if not line.strip():
                continue
            sc = json.loads(line)
            scn = folder / "scn" / f"{sc['id']}.scn"
            bs.sim.reset()
            bs.stack.stack(f"IC {scn}")
            bs.sim.step()
            want = {a["flight_id"].upper(): a for a in sc["aircraft"]}
            altered = set()

            def check_envelope():  # a performance model limit shows as a changed speed or level
                for k, fid in enumerate(bs.traf.id):
                    a = want[fid]
                    if abs(bs.traf.gs[k] / KT - a["gs_kt"]) > tol_spd_kt or (
                        a["vs_fpm"] == 0 and abs(bs.traf.alt[k] / FT - a["alt_ft"]) > tol_alt_ft
                    ):
                        altered.add(fid)

            pending = {(c["target"].upper(), c["intruder"].upper()): c["tlos_s"] for c in sc["conflicts"]}
            t_end = max(pending.values()) + 60.0
            first = {}
            check_envelope()
            while bs.sim.simt < t_end and len(first) < len(pending):
                bs.sim.step()
                if abs(bs.sim.simt - 30.0) < 0.5 * dt:
                    check_envelope()
                for a, b in bs.traf.cd.lospairs:
                    for key in ((a, b), (b, a)):
                        if key in pending and key not in first:
                            first[key] = bs.sim.simt
            n_ac = bs.traf.ntraf
            cd = bs.traf.cd
            zones = (
                float(np.mean(cd.rpz)) / 1852.0 if np.size(cd.rpz) else math.nan,
                float(np.mean(cd.hpz)) / FT if np.size(cd.hpz) else math.nan,
                float(np.mean(cd.dtlookahead)),
            )
            for key, tlos in pending.items():
                t = first.get(key, math.nan)
                rows.append((folder.name, sc["id"], key, tlos, t, t - tlos, len(altered), n_ac, zones))
    print(f"BlueSky {getattr(bs, '__version__', '1.1.1')}, simdt {dt} s")
    print(
        f"{'set':8s} {'scenario':14s} {'pair':16s} {'tlos':>7s} {'flown':>9s} {'error':>8s} {'altered':>8s}  zones (NM, ft, s)"
    )
    for r in rows:
        print(
            f"{r[0]:8s} {r[1]:14s} {r[2][0] + '-' + r[2][1]:16s} {r[3]:7.0f} {r[4]:9.2f} {r[5]:8.2f} "
            f"{r[6]:4d}/{r[7]:<4d} {r[8][0]:.4f} {r[8][1]:.0f} {r[8][2]:.0f}"
        )
    for name in sorted({r[0] for r in rows}):
        sel = [r for r in rows if r[0] == name]
        err = np.array([r[5] for r in sel])
        for lim, tmax in ((1.0, 15.0), (3.0, 120.0), (3.0, math.inf)):
            s = [abs(e) <= lim for r, e in zip(sel, err) if r[3] <= tmax]
            if s:
                print(f"{name}: t_los <= {tmax:g} s: {sum(s)}/{len(s)} intended LoS within {lim:g} s")
        scen = {r[1]: (r[6], r[7]) for r in sel}
        print(
            f"{name}: aircraft altered on load: {sum(a for a, _ in scen.values())} of "
            f"{sum(n for _, n in scen.values())}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
