"""A run's evaluation flight, recorded: the fitness rollout of `hexsitl evaluate` with attitude, rates and commands.

`evaluation_flight` flies the run exactly as `hexsitl.learning.evaluate.evaluate` does (same env,
same start, same policy) through a recording wrapper around the policy. The rollout returns the
positions; the wrapper keeps each observation and each motor command. The attitude comes from the
observation (docs/conventions.md, "Observation"): roll and pitch as they are, and yaw as the
observed relative yaw plus the yaw of the target gate, which is the gate whose rotated offset
equals the observed one at that step; the velocity is the observed one turned back by that yaw,
the body rates are observed as they are. `write_evaluation_ulog` logs the flight as a PX4 ULog.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hexsitl.env.factory import resolve_inputs
from hexsitl.learning import artifacts as art
from hexsitl.learning.evaluate import EvalResult, evaluate, load_policy
from hexsitl.models.airframe import Airframe
from hexsitl.observation import wrap_pi
from hexsitl.tracks.track import Track
from hexsitl.ulog_flight import trajectory_to_ulog
from hexsitl.ulog_topics import NavState, Pilot
from hexsitl.view.flight import ViewFlight


class RecordingPolicy:
    """Calls `policy` and keeps every observation (16,) and command (n,) it saw and gave."""

    def __init__(self, policy):
        self.policy = policy
        self.observations: list[np.ndarray] = []
        self.commands: list[np.ndarray] = []

    def __getattr__(self, name):  # model, n_act, control_rate_hz, ... as the policy has them
        return getattr(self.policy, name)

    def __call__(self, obs):
        u = self.policy(obs)
        self.observations.append(np.array(np.atleast_2d(obs)[0], dtype=float))
        self.commands.append(np.array(np.atleast_2d(u)[0], dtype=float))
        return u


@dataclass(frozen=True)
class EvaluationFlight:
    """flight: what the view draws; result: the evaluation's outcome; airframe, track: as flown;
    states: (T, 12) paper-layout states (NED position, velocity, ZYX Euler angles, body rates);
    targets: (T,) the target gate at each step."""

    flight: ViewFlight
    result: EvalResult
    airframe: Airframe
    track: Track
    states: np.ndarray
    targets: np.ndarray


def target_gates(positions: np.ndarray, obs: np.ndarray, track) -> np.ndarray:
    """(T,) index of the target gate at each step: the gate whose offset from the body, rotated by
    -yaw_gate about z, is the observed one (obs[:, 0:3])."""
    g = np.asarray(track.gate_positions, float)
    yaw = np.asarray(track.gate_yaws, float)
    d = positions[:, None, :] - g[None]
    c, s = np.cos(yaw)[None], np.sin(yaw)[None]
    rot = np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1], d[..., 2]], -1)
    err = np.linalg.norm(rot - obs[:, None, 0:3], axis=-1)
    return np.argmin(err, axis=1)


def evaluation_flight(run, track=None, airframe=None) -> EvaluationFlight:
    """Fly `run` (a training folder or a policy .onnx) as `hexsitl evaluate` does and record it."""
    path = Path(run)
    policy = load_policy(path) if path.suffix == ".onnx" else load_policy(art.check_run_dir(path))
    if path.suffix == ".onnx":
        airframe = airframe or policy.airframe
        track = track or policy.track
    else:
        airframe = airframe or str(path / art.AIRFRAME)
        track = track or str(path / art.TRACK)
    airframe, track = resolve_inputs(airframe, track)
    rec = RecordingPolicy(policy)
    result = evaluate(path, track, policy=rec, airframe=airframe)
    obs = np.array(rec.observations)
    pos = np.asarray(result.trajectory, float)[: len(obs)]
    gates = target_gates(pos, obs, track)
    gate_yaw = np.asarray(track.gate_yaws, float)[gates]
    yaw = wrap_pi(obs[:, 8] + gate_yaw)
    euler = np.stack([obs[:, 6], obs[:, 7], yaw], 1)
    c, s = np.cos(gate_yaw), np.sin(gate_yaw)
    vel = np.stack([c * obs[:, 3] - s * obs[:, 4], s * obs[:, 3] + c * obs[:, 4], obs[:, 5]], 1)
    times = np.arange(len(obs)) * result.dt
    labels = tuple(f"gate {int(g)}" for g in gates)
    flight = ViewFlight.from_euler(times, pos, euler, np.array(rec.commands), labels)
    states = np.hstack([pos, vel, euler, obs[:, 9:12]])
    return EvaluationFlight(flight, result, airframe, track, states, gates)


def write_evaluation_ulog(run, out, *, track=None, airframe=None, rate_hz: float = 0.0) -> Path:
    """Fly `run` as `hexsitl evaluate` does and write the flight as a ULog (every step by default):
    the pilot is the policy, the position setpoint the target gate, the gate passes logged strings."""
    ev = evaluation_flight(run, track, airframe)
    gates = np.asarray(ev.track.gate_positions, float)
    passed = np.concatenate([[0], np.cumsum(ev.targets[1:] != ev.targets[:-1])])
    events = [(float(ev.flight.times[i]), f"gate {int(ev.targets[i - 1])} passed")
              for i in np.flatnonzero(np.diff(ev.targets)) + 1]
    return trajectory_to_ulog(out, ev.flight.times, ev.states, ev.flight.commands, "paper",
                              position_setpoints=gates[ev.targets], target_gates=ev.targets, gates_passed=passed,
                              events=events, pilot=Pilot.POLICY, nav_state=NavState.AUTO_MISSION,
                              rate_hz=rate_hz, airframe=ev.airframe, track=ev.track)
