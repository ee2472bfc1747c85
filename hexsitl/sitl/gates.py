"""Gate passing along a track (docs/conventions.md, "Gate passing"): which gate is next, and when it is passed.

The rule is the racing env's (hexsitl/env/core.py): a gate is passed when the signed distance
along its normal n = (cos yaw, sin yaw, 0) goes from < 0 to > 0 between two consecutive
positions while every axis of |p - p_gate| < size / 2 at the new position. Passing advances the
target; a looping track wraps to gate 0, and every n_gates passes make a lap. A tracker made
with `once=True` stops after the last gate even on a looping track (a mission flown once).
tests/test_sitl_gate_parity.py checks the tracker against the env core on the same flights.
"""

from __future__ import annotations

import numpy as np

from hexsitl.tracks import Track


class GateTracker:
    """The target gate of one vehicle on `track`; `update` reports passes.

    Args:
        track: the gates. target: the first gate to pass.
        once: stop after the last gate (default: when the track does not loop, as the env).
    Attributes:
        target: index of the gate to pass next; equal to n_gates when the gates are done.
        passed: number of gates passed since the last `reset`.
    """

    def __init__(self, track: Track, target: int = 0, once: bool | None = None):
        self.track = track
        self.once = (not track.loop) if once is None else bool(once)
        self.reset(target)

    def reset(self, target: int = 0) -> None:
        self.target = int(target) % self.track.n_gates
        self.passed = 0
        self._prev: float | None = None

    def resync(self, position) -> None:
        """Follow on from `position` (3,) without counting a pass: after a gap in the positions
        fed (the body moved while the tracker was not watching), the next update compares with
        where the body is now, as the env's next step compares with its present state."""
        self._prev = None if self.done else self.signed_distance(np.asarray(position, dtype=float))

    @property
    def done(self) -> bool:
        return self.target >= self.track.n_gates

    @property
    def laps(self) -> int:
        """Whole laps: every n_gates passes since the last reset (the env's lap count)."""
        return self.passed // self.track.n_gates

    def signed_distance(self, position) -> float:
        """Distance (m) of `position` (3,) in front of the target gate's plane (along its normal)."""
        g = self.target
        return float(np.dot(np.asarray(position) - self.track.gate_positions[g], self.track.gate_normals[g]))

    def update(self, position) -> int | None:
        """Feed the position (3,) after a step; returns the index of the gate passed, or None."""
        if self.done:
            return None
        position = np.asarray(position, dtype=float)
        d = self.signed_distance(position)
        prev, self._prev = self._prev, d
        if prev is None or not (prev < 0.0 < d):
            return None
        g = self.target
        half = self.track.gate_sizes[g] / 2
        if not np.all(np.abs(position - self.track.gate_positions[g]) < half):
            return None
        self.passed += 1
        nxt = g + 1
        self.target = nxt % self.track.n_gates if (self.track.loop and not self.once) else nxt
        self.resync(position)
        return g
