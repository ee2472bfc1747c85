"""Bodies' optimal fitness beside their policies' gates: read from a run store, a cache, or solved once and cached.

The optimum of a body on a track (`hexsitl.optimal`, the evolution's search settings) is keyed by
(genome, propeller, track TOML, physics, solver settings) and cached in an SQLite file beside the
run or comparison (`optimal_cache.sqlite`, table `optimal_cache`), so a report solves each body
once. An optimal-fitness run's store already holds its bodies' optima and is read first.
`OptimumMode` says how far a report goes: off, cached (stored or cached values only: never slow)
or solve (solve what is missing, then cache it).
"""

from __future__ import annotations

import hashlib
import json
import math
import sqlite3
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib as _toml
else:  # pragma: no cover
    import tomli as _toml

from hexsitl.enums import ParseEnum
from hexsitl.errors import AirframeError
from hexsitl.evolution.optimal_fitness import OPTIMAL_KEY, SEARCH_CONFIG, solve_body
from hexsitl.evolution.store import now
from hexsitl.models.airframe import Airframe
from hexsitl.tracks import Track

#: the cache file beside a run or comparison
CACHE_FILE = "optimal_cache.sqlite"
_SCHEMA = ("CREATE TABLE IF NOT EXISTS optimal_cache (key TEXT PRIMARY KEY, body TEXT NOT NULL, "
           "track TEXT NOT NULL, physics TEXT NOT NULL, value TEXT NOT NULL, created TEXT NOT NULL)")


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


def optimum_key(genome, propeller: str, track_toml: str, physics: str) -> str:
    """The cache key of one (body, track, physics) under the search's solver settings (sha256 hex)."""
    g = [[float(v).hex() for v in arm] for arm in np.asarray(genome, dtype=float)]
    blob = json.dumps({"genome": g, "propeller": propeller, "track": track_toml, "physics": physics,
                       "config": SEARCH_CONFIG.to_dict()}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


class OptimumCache:
    """The SQLite cache of optima beside a run or comparison (created on first write; never required:
    a folder that cannot be written just goes uncached)."""

    def __init__(self, folder):
        self.path = Path(folder) / CACHE_FILE

    def get(self, key: str) -> Optimum | None:
        if not self.path.is_file():
            return None
        try:
            with sqlite3.connect(f"{self.path.resolve().as_uri()}?mode=ro", uri=True, timeout=30.0) as conn:
                row = conn.execute("SELECT value FROM optimal_cache WHERE key=?", (key,)).fetchone()
        except sqlite3.Error:
            return None
        return None if row is None else Optimum.from_info(json.loads(row[0]), "cache")

    def put(self, key: str, body: str, track: str, physics: str, info: dict) -> None:
        try:
            conn = sqlite3.connect(self.path, timeout=30.0)
        except sqlite3.Error:
            return
        try:
            with conn:
                conn.execute(_SCHEMA)
                conn.execute("INSERT OR REPLACE INTO optimal_cache VALUES (?, ?, ?, ?, ?, ?)",
                             (key, body, track, physics, json.dumps(info, allow_nan=False), now()))
        except sqlite3.Error:
            pass
        finally:
            conn.close()


def body_optimum(genome, propeller: str, track_toml: str, physics: str, cache: OptimumCache | None,
                 mode: OptimumMode | str = OptimumMode.CACHED, name: str = "body") -> Optimum | None:
    """The body's optimum from the cache, or solved (mode solve) and cached; None when not known."""
    mode = OptimumMode.parse(mode)
    if mode is OptimumMode.OFF:
        return None
    key = optimum_key(genome, propeller, track_toml, physics)
    hit = cache.get(key) if cache is not None else None
    if hit is not None or mode is not OptimumMode.SOLVE:
        return hit
    track = Track.from_dict(_toml.loads(track_toml), source=f"{name} track")
    try:
        airframe = Airframe.from_genome(np.asarray(genome, dtype=float), propeller, name=name)
    except AirframeError as exc:  # a genome the airframe refuses has no optimum
        info = {"converged": False, "fitness": None, "total_time": None, "reason": f"{type(exc).__name__}: {exc}"}
    else:
        _, info = solve_body(airframe, track, physics)
    if cache is not None:
        cache.put(key, name, track.name, physics, {k: info.get(k) for k in ("converged", "fitness",
                                                                               "total_time", "reason")})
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


__all__ = ["CACHE_FILE", "Optimum", "OptimumCache", "OptimumMode", "body_optimum", "gates_summary",
           "optimum_key", "stored_optimum"]
