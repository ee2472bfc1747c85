"""The body genome: n arms x 6 values (l, psi_a, theta_a, psi_m, theta_m, dir), ranges and wrapping."""

from __future__ import annotations

import math

import numpy as np

from hexsitl.errors import AirframeError

#: column names, in order
GENES = ("l", "psi_a", "theta_a", "psi_m", "theta_m", "dir")
#: lower and upper bounds per column (m, rad, rad, rad, rad, {0,1}); angles wrap in [-pi, pi)
GENOME_LOW = np.array([0.09, -math.pi, -math.pi, -math.pi, -math.pi, 0.0])
GENOME_HIGH = np.array([0.4, math.pi, math.pi, math.pi, math.pi, 1.0])
ANGLE_COLUMNS = (1, 2, 3, 4)
MIN_ARMS, MAX_ARMS = 3, 8


def wrap_angle(a):
    """Wrap angles (rad) into [-pi, pi); values already inside are returned bit-exact."""
    a = np.asarray(a, dtype=float)
    inside = (a >= -math.pi) & (a < math.pi)
    w = (a + math.pi) % (2 * math.pi) - math.pi
    w = np.where(w >= math.pi, w - 2 * math.pi, w)
    return np.where(inside, a, w)


def normalise_genome(genome: np.ndarray) -> np.ndarray:
    """Check and canonicalise a genome.

    Args:
        genome: (n, 6) array-like; angles in any range, dir in [0, 1]: above 0.5 clockwise,
            below counter-clockwise (0.5 itself is ambiguous and refused).
    Returns:
        (n, 6) float64 copy with angles wrapped into [-pi, pi) and dir in {0, 1}.
    Raises:
        AirframeError: wrong shape, non-finite values, arm count outside 3..8 or an arm
            length outside [0.09, 0.4] m, a dir outside [0, 1] or of 0.5.
    """
    try:
        g = np.array(genome, dtype=float, copy=True)
    except (TypeError, ValueError) as exc:
        raise AirframeError(f"genome must be a numeric (n_arms, 6) array: {exc}") from None
    if g.ndim != 2 or g.shape[1] != 6:
        raise AirframeError(f"genome must have shape (n_arms, 6), got {g.shape}")
    if not MIN_ARMS <= g.shape[0] <= MAX_ARMS:
        raise AirframeError(f"genome must have {MIN_ARMS}..{MAX_ARMS} arms, got {g.shape[0]}")
    if not np.all(np.isfinite(g)):
        bad = np.argwhere(~np.isfinite(g))[0]
        raise AirframeError(f"genome arm {bad[0]} {GENES[bad[1]]} is not finite")
    lo, hi = GENOME_LOW[0], GENOME_HIGH[0]
    out = np.flatnonzero((g[:, 0] < lo - 1e-12) | (g[:, 0] > hi + 1e-12))
    if out.size:
        i = out[0]
        raise AirframeError(f"genome arm {i} l = {g[i, 0]} m is outside [{lo}, {hi}] m")
    spin = np.flatnonzero((g[:, 5] < 0.0) | (g[:, 5] > 1.0) | (g[:, 5] == 0.5))
    if spin.size:
        i = spin[0]
        raise AirframeError(f"genome arm {i} dir = {g[i, 5]:g}: expected 1 (cw) or 0 (ccw)")
    g[:, ANGLE_COLUMNS] = wrap_angle(g[:, ANGLE_COLUMNS])
    g[:, 5] = (g[:, 5] > 0.5).astype(float)
    return g


def random_genome(rng: np.random.Generator, n_arms: int = 6) -> np.ndarray:
    """A uniformly random genome (n_arms, 6) over the genome ranges."""
    g = rng.uniform(GENOME_LOW, GENOME_HIGH, size=(n_arms, 6))
    g[:, 5] = rng.integers(0, 2, size=n_arms)
    return normalise_genome(g)


def standard_genome(n_arms: int = 6, length: float = 0.24) -> np.ndarray:
    """The conventional multirotor: equal arms every 360/n deg, vertical thrust, alternating spin.

    Arm k points at psi_a = k * 360/n deg (arm 0 forward); even arms spin clockwise.
    """
    g = np.zeros((n_arms, 6))
    g[:, 0] = length
    g[:, 1] = wrap_angle(np.arange(n_arms) * 2 * math.pi / n_arms)
    g[:, 5] = (np.arange(n_arms) % 2 == 0).astype(float)
    return g
