"""BlueSky ``.scn`` export and import of skysep scenarios.

:func:`to_scn` writes what BlueSky 1.1.1, really run, flies as intended:

- ``ASAS ON`` first (``IC`` switches BlueSky's detection off, and ``ASAS ON`` resets the zones),
  then ``ZONER``/``ZONEDH``/``DTLOOK`` with the scenario's minima;
- one ``CRE acid,type,lat,lon,hdg,alt,spd`` per aircraft, intruders included (speed as CAS in
  kt through the ISA, as BlueSky's CRE expects; heading = track, no wind). BlueSky's own
  ``CRECONFS`` places intruders with its *configured default* protected zone (settings
  ``asas_pzr``, 5 NM), not the file's ``ZONER``, so it is written only as a comment
  ``# skysep-conflict: CRECONFS ...`` that records the intended conflict for skysep's reader;
- for a climbing or descending aircraft ``ALT acid,target,vs``: BlueSky ignores ``VS`` without
  an altitude target. The target is where the vertical speed leads in
  :data:`SCN_ALT_HORIZON_S` seconds (clipped to 0 .. 100,000 ft).

Replays in BlueSky match skysep's own prediction closely for short look-aheads only: BlueSky
flies constant-track (rhumb-line) paths and skysep great circles. Measured with
``benchmarks/bluesky_replay.py``: t_los 60-120 s within 0.5 s and 0.1 NM, but at 1200 s up to
31 s and a median 1.4 NM off. The export's header comment says so.

:func:`from_scn` reads CRE, CRECONFS, HDG, SPD, ALT, VS, DEL and the zone commands at t = 0 with
BlueSky's semantics: ``ALT`` sets a target (the aircraft climbs towards it at the ``ALT``/``VS``
rate, default 1500 fpm), ``VS`` alone does not make an aircraft climb, and a ``CRECONFS`` command
places its intruder with BlueSky's default zone (``bluesky_pzr_nm``/``bluesky_pzh_ft``), whatever
``ZONER`` says. Any other command, or a timed one, is a warning naming the line.
"""

from __future__ import annotations

import math
import re
import warnings
from pathlib import Path

import numpy as np

from skysep import atmosphere, units
from skysep.errors import InputError
from skysep.files import write_text
from skysep.scenarios.io import MINIMA_KEYS, SCHEMA, VERSION
from skysep.scenarios.scenario import IntendedConflict, Scenario
from skysep.traffic.state import PHYSICAL_LIMITS, TrafficState


def _cas_kt(gs_ms, alt_m):
    return float(atmosphere.tas_to_cas(gs_ms, alt_m) / units.KT)


SCN_ALT_HORIZON_S = 3600.0
"""``ALT`` targets of climbing/descending aircraft: where their vertical speed leads in this time."""
_CONFLICT_TAG = "# skysep-conflict: "
_CONFLICT_PREFIX = _CONFLICT_TAG + "CRECONFS "
_DEFAULT_CLIMB_FPM = 1500.0


