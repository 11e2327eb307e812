"""skysep inside BlueSky 1.1.1: skysep's exact detection as a BlueSky CD method and skysep's
resolvers (the shipped policies, a ``policy.pt``, MVP, ``vo``, ...) as a CR method.

Imported by the plugin file that ``skysep bluesky install`` puts in BlueSky's ``plugins`` folder
(:mod:`skysep.interop.bluesky.plugin_file`); importing it registers, in BlueSky's own way
(subclasses of its replaceable ``ConflictDetection`` / ``ConflictResolution``, stack commands):

* ``CDMETHOD SKYSEP`` (``ASAS SKYSEP``): :func:`skysep.conflicts.detection.detect` on BlueSky's
  traffic arrays each ASAS update, with BlueSky's zones and look-ahead (``ZONER``, ``ZONEDH``,
  ``DTLOOK``, per aircraft where set per aircraft: a pair uses the larger zones of its two aircraft
  and the ownship's look-ahead, as BlueSky's StateBased does). It fills BlueSky's conflict database
  exactly as StateBased does (``confpairs`` both ways, ``lospairs``, ``qdr``, ``dist``, ``dcpa``,
  ``tcpa``, ``tLOS``, ``inconf``, ``tcpamax``) -- but with exact great-circle CPA instead of flat
  earth, and without the N x N matrices.
* ``RESO SKYSEP``: :class:`skysep.interop.bluesky.controller.Controller` with the resolver named by
  ``SKYSEPRESO name|path`` (default: ``dgn-uav-sides`` for zones below 1 NM, else
  ``maddpg-enroute``). It decides every decision interval of the resolver's env (UAV 3 s, en-route
  15 s) on BlueSky's conflicts (whatever CD method is selected), commands track and speed through
  BlueSky's ASAS channels (``cr.trk``, ``cr.tas``, ``cr.active``; altitude and vertical speed stay
  the autopilot's) and, when an aircraft leaves its episode, hands it back to its autopilot
  (directing it to its active waypoint where it has a route, as BlueSky's own methods do).
  ``RESOOFF`` aircraft are never commanded.

Units at this edge: BlueSky's lat/lon [deg], alt [m], gs/tas [m/s], trk [deg], vs [m/s].
"""

# no ``from __future__ import annotations``: BlueSky's stack reads the command annotations
# ("word") as argument types at run time
import bluesky as bs
import numpy as np
from bluesky import stack
from bluesky.core.entity import getproxied
from bluesky.traffic.asas import ConflictDetection, ConflictResolution

from skysep.conflicts.minima import SeparationMinima
from skysep.interop.bluesky.controller import UAV_ZONE_MAX_M, Controller
from skysep.interop.bluesky.database import conflict_database

DEFAULT_UAV, DEFAULT_ENROUTE = "dgn-uav-sides", "maddpg-enroute"


def say(text: str) -> None:
    """A line in BlueSky's console (GUI) and on its standard output (headless, logs)."""
    print(text, flush=True)
    try:
        stack.echo(text)
    except Exception:  # noqa: BLE001 -- a console that is not there must not stop the simulation
        pass


def _arrays(traf) -> tuple:
    """BlueSky's traffic arrays in the order of the BlueSky-free functions: id, lat, lon, alt, gs, trk, vs."""
    return traf.id, traf.lat, traf.lon, traf.alt, traf.gs, traf.trk, traf.vs


def _pair_indices(ids, pairs) -> tuple[np.ndarray, np.ndarray]:
    """Aircraft indices (i, j) of BlueSky's id pairs, by a sorted lookup (no loop over pairs)."""
    ids = np.asarray(ids, dtype=str)
    p = np.asarray(pairs, dtype=str).reshape(-1, 2)
    order = np.argsort(ids, kind="stable")
    at = lambda col: order[np.searchsorted(ids, col, sorter=order)].astype(np.int64)  # noqa: E731
    return at(p[:, 0]), at(p[:, 1])


ZONE_SETTINGS = ("rpz_def", "hpz_def", "dtlookahead_def", "dtnolook_def")
ZONE_FLAGS = ("global_rpz", "global_hpz", "global_dtlook", "global_dtnolook")
ZONE_ARRAYS = ("rpz", "hpz", "dtlookahead", "dtnolook")


class SKYSEP(ConflictDetection):
    """CDMETHOD SKYSEP: skysep's exact state-based detection (see the module docstring).

    Selecting it keeps the zones in force (``ZONER``, ``ZONEDH``, ``DTLOOK``, ``DTNOLOOK``, global
    and per aircraft): BlueSky's own methods each keep their own zones, so a scenario's ``ZONER``
    followed by ``CDMETHOD CSTATEBASED`` silently falls back to 5 NM."""

    @classmethod
    def select(cls, instance=None):
        prev = getproxied(bs.traf.cd) if getattr(bs, "traf", None) is not None else None
        super().select(instance)
        new = cls._instance
        if prev is None or prev is new or not isinstance(prev, ConflictDetection):
            return
        for name in ZONE_SETTINGS + ZONE_FLAGS:
            setattr(new, name, getattr(prev, name))
        for name in ZONE_ARRAYS:
            old, mine = getattr(prev, name), getattr(new, name)
            if np.shape(old) == np.shape(mine):
                mine[:] = old

    def detect(self, ownship, intruder, rpz, hpz, dtlookahead):
        return conflict_database(
            *_arrays(ownship),
            rpz,
            hpz,
            dtlookahead,
        )


