"""The paper's evolutionary operators: one-gene Gaussian mutation, tournament selection, truncation.

All functions are pure: randomness comes in as a numpy Generator, fitness as arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hexsitl.models.genome import ANGLE_COLUMNS, GENOME_HIGH, GENOME_LOW, GENES, wrap_angle

DIR_COLUMN = 5
LENGTH_COLUMN = 0


@dataclass(frozen=True)
class GeneChange:
    """One change of one gene: arm index, gene name, old and new value (genome units).

    A mutation is one; a repair is a sequence of them.
    """

    arm: int
    gene: str
    old: float
    new: float

    def to_dict(self) -> dict:
        return {"arm": self.arm, "gene": self.gene, "old": self.old, "new": self.new}


#: what one mutation changed
Mutation = GeneChange


def mutate(genome: np.ndarray, rng: np.random.Generator, sigma: float = 0.05) -> tuple[np.ndarray, Mutation]:
    """The paper's mutation: one arm and one of its 6 parameters, each chosen uniformly.

    l and the four angles get Gaussian noise with standard deviation `sigma` times the
    parameter's range (0.31 m for l, 2 pi for angles); angles wrap into [-pi, pi), l is
    clipped to [0.09, 0.4] m. The spin direction is flipped instead.

    Args:
        genome: (n, 6) canonical genome (not modified).
        rng: the offspring's random stream.
        sigma: noise as a fraction of the range (paper: 0.05).
    Returns:
        (child genome (n, 6), Mutation record).
    """
    g = np.array(genome, dtype=float, copy=True)
    arm = int(rng.integers(g.shape[0]))
    gene = int(rng.integers(6))
    old = float(g[arm, gene])
    if gene == DIR_COLUMN:
        new = 1.0 - float(old > 0.5)
    else:
        span = GENOME_HIGH[gene] - GENOME_LOW[gene]
        new = old + float(rng.normal(0.0, sigma * span))
        if gene in ANGLE_COLUMNS:
            new = float(wrap_angle(new))
        else:
            new = float(np.clip(new, GENOME_LOW[gene], GENOME_HIGH[gene]))
    g[arm, gene] = new
    return g, Mutation(arm, GENES[gene], old, new)


def _rank_order(fitness: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """Indices sorting by fitness descending, then id ascending (older individuals win ties)."""
    return np.lexsort((ids, -fitness))


def tournament(fitness, rng: np.random.Generator, size: int = 3) -> int:
    """Tournament selection with replacement: draw `size` members uniformly, keep the fittest.

    A tie goes to the member drawn first, so tied members win equally often. Integer gate
    counts tie often; an age tie-break would hand the oldest of them every tied tournament.

    Args:
        fitness: (mu,) fitness of the population.
        rng: random stream.
        size: tournament size (paper 3); members are drawn with replacement.
    Returns:
        Index into `fitness` of the winner.
    """
    f = np.asarray(fitness, dtype=float)
    drawn = rng.integers(f.size, size=size)
    return int(drawn[int(np.argmax(f[drawn]))])  # argmax: the first of the maxima


def truncation(fitness, mu: int, ids=None) -> np.ndarray:
    """Truncation survival: the `mu` fittest of parents + offspring, best first.

    Args:
        fitness: (k,) fitness of the candidates (k >= mu).
        mu: survivors.
        ids: (k,) individual ids breaking ties (smaller, i.e. older, wins); default the index.
    Returns:
        (mu,) indices into `fitness`, sorted best first.
    """
    f = np.asarray(fitness, dtype=float)
    idx = np.arange(f.size) if ids is None else np.asarray(ids)
    if mu > f.size:
        raise ValueError(f"cannot keep {mu} of {f.size} candidates")
    return _rank_order(f, idx)[:mu]


__all__ = ["GeneChange", "Mutation", "mutate", "tournament", "truncation"]
