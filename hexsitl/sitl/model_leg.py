"""A model-based mission leg: the PositionController flies one gate (or waypoint) through its frame.

The setpoint ramps (at the speed parameters) to a point LEAD_IN m before the gate on its axis;
once the body is within ALIGNED m of it, on through the gate to LEAD_OUT m past it, so the body
crosses the gate plane forwards, near the centre, and the gate tracker counts the pass by the
same rule as the policy's. A body that reaches the far point without the pass being counted
(it crossed outside the frame) goes back to the near point and tries again.
"""

from __future__ import annotations

import numpy as np

LEAD_IN = 1.5  # m before the gate
LEAD_OUT = 1.0  # m past the gate
ALIGNED = 0.3  # m


class ModelLeg:
    """The two setpoints of a model-based pass of gate `k` of `track`; `goal(position)` picks one."""

    def __init__(self, track, k: int):
        p, n = np.asarray(track.gate_positions[k], float), np.asarray(track.gate_normals[k], float)
        self.gate = int(k)
        self.entry = p - LEAD_IN * n
        self.exit = p + LEAD_OUT * n
        self.through = False

    def goal(self, position) -> np.ndarray:
        """(3,) NED goal for the body at `position` (3,)."""
        position = np.asarray(position, dtype=float)
        if not self.through and np.linalg.norm(position - self.entry) < ALIGNED:
            self.through = True
        elif self.through and np.linalg.norm(position - self.exit) < ALIGNED:
            self.through = False  # at the far point without a pass: try again
        return self.exit if self.through else self.entry
