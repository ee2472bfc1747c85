"""Fitness evaluation: a deterministic 12 s rollout from the track's start (the paper's fitness).

The result carries the flight itself (`EvalFlight`: the core's states, the applied motor commands
and the target gate at every step, with the body and track flown), so that a figure, a replay or
a log of the evaluation needs no second flight.

Also where a policy is opened from what `train` writes (`trained_policy`, `load_policy`): the
policies themselves are hexsitl.policy's.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hexsitl.actions import actions_to_commands, commands_to_actions
from hexsitl.env.config import CrashReason, EnvConfig
from hexsitl.env.core import StepOut
from hexsitl.env.factory import make_core, resolve_inputs
from hexsitl.env.fitness import fitness_env
from hexsitl.errors import TrainingError
from hexsitl.learning import artifacts as art
from hexsitl.learning.config import TrainConfig
from hexsitl.models.airframe import Airframe
from hexsitl.models.dynamics import PhysicsConfig
from hexsitl.policy.onnx import OnnxPolicy
from hexsitl.policy.sb3 import SB3Policy, load_model
from hexsitl.tracks.track import Track


@dataclass(frozen=True, eq=False)
class EvalFlight:
    """The evaluation flight step by step, as the env core flew it: T steps of dt seconds.

    physics: "paper" | "realistic", the layout of `states` (T, nx): the core's state at each step,
    the one the policy observed there (paper: NED position, velocity, ZYX Euler angles, body rates;
    realistic: NED position, velocity, quaternion w-first body -> NED, body rates, rotor state);
    commands (T, n): the motor commands U in [0, 1] applied from each state; targets (T,): the
    target gate at each state; airframe, track: the body and track flown. The state after the
    last step is not kept (the episode ended there).
    """

    physics: str
    dt: float
    states: np.ndarray = field(repr=False)
    commands: np.ndarray = field(repr=False)
    targets: np.ndarray = field(repr=False)
    airframe: Airframe = field(repr=False)
    track: Track = field(repr=False)

    @property
    def times(self) -> np.ndarray:
        """(T,) s from the start."""
        return np.arange(len(self.states)) * self.dt

    @property
    def positions(self) -> np.ndarray:
        """(T, 3) NED m."""
        return self.states[:, 0:3]

    @property
    def speeds(self) -> np.ndarray:
        """(T,) m/s."""
        return np.linalg.norm(self.states[:, 3:6], axis=1)


@dataclass(frozen=True)
class EvalResult:
    """Outcome of the evaluation rollout.

    gates: gates passed within the episode (0 on a crash if crash_means_zero); lap_time: mean
    lap time (s) or None; max_reward: best training-episode return (None without a record);
    episode_return: return of the evaluation episode; crashed and crash (reason);
    trajectory (T, 3) NED positions and speeds (T,) m/s for plotting, one sample per step of dt
    seconds (the flight's control period); flight: the whole flight (EvalFlight: states,
    commands, target gates, body and track) where `evaluate` flew it, else None.
    """

    gates: int
    lap_time: float | None
    max_reward: float | None
    crashed: bool
    crash: str
    episode_return: float
    steps: int
    trajectory: np.ndarray = field(repr=False)
    speeds: np.ndarray = field(repr=False)
    dt: float = 0.01
    flight: EvalFlight | None = field(default=None, repr=False)

    def to_dict(self) -> dict:
        return {"gates": self.gates, "lap_time": self.lap_time, "max_reward": self.max_reward,
                "crashed": self.crashed, "crash": self.crash, "episode_return": self.episode_return,
                "steps": self.steps}


def trained_policy(run_dir) -> SB3Policy:
    """The SB3 policy of training folder `run_dir` (TrainingError unless it is a complete one)."""
    run_dir = art.check_run_dir(run_dir)
    model = load_model(run_dir / art.MODEL)
    path = run_dir / art.NORMALISATION
    if not path.is_file():
        raise TrainingError(f"{run_dir}: not a trained policy folder (missing {art.NORMALISATION})")
    return SB3Policy(model, art.Normalisation.load(path), source=run_dir)


def load_policy(path):
    """A training folder (SB3) or an .onnx file, as a commands callable."""
    path = Path(path)
    return OnnxPolicy(path) if path.suffix == ".onnx" else trained_policy(path)


def evaluation_config(physics) -> EnvConfig:
    """The env of the paper's fitness: the track's fixed start and its own bounds.

    physics: a physics name ("paper" | "realistic": its default settings) or a full PhysicsConfig
    (an exported policy's own settings, control rate included).
    """
    return fitness_env(physics if isinstance(physics, PhysicsConfig) else PhysicsConfig(physics))


def fly(policy, airframe, track, env_config: EnvConfig) -> tuple[StepOut, EvalFlight]:
    """One deterministic episode, recorded. Returns (StepOut of the end, the EvalFlight).

    policy: observations (1, 16) -> motor commands U (1, n); airframe, track: objects or names.
    """
    airframe, track = resolve_inputs(airframe, track)
    core = make_core(airframe, track, env_config, n_envs=1, seed=0)
    obs = core.reset(0)
    states, actions, targets = [], [], []
    for _ in range(env_config.episode_steps):
        a = commands_to_actions(policy(obs))
        states.append(core.states[0].copy())
        actions.append(a[0].copy())
        targets.append(int(core.target[0]))
        out = core.step(a)
        if out.done_idx.size:
            commands = actions_to_commands(np.array(actions))  # as the core applied them, element by element
            flight = EvalFlight(str(env_config.physics.physics.value), float(env_config.physics.dt),
                                np.array(states), commands, np.array(targets, dtype=np.int64), airframe, track)
            return out, flight
        obs = out.obs
    raise AssertionError("episode did not end")  # pragma: no cover - the core truncates


def rollout(policy, airframe, track, env_config: EnvConfig):
    """One deterministic episode. Returns (StepOut of the end, positions (T, 3), speeds (T,)):
    the state at each of its T steps, before the step (see `fly` for the whole flight)."""
    out, flight = fly(policy, airframe, track, env_config)
    return out, flight.positions, flight.speeds


def _check_fit(source, policy, airframe, config: EnvConfig) -> None:
    """TrainingError unless the policy commands this body's rotors at the flight's control rate."""
    model = getattr(policy, "model", None)
    n = getattr(policy, "n_act", None) or (model.action_space.shape[0] if model is not None else None)
    if n is not None and n != airframe.n_rotors:
        raise TrainingError(f"{source}: the policy commands {n} motors, the body '{airframe.name}' has "
                            f"{airframe.n_rotors} rotors")
    rate = getattr(policy, "control_rate_hz", None)
    if rate is not None and abs(rate * config.physics.dt - 1.0) > 1e-9:
        raise TrainingError(f"{source}: the policy acts at {rate:g} Hz; the fitness flight steps at "
                            f"{1.0 / config.physics.dt:g} Hz")


def evaluate(run_dir, track=None, *, crash_means_zero: bool = False, policy=None,
             airframe=None, physics=None) -> EvalResult:
    """Fitness of a trained policy: gates passed in a deterministic 12 s rollout from the start.

    Args:
        run_dir: a training folder (or an .onnx file when `policy` is None).
        track: Track or name/path; default the track the policy was trained on.
        crash_means_zero: the public code's rule (a crash scores 0 gates).
        policy, airframe, physics: override what is read from run_dir (physics: a name or a
            PhysicsConfig).
    """
    run_dir = Path(run_dir)
    max_reward = None
    if run_dir.suffix == ".onnx":
        pol = policy or OnnxPolicy(run_dir)
        airframe = airframe or pol.airframe
        track = track or pol.track
        physics = physics or pol.physics_config
    else:
        run_dir = art.check_run_dir(run_dir)
        pol = policy or load_policy(run_dir)
        airframe = airframe or str(run_dir / art.AIRFRAME)
        track = track or str(run_dir / art.TRACK)
        physics = physics or TrainConfig.load(run_dir / art.CONFIG).physics
        if (run_dir / art.EPISODES).is_file():
            rets = art.read_episodes(run_dir / art.EPISODES)["return"]
            max_reward = float(rets.max()) if rets.size else None
    airframe, track = resolve_inputs(airframe, track)
    config = evaluation_config(physics)
    _check_fit(run_dir, pol, airframe, config)
    out, flight = fly(pol, airframe, track, config)
    reason = CrashReason(int(out.ep_crash[0]))
    crashed = reason in (CrashReason.OUT_OF_BOUNDS, CrashReason.NONFINITE)
    gates = 0 if (crashed and crash_means_zero) else int(out.ep_gates[0])
    lap = float(out.ep_lap_time[0])
    return EvalResult(gates, lap if lap == lap else None, max_reward, crashed, reason.name.lower(),
                      float(out.ep_return[0]), int(out.ep_length[0]), flight.positions, flight.speeds,
                      flight.dt, flight)
