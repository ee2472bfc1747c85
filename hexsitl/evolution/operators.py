"""The paper's evolutionary operators: one-gene Gaussian mutation, tournament selection, truncation.

All functions are pure: randomness comes in as a numpy Generator, fitness as arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hexsitl.models.genome import ANGLE_COLUMNS, GENES, GENOME_HIGH, GENOME_LOW, wrap_angle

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


def _scores(fitness, secondary) -> tuple[np.ndarray, np.ndarray]:
    """(primary, secondary) as float arrays; a missing secondary (None, NaN) ranks lowest."""
    f = np.asarray(fitness, dtype=float)
    if secondary is None:
        return f, np.zeros_like(f)
    s = np.array([np.nan if v is None else v for v in np.asarray(secondary, dtype=object).reshape(-1)],
                 dtype=float)
    if s.shape != f.shape:
        raise ValueError(f"{s.size} secondary scores for {f.size} fitness values")
    return f, np.where(np.isfinite(s), s, -np.inf)


def tournament(fitness, rng: np.random.Generator, size: int = 3, secondary=None) -> int:
    """Tournament selection with replacement: draw `size` members uniformly, keep the fittest.

    Fittest means most gates (the paper's fitness), then the higher secondary score (the
    evaluation flight's return: continuous progress along the track, see docs/evolution.md).
    A tie on both goes to the member drawn first, so tied members win equally often; an age
    tie-break would hand the oldest of them every tied tournament.

    Args:
        fitness: (mu,) fitness of the population.
        rng: random stream.
        size: tournament size (paper 3); members are drawn with replacement.
        secondary: (mu,) tie-break scores, or None (ties go to the first drawn).
    Returns:
        Index into `fitness` of the winner.
    """
    f, s = _scores(fitness, secondary)
    drawn = rng.integers(f.size, size=size)
    order = np.lexsort((np.arange(size), -s[drawn], -f[drawn]))  # last key is the primary one
    return int(drawn[order[0]])


def truncation(fitness, mu: int, ids=None, secondary=None) -> np.ndarray:
    """Truncation survival: the `mu` fittest of parents + offspring, best first.

    Ranked by fitness, then the secondary score, then the younger individual (larger id):
    on a complete tie an offspring replaces its equal, so the search drifts over plateaus
    instead of keeping the oldest bodies forever.

    Args:
        fitness: (k,) fitness of the candidates (k >= mu).
        mu: survivors.
        ids: (k,) individual ids breaking the last ties (larger, i.e. younger, wins); default the index.
        secondary: (k,) tie-break scores, or None.
    Returns:
        (mu,) indices into `fitness`, sorted best first.
    """
    f, s = _scores(fitness, secondary)
    idx = np.arange(f.size) if ids is None else np.asarray(ids)
    if mu > f.size:
        raise ValueError(f"cannot keep {mu} of {f.size} candidates")
    return np.lexsort((-idx, -s, -f))[:mu]


__all__ = ["GeneChange", "Mutation", "mutate", "tournament", "truncation"]
