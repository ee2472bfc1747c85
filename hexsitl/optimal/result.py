"""The outcome of a time-optimal solve (a frozen dataclass) and the flight measures taken from its trajectory."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hexsitl.models.dynamics import Physics
from hexsitl.optimal.stack import solver_stack

#: IPOPT's status of a solve stopped at its CPU-time limit
CPU_LIMIT = "Maximum_CpuTime_Exceeded"


@dataclass(frozen=True, eq=False)
class Stage:
    """One IPOPT solve: its name, IPOPT's return status, iterations, wall time and process CPU time (s)."""

    name: str
    status: str
    iterations: int
    seconds: float
    cpu_seconds: float

    @property
    def succeeded(self) -> bool:
        """IPOPT converged to its tolerance (Solve_Succeeded)."""
        return self.status == "Solve_Succeeded"

    @property
    def acceptable(self) -> bool:
        """Converged to tolerance or to IPOPT's relaxed acceptable level."""
        return self.succeeded or self.status == "Solved_To_Acceptable_Level"

    def to_dict(self) -> dict:
        return {"name": self.name, "status": self.status, "iterations": self.iterations,
                "seconds": round(self.seconds, 4),
                "cpu_seconds": round(self.cpu_seconds, 4)}


@dataclass(frozen=True, eq=False)
class OptimalResult:
    """A minimum-time flight of one body through one track, or why there is none.

    Attributes:
        body, track, physics: what was solved (names; physics "paper" | "realistic").
        laps: start-up laps; steady: whether a periodic steady lap ends the flight.
        converged: the final stage reached IPOPT's Solve_Succeeded, the stages before it at least
            IPOPT's acceptable level (they only shape its start and its times); never True for
            an unconverged iterate.
        status: IPOPT's return status of the stage that decided (the last one, or the failing one).
        reason: why there is no optimum (None when converged).
        stages: the IPOPT solves in order (retries included).
        build_seconds: NLP construction (free-time NLP, 0 when cached; grid NLP); solve_seconds:
            the IPOPT solves (wall time); solve_cpu_seconds: their process CPU time (what a
            shared machine's load does not inflate).
        dt: the sample period of `t`/`states`/`commands` (the simulator's dt on the grid stage).
        t (T + 1,) s; states (T + 1, nx) in the simulator's state order (`state_names`); commands
            (T, n) U in [0, 1], command i held from t[i] to t[i + 1].
        crossings: (S,) sample index at which each segment's gate is crossed.
        steady_start: sample index where the periodic steady lap starts (None without one); the
            last sample equals it, so samples steady_start + 1 .. end repeat.
        lap_times: each start-up lap's time (s), then the steady lap's (when there is one).
        steady_lap_time: the periodic lap's time (s) or None.
        total_time: time of the whole solved flight (s).
        fitness: gates this flight passes within the 12 s fitness flight (the steady lap
            repeated), by the env's rule; None when not converged.
        peak_speed (m/s), peak_acceleration (m/s^2, kinematic), peak_tilt (rad).
        warm: the free-time stage's solution (X, V, H, intervals) for warm-starting a relative.
        stack: the numeric stack the solve ran on (`stack.solver_stack`, taken when the result is made).
    """

    body: str
    track: str
    physics: str
    laps: int
    steady: bool
    converged: bool
    status: str
    reason: str | None
    stages: tuple[Stage, ...]
    build_seconds: float
    solve_seconds: float
    dt: float | None = None
    state_names: tuple[str, ...] = ()
    t: np.ndarray | None = field(default=None, repr=False)
    states: np.ndarray | None = field(default=None, repr=False)
    commands: np.ndarray | None = field(default=None, repr=False)
    crossings: np.ndarray | None = field(default=None, repr=False)
    steady_start: int | None = None
    lap_times: tuple[float, ...] = ()
    steady_lap_time: float | None = None
    total_time: float | None = None
    fitness: int | None = None
    peak_speed: float | None = None
    peak_acceleration: float | None = None
    peak_tilt: float | None = None
    warm: tuple | None = field(default=None, repr=False)
    stack: dict = field(default_factory=solver_stack)

    @property
    def cpu_limited(self) -> bool:
        """A stage stopped at IPOPT's CPU-time limit (`OptimalConfig.max_cpu_s`): where it stopped, and so
        everything after it, depends on the machine's speed and load, not only on the numeric stack."""
        return any(s.status == CPU_LIMIT for s in self.stages)

    def flight(self) -> Flight:
        """The sampled flight of a converged result; ValueError for a result without one."""
        if not self.converged or self.t is None or self.states is None or self.commands is None \
                or self.crossings is None:
            raise ValueError(f"{self.body} on {self.track} has no flight: {self.reason}")
        return Flight(self.t, self.states, self.commands, self.crossings, self.steady_start, self.dt)

    def to_dict(self) -> dict:
        """JSON-friendly summary (no trajectory arrays)."""
        def r(x, d=4):
            return None if x is None else round(float(x), d)

        return {
            "body": self.body, "track": self.track, "physics": self.physics, "laps": self.laps,
            "steady_lap": self.steady, "converged": self.converged, "status": self.status,
            "reason": self.reason, "fitness": self.fitness, "total_time": r(self.total_time),
            "lap_times": [r(x) for x in self.lap_times], "steady_lap_time": r(self.steady_lap_time),
            "peak_speed": r(self.peak_speed, 3), "peak_acceleration": r(self.peak_acceleration, 3),
            "peak_tilt_deg": None if self.peak_tilt is None else round(math.degrees(self.peak_tilt), 2),
            "build_seconds": r(self.build_seconds, 3), "solve_seconds": r(self.solve_seconds, 3),
            "solve_cpu_seconds": r(sum(s.cpu_seconds for s in self.stages), 3),
            "dt": self.dt, "samples": None if self.t is None else int(self.t.size),
            "stages": [s.to_dict() for s in self.stages],
            "cpu_limited": self.cpu_limited, "stack": dict(self.stack),
        }


@dataclass(frozen=True, eq=False)
class Flight:
    """The arrays of a converged result: t (T + 1,), states (T + 1, nx), commands (T, n), crossings
    (S,), steady_start (index or None), dt (s, or None for a free-time result's uneven samples)."""

    t: np.ndarray
    states: np.ndarray
    commands: np.ndarray
    crossings: np.ndarray
    steady_start: int | None
    dt: float | None


def tilt(physics, states: np.ndarray) -> np.ndarray:
    """(T,) angle (rad) between the body's z axis and the world's, of states (T, nx)."""
    if Physics.parse(physics) is Physics.PAPER:
        c = np.cos(states[:, 6]) * np.cos(states[:, 7])
    else:
        q = states[:, 6:10] / np.linalg.norm(states[:, 6:10], axis=1, keepdims=True)
        c = 1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2)
    return np.arccos(np.clip(c, -1.0, 1.0))


def peaks(physics, t: np.ndarray, states: np.ndarray) -> tuple[float, float, float]:
    """(peak speed m/s, peak kinematic acceleration m/s^2, peak tilt rad) of a sampled flight."""
    vel = states[:, 3:6]
    acc = np.diff(vel, axis=0) / np.diff(t)[:, None]
    return (float(np.linalg.norm(vel, axis=1).max()), float(np.linalg.norm(acc, axis=1).max()),
            float(tilt(physics, states).max()))
