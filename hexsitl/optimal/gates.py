"""The env's gate rule over a sampled flight: which gates a position sequence passes, and when.

The rule of `hexsitl.env.core` (and its C twin): between two consecutive samples the signed
distance to the target gate along its normal goes from < 0 to > 0 while the new position is
inside the opening on every axis (|p - g| < size / 2); then the target advances (tracks loop). A
sample outside the track's out-of-bounds box ends the flight, keeping the gates passed so far.
"""

from __future__ import annotations

import numpy as np


def gate_passes(track, positions, lo, hi) -> tuple[np.ndarray, int | None]:
    """(sample indices (K,) at which a gate counts, index of the first out-of-bounds sample or None).

    positions: (T + 1, 3) NED m, one per control step; lo, hi: (3,) the out-of-bounds box.
    """
    p = np.asarray(positions, dtype=float)
    gates, normals, half = track.gate_positions, track.gate_normals, track.gate_sizes / 2
    n_gates = gates.shape[0]
    target: int | None = 0
    passes: list[int] = []
    crash: int | None = None
    for t in range(1, p.shape[0]):
        if np.any(p[t] < lo) or np.any(p[t] > hi):
            crash = t
            break
        if target is None:
            continue
        g, nrm = gates[target], normals[target]
        s_prev, s_new = float(np.dot(p[t - 1] - g, nrm)), float(np.dot(p[t] - g, nrm))
        if s_prev < 0 < s_new and np.all(np.abs(p[t] - g) < half[target]):
            passes.append(t)
            if not track.loop and target == n_gates - 1:
                target = None  # finished
            else:
                target = (target + 1) % n_gates
    return np.array(passes, dtype=np.int64), crash


def tile_steady(states: np.ndarray, steady_start: int | None, samples: int) -> np.ndarray:
    """`samples` rows of a flight (T + 1, k) whose rows steady_start..T are a periodic lap
    (row T equals row steady_start), repeated as often as needed; without a steady lap the
    flight is cut at its end (fewer rows may come back)."""
    states = np.asarray(states)
    if steady_start is None or states.shape[0] >= samples:
        return states[:samples]
    lap = states[steady_start + 1:]
    reps = -(-(samples - states.shape[0]) // max(lap.shape[0], 1))
    return np.concatenate([states, *([lap] * reps)])[:samples]