def to_scn(s: Scenario) -> str:
    """The scenario as BlueSky .scn text (see the module docstring)."""
    st = s.state
    a = st.to_aviation()
    lines = [
        f"# skysep scenario {s.id} ({SCHEMA} v{VERSION}, generator {s.generator}, seed {s.seed})",
        "# BlueSky flies rhumb lines, skysep great circles: intended conflicts replay within ~0.5 s",
        "# and 0.1 NM for t_los <= 120 s, but up to ~30 s and ~1.4 NM off at t_los = 1200 s.",
        "00:00:00.00>ASAS ON",
    ]
    # each minimum the scenario states (every key of a scenario file's minima is optional): a
    # missing one leaves BlueSky's own setting
    for key, cmd, fmt in (("rpz_nm", "ZONER", ".9f"), ("hpz_ft", "ZONEDH", ".3f"), ("lookahead_s", "DTLOOK", "g")):
        if key in (s.minima or {}):
            lines.append(f"00:00:00.00>{cmd} {s.minima[key]:{fmt}}")
    made = {c.intruder: c for c in s.conflicts}
    for k in range(st.n):
        fid = str(a["flight_id"][k])
        cre = (
            f"00:00:00.00>CRE {fid},{a['type'][k] or 'B744'},{a['lat'][k]:.9f},{a['lon'][k]:.9f},"
            f"{a['trk_deg'][k]:.6f},{a['alt_ft'][k]:.3f},{_cas_kt(st.gs[k], st.alt[k]):.6f}"
        )
        c = made.get(fid)
        if c is not None:
            args = [fid, a["type"][k] or "B744", c.target, f"{c.angle_deg:.6f}", f"{c.dcpa_nm:.6f}", f"{c.tlos_s:g}"]
            if c.dh_ft is not None or c.intruder_gs_kt is not None:
                args += [
                    f"{c.dh_ft:g}" if c.dh_ft is not None else "0",
                    f"{c.tlosv_s:g}" if c.tlosv_s is not None else f"{c.tlos_s:g}",
                ]
            if c.intruder_gs_kt is not None:
                args.append(f"{_cas_kt(c.intruder_gs_kt * units.KT, st.alt[k]):.6f}")
            lines.append(_CONFLICT_PREFIX + ",".join(args))
        lines.append(cre)
        if a["vs_fpm"][k] != 0.0:
            hi = PHYSICAL_LIMITS["alt_ft"][1]  # a target the reader accepts
            target = min(max(a["alt_ft"][k] + a["vs_fpm"][k] * SCN_ALT_HORIZON_S / 60.0, 0.0), hi)
            lines.append(f"00:00:00.00>ALT {fid},{target:.3f},{abs(a['vs_fpm'][k]):.6f}")
    return "\n".join(lines) + "\n"


def write_scn(s: Scenario, path: str | Path) -> Path:
    """Write :func:`to_scn` atomically."""
    return write_text(to_scn(s), path)


_TIME = re.compile(r"^\s*(\d+):(\d+):(\d+(?:\.\d*)?)\s*>\s*(.*)$")


def _alt_ft(tok: str, where: str) -> float:
    t = tok.strip().upper()
    try:
        v = float(t[2:]) * 100.0 if t.startswith("FL") else float(t)
    except ValueError:
        raise InputError(f"{where}: altitude {tok!r}: expected feet or FLnnn") from None
    lo, hi = PHYSICAL_LIMITS["alt_ft"]
    if not (math.isfinite(v) and lo <= v <= hi):
        raise InputError(f"{where}: altitude {tok!r}: expected {lo:g} to {hi:g} ft")
    return v


def _float(tok: str, where: str, what: str, lo: float = -math.inf, hi: float = math.inf) -> float:
    try:
        v = float(tok)
    except ValueError:
        raise InputError(f"{where}: {what} {tok!r}: expected a number (decimal degrees for positions)") from None
    if not math.isfinite(v):
        raise InputError(f"{where}: {what} {tok!r}: expected a finite number")
    if not lo <= v <= hi:
        raise InputError(f"{where}: {what} {tok!r}: expected a value in [{lo:g}, {hi:g}]")
    return v


def _speed_tas(tok: str, alt_m: float, where: str) -> float:
    v = _float(tok, where, "speed", 0.0, PHYSICAL_LIMITS["gs_kt"][1])
    if 0 < v < 1:  # BlueSky reads a speed below 1 as a Mach number
        return float(atmosphere.mach_to_tas(v, alt_m))
    tas = float(atmosphere.cas_to_tas(v * units.KT, alt_m))
    # at_most: a CAS of 2000 kt at 0 ft is 2000 kt TAS, whatever the rounding of the conversion
    if not (math.isfinite(tas) and units.at_most(tas, PHYSICAL_LIMITS["gs_kt"][1] * units.KT)):
        raise InputError(
            f"{where}: speed {tok!r}: a CAS of {v:g} kt is beyond {PHYSICAL_LIMITS['gs_kt'][1]:g} kt true airspeed"
        )
    return tas


