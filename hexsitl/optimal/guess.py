"""Initial guesses: a slow straight-line flight through the gates, or a previous solution resampled.

The straight-line guess runs, for each segment, from the previous gate out along its normal,
into the next gate along its normal and through it (so a gate flown twice in opposite
directions, as in shuttlerun, gets a turn), at `guess_speed`, at the start's attitude and the
hover command; `at_attitude` turns every node after the start to the body's hover attitude (in
paper physics a body that hovers tilted or inverted starts level, and cannot fly a level guess's
path). `resample` moves any
trajectory (a parent's, or a coarser grid's) onto another segment layout by interpolating each
segment in its own normalised time.
"""

from __future__ import annotations

import numpy as np

from hexsitl.optimal.plan import Plan

#: the turn-in/turn-out distance of the guess as a fraction of the gate size
LEAD = 0.5
#: the shortest segment time of the guess (s)
MIN_SEGMENT_TIME = 0.4


def _path(points: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """Points (F, 3) at arc-length fractions (F,) along the polyline `points` (K, 3)."""
    legs = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(legs)])
    if s[-1] <= 0:
        return np.repeat(points[:1], fractions.size, axis=0)
    target = fractions * s[-1]
    return np.stack([np.interp(target, s, points[:, i]) for i in range(3)], axis=1)


def segment_paths(track, plan: Plan, start, lo, hi) -> list[np.ndarray]:
    """The guess's polyline (K, 3) of each segment: from the previous gate (or the start) out along
    its normal, into the next gate along its normal; corners clipped into the box [lo, hi]."""
    gates, normals, sizes = track.gate_positions, track.gate_normals, track.gate_sizes
    prev, prev_dir, lead_prev = np.asarray(start, float), None, 0.0
    out = []
    for gate in plan.gates:
        target, lead = gates[gate], LEAD * sizes[gate]
        pts = [prev]
        if prev_dir is not None:
            pts.append(prev + lead_prev * prev_dir)
        pts += [target - lead * normals[gate], target]
        arr = np.clip(np.array(pts), lo, hi)
        arr[0], arr[-1] = prev, target
        out.append(arr)
        prev, prev_dir, lead_prev = target, normals[gate], lead
    return out


def path_length(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def straight_line(paths: list[np.ndarray], x0: np.ndarray, v_hover: np.ndarray, intervals: tuple[int, ...],
                  speed: float, max_interval):
    """(X (nx, M + 1), V (n, M), H (S,)) of the slow straight-line guess along `paths` (segment_paths).

    x0: start state (its attitude and rotor speeds are kept at every node); max_interval: (s) the
    longest interval, one for all or (S,) per segment (a segment is flown faster than `speed`
    where it would need longer ones).
    """
    M = int(sum(intervals))
    max_interval = np.broadcast_to(np.asarray(max_interval, dtype=float), (len(paths),))
    X = np.tile(np.asarray(x0, float)[:, None], (1, M + 1))
    H = np.empty(len(paths))
    node = 0
    for k, pts in enumerate(paths):
        N = intervals[k]
        seconds = min(max(path_length(pts) / speed, MIN_SEGMENT_TIME), N * float(max_interval[k]))
        H[k] = seconds / N
        X[0:3, node:node + N + 1] = _path(pts, np.linspace(0.0, 1.0, N + 1)).T
        X[3:6, node:node + N + 1] = np.gradient(X[0:3, node:node + N + 1], H[k], axis=1)
        node += N
    X[3:6, 0] = x0[3:6]
    V = np.tile(np.asarray(v_hover, float)[:, None], (1, M))
    return X, V, H


def at_attitude(X: np.ndarray, x0: np.ndarray, hover_euler: np.ndarray) -> np.ndarray:
    """X (12, M + 1) of paper physics with every node after the first at the body's hover attitude:
    ZYX Euler roll and pitch of `hover_euler` (3,) rad, yaw the start's plus the hover's. (Realistic
    physics starts the fitness flight at the hover attitude already, and its guess keeps x0's.)"""
    X = np.array(X, dtype=float, copy=True)
    e = np.asarray(hover_euler, dtype=float)
    X[6, 1:], X[7, 1:], X[8, 1:] = e[0], e[1], float(x0[8]) + e[2]
    return X


def resample(X, V, H, intervals_from: tuple[int, ...], intervals_to: tuple[int, ...]):
    """(X, V, H) moved from one segment layout to another with the same segments.

    Each segment is interpolated linearly in its normalised time (states at nodes, commands
    piecewise constant); H is rescaled so that each segment keeps its duration. A quaternion part
    is renormalised by the caller's model when it is stepped (the solver fixes the guess).
    """
    X, V, H = np.asarray(X, float), np.asarray(V, float), np.asarray(H, float)
    if len(intervals_from) != len(intervals_to):
        raise ValueError("resample needs the same segments on both sides")
    out_X, out_V = [X[:, :1]], []
    start = 0
    for a, b in zip(intervals_from, intervals_to):
        src = np.linspace(0.0, 1.0, a + 1)
        dst = np.linspace(0.0, 1.0, b + 1)
        seg = X[:, start:start + a + 1]
        out_X.append(np.stack([np.interp(dst[1:], src, row) for row in seg]))
        mids = (np.arange(b) + 0.5) / b
        idx = np.minimum((mids * a).astype(int), a - 1)
        out_V.append(V[:, start + idx])
        start += a
    counts_from, counts_to = np.asarray(intervals_from, float), np.asarray(intervals_to, float)
    return np.concatenate(out_X, axis=1), np.concatenate(out_V, axis=1), H * counts_from / counts_to

