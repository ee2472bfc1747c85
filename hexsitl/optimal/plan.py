"""Which gate each segment of the flight ends at, and the start state: the fitness flight's layout.

A flight is `laps` start-up laps from rest (segment i ends at gate i mod G) followed, on a looped
track, by one periodic steady lap: G more segments that end in the state they start in (the
crossing of the last gate), so that repeating the steady lap fills the 12 s fitness flight.
"""

from __future__ import annotations

from dataclasses import dataclass

from hexsitl.env.fitness import fitness_env, fitness_start
from hexsitl.errors import ConfigError
from hexsitl.optimal.config import OptimalConfig

#: the fitness flight's start (hexsitl.env.fitness): where every optimal flight from rest begins
start_state = fitness_start
__all__ = ["Plan", "fitness_env", "make_plan", "start_state"]


@dataclass(frozen=True)
class Plan:
    """The segment layout of one flight.

    gates: (S,) gate index each segment ends at; steady_from: index of the first segment of the
    periodic steady lap, or None without one; n_gates: G.
    """

    gates: tuple[int, ...]
    steady_from: int | None
    n_gates: int

    @property
    def n_segments(self) -> int:
        return len(self.gates)

    @property
    def startup_segments(self) -> int:
        """Segments flown before the steady lap (all of them without one)."""
        return self.n_segments if self.steady_from is None else self.steady_from


def make_plan(track, config: OptimalConfig) -> Plan:
    """The plan of `config.laps` start-up laps (+ a periodic lap when the track loops and config asks)."""
    g = track.n_gates
    if not track.loop and config.laps != 1:
        raise ConfigError(f"track {track.name!r} does not loop: it has one lap, got laps = {config.laps}")
    startup = config.laps * g
    periodic = bool(config.periodic and track.loop)
    total = startup + (g if periodic else 0)
    return Plan(tuple(i % g for i in range(total)), startup if periodic else None, g)
