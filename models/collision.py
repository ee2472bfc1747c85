"""Motor bounding boxes (the paper's repair rule): H x H x 2H boxes, body-axis aligned, centred on motors."""

from __future__ import annotations

import numpy as np


def box_half_extents(diameter: float) -> np.ndarray:
    """Half-extents (3,) of one motor box (m): width and depth = propeller diameter H, height 2H."""
    return np.array([diameter / 2, diameter / 2, diameter])


def overlapping_pairs(positions: np.ndarray, diameter: float) -> list[tuple[int, int]]:
    """Pairs (i, j), i < j, of motors whose boxes overlap (strictly: touching boxes are fine).

    Args:
        positions: (n, 3) motor positions, body frame (m).
        diameter: propeller diameter H (m).
    """
    r = np.asarray(positions, dtype=float)
    half = box_half_extents(diameter)
    gap = np.abs(r[:, None, :] - r[None, :, :])  # (n, n, 3)
    hit = np.all(gap < 2 * half - 1e-12, axis=-1)
    i, j = np.nonzero(np.triu(hit, k=1))
    return list(zip(i.tolist(), j.tolist()))
