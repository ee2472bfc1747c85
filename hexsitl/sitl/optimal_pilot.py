"""The optimal pilot: flies the body's time-optimal flight through its own track with the optimum's LQR tracker.

`OptimalPilot(airframe, track, config, start=None)` solves the body's minimum-time flight through
`track` (`hexsitl.optimal.solve_optimal`, default settings: one start-up lap then the periodic
steady lap) from `start` (the body at rest, level, hovering there; None: the fitness flight's
start, at rest at the track start) in the physics the vehicle flies, and the time-varying LQR
gains along it (`hexsitl.optimal.tracker.gains`: the simulator's own step linearised at every
10 ms sample). The navigator starts it where Takeoff leaves the vehicle (`trajectory_start`: the
takeoff point above home, moved at most START_REACH to lie START_MARGIN inside the track's
bounds; the commander's Takeoff climbs to that height), so a mission races from its first step.
Beside the trajectory's own gates in 12 s (`fitness`) the pilot knows the body's optimal fitness
(`optimum`: the same solve from the track start; a second solve when the trajectory starts
elsewhere). `prepare()` does it once (seconds in paper physics, about 20 s per solve in
realistic physics) and caches it per (body, track, start, physics, settings) for the process and
on disk (`hexsitl.optimal.cache`: the reference and gains as arrays, the optimal fitness as the
record that reports read too), so a second vehicle, a reboot, a pilot switch or a vehicle
started after `adopt` (the demo's own solve) pays nothing.

Flying: `act(k, state)` is the command of the k-th control step since the optimal leg started
(time counts from the leg's start, where the body is at rest at the trajectory's start state).
The reference is the solved flight with its steady lap repeated; the gains come for the 12 s
fitness flight, and past its first half (`PERIODIC_FROM`) step k is mapped back by whole steady
laps (the reference is periodic there and the gains far from the horizon's end are too), so the
pilot races a looped track for as long as the mission runs. An open track (no steady lap) ends
with its reference (`ended(k)`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hexsitl.errors import ConfigError, HexsitlError, TrackError
from hexsitl.models.dynamics import Physics, PhysicsConfig
from hexsitl.optimal import OptimalConfig, OptimalResult, cache, solve_optimal, tracker
from hexsitl.optimal.step import to_command

#: fraction of the 12 s gain horizon after which step k is mapped back by whole steady laps
PERIODIC_FROM = 0.5
#: m: the optimal leg is given up (the vehicle holds) when the body is this far off the reference
TRACK_LOST = 1.0
#: m: the takeoff point starts the trajectory only this far inside the track's bounds (a start on
#: the box's edge leaves the tracker no room: its first overshoot would leave the crash box)
START_MARGIN = 0.5
#: m: the farthest the takeoff point is moved to start the trajectory inside the box (farther: the
#: track start, the optimal fitness's own start)
START_REACH = 1.0
#: the arrays of a cached reference; ARRAYS_FORMAT is bumped when they change meaning
ARRAY_FIELDS = ("x_ref", "v_ref", "K", "fitness", "optimum", "steady_start", "rows")
ARRAYS_FORMAT = 3
#: m: a trajectory from the takeoff point is solved in the track's box shrunk by this much (the
#: optimum hugs the box where that pays: from circle's takeoff point it climbs to the ceiling, and
#: a tracker millimetres off the reference would leave the mission area there); the track start's
#: trajectory is the optimal fitness's own flight, solved in the full box
BOX_ROOM = 0.1

_MEMORY: dict = {}  # cache key -> (OptimalResult or None, reason or None, reference arrays or None)


def forget() -> None:
    """Drop the process's memo of solved references (as a new process starts; the disk cache stays)."""
    _MEMORY.clear()


