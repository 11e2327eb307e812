"""Scenario files: skysep's own JSON format (and scenario sets: a file or a ``skysep generate`` folder).

skysep format (schema ``skysep.scenario``, version 1; units in the field names)::

    {"schema": "skysep.scenario", "version": 1, "id": "uav-0001", "generator": "uav-algorithm2",
     "seed": 1, "base": null, "params": {...}, "minima": {"rpz_nm": .., "hpz_ft": .., "lookahead_s": ..},
     "aircraft": [{"flight_id": "UAV1", "type": "M600", "lat_deg": .., "lon_deg": .., "alt_ft": ..,
                   "gs_kt": .., "trk_deg": .., "vs_fpm": ..}, ...],
     "conflicts": [{"target": "UAV1", "intruder": "UAV2", "angle_deg": .., "dcpa_nm": .., "tlos_s": ..}]}

A ``.json`` file holds one scenario, a ``.jsonl`` file one per line. Loading validates every
field; an error names the file, the line and the field (``aircraft[2].alt_ft``).

BlueSky ``.scn`` files: :mod:`skysep.scenarios.scn`.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from skysep.errors import InputError
from skysep.files import atomic_path, write_text
from skysep.scenarios.scenario import IntendedConflict, Scenario
from skysep.traffic.state import PHYSICAL_LIMITS, TrafficState

SCHEMA = "skysep.scenario"
VERSION = 1
AIRCRAFT_FIELDS = ("flight_id", "type", "lat_deg", "lon_deg", "alt_ft", "gs_kt", "trk_deg", "vs_fpm")
CONFLICT_FIELDS = ("target", "intruder", "angle_deg", "dcpa_nm", "tlos_s")


# -- skysep JSON -----------------------------------------------------------------------------
def to_dict(s: Scenario) -> dict:
    """The file record of a scenario (aviation units, see the module docstring)."""
    if s.state.batched:
        raise ValueError("to_dict takes a scenario with an unbatched state")
    a = s.state.to_aviation()
    aircraft = [
        {
            "flight_id": str(a["flight_id"][k]),
            "type": str(a["type"][k]),
            "lat_deg": float(a["lat"][k]),
            "lon_deg": float(a["lon"][k]),
            "alt_ft": float(a["alt_ft"][k]),
            "gs_kt": float(a["gs_kt"][k]),
            "trk_deg": float(a["trk_deg"][k]),
            "vs_fpm": float(a["vs_fpm"][k]),
        }
        for k in range(s.state.n)
    ]
    conflicts = [{k: v for k, v in vars(c).items() if v is not None} for c in s.conflicts]
    return {
        "schema": SCHEMA,
        "version": VERSION,
        "id": s.id,
        "generator": s.generator,
        "seed": s.seed,
        "base": s.base,
        "params": s.params,
        "minima": s.minima,
        "aircraft": aircraft,
        "conflicts": conflicts,
    }


def _num(rec: dict, key: str, where: str, lo: float = -math.inf, hi: float = math.inf) -> float:
    if key not in rec:
        raise InputError(f"{where}.{key}: missing")
    v = rec[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(f"{where}.{key}: expected a finite number, got {_short(v)}")
    try:
        v = float(v)
    except OverflowError:
        raise InputError(f"{where}.{key}: the number {_short(v)} is too large") from None
    if not math.isfinite(v):
        raise InputError(f"{where}.{key}: expected a finite number, got {v!r}")
    if not lo <= v <= hi:
        raise InputError(f"{where}.{key}: {v:.12g} is outside [{lo:g}, {hi:g}]")
    return float(v)


def _short(v) -> str:
    r = repr(v)
    return r if len(r) <= 40 else r[:37] + "..."


def _lim(key: str) -> tuple[float, float]:
    return PHYSICAL_LIMITS[key]


MINIMA_KEYS = {"rpz_nm": (1e-6, 1000.0), "hpz_ft": (1e-6, 100_000.0), "lookahead_s": (1e-6, 86_400.0)}
"""The ``minima`` record of a scenario file: each key optional, each a positive number."""


def _minima_record(m, where: str) -> dict:
    if m is None:
        return {}
    if not isinstance(m, dict):
        raise InputError(f"{where}.minima: expected an object with {sorted(MINIMA_KEYS)}, got {_short(m)}")
    extra = sorted(set(m) - set(MINIMA_KEYS))
    if extra:
        raise InputError(f"{where}.minima.{extra[0]}: unknown key; expected {sorted(MINIMA_KEYS)}")
    return {k: _num(m, k, f"{where}.minima", *MINIMA_KEYS[k]) for k in m}


def from_dict(d: dict, where: str = "<scenario>") -> Scenario:
    """Validate a file record and build the Scenario; errors name ``where`` and the field."""
    if not isinstance(d, dict):
        raise InputError(f"{where}: expected a JSON object")
    if d.get("schema") != SCHEMA:
        raise InputError(f"{where}.schema: expected {SCHEMA!r}, got {d.get('schema')!r}")
    if d.get("version") != VERSION or isinstance(d.get("version"), bool):  # True == 1 in Python
        raise InputError(f"{where}.version: this skysep reads version {VERSION}, got {d.get('version')!r}")
    if not isinstance(d.get("id"), str) or not d["id"]:
        raise InputError(f"{where}.id: expected a non-empty string")
    acs = d.get("aircraft")
    if not isinstance(acs, list) or not acs:
        raise InputError(f"{where}.aircraft: expected a non-empty list")
    cols: dict[str, list] = {k: [] for k in AIRCRAFT_FIELDS}
    for n, rec in enumerate(acs):
        w = f"{where}: aircraft[{n}]"
        if not isinstance(rec, dict):
            raise InputError(f"{w}: expected an object")
        fid = rec.get("flight_id")
        if not isinstance(fid, str) or not fid:
            raise InputError(f"{w}.flight_id: expected a non-empty string")
        if fid in cols["flight_id"]:
            raise InputError(f"{w}.flight_id: duplicate {fid!r}")
        cols["flight_id"].append(fid)
        if not isinstance(rec.get("type", ""), str):
            raise InputError(f"{w}.type: expected a string, got {_short(rec.get('type'))}")
        cols["type"].append(rec.get("type", ""))
        cols["lat_deg"].append(_num(rec, "lat_deg", w, *_lim("lat")))
        cols["lon_deg"].append(_num(rec, "lon_deg", w, *_lim("lon")))
        cols["alt_ft"].append(_num(rec, "alt_ft", w, *_lim("alt_ft")))
        cols["gs_kt"].append(_num(rec, "gs_kt", w, *_lim("gs_kt")))
        cols["trk_deg"].append(_num(rec, "trk_deg", w, *_lim("trk_deg")))
        cols["vs_fpm"].append(_num(rec, "vs_fpm", w, *_lim("vs_fpm")) if "vs_fpm" in rec else 0.0)
    state = TrafficState.from_aviation(
        cols["flight_id"],
        cols["lat_deg"],
        cols["lon_deg"],
        cols["alt_ft"],
        cols["gs_kt"],
        cols["trk_deg"],
        cols["vs_fpm"],
        cols["type"],
    )
    conflicts = []
    recs = d.get("conflicts")
    if recs is not None and not isinstance(recs, list):
        raise InputError(f"{where}.conflicts: expected a list, got {_short(recs)}")
    for n, rec in enumerate(recs or []):
        w = f"{where}: conflicts[{n}]"
        if not isinstance(rec, dict):
            raise InputError(f"{w}: expected an object")
        for key in ("target", "intruder"):
            if not isinstance(rec.get(key), str) or rec.get(key) not in cols["flight_id"]:
                raise InputError(f"{w}.{key}: {_short(rec.get(key))} is not an aircraft of the scenario")
        if rec["target"] == rec["intruder"]:
            raise InputError(f"{w}: an aircraft cannot be its own intruder ({rec['target']!r})")
        opt = {k: _num(rec, k, w) for k in ("intruder_gs_kt", "dh_ft", "tlosv_s") if rec.get(k) is not None}
        if rec.get("side") is not None:
            if rec["side"] not in (1, -1) or isinstance(rec["side"], bool):
                raise InputError(f"{w}.side: expected 1 (CRECONF's side) or -1 (mirrored), got {_short(rec['side'])}")
            opt["side"] = int(rec["side"])
        conflicts.append(
            IntendedConflict(
                rec["target"],
                rec["intruder"],
                _num(rec, "angle_deg", w),
                _num(rec, "dcpa_nm", w, 0),
                _num(rec, "tlos_s", w, 0),
                **opt,
            )
        )
    params = d.get("params")
    if params is not None and not isinstance(params, dict):
        raise InputError(f"{where}.params: expected an object, got {_short(params)}")
    seed = d.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63):
        raise InputError(f"{where}.seed: expected a non-negative integer or null, got {_short(seed)}")
    for key in ("generator", "base"):
        if d.get(key) is not None and not isinstance(d.get(key), str):
            raise InputError(f"{where}.{key}: expected a string, got {_short(d.get(key))}")
    return Scenario(
        id=d["id"],
        state=state,
        conflicts=tuple(conflicts),
        generator=str(d.get("generator") or "manual"),
        params=params or {},
        seed=seed,
        base=d.get("base"),
        minima=_minima_record(d.get("minima"), where),
    )


def write_scenarios(scenarios: list[Scenario], path: str | Path) -> Path:
    """Write one scenario (.json) or many (.jsonl, one per line), atomically."""
    path = Path(path)
    if path.suffix == ".json":
        if len(scenarios) != 1:
            raise ValueError(f"{path}: a .json file holds one scenario; use .jsonl for {len(scenarios)}")
        return write_text(json.dumps(to_dict(scenarios[0]), indent=1) + "\n", path)
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8") as f:
        for s in scenarios:
            f.write(json.dumps(to_dict(s), separators=(",", ":")) + "\n")
    return path


def read_scenarios(path: str | Path) -> list[Scenario]:
    """Read a .json (one scenario) or .jsonl (one per line) file, validating every field."""
    from skysep.files import read_text

    path = Path(path)
    text = read_text(path)
    if path.suffix == ".json":
        try:
            d = json.loads(text)
        except json.JSONDecodeError as e:
            raise InputError(f"{path}: line {e.lineno}: not valid JSON ({e.msg})") from None
        except ValueError as e:  # e.g. an integer of more digits than Python converts
            raise InputError(f"{path}: not valid JSON ({str(e).splitlines()[0][:120]})") from None
        except RecursionError:
            raise InputError(f"{path}: JSON nested too deeply") from None
        return [from_dict(d, str(path))]
    out = []
    # JSON Lines are separated by \n only: U+2028 and other line breaks may sit inside strings
    for n, line in enumerate(text.split("\n"), 1):
        if not line.strip():
            continue
        try:
            d = json.loads(line)
        except json.JSONDecodeError as e:
            raise InputError(f"{path}: line {n}: not valid JSON ({e.msg})") from None
        except ValueError as e:  # e.g. an integer of more digits than Python converts
            raise InputError(f"{path}: line {n}: not valid JSON ({str(e).splitlines()[0][:120]})") from None
        except RecursionError:
            raise InputError(f"{path}: line {n}: JSON nested too deeply") from None
        out.append(from_dict(d, f"{path}: line {n}"))
    return out


def load_scenario_set(scenarios, split: str = "all") -> tuple[list, str]:
    """Scenario list and a name for errors: a list, a ``scenarios.jsonl`` path or its folder; the
    ``split`` from the folder's ``manifest.json``."""
    if not isinstance(scenarios, (str, Path)):
        return list(scenarios), "scenarios"
    path = Path(scenarios)
    if path.is_dir():
        path = path / "scenarios.jsonl"
    scen = read_scenarios(path)
    if split != "all":
        man = path.parent / "manifest.json"
        try:
            ids = set(json.loads(man.read_text(encoding="utf-8"))["split"][split])
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ValueError(
                f"{man}: split={split!r} needs the manifest.json of `skysep generate` beside "
                f"{path.name} ({type(exc).__name__}: {exc})"
            ) from None
        scen = [s for s in scen if s.id in ids]
        if not scen:
            raise ValueError(f"{path}: no scenario of the {split!r} split")
    return scen, str(path)
