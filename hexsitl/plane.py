"""Plane geometry the drawings share (label placement): distances of points to segments."""

from __future__ import annotations

import numpy as np


def segments_distance(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Distance of each point (P, 2) to the nearest of the segments (S, 2, 2); inf without segments."""
    points = np.asarray(points, dtype=float)
    segments = np.asarray(segments, dtype=float).reshape(-1, 2, 2)
    if not len(segments):
        return np.full(len(points), np.inf)
    a, b = segments[:, 0], segments[:, 1]  # (S, 2)
    ab = b - a
    length2 = np.maximum((ab * ab).sum(axis=1), 1e-12)
    rel = points[:, None, :] - a[None]  # (P, S, 2)
    t = np.clip((rel * ab[None]).sum(axis=2) / length2[None], 0.0, 1.0)
    nearest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(points[:, None, :] - nearest, axis=2).min(axis=1)
