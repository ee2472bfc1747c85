"""The leg plan: who flies each leg of a mission: the ONNX policy, the PositionController or the optimal pilot.

The `HX_PILOT` parameter picks the rule (`PilotMode`):

- POLICY: the policy flies every leg (arming first runs its preflight check, `preflight.py`).
- MODEL: the model-based controller flies every leg (any hover-feasible body).
- OPTIMAL: the optimal pilot (`optimal_pilot.py`: the body's time-optimal flight through its own
  track, tracked by a time-varying LQR) flies a mission that is its own track, from the
  trajectory's start (arming first runs its preflight check); any other mission is model-based
  (the optimum exists for the own track only).
- AUTO (default): the policy flies the legs it was trained for, the model-based controller the
  rest. A mission that is the policy's own track (its gates, to 5 cm) is all policy. On any
  other mission, the leg towards gate k is the policy's when everything its observation holds
  there is inside its training envelope (`Envelope`, from its training track): the distances
  from gate k-1 to gate k and from gate k to gate k+1 are at most the track's longest gate
  spacing (+10 %), the turn between gate k-1's and gate k's heading at most the track's largest
  (+15 deg), gate k's height within the track's heights (+-0.5 m), its size at least the
  track's smallest, and, for a policy trained on a looping track, there is a gate after it (the
  last gate of a mission flown once is model-based: its observation has no next gate). A
  policy without a track in its metadata, or one that failed its preflight check, flies
  nothing in AUTO. AUTO never picks the optimal pilot (it is not solved unless asked for: a
  solve costs seconds, and on its own track a fit policy is what AUTO is for).

A leg plan is a tuple of `Pilot`, one per gate, made once per mission (and when the
parameter or the preflight verdict changes), so the control loop only indexes it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum, IntEnum

import numpy as np

SPACING_MARGIN = 1.10
TURN_MARGIN = math.radians(15.0)
HEIGHT_MARGIN = 0.5  # m


class PilotMode(IntEnum):
    """Values of the HX_PILOT parameter."""

    AUTO = 0
    POLICY = 1
    MODEL = 2
    OPTIMAL = 3


class Pilot(Enum):
    """Who flies a leg."""

    POLICY = "policy"
    MODEL = "model-based"
    OPTIMAL = "optimal"


def _spacings(track) -> np.ndarray:
    """(G,) distance from gate k-1 to gate k (gate 0: from the last gate when looping, else 0)."""
    p = track.gate_positions
    d = np.linalg.norm(p - np.roll(p, 1, axis=0), axis=1)
    if not track.loop:
        d[0] = 0.0
    return d


def _turns(track) -> np.ndarray:
    """(G,) |heading change| (rad) from gate k-1 to gate k (gate 0 of an open track: 0)."""
    y = track.gate_yaws
    t = np.abs((y - np.roll(y, 1) + math.pi) % (2 * math.pi) - math.pi)
    if not track.loop:
        t[0] = 0.0
    return t


@dataclass(frozen=True)
class Envelope:
    """What the policy saw in training, from its track: limits of the legs it may fly."""

    max_spacing: float
    max_turn: float
    min_height: float  # m above home (-z)
    max_height: float
    min_size: float
    loops: bool  # the training track loops: every observation it saw had a next gate

    @classmethod
    def of(cls, track) -> Envelope:
        h = -track.gate_positions[:, 2]
        return cls(max_spacing=float(_spacings(track).max()) * SPACING_MARGIN,
                   max_turn=float(_turns(track).max()) + TURN_MARGIN,
                   min_height=float(h.min()) - HEIGHT_MARGIN, max_height=float(h.max()) + HEIGHT_MARGIN,
                   min_size=float(track.gate_sizes.min()), loops=bool(track.loop))

    def outside(self, track, k: int, spacing: np.ndarray, turns: np.ndarray) -> str | None:
        """Why the leg towards gate k of `track` is outside the envelope, or None.

        spacing, turns: `_spacings(track)` and `_turns(track)`, computed once per track.
        """
        n = track.n_gates
        if spacing[k] > self.max_spacing:
            return f"gate {k} {spacing[k]:.1f} m from last > {self.max_spacing:.1f}"
        nxt = (k + 1) % n
        if (track.loop or k + 1 < n) and spacing[nxt] > self.max_spacing:
            return f"gate {nxt} {spacing[nxt]:.1f} m on > {self.max_spacing:.1f}"
        if turns[k] > self.max_turn:
            return f"turn {math.degrees(turns[k]):.0f} deg at gate {k}"
        height = -float(track.gate_positions[k, 2])
        if not self.min_height <= height <= self.max_height:
            return f"gate {k} at {height:.1f} m, not {self.min_height:.1f}-{self.max_height:.1f}"
        if self.loops and not track.loop and k == n - 1:
            return "no gate after it"
        if track.gate_sizes[k] < self.min_size:
            return f"gate {k} {track.gate_sizes[k]:.1f} m wide < {self.min_size:.1f}"
        return None


@dataclass(frozen=True)
class LegPlan:
    """pilots: (G,) Pilot per gate; reasons: (G,) why a leg is model-based in AUTO (or '')."""

    pilots: tuple
    reasons: tuple

    def summary(self) -> str:
        if all(p is Pilot.OPTIMAL for p in self.pilots):
            return "all legs optimal"
        n_policy = sum(p is Pilot.POLICY for p in self.pilots)
        if n_policy == len(self.pilots):
            return "all legs policy"
        if n_policy == 0:
            return "all legs model-based"
        return f"{n_policy} of {len(self.pilots)} legs policy"


def plan_legs(mode: PilotMode, track, own_track, is_own: bool, policy_fit: bool,
              optimal_unfit: str | None = None) -> LegPlan:
    """The pilot of each leg of a mission over `track`.

    Args:
        mode: the HX_PILOT rule. track: the mission's gates. own_track: the policy's training
            track (None: unknown). is_own: the mission is the policy's own track.
        policy_fit: there is a policy and it has not failed its preflight check.
        optimal_unfit: in OPTIMAL, why the optimal pilot cannot fly (None: it passed its check).
    """
    n = track.n_gates
    if mode is PilotMode.OPTIMAL:
        why = optimal_unfit or ("" if is_own else "not its track")
        if why:
            return LegPlan((Pilot.MODEL,) * n, (f"optimal: {why}",) * n)
        return LegPlan((Pilot.OPTIMAL,) * n, ("",) * n)
    if mode is PilotMode.POLICY:
        return LegPlan((Pilot.POLICY,) * n, ("",) * n)
    if mode is PilotMode.MODEL:
        return LegPlan((Pilot.MODEL,) * n, ("HX_PILOT = 2",) * n)
    if not policy_fit:
        return LegPlan((Pilot.MODEL,) * n, ("no fit policy",) * n)
    if is_own:
        return LegPlan((Pilot.POLICY,) * n, ("",) * n)
    if own_track is None:
        return LegPlan((Pilot.MODEL,) * n, ("the policy's track is unknown",) * n)
    env = Envelope.of(own_track)
    spacing, turns = _spacings(track), _turns(track)
    reasons = tuple(env.outside(track, k, spacing, turns) or "" for k in range(n))
    return LegPlan(tuple(Pilot.MODEL if r else Pilot.POLICY for r in reasons), reasons)