def trajectory_start(track, takeoff_alt: float) -> np.ndarray | None:
    """(3,) NED m: where the trajectory starts after a takeoff to `takeoff_alt` m above home (the
    NED origin): the takeoff point moved into `track`'s bounds shrunk by START_MARGIN (the nearest
    such point: unmoved when it lies there), when that moves it at most START_REACH; else None
    (the track start). PX4's default MIS_TAKEOFF_ALT, 2.5 m, ends on the built-in tracks'
    ceiling: their trajectory starts 0.5 m below it, a short settled approach after the takeoff."""
    point = np.array([0.0, 0.0, -float(takeoff_alt)])
    lo = np.asarray(track.bounds_min, dtype=float) + START_MARGIN
    hi = np.asarray(track.bounds_max, dtype=float) - START_MARGIN
    if np.any(lo > hi):
        return None  # a box too thin for the margin
    moved = np.clip(point, lo, hi)
    return moved if float(np.linalg.norm(moved - point)) <= START_REACH + 1e-12 else None


def _pilot_settings() -> dict:
    """What the pilot's arrays depend on besides the solve: their format, the tracker's weights, the box room."""
    return {"arrays": ARRAYS_FORMAT, **{f"w_{k}": v for k, v in tracker.WEIGHTS.items()},
            "command_weight": tracker.COMMAND_WEIGHT, "box_room": BOX_ROOM}


def with_room(track, room: float = BOX_ROOM):
    """`track` with its box shrunk by `room` m on every side (unchanged where that would leave a gate
    or its start outside the box)."""
    lo, hi = np.asarray(track.bounds_min, float) + room, np.asarray(track.bounds_max, float) - room
    try:
        return dataclasses.replace(track, bounds_min=tuple(lo.tolist()), bounds_max=tuple(hi.tolist()))
    except TrackError:
        return track