def from_scn(
    path: str | Path, scenario_id: str | None = None, bluesky_pzr_nm: float = 5.0, bluesky_pzh_ft: float = 1000.0
) -> Scenario:
    """Read a BlueSky .scn file (t = 0 commands) into a Scenario; see the module docstring.

    ``bluesky_pzr_nm``/``bluesky_pzh_ft``: the protected zone BlueSky's ``CRECONFS`` places
    intruders with (its settings ``asas_pzr``/``asas_pzh``; BlueSky's defaults 5 NM / 1000 ft).
    """
    from skysep.scenarios.creconf import creconf

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    ac: dict[str, dict] = {}
    conflicts = []
    minima = {"rpz_nm": 5.0, "hpz_ft": 1000.0, "lookahead_s": 300.0}
    tagged = []  # (where, args) of skysep-conflict comments: intended conflicts, resolved at the end
    from skysep.files import read_text

    for n, raw in enumerate(read_text(path).splitlines(), 1):
        where = f"{path}: line {n}"
        if raw.startswith(_CONFLICT_PREFIX):
            tagged.append((where, [p for p in re.split(r"[,\s]+", raw[len(_CONFLICT_PREFIX) :].strip()) if p]))
            continue
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        m = _TIME.match(line)
        t = 0.0
        if m:
            if max(len(m.group(1)), len(m.group(2)), len(m.group(3))) > 12:  # int/float conversion limits
                raise InputError(f"{where}: time stamp {line.split('>', 1)[0][:40]}...: out of range")
            t = int(m.group(1)) * 3600 + int(m.group(2)) * 60 + float(m.group(3))
            line = m.group(4)
        parts = [p for p in re.split(r"[,\s]+", line.strip()) if p]
        if not parts:
            continue
        cmd, args = parts[0].upper(), parts[1:]
        if t > 0:
            warnings.warn(f"{where}: {cmd} at t = {t:g} s ignored (only t = 0 is imported)", stacklevel=2)
            continue

        def need(k):
            if len(args) < k:
                raise InputError(f"{where}: {cmd} needs {k} arguments, got {len(args)}")

        def known(fid):
            if fid.upper() not in ac:
                raise InputError(f"{where}: {cmd}: unknown aircraft {fid!r}")
            return ac[fid.upper()]

        if cmd == "CRE":
            need(7)
            alt_m = _alt_ft(args[5], where) * units.FT
            ac[args[0].upper()] = {
                "id": args[0].upper(),
                "type": args[1].upper(),
                "lat": _float(args[2], where, "latitude", -90, 90),
                "lon": _float(args[3], where, "longitude", -180, 180),
                "trk": _float(args[4], where, "heading", -360, 360),
                "alt": alt_m,
                "gs": _speed_tas(args[6], alt_m, where),
                "vs": 0.0,
                "selalt": alt_m,
                "selvs": None,
            }
        elif cmd == "CRECONFS":
            need(6)
            tgt = known(args[2])
            if args[0].upper() == tgt["id"]:
                raise InputError(f"{where}: CRECONFS: {args[0]!r} cannot be its own intruder")
            if args[0].upper() in ac:
                raise InputError(f"{where}: CRECONFS: aircraft {args[0]!r} exists already")
            dpsi = _float(args[3], where, "dpsi", -360, 360)
            dcpa = _float(args[4], where, "dcpa", 0, 1000)
            tlosh = _float(args[5], where, "tlosh", 0, 86_400)
            dh = _float(args[6], where, "dH") if len(args) > 6 else None
            tlosv = _float(args[7], where, "tlosv") if len(args) > 7 else None
            tstate = TrafficState.from_aviation(
                [tgt["id"]],
                [tgt["lat"]],
                [tgt["lon"]],
                [tgt["alt"] / units.FT],
                [tgt["gs"] / units.KT],
                [tgt["trk"]],
                [tgt["vs"] / units.FPM],
            )
            gs_i = _speed_tas(args[8], tgt["alt"] + (dh or 0.0) * units.FT, where) if len(args) > 8 else None
            try:
                intr = creconf(
                    tstate,
                    math.radians(dpsi),
                    dcpa * units.NM,
                    tlosh,
                    bluesky_pzr_nm * units.NM,
                    intruder_gs=gs_i,
                    dh_m=None if not dh else dh * units.FT,
                    tlosv_s=tlosv,
                    hpz_m=bluesky_pzh_ft * units.FT,
                    ids=[args[0].upper()],
                )
            except ValueError as exc:  # a geometry CRECONF cannot build (e.g. no relative velocity)
                raise InputError(f"{where}: CRECONFS: {exc}") from None
            ac[args[0].upper()] = {
                "id": args[0].upper(),
                "type": args[1].upper(),
                "lat": float(np.degrees(intr.lat[0])),
                "lon": float(np.degrees(intr.lon[0])),
                "trk": float(np.degrees(intr.trk[0])),
                "alt": float(intr.alt[0]),
                "gs": float(intr.gs[0]),
                "vs": float(intr.vs[0]),
                "selalt": None,
                "selvs": None,
            }
            conflicts.append(
                IntendedConflict(
                    tgt["id"],
                    args[0].upper(),
                    dpsi,
                    dcpa,
                    tlosh,
                    None if gs_i is None else gs_i / units.KT,
                    dh or None,
                    tlosv,
                )
            )
        elif cmd == "HDG":
            need(2)
            known(args[0])["trk"] = _float(args[1], where, "heading", -360, 360)
        elif cmd == "SPD":
            need(2)
            a = known(args[0])
            a["gs"] = _speed_tas(args[1], a["alt"], where)
        elif cmd == "ALT":  # a target altitude (BlueSky: the aircraft climbs/descends towards it)
            need(2)
            a = known(args[0])
            a["selalt"] = _alt_ft(args[1], where) * units.FT
            if len(args) > 2:
                a["selvs"] = _float(args[2], where, "vertical speed", *PHYSICAL_LIMITS["vs_fpm"]) * units.FPM
        elif cmd == "VS":  # a rate only: without an ALT target BlueSky stays level
            need(2)
            known(args[0])["selvs"] = _float(args[1], where, "vertical speed", *PHYSICAL_LIMITS["vs_fpm"]) * units.FPM
        elif cmd == "DEL":
            need(1)
            known(args[0])
            del ac[args[0].upper()]
        elif cmd == "ASAS":  # conflict detection on or off: no aircraft state (to_scn writes ASAS ON)
            pass
        elif cmd in ("ZONER", "ZONEDH", "DTLOOK"):
            need(1)
            key = {"ZONER": "rpz_nm", "ZONEDH": "hpz_ft", "DTLOOK": "lookahead_s"}[cmd]
            lo, hi = {
                "rpz_nm": MINIMA_KEYS["rpz_nm"],
                "hpz_ft": MINIMA_KEYS["hpz_ft"],
                "lookahead_s": MINIMA_KEYS["lookahead_s"],
            }[key]
            minima[key] = _float(args[0], where, cmd, lo, hi)
        else:
            warnings.warn(f"{where}: unsupported command {cmd!r} ignored", stacklevel=2)
    if not ac:
        raise InputError(f"{path}: no aircraft created (no CRE or CRECONFS at t = 0)")
    for a in ac.values():  # BlueSky's autopilot: climb at the selected rate only towards a target
        if a["selalt"] is not None and a["selalt"] != a["alt"]:
            rate = abs(a["selvs"]) if a["selvs"] else _DEFAULT_CLIMB_FPM * units.FPM
            a["vs"] = math.copysign(rate, a["selalt"] - a["alt"])
    for where, args in tagged:  # intended conflicts recorded by to_scn (positions come from CRE)
        if len(args) < 6:
            raise InputError(f"{where}: skysep-conflict CRECONFS needs 6 arguments, got {len(args)}")
        fid, tgt_id = args[0].upper(), args[2].upper()
        if fid not in ac or tgt_id not in ac:
            raise InputError(f"{where}: skysep-conflict names an aircraft that is not created ({fid}, {tgt_id})")
        dpsi, dcpa, tlosh = (_float(args[k], where, w) for k, w in ((3, "dpsi"), (4, "dcpa"), (5, "tlosh")))
        dh = _float(args[6], where, "dH") if len(args) > 6 else None
        tlosv = _float(args[7], where, "tlosv") if len(args) > 7 else None
        gs_i = (
            _speed_tas(args[8], ac[tgt_id]["alt"] + (dh or 0.0) * units.FT, where) / units.KT if len(args) > 8 else None
        )
        conflicts.append(IntendedConflict(tgt_id, fid, dpsi, dcpa, tlosh, gs_i, dh or None, tlosv))
    v = list(ac.values())
    state = TrafficState.from_aviation(
        [a["id"] for a in v],
        [a["lat"] for a in v],
        [a["lon"] for a in v],
        [a["alt"] / units.FT for a in v],
        [a["gs"] / units.KT for a in v],
        [a["trk"] for a in v],
        [a["vs"] / units.FPM for a in v],
        [a["type"] for a in v],
    )
    return Scenario(
        id=scenario_id or path.stem, state=state, conflicts=tuple(conflicts), generator="bluesky-scn", minima=minima
    )