class SkysepResolution(ConflictResolution):
    """RESO SKYSEP: skysep's resolvers through :class:`Controller` (see the module docstring)."""

    spec = ""
    """The resolver of ``SKYSEPRESO`` (class-wide, so it survives BlueSky's method selection)."""

    def __init__(self):
        super().__init__()
        self.controller = None
        self.next_t = -np.inf
        self._key = None

    def reset(self):
        super().reset()
        self.controller = None
        self.next_t = -np.inf

    def _controller(self, conf):
        m = SeparationMinima(
            horizontal_m=float(conf.rpz_def), vertical_m=float(conf.hpz_def), lookahead_s=float(conf.dtlookahead_def)
        )
        spec = SkysepResolution.spec or (DEFAULT_UAV if m.horizontal_m < UAV_ZONE_MAX_M else DEFAULT_ENROUTE)
        key = (spec, m.horizontal_m, m.vertical_m, m.lookahead_s)
        if self.controller is None or key != self._key:
            self.controller, self._key = Controller(spec, m), key
            say(
                f"SKYSEP: resolving with {spec} ({self.controller.kind.name}, a decision every "
                f"{self.controller.decision_s:g} s)"
            )
            if self.controller.zone_note:
                say(f"SKYSEP: note: {self.controller.zone_note}")
        return self.controller

    def update(self, conf, ownship, intruder):
        t = float(bs.sim.simt)
        if ownship.ntraf == 0 or t + 1e-6 < self.next_t:
            return  # between decisions the commands stand
        try:
            ctl = self._controller(conf)
        except Exception as exc:  # noqa: BLE001 -- a bad policy must not stop BlueSky: say why, resolve nothing
            say(f"SKYSEP: cannot resolve with {SkysepResolution.spec or 'the default policy'}: {exc}; RESO OFF")
            ConflictResolution.select()
            self.active[:] = False
            return
        if not conf.confpairs and not ctl.refs:
            return
        ci, cj = _pair_indices(ownship.id, conf.confpairs)
        d = ctl.decide(
            t,
            *_arrays(ownship),
            ci,
            cj,
            np.asarray(conf.tLOS, np.float64),
            ref_trk_deg=ownship.ap.trk,
            ref_gs_ms=ownship.ap.tas,
            types=ownship.type,
            can_act=~np.asarray(self.resooffac, bool),
        )
        self.trk = np.where(d.controlled, d.trk_deg, ownship.ap.trk)
        self.tas = np.where(d.controlled, d.gs_ms, ownship.ap.tas)
        self.alt = np.asarray(ownship.ap.alt, np.float64).copy()
        self.vs = np.asarray(ownship.ap.vs, np.float64).copy()
        self.active = d.controlled.copy()
        for k in np.flatnonzero(d.released):  # back to the route, as BlueSky's own methods do
            route = ownship.ap.route[k]
            iwp = route.findact(k)
            if iwp != -1:
                route.direct(k, route.wpname[iwp])
        self.next_t = t + ctl.decision_s


SkysepResolution.__name__ = "SKYSEP"  # BlueSky names a method by its class: RESO SKYSEP


@stack.command(name="SKYSEPRESO")
def skysepreso(spec: "word" = ""):  # noqa: F821 -- an argument type of BlueSky's stack, not a class
    """Resolver of RESO SKYSEP: a shipped policy (dgn-uav-sides, dgn-uav, maddpg-enroute), a
    policy.pt or run folder, or a baseline (mvp, vo, search, turn-right, none, ...)."""
    if not spec:
        return True, (
            f"SKYSEPRESO: {SkysepResolution.spec or 'default'} (default: {DEFAULT_UAV} below 1 NM zones, "
            f"else {DEFAULT_ENROUTE}); names: dgn-uav-sides, dgn-uav, maddpg-enroute, mvp, vo, search, "
            "a policy.pt or run folder"
        )
    from skysep.evaluation.baselines import resolve_policy

    try:
        resolve_policy(spec)
    except Exception as exc:  # noqa: BLE001 -- an unknown name is the user's typo: say so, change nothing
        return False, f"SKYSEPRESO: {exc}"
    SkysepResolution.spec = spec
    return True, f"SKYSEPRESO: RESO SKYSEP resolves with {spec}"


def register() -> None:
    """Nothing more to do: importing this module registered the methods and the command."""
