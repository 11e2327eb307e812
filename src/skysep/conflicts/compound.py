"""Compound conflicts (report §7, after Koca et al.'s compound ecosystems).

Over a simulated run, pairwise conflicts are grouped into one compound conflict when they
share an aircraft and overlap in time by more than ``min_overlap`` (10 %) of the duration of
each of the two (the stricter reading of "overlap in time more than 10 % of their duration");
groups are the connected components of that relation (scipy.sparse.csgraph).

:func:`conflict_intervals` turns per-step detections of a run into intervals (a pair in
conflict at consecutive steps is one interval, from its first to its last step).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from skysep.conflicts.detection import Conflicts


@dataclass(frozen=True, eq=False)
class Intervals:
    """Pairwise conflict intervals, equal-length arrays: aircraft i < j, start/end times [s]."""

    i: np.ndarray
    j: np.ndarray
    start: np.ndarray
    end: np.ndarray

    def __len__(self) -> int:
        return int(self.i.size)


@dataclass(frozen=True)
class CompoundConflict:
    """One compound conflict: its aircraft, its pairwise conflicts (rows of the intervals), its span."""

    aircraft: tuple[int, ...]
    pairs: tuple[tuple[int, int], ...]
    start: float
    end: float


def conflict_intervals(times, detections: list[Conflicts], n: int) -> Intervals:
    """Intervals from a run: ``detections[k]`` is the Conflicts at ``times[k]`` (unbatched, n aircraft)."""
    times = np.asarray(times, dtype=np.float64)
    if times.size != len(detections):
        raise ValueError("conflict_intervals: one detection per time step")
    step = np.concatenate([np.full(len(c), k) for k, c in enumerate(detections)] or [np.zeros(0)]).astype(np.int64)
    key = np.concatenate([c.i * n + c.j for c in detections] or [np.zeros(0)]).astype(np.int64)
    if key.size == 0:
        z = np.zeros(0, np.int64)
        return Intervals(z, z, np.zeros(0), np.zeros(0))
    order = np.lexsort((step, key))
    key, step = key[order], step[order]
    new = np.r_[True, (key[1:] != key[:-1]) | (step[1:] != step[:-1] + 1)]
    first = np.flatnonzero(new)
    last = np.r_[first[1:] - 1, key.size - 1]
    k = key[first]
    return Intervals(k // n, k % n, times[step[first]], times[step[last]])


def compound_conflicts(iv: Intervals, min_overlap: float = 0.1) -> list[CompoundConflict]:
    """Group pairwise conflict intervals into compound conflicts (see the module docstring).

    Two zero-length intervals (conflicts each seen at one step) are linked when they are at the
    same time; a zero-length and a longer one never are (their overlap, 0 s, is not more than
    ``min_overlap`` of the longer one's duration).
    Groups are sorted by start time; single pairwise conflicts are groups of one.
    """
    m = len(iv)
    if m == 0:
        return []
    # incidences (interval, aircraft), then every two intervals sharing an aircraft
    inc_iv = np.r_[np.arange(m), np.arange(m)]
    inc_ac = np.r_[iv.i, iv.j]
    order = np.argsort(inc_ac, kind="stable")
    inc_iv, inc_ac = inc_iv[order], inc_ac[order]
    starts = np.flatnonzero(np.r_[True, inc_ac[1:] != inc_ac[:-1]])
    counts = np.diff(np.r_[starts, inc_ac.size])
    # all ordered pairs within each aircraft's group, vectorised via repeat/offsets
    rep = np.repeat(counts, counts)
    grp_start = np.repeat(starts, counts)
    a_pos = np.repeat(np.arange(inc_ac.size), rep)
    b_off = np.arange(a_pos.size) - np.repeat(np.r_[0, np.cumsum(rep)[:-1]], rep)
    b_pos = grp_start[a_pos] + b_off
    a, b = inc_iv[a_pos], inc_iv[b_pos]
    sel = a < b
    a, b = a[sel], b[sel]
    overlap = np.minimum(iv.end[a], iv.end[b]) - np.maximum(iv.start[a], iv.start[b])
    dur = np.maximum(iv.end[a] - iv.start[a], iv.end[b] - iv.start[b])
    linked = np.where(dur > 0, overlap > min_overlap * dur, overlap >= 0)
    g = coo_matrix((np.ones(int(linked.sum())), (a[linked], b[linked])), shape=(m, m))
    n_groups, label = connected_components(g, directed=False)
    out = []
    for lab in range(n_groups):  # one record per group
        idx = np.flatnonzero(label == lab)
        ac = tuple(sorted(set(iv.i[idx].tolist()) | set(iv.j[idx].tolist())))
        out.append(
            CompoundConflict(
                ac,
                tuple(zip(iv.i[idx].tolist(), iv.j[idx].tolist())),
                float(iv.start[idx].min()),
                float(iv.end[idx].max()),
            )
        )
    return sorted(out, key=lambda c: (c.start, c.aircraft))
