"""Settings of the time-optimal solve (a frozen dataclass): grid, bounds, IPOPT limits."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from hexsitl.errors import ConfigError

#: the fitness flight's length (s): 1200 steps at 100 Hz
FITNESS_SECONDS = 12.0
#: the most start-up laps a solve accepts (more is a typo, and the NLP grows with each)
MAX_LAPS = 20


@dataclass(frozen=True)
class OptimalConfig:
    """How the minimum-time problem is discretised and solved.

    Attributes:
        laps: start-up laps flown from rest before the periodic steady lap (>= 1); the steady lap
            ends in the state it starts in, so repeating it fills the fitness flight.
        periodic: add the periodic steady lap (looped tracks only).
        nodes_per_gate: shooting intervals per gate segment in the free-time stages.
        substeps: integrator steps per shooting interval in the free-time stages.
        max_tilt: bound (rad) on roll and pitch of paper physics (its ZYX Euler angles are
            singular at pitch +-pi/2); realistic physics (quaternions) needs none.
        max_rate: bound (rad/s) on every body rate (keeps IPOPT away from spinning solutions).
        gate_margin: (m) the crossing point stays this far inside the gate's opening.
        crossing_eps: (m) on the simulator's grid, the step before a crossing ends at least
            this far before the gate plane and the crossing step at least this far past it.
        guess_speed: (m/s) speed of the straight-line initial guess and slow first stage (faster
            where a segment would otherwise need intervals longer than `max_substep` allows).
        max_substep: (s) longest integrator step of the free-time stages: the interval length
            is bounded by substeps * max_substep (RK4 on the 0.04 s motor lag is unstable
            beyond about 0.1 s, and long Euler steps are inaccurate).
        effort_weight: weight of the command regulariser in the minimum-time stage.
        max_iter: IPOPT iteration limit per stage.
        max_cpu_s: IPOPT CPU-time limit (s) per stage.
        tol: IPOPT's convergence tolerance.
        grid: finish with a third stage on the simulator's own control grid (dt, its discrete
            step), so that the result replays exactly in hexsitl's Simulator.
    """

    laps: int = 1
    periodic: bool = True
    nodes_per_gate: int = 8
    substeps: int = 2
    max_tilt: float = 1.2
    max_rate: float = 30.0
    gate_margin: float = 0.05
    crossing_eps: float = 1e-4
    guess_speed: float = 2.0
    max_substep: float = 0.03
    effort_weight: float = 1e-3
    max_iter: int = 3000
    max_cpu_s: float = 300.0
    tol: float = 1e-6
    grid: bool = True

    def __post_init__(self):
        if isinstance(self.laps, bool) or int(self.laps) != self.laps or not 1 <= self.laps <= MAX_LAPS:
            raise ConfigError(f"laps must be an integer from 1 to {MAX_LAPS}, got {self.laps!r}")
        for name in ("nodes_per_gate", "substeps", "max_iter"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < 1:
                raise ConfigError(f"{name} must be a positive integer, got {value!r}")
        for name in ("max_tilt", "max_rate", "guess_speed", "max_substep", "max_cpu_s", "tol", "crossing_eps"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"{name} must be a positive number, got {value!r}")
        if not (math.isfinite(self.gate_margin) and self.gate_margin >= 0):
            raise ConfigError(f"gate_margin must be a non-negative number, got {self.gate_margin!r}")
        if not (math.isfinite(self.effort_weight) and self.effort_weight >= 0):
            raise ConfigError(f"effort_weight must be a non-negative number, got {self.effort_weight!r}")
        if self.max_tilt >= math.pi / 2:
            raise ConfigError("max_tilt must stay below pi/2 (the Euler singularity of paper physics)")
        object.__setattr__(self, "laps", int(self.laps))

    def to_dict(self) -> dict:
        return asdict(self)
