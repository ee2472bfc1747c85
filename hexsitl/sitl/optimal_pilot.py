"""The optimal pilot: flies the body's time-optimal flight through its own track with the optimum's LQR tracker.

`OptimalPilot(airframe, track, config)` solves the body's minimum-time flight through `track`
(`hexsitl.optimal.solve_optimal`, default settings: from the fitness flight's start, at rest at the
track start, one start-up lap then the periodic steady lap) in the physics the vehicle flies, and
the time-varying LQR gains along it (`hexsitl.optimal.tracker.gains`: the simulator's own step
linearised at every 10 ms sample). `prepare()` does both once (seconds in paper physics, about
20 s in realistic physics) and caches them per (body, track, physics) for the process, so a
second vehicle, a reboot or a pilot switch pays nothing.

Flying: `act(k, state)` is the command of the k-th control step since the optimal leg started
(time counts from the leg's start, where the body is at rest at the trajectory's start state).
The reference is the solved flight with its steady lap repeated; the gains come for the 12 s
fitness flight, and past its first half (`PERIODIC_FROM`) step k is mapped back by whole steady
laps (the reference is periodic there and the gains far from the horizon's end are too), so the
pilot races a looped track for as long as the mission runs. An open track (no steady lap) ends
with its reference (`ended(k)`).
"""

from __future__ import annotations

import numpy as np

from hexsitl.errors import HexsitlError
from hexsitl.models.dynamics import Physics, PhysicsConfig
from hexsitl.optimal import OptimalConfig, OptimalResult, solve_optimal
from hexsitl.optimal.step import to_command
from hexsitl.optimal.tracker import gains

#: fraction of the 12 s gain horizon after which step k is mapped back by whole steady laps
PERIODIC_FROM = 0.5
#: m: the optimal leg is given up (the vehicle holds) when the body is this far off the reference
TRACK_LOST = 1.0

_CACHE: dict = {}


def _key(airframe, track, config: PhysicsConfig) -> tuple:
    return (airframe.name, np.asarray(airframe.genome).tobytes(), track.name,
            np.asarray(track.gate_positions).tobytes(), np.asarray(track.gate_yaws).tobytes(), bool(track.loop),
            repr(config))


class OptimalPilot:
    """The tracker of one body's optimal flight through one track (see the module doc).

    Attributes (after `prepare()`): result (OptimalResult), reason (why there is no flight to
    track, or None), x_ref (T + 1, nx) and v_ref (T, n) the reference in the solver's command
    variable, K (T, n, nx) the gains, start (nx,) the trajectory's start state (at rest).
    """

    def __init__(self, airframe, track, config: PhysicsConfig):
        self.airframe, self.track, self.config = airframe, track, config
        self.physics: Physics = config.physics
        self.result: OptimalResult | None = None
        self.reason: str | None = None
        self.period: int | None = None  # steps of the steady lap (None: no steady lap)
        self._base: int | None = None  # first sample of the periodic mapping (None: none)
        self._prepared = False

    # ---- the solve -------------------------------------------------------------------------------
    def prepare(self) -> str | None:
        """Solve (or take from the cache) the optimum and its gains; returns why not (None: ready)."""
        if self._prepared:
            return self.reason
        key = _key(self.airframe, self.track, self.config)
        if key not in _CACHE:
            _CACHE[key] = self._solve()
        self.result, self.reason, ref = _CACHE[key]
        if ref is not None:
            self.x_ref, self.v_ref, self.K = ref
            f = self.result.flight()
            rows = f.states.shape[0] - 1
            self.period = None if f.steady_start is None else rows - f.steady_start
            steps = self.v_ref.shape[0]
            base = None
            if self.period is not None and f.steady_start is not None:
                base = max(f.steady_start, int(steps * PERIODIC_FROM) - self.period)
                if base + self.period > steps:
                    base = None
            self._base = base
        self._prepared = True
        return self.reason

    def _solve(self):
        try:
            result = solve_optimal(self.airframe, self.track, self.config, OptimalConfig())
        except HexsitlError as exc:  # a body that cannot hover, a track the solver refuses
            return None, f"no optimal flight: {exc}", None
        if not result.converged:
            return result, f"no optimal flight ({result.status}: {result.reason})", None
        return result, None, gains(result, self.airframe, self.config)

    @property
    def fitness(self) -> int | None:
        """The optimal fitness: gates of the solved flight in the 12 s fitness flight (None unsolved)."""
        return None if self.result is None else self.result.fitness

    @property
    def start(self) -> np.ndarray:
        """(nx,) the trajectory's start state: at rest at the track start (the fitness flight's start)."""
        return self.x_ref[0]

    # ---- flying ----------------------------------------------------------------------------------
    def index(self, k: int) -> int:
        """The reference sample of control step k since the leg's start (periodic past PERIODIC_FROM)."""
        base, period = self._base, self.period
        if base is not None and period is not None and k >= base + period:
            return base + (k - base) % period
        return k

    def ended(self, k: int) -> bool:
        """Whether step k is past the reference (only an open track's reference ends)."""
        return self.index(k) >= self.v_ref.shape[0]

    def reference(self, k: int) -> np.ndarray:
        """(nx,) the reference state at the start of step k."""
        return self.x_ref[self.index(k)]

    def off_track(self, k: int, state) -> float:
        """m between the body's position and the reference's at step k."""
        return float(np.linalg.norm(np.asarray(state)[0:3] - self.reference(k)[0:3]))

    def act(self, k: int, state) -> np.ndarray:
        """Motor commands U (n,) in [0, 1] for step k since the leg's start from `state` (nx,)."""
        i = self.index(k)
        err = np.asarray(state, dtype=float) - self.x_ref[i]
        if self.physics is Physics.PAPER:
            err[6:9] = (err[6:9] + np.pi) % (2 * np.pi) - np.pi
        v = np.clip(self.v_ref[i] - self.K[i] @ err, 0.0, 1.0)
        return np.asarray(to_command(self.physics, v), dtype=float)
