"""A run's evaluation flight as a view shows it: the fitness rollout of `hexsitl evaluate`, replayed or logged.

`hexsitl.learning.evaluate.evaluate` returns the flight it flew (`EvalResult.flight`: the core's
states, the applied motor commands and the target gate at every step, with the body and track), so
nothing here flies again: `flight_of(result)` turns an evaluation into what the view draws,
`write_evaluation_replay(result, out)` writes its 3-D replay (what `hexsitl evaluate --html` and
the demo write), `evaluation_flight(run)` evaluates a run and keeps both, and
`write_evaluation_ulog` logs the flight as a PX4 ULog.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hexsitl.errors import ConfigError
from hexsitl.learning.evaluate import EvalResult, evaluate
from hexsitl.models.airframe import Airframe
from hexsitl.tracks.track import Track
from hexsitl.ulog_flight import trajectory_to_ulog
from hexsitl.ulog_topics import NavState, Pilot
from hexsitl.view.flight import ViewFlight
from hexsitl.view.replay import write_replay


@dataclass(frozen=True)
class EvaluationFlight:
    """flight: what the view draws; result: the evaluation's outcome (its `flight` the EvalFlight);
    airframe, track: as flown; states: (T, nx) the core's states in the result's physics layout;
    targets: (T,) the target gate at each step; physics: "paper" | "realistic" (the states' layout)."""

    flight: ViewFlight
    result: EvalResult
    airframe: Airframe
    track: Track
    states: np.ndarray
    targets: np.ndarray
    physics: str


def race_title(result: EvalResult) -> str:
    """The replay's text beside the body for an evaluation: gates passed and the lap time."""
    lap = "" if result.lap_time is None else f", lap {result.lap_time:.2f} s"
    return f"{result.gates} gate{'' if result.gates == 1 else 's'}{lap}"


def flight_of(result: EvalResult) -> EvaluationFlight:
    """The evaluation `result` as a view shows it: its states, commands and target gate at each step.
    ConfigError for a result that carries no flight (one built by hand, not by `evaluate`)."""
    ev = result.flight
    if ev is None:
        raise ConfigError("this evaluation result carries no flight (it was not returned by evaluate())")
    labels = tuple(f"gate {int(g)}" for g in ev.targets)
    flight = ViewFlight.from_states(ev.times, ev.states, ev.physics, ev.commands, labels)
    return EvaluationFlight(flight, result, ev.airframe, ev.track, ev.states, ev.targets, ev.physics)


def evaluation_flight(run, track=None, airframe=None) -> EvaluationFlight:
    """Evaluate `run` (a training folder or a policy .onnx) as `hexsitl evaluate` does and keep its flight."""
    return flight_of(evaluate(Path(run), track, airframe=airframe))


def write_evaluation_replay(result: EvalResult, out, *, optimal=None, fps: float = 25.0,
                            title: str | None = None) -> Path:
    """Write the 3-D replay of an evaluation's flight to `out` (.html); returns the path.

    optimal: (times (K,), positions (K, 3) NED) of a second trajectory drawn beside it (e.g. the
    body's time-optimal one), or None. title: beside the body (default: gates and lap time).
    """
    ev = flight_of(result)
    return write_replay(ev.flight, ev.airframe, ev.track, out, optimal=optimal, fps=fps,
                        title=title if title is not None else race_title(result))


def write_evaluation_ulog(run, out, *, track=None, airframe=None, rate_hz: float = 0.0) -> Path:
    """Fly `run` as `hexsitl evaluate` does and write the flight as a ULog (every step by default):
    the pilot is the policy, the position setpoint the target gate, the gate passes logged strings."""
    ev = evaluation_flight(run, track, airframe)
    gates = np.asarray(ev.track.gate_positions, float)
    passed = np.concatenate([[0], np.cumsum(ev.targets[1:] != ev.targets[:-1])])
    events = [(float(ev.flight.times[i]), f"gate {int(ev.targets[i - 1])} passed")
              for i in np.flatnonzero(np.diff(ev.targets)) + 1]
    return trajectory_to_ulog(out, ev.flight.times, ev.states, ev.flight.commands, ev.physics,
                              position_setpoints=gates[ev.targets], target_gates=ev.targets, gates_passed=passed,
                              events=events, pilot=Pilot.POLICY, nav_state=NavState.AUTO_MISSION,
                              rate_hz=rate_hz, airframe=ev.airframe, track=ev.track)
