"""Bodies' optimal fitness beside their policies' gates: read from a run store, a cache, or solved once and cached.

The optimum of a body on a track (`hexsitl.optimal`, the evolution's search settings) is a record
in hexsitl's one cache of optima (`hexsitl.optimal.cache`: `HEXSITL_CACHE_DIR`, else the user cache
folder, `optimal/`), keyed by genome, propeller, track, physics, solver settings and the solver's
version, so each body is solved once for every report, comparison, evaluation and the SITL's
optimal pilot. An optimal-fitness run's store already holds its bodies' optima and is read first.
`OptimumMode` says how far a report goes: off, cached (stored or cached values only: never slow)
or solve (solve what is missing, then cache it).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib as _toml
else:  # pragma: no cover
    import tomli as _toml

from hexsitl.enums import ParseEnum
from hexsitl.errors import AirframeError
from hexsitl.evolution.optimal_fitness import OPTIMAL_KEY, SEARCH_CONFIG, solve_body
from hexsitl.models.airframe import Airframe
from hexsitl.optimal import cache as optima
from hexsitl.tracks import Track


class OptimumMode(ParseEnum, what="optimal mode"):
    """How a report gets bodies' optimal fitness."""

    OFF = "off"  #: no optimum column
    CACHED = "cached"  #: values stored in the run or cached; none solved
    SOLVE = "solve"  #: solve the missing ones (seconds each on circle-sized tracks) and cache them


@dataclass(frozen=True)
class Optimum:
    """A body's optimal fitness on a track, or why there is none.

    Attributes:
        fitness: gates of the time-optimal flight within the 12 s fitness flight (None: no optimum).
        total_time: s, of the solved flight (start-up lap + steady lap); None without one.
        converged: the solve converged.
        reason: why there is no optimum (None when converged).
        source: "run store", "cache" or "solved".
    """

    fitness: int | None
    total_time: float | None
    converged: bool
    reason: str | None
    source: str

    @classmethod
    def from_info(cls, info: dict, source: str) -> Optimum:
        """From the summary an optimal-fitness solve stores (`extra.optimal`)."""
        fit = info.get("fitness")
        return cls(None if fit is None else int(fit), info.get("total_time"), bool(info.get("converged")),
                   info.get("reason"), source)

    def ratio(self, gates) -> float:
        """gates / optimal fitness (NaN without an optimum or gates)."""
        if self.fitness is None or self.fitness <= 0 or gates is None or not math.isfinite(float(gates)):
            return math.nan
        return float(gates) / self.fitness

    def to_dict(self) -> dict:
        return {"fitness": self.fitness, "total_time": self.total_time, "converged": self.converged,
                "reason": self.reason, "source": self.source}


def _track(track_toml: str, name: str = "body") -> Track:
    return Track.from_dict(_toml.loads(track_toml), source=f"{name} track")


def optimum_key(genome, propeller: str, track_toml: str, physics: str) -> str:
    """The cache key of one (body, track, physics) under the search's solver settings (sha256 hex;
    `hexsitl.optimal.cache.optimum_key` of the parsed track)."""
    return optima.optimum_key(genome, propeller, _track(track_toml), physics, SEARCH_CONFIG)


class OptimumCache:
    """Optima as records of hexsitl's one cache of optima (`hexsitl.optimal.cache`; never required:
    a cache folder that cannot be written just goes uncached)."""

    def get(self, key: str) -> Optimum | None:
        record = optima.load_record(key)
        return None if record is None else Optimum.from_info(record, "cache")

    def put(self, key: str, body: str, track: str, physics: str, info: dict) -> None:
        optima.store_record(key, info, body=body, track=track, physics=physics)


def body_optimum(genome, propeller: str, track_toml: str, physics: str, cache: OptimumCache | None,
                 mode: OptimumMode | str = OptimumMode.CACHED, name: str = "body") -> Optimum | None:
    """The body's optimum from the cache, or solved (mode solve) and cached; None when not known."""
    mode = OptimumMode.parse(mode)
    if mode is OptimumMode.OFF:
        return None
    track = _track(track_toml, name)
    key = optimum_key(genome, propeller, track_toml, physics)
    hit = cache.get(key) if cache is not None else None
    if hit is not None or mode is not OptimumMode.SOLVE:
        return hit
    try:
        airframe = Airframe.from_genome(np.asarray(genome, dtype=float), propeller, name=name)
    except AirframeError as exc:  # a genome the airframe refuses has no optimum
        info = {"converged": False, "fitness": None, "total_time": None, "reason": f"{type(exc).__name__}: {exc}"}
    else:
        _, info = solve_body(airframe, track, physics)
    if cache is not None:
        cache.put(key, name, track.name, physics, info)
    return Optimum.from_info(info, "solved")


def stored_optimum(training) -> Optimum | None:
    """The optimum an optimal-fitness run stored with a search task's record, else None."""
    info = (training.extra or {}).get(OPTIMAL_KEY) if training is not None else None
    return None if info is None else Optimum.from_info(info, "run store")


def gates_summary(values) -> tuple[int, float, float]:
    """(count, median, max) of policies' gates, NaN-free (NaN statistics when there are none)."""
    x = np.asarray([v for v in values if v is not None and math.isfinite(float(v))], dtype=float)
    if not x.size:
        return 0, math.nan, math.nan
    return int(x.size), float(np.median(x)), float(x.max())


__all__ = ["Optimum", "OptimumCache", "OptimumMode", "body_optimum", "gates_summary",
           "optimum_key", "stored_optimum"]
