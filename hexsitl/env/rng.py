"""Counter-based random numbers (splitmix64) shared bit-for-bit by the numpy and C env cores.

A draw depends only on (seed, env index, episode index, draw index), never on how many draws
came before, so resets are reproducible whatever the batch composition or backend.
"""

from __future__ import annotations

import numpy as np

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLD = np.uint64(0x9E3779B97F4A7C15)


def splitmix64(z: np.ndarray) -> np.ndarray:
    """The splitmix64 finaliser on uint64 arrays (wrapping arithmetic)."""
    with np.errstate(over="ignore"):
        z = np.asarray(z, dtype=np.uint64) + _GOLD
        z = (z ^ (z >> np.uint64(30))) * _M1
        z = (z ^ (z >> np.uint64(27))) * _M2
        return z ^ (z >> np.uint64(31))


def uniform(seed: int, env, episode, draw: int) -> np.ndarray:
    """Uniform [0, 1) doubles for arrays of env and episode indices and one draw index."""
    with np.errstate(over="ignore"):
        key = splitmix64(np.uint64(seed & 0xFFFFFFFFFFFFFFFF))
        key = splitmix64(key ^ np.asarray(env, dtype=np.uint64))
        key = splitmix64(key ^ np.asarray(episode, dtype=np.uint64))
        key = splitmix64(key ^ np.uint64(draw))
    return (key >> np.uint64(11)).astype(np.float64) * (1.0 / 9007199254740992.0)