class OptimalPilot:
    """The tracker of one body's optimal flight through one track (see the module doc).

    Args: airframe, track, config (the PhysicsConfig the vehicle flies); disk: use the disk cache
    (`hexsitl.optimal.cache`) besides the process's own; start: (3,) NED m where the trajectory starts (the
    body at rest, hovering, facing the track's start yaw), None: the track start.
    Attributes (after `prepare()`): reason (why there is no flight to track, or None); result
    (the OptimalResult when solved or adopted in this process, None when the reference came from
    the disk cache); fitness (the trajectory's gates in 12 s from its start); optimum (the body's
    optimal fitness: gates in 12 s from the track start); x_ref (T + 1, nx) and v_ref (T, n) the
    reference in the solver's command variable; K (T, n, nx) the gains; steady_start (sample of
    the steady lap's start, None without one) and period (its steps); start (nx,) the
    trajectory's start state (at rest).
    """

    def __init__(self, airframe, track, config: PhysicsConfig, disk: bool = True, start=None):
        self.airframe, self.track, self.config, self.disk = airframe, track, config, disk
        self.start_position = None if start is None else tuple(float(v) for v in np.asarray(start, dtype=float))
        self.physics: Physics = config.physics
        self.key = cache.body_key(airframe, track, config, OptimalConfig(), self.start_position, _pilot_settings())
        #: the key of the body's optimal-fitness record (from the track start, the solver's default settings)
        self.optimum_key = cache.body_key(airframe, track, config, OptimalConfig())
        self.result: OptimalResult | None = None
        self.reason: str | None = None
        self.fitness: int | None = None
        self.optimum: int | None = None
        self.steady_start: int | None = None
        self.period: int | None = None  # steps of the steady lap (None: no steady lap)
        self._base: int | None = None  # first sample of the periodic mapping (None: none)
        self._prepared = False

    # ---- the solve -------------------------------------------------------------------------------
    def prepare(self) -> str | None:
        """Solve (or take from a cache) the optimum and its gains; returns why not (None: ready)."""
        if self._prepared:
            return self.reason
        if self.key not in _MEMORY:
            arrays = cache.load_arrays(self.key, ARRAY_FIELDS) if self.disk else None
            _MEMORY[self.key] = (None, None, arrays) if arrays is not None else self._solve()
        self._take(*_MEMORY[self.key])
        return self.reason

    def adopt(self, result: OptimalResult) -> OptimalPilot:
        """Track `result` (a solve of this body, track, start and physics made elsewhere, e.g. by the
        demo) and cache it, in the process and on disk, for a vehicle flying the same."""
        if self.start_position is not None:
            raise ConfigError("adopt takes a solve from the track start: this pilot starts at "
                              f"{list(self.start_position)}")
        entry = self._reference(result, None)
        _MEMORY[self.key] = entry
        self._prepared = False
        self._take(*entry)
        return self

    def _solve(self):
        try:
            track = self.track if self.start_position is None else with_room(self.track)
            result = solve_optimal(self.airframe, track, self.config, OptimalConfig(), start=self.start_position)
            optimum = None
            if self.start_position is not None and result.converged:  # the body's optimal fitness
                optimum = self._optimum()
        except HexsitlError as exc:  # a body that cannot hover, a track the solver refuses
            return None, f"no optimal flight: {exc}", None
        except (RuntimeError, ValueError, ArithmeticError) as exc:  # CasADi's evaluation errors (non-finite values)
            return None, f"no optimal flight: solve failed ({type(exc).__name__}: {exc})", None
        return self._reference(result, optimum)

    def _optimum(self) -> int | None:
        """The body's optimal fitness (from the track start): the cached record, else solved (and recorded)."""
        record = cache.load_record(self.optimum_key) if self.disk else None
        if record is None:
            record = cache.record_of(solve_optimal(self.airframe, self.track, self.config, OptimalConfig()))
            self._record(record)
        return record["fitness"]

    def _record(self, record: dict) -> None:
        if self.disk:
            cache.store_record(self.optimum_key, record, body=self.airframe.name, track=self.track.name,
                               physics=self.physics.value)

    def _reference(self, result: OptimalResult, optimum: int | None):
        """The cache entry of a solve from this pilot's start; optimum: the fitness from the track
        start (None: the result's own, when it starts there)."""
        if self.start_position is None:  # the solve from the track start is the optimal fitness's own
            optimum = result.fitness
            self._record(cache.record_of(result))
        if not result.converged:
            return result, f"no optimal flight ({result.status}: {result.reason})", None
        x_ref, v_ref, K = tracker.gains(result, self.airframe, self.config)
        f = result.flight()
        arrays = {"x_ref": x_ref, "v_ref": v_ref, "K": K, "fitness": np.int64(result.fitness or 0),
                  "optimum": np.int64(-1 if optimum is None else optimum),
                  "steady_start": np.int64(-1 if f.steady_start is None else f.steady_start),
                  "rows": np.int64(f.states.shape[0] - 1)}
        if self.disk and not result.cpu_limited:  # a CPU-limited solve is not this stack's optimum (cache.store_record)
            cache.store_arrays(self.key, arrays)
        return result, None, arrays

    def _take(self, result, reason, arrays) -> None:
        self.result, self.reason = result, reason
        self._prepared = True
        if arrays is None:
            return
        self.x_ref, self.v_ref, self.K = arrays["x_ref"], arrays["v_ref"], arrays["K"]
        self.fitness = int(arrays["fitness"])
        self.optimum = None if int(arrays["optimum"]) < 0 else int(arrays["optimum"])
        steady = int(arrays["steady_start"])
        self.steady_start = None if steady < 0 else steady
        self.period = None if self.steady_start is None else int(arrays["rows"]) - self.steady_start
        steps, base = self.v_ref.shape[0], None
        if self.period is not None and self.steady_start is not None:
            base = max(self.steady_start, int(steps * PERIODIC_FROM) - self.period)
            if base + self.period > steps:
                base = None
        self._base = base

    @property
    def start(self) -> np.ndarray:
        """(nx,) the trajectory's start state: at rest at its start (the track start unless given)."""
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
