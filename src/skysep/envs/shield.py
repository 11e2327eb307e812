"""The en-route pair env's safety shield: any policy's actions, except where they would induce a
conflict with surrounding traffic at the next decision (``POLICY+shield`` in ``skysep evaluate``);
a replacement is judged over the fly-out, not one decision, so it never trades an induced
conflict now for a loss of separation later.

Predicted exactly with the env's own simulation (:meth:`EnroutePairVec.predicted_induced` flies the
same step on copies of the rows, and the fly-out after it), so the shield and the env never
disagree about a candidate.
"""

from __future__ import annotations

import numpy as np

from skysep.envs.flyout import N_AGENTS

SHIELD_TURNS_DEG = (-45.0, -30.0, -15.0, 0.0, 15.0, 30.0, 45.0)
"""Heading changes [deg] each agent may get from :func:`shield`. Candidates are the joint changes in
this order, the first agent's major (left-most first): among equally good candidates the first wins."""


def shield(vec, actions: np.ndarray) -> np.ndarray:
    """A safety shield (minimal intervention) for the en-route pair env ``vec``: rows whose
    ``actions`` would induce a conflict with surrounding traffic at the next decision
    (:meth:`~skysep.envs.enroute_pair.EnroutePairVec.predicted_induced`) get, of the
    :data:`SHIELD_TURNS_DEG` x :data:`SHIELD_TURNS_DEG` joint heading changes (each agent's speed as
    proposed), the one with the fewest new LoS pairs in the decision, then the fewest induced
    conflicts, then the fewest pairs that lose separation in the fly-out after it
    (``predicted_induced(..., flyout=True)``), then the nearest to the proposal (sum of |heading
    change difference|); the proposal stays when no candidate is better. Returns (B, 2, 3) actions."""

    a = np.clip(np.asarray(actions, np.float64).reshape(vec.num_envs, N_AGENTS, 3), -1.0, 1.0)
    induced, los = vec.predicted_induced(a)
    bad = np.flatnonzero(induced.sum(axis=1) > 0)
    if bad.size == 0:
        return a
    turns = np.radians(np.asarray(SHIELD_TURNS_DEG, np.float64))
    pair_turns = np.stack(np.meshgrid(turns, turns, indexing="ij"), axis=-1).reshape(-1, N_AGENTS)  # (K, 2)
    K, m = pair_turns.shape[0], bad.size
    prop_turn, _ = vec.turn_and_speed(a[bad])  # (m, 2)
    cand = np.empty((m, K + 1, N_AGENTS, 3))
    cand[:, 0] = a[bad]
    cand[:, 1:, :, 0] = np.sin(pair_turns)[None]
    cand[:, 1:, :, 1] = np.cos(pair_turns)[None]
    cand[:, 1:, :, 2] = a[bad][:, None, :, 2]
    c_ind, c_los, c_fly = vec.predicted_induced(cand.reshape(-1, N_AGENTS, 3), np.repeat(bad, K + 1), flyout=True)
    turn_all, _ = vec.turn_and_speed(cand)
    dist = np.abs(turn_all - prop_turn[:, None, :]).sum(axis=2)  # (m, K + 1), < 2 pi
    # lexicographic: new LoS pairs, induced conflicts, fly-out LoS pairs, closeness (dist < 2 pi)
    keys = (dist, c_fly.reshape(m, K + 1), c_ind.sum(axis=1).reshape(m, K + 1), c_los.reshape(m, K + 1))
    best = np.lexsort(keys, axis=-1)[:, 0]  # stable: ties go to the earliest, the proposal (column 0)
    out = a.copy()
    out[bad] = cand[np.arange(m), best]
    return out
