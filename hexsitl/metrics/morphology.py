"""Morphological metrics of the paper: edit distance between bodies, novelty and diversity.

Paper section "Metrics for Analysis". A body is its genome, an array ``(n_arms, 6)`` with
columns ``l`` (m), ``psi_a``, ``theta_a``, ``psi_m``, ``theta_m`` (rad) and ``dir`` ({0, 1}).

Readings of the paper made here (each is tested):

* Normalisation to [0, 1] is linear per column over ``GENOME_LOW``/``GENOME_HIGH``; angles are
  wrapped into [-pi, pi) first, so -pi maps to 0 and angles just below +pi map to just below 1.
  The paper does not treat angles as circular, so neither does this module: two angles either
  side of +-pi are far apart.
* ``dir`` follows the public code's convention (> 0.5 means clockwise) and normalises to 0 or 1.
* The edit distance needs equal arm counts (the paper's bijection); unequal counts raise
  ``ValueError`` rather than inventing a cost for unmatched arms.
* ``D_max`` in the novelty is the largest pairwise distance between members of the reference
  set S itself (not involving the individual A), so novelty can exceed 1 for an individual
  outside the spread of S.

All functions are pure; errors are ``ValueError``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist

#: lower bounds per column: l (m), psi_a, theta_a, psi_m, theta_m (rad), dir
GENOME_LOW = (0.09, -math.pi, -math.pi, -math.pi, -math.pi, 0)
#: upper bounds per column, same order as GENOME_LOW
GENOME_HIGH = (0.4, math.pi, math.pi, math.pi, math.pi, 1)

_ANGLES = slice(1, 5)
_L_TOL = 1e-9  # m; arm lengths this far outside the range are clipped, further ones rejected


def _as_genome(genome) -> np.ndarray:
    """Validate a genome: float64 ``(n_arms, 6)``, n_arms >= 1, all finite."""
    g = np.asarray(genome, dtype=float)
    if g.ndim != 2 or g.shape[1] != 6 or g.shape[0] < 1:
        raise ValueError(f"genome must have shape (n_arms >= 1, 6), got {g.shape}")
    if not np.all(np.isfinite(g)):
        raise ValueError("genome contains non-finite values")
    return g


def normalise_genome(genome) -> np.ndarray:
    """Map a genome to the unit cube, column by column.

    Args:
        genome: ``(n_arms, 6)`` array-like in genome units (m, rad, {0, 1}); angles in any
            range (wrapped here), dir > 0.5 means clockwise.
    Returns:
        ``(n_arms, 6)`` float64 array in [0, 1].
    Raises:
        ValueError: wrong shape, non-finite values, or an arm length outside [0.09, 0.4] m.
    """
    g = _as_genome(genome)
    low, high = np.asarray(GENOME_LOW, float), np.asarray(GENOME_HIGH, float)
    length = g[:, 0]
    if np.any(length < low[0] - _L_TOL) or np.any(length > high[0] + _L_TOL):
        raise ValueError(f"arm length outside [{low[0]}, {high[0]}] m: {length}")
    out = np.empty_like(g)
    out[:, 0] = np.clip((length - low[0]) / (high[0] - low[0]), 0.0, 1.0)
    # (x + pi) mod 2pi is the wrapped angle shifted to [0, 2pi); rounding can give exactly 2pi
    out[:, _ANGLES] = np.clip(np.mod(g[:, _ANGLES] + math.pi, 2 * math.pi) / (2 * math.pi), 0.0, 1.0)
    out[:, 5] = (g[:, 5] > 0.5).astype(float)
    return out


def _matched_cost(na: np.ndarray, nb: np.ndarray) -> float:
    """Minimum total Euclidean cost of a bijection between the rows of two normalised genomes."""
    if na.shape[0] != nb.shape[0]:
        raise ValueError(
            f"edit distance needs equal arm counts, got {na.shape[0]} and {nb.shape[0]}"
        )
    cost = cdist(na, nb)  # (n, n): C_ij = ||a_i - e_j||_2
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].sum())


def edit_distance(a, b) -> float:
    """Edit distance D(A, E) between two bodies (paper, "Metrics for Analysis").

    Both genomes are normalised to [0, 1]; the arms are matched one to one by the Hungarian
    algorithm minimising the summed Euclidean distances; D is that sum. D is symmetric,
    invariant to the order of the arms and satisfies the triangle inequality.

    Args:
        a, b: genomes ``(n_arms, 6)`` with the same number of arms.
    Returns:
        D >= 0 (dimensionless; at most n_arms * sqrt(6)).
    Raises:
        ValueError: invalid genomes or different arm counts.
    """
    return _matched_cost(normalise_genome(a), normalise_genome(b))


def _normalise_all(genomes) -> list[np.ndarray]:
    if isinstance(genomes, np.ndarray) and genomes.ndim == 3:
        genomes = list(genomes)
    genomes = list(genomes)
    if not genomes:
        raise ValueError("need at least one genome")
    return [normalise_genome(g) for g in genomes]


def _matrix(normed: Sequence[np.ndarray]) -> np.ndarray:
    k = len(normed)
    d = np.zeros((k, k))
    for i in range(k):
        for j in range(i + 1, k):
            d[i, j] = d[j, i] = _matched_cost(normed[i], normed[j])
    return d


def distance_matrix(genomes) -> np.ndarray:
    """Pairwise edit distances of a set of bodies.

    Args:
        genomes: sequence of k genomes ``(n_arms, 6)`` (or one ``(k, n_arms, 6)`` array).
    Returns:
        ``(k, k)`` symmetric float64 matrix with a zero diagonal; entry (i, j) = D(E_i, E_j).
    Raises:
        ValueError: empty set, invalid genomes or unequal arm counts.
    """
    return _matrix(_normalise_all(genomes))


def novelty(a, population, *, d_max: float | None = None) -> float:
    """Novelty N(A, S) = (1/mu) sum_j D(A, E_j) / D_max of a body w.r.t. a reference set.

    ``D_max`` is the largest pairwise edit distance between members of S (A itself does not
    take part unless it is a member of S). If A is a member of S its zero self-distance counts
    in the mean, as the paper's formula has it.

    Degenerate S (one member, or all members identical: D_max = 0): the novelty is 0.0 when
    A equals every member, otherwise 1.0 (all D(A, E_j) are then equal, and normalising by
    that common distance is the only finite choice).

    Args:
        a: genome ``(n_arms, 6)``.
        population: the reference set S, a sequence of mu >= 1 genomes ``(n_arms, 6)``.
        d_max: optional precomputed D_max of S (e.g. ``distance_matrix(S).max()``), to score
            many individuals against one set without recomputing it.
    Returns:
        N >= 0 (dimensionless).
    Raises:
        ValueError: empty set, invalid genomes, unequal arm counts or a negative d_max.
    """
    na = normalise_genome(a)
    normed = _normalise_all(population)
    dists = np.array([_matched_cost(na, e) for e in normed])
    if d_max is None:
        d_max = float(_matrix(normed).max())
    elif d_max < 0 or not math.isfinite(d_max):
        raise ValueError(f"d_max must be finite and >= 0, got {d_max}")
    if d_max <= 0.0:
        top = float(dists.max())
        if top <= 0.0:
            return 0.0
        d_max = top
    return float(dists.mean() / d_max)


def diversity(population) -> float:
    """Diversity Div(S) = (1/mu) sum_i sum_j D(E_i, E_j), exactly the paper's formula.

    The double sum runs over all ordered pairs (each unordered pair counts twice, the zero
    diagonal once), divided by mu, not by the number of pairs. A single member gives 0.

    Args:
        population: a sequence of mu >= 1 genomes ``(n_arms, 6)``.
    Returns:
        Div >= 0 (dimensionless).
    Raises:
        ValueError: empty set, invalid genomes or unequal arm counts.
    """
    d = distance_matrix(population)
    return float(d.sum() / d.shape[0])
