"""The policy's preflight check: fly it for a few simulated seconds in a throwaway simulator.

Before the vehicle arms with the policy as pilot, `check_policy` starts a fresh Simulator of the
same body and physics in the state in which the navigator hands a mission on the policy's own
track over to it (`policy_start`): a settled hover at the fitness flight's start position (kept
ENTRY_MARGIN inside the track's box), facing as the fitness flight starts. That is the start the
policy's fitness was measured from (at rest at the track start), held at the body's hover attitude
as the PositionController leaves it. The policy flies HX_PF_TIME seconds from there. The check
fails when the state stops being finite, the body leaves the track's crash box (the env's
out-of-bounds rule, EnvConfig.bounds, which includes the ground), or the policy outputs a
non-finite command. The vehicle's own simulator and state are never touched.

The optimal pilot's check (`check_optimal`) is the same throwaway flight of its tracker: from the
optimal trajectory's start state (at rest where its leg begins: the takeoff point or the track
start) for the whole 12 s fitness flight, by the same rules (finite, inside the crash box), and it
also fails when there is no optimal flight to track (the solve did not converge, the body cannot
hover). Its result carries the trajectory's gates in 12 s and the body's optimal fitness beside
the gates the tracker passed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hexsitl.env.config import EnvConfig
from hexsitl.env.fitness import fitness_start
from hexsitl.optimal.config import FITNESS_SECONDS
from hexsitl.simulator import Simulator
from hexsitl.sitl.gates import GateTracker
from hexsitl.sitl.ground import inside

#: m: a hand-over point is kept this far inside the track's box (the navigator's entry points)
ENTRY_MARGIN = 0.5


@dataclass(frozen=True)
class PreflightResult:
    """ok: the pilot held the body; reason: why not ('' when ok); flown: simulated s; gates passed;
    trajectory: the gates in 12 s of the trajectory the optimal pilot's tracker flew, from its start;
    optimum: the body's optimal fitness (gates in 12 s from the track start); both None for a policy."""

    ok: bool
    reason: str
    flown: float
    gates: int
    optimum: int | None = None
    trajectory: int | None = None


def inside_box(track, point) -> np.ndarray:
    """(3,) `point` (NED m) moved ENTRY_MARGIN inside the track's box where it is closer to a face."""
    lo, hi = np.asarray(track.bounds_min, float) + ENTRY_MARGIN, np.asarray(track.bounds_max, float) - ENTRY_MARGIN
    return np.clip(np.asarray(point, dtype=float), lo, hi)


def start_yaw(controller, airframe, config, track) -> float:
    """The yaw (rad, relative to the hover attitude: the PositionController's) of the fitness start."""
    return float(controller.body_yaw(fitness_start(airframe, track, config)[None])[0])


def policy_start(controller, airframe, config, track) -> np.ndarray:
    """Hover state (nx,) where a mission on the policy's own `track` is handed over to it: the
    fitness flight's start position (inside_box) and yaw, at the hover attitude."""
    return controller.hover_state(inside_box(track, track.start_position),
                                  start_yaw(controller, airframe, config, track))


def check_policy(pilot, airframe, config, controller, track, seconds: float) -> PreflightResult:
    """Fly `pilot` (an OnnxPilot) on `track` for `seconds` from its hand-over hover; see the module doc."""
    if track is None:
        return PreflightResult(False, "no track to fly", 0.0, 0)
    sim = Simulator(airframe, config)
    lo, hi = EnvConfig().bounds(track)
    state = policy_start(controller, airframe, config, track)
    tracker = GateTracker(track)
    tracker.resync(state[0:3])
    dt = float(config.dt)
    steps = int(round(seconds / dt))
    for i in range(steps):
        u = pilot.act(state, track, tracker.target)
        if not np.all(np.isfinite(u)):
            return PreflightResult(False, f"NaN command at {i * dt:.2f} s", i * dt, tracker.passed)
        state = np.asarray(sim.step(state[None], u[None])[0], dtype=float)
        t = (i + 1) * dt
        if not np.all(np.isfinite(state)) or bool(np.any(sim.invalid)):
            return PreflightResult(False, f"diverged at {t:.2f} s", t, tracker.passed)
        p = state[0:3]
        if not inside(p, lo, hi):
            where = "hit the ground" if p[2] > hi[2] else "left box"
            return PreflightResult(False, f"{where} at {t:.2f} s", t, tracker.passed)
        tracker.update(p)
    return PreflightResult(True, "", steps * dt, tracker.passed)


def check_optimal(pilot, seconds: float = FITNESS_SECONDS, body=None) -> PreflightResult:
    """Fly `pilot` (an OptimalPilot, prepared here if not yet) for `seconds` from its trajectory's
    start in a fresh Simulator of its body (or of `body`: a tracker flown on a body it was not
    solved for) and physics; see the module doc."""
    reason = pilot.prepare()
    if reason is not None:
        return PreflightResult(False, reason, 0.0, 0)
    track, known = pilot.track, {"optimum": pilot.optimum, "trajectory": pilot.fitness}
    sim = Simulator(pilot.airframe if body is None else body, pilot.config)
    lo, hi = EnvConfig().bounds(track)
    state = np.array(pilot.start, dtype=float)
    tracker = GateTracker(track)
    tracker.resync(state[0:3])
    dt = float(pilot.config.dt)
    steps = int(round(seconds / dt))
    for i in range(steps):
        if pilot.ended(i):
            return PreflightResult(True, "", i * dt, tracker.passed, **known)
        u = pilot.act(i, state)
        state = np.asarray(sim.step(state[None], u[None])[0], dtype=float)
        t = (i + 1) * dt
        if not np.all(np.isfinite(state)) or bool(np.any(sim.invalid)):
            return PreflightResult(False, f"diverged at {t:.2f} s", t, tracker.passed, **known)
        p = state[0:3]
        if not inside(p, lo, hi):
            where = "hit the ground" if p[2] > hi[2] else "left box"
            return PreflightResult(False, f"{where} at {t:.2f} s", t, tracker.passed, **known)
        tracker.update(p)
    return PreflightResult(True, "", steps * dt, tracker.passed, **known)
