"""The one disk cache of solved optima: optimal-fitness records and the optimal pilot's arrays, keyed by their inputs.

Where: `HEXSITL_CACHE_DIR` (else `platformdirs.user_cache_dir("hexsitl")`) `/optimal/`, shared by
everything that solves optima: `hexsitl report`, `compare` and `evaluate` (their optimal fitness
column, `hexsitl.reports.optimum`) and the SITL's optimal pilot (`hexsitl.sitl.optimal_pilot`), so a
body solved by one is known to the others.

What: `<key>.json`, a record (a few fields: converged, fitness, total_time, reason, and the body,
track and physics names for a person reading the folder); `<key>.npz`, named arrays (the optimal
pilot's reference and gains).

The key (`optimum_key`) is a sha256 of everything a solve depends on: the body (genome and
propeller), the whole track (its data, as `Track.to_dict` writes it), the start (None: the track
start), the physics config, the solver's settings (`OptimalConfig`), `SOLVER_VERSION`, the numeric
stack (`stack.solver_stack`: CasADi's and numpy's versions, which move IPOPT's local optimum), and the
caller's own settings (`extra`: the tracker's weights of the pilot's arrays). A change of any of
them is another key, so a stale entry is never read; nothing is ever invalidated in place.
Writes are atomic (a temporary file renamed into place), so concurrent writers never leave half
a file; an entry that cannot be read is a miss (and solved again), and a folder that cannot be
written just goes uncached.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from hexsitl.models.dynamics import Physics, PhysicsConfig
from hexsitl.optimal.config import OptimalConfig
from hexsitl.optimal.stack import solver_stack

#: bumped whenever hexsitl/optimal changes what a solve returns (its formulation, stages, the
#: tracker's gains): every entry written before is then another key, never read again
SOLVER_VERSION = 3
#: the fields of a fitness record (besides its labels)
RECORD_FIELDS = ("converged", "fitness", "total_time", "reason")


def cache_root() -> Path:
    """The cache folder (not created here)."""
    root = os.environ.get("HEXSITL_CACHE_DIR")
    if not root:
        import platformdirs  # a core dependency, loaded only when the cache is used

        root = platformdirs.user_cache_dir("hexsitl")
    return Path(root) / "optimal"


def _physics(physics) -> PhysicsConfig:
    return physics if isinstance(physics, PhysicsConfig) else PhysicsConfig(Physics.parse(physics))


def optimum_key(genome, propeller: str, track, physics, settings: OptimalConfig | dict = OptimalConfig(),
                start=None, extra: dict | None = None) -> str:
    """The key (sha256 hex) of one solve: genome (n, 4) and propeller name of the body, `track` (a
    Track), physics (PhysicsConfig or its name), solver settings, start ((3,) NED m or None),
    and `extra` (JSON-able settings of the caller's own, e.g. the pilot's tracker weights)."""
    g = [[float(v).hex() for v in arm] for arm in np.asarray(genome, dtype=float)]
    s = settings.to_dict() if isinstance(settings, OptimalConfig) else dict(settings)
    blob = {"solver_version": SOLVER_VERSION, "stack": solver_stack(), "genome": g, "propeller": str(propeller),
            "track": track.to_dict(),
            "physics": repr(_physics(physics)), "settings": s,
            "start": None if start is None else [float(v).hex() for v in np.asarray(start, dtype=float)],
            "extra": extra or {}}
    return hashlib.sha256(json.dumps(blob, sort_keys=True, default=str).encode()).hexdigest()


def body_key(airframe, track, physics, settings: OptimalConfig | dict = OptimalConfig(), start=None,
             extra: dict | None = None) -> str:
    """optimum_key of an Airframe (its genome and propeller)."""
    return optimum_key(airframe.genome, airframe.propeller.name, track, physics, settings, start, extra)


def record_of(result) -> dict:
    """The fitness record (RECORD_FIELDS) of an OptimalResult."""
    return {"converged": bool(result.converged), "fitness": result.fitness, "total_time": result.total_time,
            "reason": result.reason, "cpu_limited": result.cpu_limited}


# ---- reading and writing ---------------------------------------------------------------------------
def _write(path: Path, write) -> Path | None:
    """Atomically write `path` with write(binary file); None when the folder cannot be written."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=path.suffix)
    except OSError:
        return None
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
        os.replace(tmp, path)
        return path
    except OSError:
        Path(tmp).unlink(missing_ok=True)
        return None


def load_record(key: str) -> dict | None:
    """The record stored under `key` (RECORD_FIELDS and its labels), or None when absent or unreadable."""
    try:
        data = json.loads((cache_root() / f"{key}.json").read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or any(k not in data for k in RECORD_FIELDS):
        return None
    return data


def store_record(key: str, record: dict, **labels) -> Path | None:
    """Write `record` (RECORD_FIELDS; a non-finite total_time is stored as None) and `labels` (body,
    track, physics: for a person reading the folder) under `key`; None when it cannot be written, or when
    a stage of the solve stopped at IPOPT's CPU-time limit (`cpu_limited`): where such a solve ends
    depends on the machine's speed and load, so it is not the body's optimum on this stack."""
    if record.get("cpu_limited"):
        return None
    rec = {k: record.get(k) for k in RECORD_FIELDS}
    t = rec["total_time"]
    rec["total_time"] = None if t is None or not math.isfinite(float(t)) else float(t)
    rec["fitness"] = None if rec["fitness"] is None else int(rec["fitness"])
    blob = json.dumps({**{k: str(v) for k, v in labels.items()}, **rec}, sort_keys=True, allow_nan=False)
    return _write(cache_root() / f"{key}.json", lambda f: f.write(blob.encode()))


def load_arrays(key: str, fields) -> dict | None:
    """The arrays `fields` stored under `key`, or None when absent, unreadable or missing one."""
    try:
        with np.load(cache_root() / f"{key}.npz", allow_pickle=False) as data:
            return {k: np.array(data[k]) for k in fields}
    except (OSError, KeyError, ValueError):
        return None


def store_arrays(key: str, arrays: dict) -> Path | None:
    """Write the named `arrays` under `key`; None when the cache folder cannot be written."""
    return _write(cache_root() / f"{key}.npz",
                  lambda f: np.savez(f, **{k: np.asarray(v) for k, v in arrays.items()}))  # type: ignore[arg-type]


__all__ = ["RECORD_FIELDS", "SOLVER_VERSION", "body_key", "cache_root", "load_arrays", "load_record",
           "optimum_key", "record_of", "store_arrays", "store_record"]
