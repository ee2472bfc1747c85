"""The optimal pilot's disk cache: a solved reference and its gains, kept between processes.

A vehicle started with `--pilot optimal` solves the body's optimal flight (seconds to tens of
seconds); the demo solves the same flight just before it starts the vehicle. Both go through
this cache, so the second pays nothing. One `.npz` per key in
`HEXSITL_CACHE_DIR` (else `platformdirs.user_cache_dir("hexsitl")`) `/optimal/`. The key hashes
everything the reference depends on: the body (name and genome), the track (gates, sizes,
start, bounds, looping), the physics config, the solver's settings, the tracker's weights and
hexsitl's version; a file that cannot be read is ignored (and solved again). Writes are atomic
(a temporary file renamed into place), so concurrent vehicles never read half a file.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

import numpy as np

from hexsitl import __version__

#: bump when the stored arrays change meaning
FORMAT = 2
FIELDS = ("x_ref", "v_ref", "K", "fitness", "optimum", "steady_start", "rows")


def cache_root() -> Path:
    """The folder of cached references (not created here)."""
    root = os.environ.get("HEXSITL_CACHE_DIR")
    if not root:
        import platformdirs  # a core dependency, loaded only when the cache is used

        root = platformdirs.user_cache_dir("hexsitl")
    return Path(root) / "optimal"


def cache_key(airframe, track, config, solver_settings: dict, tracker_settings: dict, start=None) -> str:
    """Hex digest naming the reference of `airframe` on `track` in `config` (a PhysicsConfig)."""
    h = hashlib.sha256()
    for part in (FORMAT, __version__, airframe.name, repr(config), sorted(solver_settings.items()),
                 sorted(tracker_settings.items()), start, track.loop, track.start_position, track.bounds_min,
                 track.bounds_max):
        h.update(repr(part).encode())
        h.update(b"\0")
    for arr in (airframe.genome, track.gate_positions, track.gate_yaws, track.gate_sizes):
        h.update(np.ascontiguousarray(np.asarray(arr, dtype=float)).tobytes())
    return h.hexdigest()[:32]


def load(key: str) -> dict | None:
    """The arrays stored under `key` (FIELDS), or None when absent or unreadable."""
    path = cache_root() / f"{key}.npz"
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: np.array(data[k]) for k in FIELDS}
    except (OSError, KeyError, ValueError):
        return None


def store(key: str, arrays: dict) -> Path | None:
    """Write `arrays` (FIELDS) under `key`; None when the cache folder cannot be written."""
    root = cache_root()
    try:
        root.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=root, prefix=".tmp-", suffix=".npz")
    except OSError:
        return None
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **{k: np.asarray(arrays[k]) for k in FIELDS})  # type: ignore[arg-type]
        path = root / f"{key}.npz"
        os.replace(tmp, path)
        return path
    except OSError:
        Path(tmp).unlink(missing_ok=True)
        return None
