"""The paper's repair operator: move motors until no two motor boxes (H x H x 2H, body-axis aligned) overlap.

Rule (paper): each motor occupies a box centred on it, aligned with the body axes, width and
depth the propeller diameter H, height 2H; a body is valid when no two boxes overlap
(`hexsitl.models.collision.overlapping_pairs`; touching is allowed).

Procedure (hexsitl's design; the paper states the rule, not the moves). While boxes overlap:

1. take the first overlapping pair (i, j) in index order;
2. for each of its two motors k and each position gene of k's arm (l, psi_a, theta_a), find
   the nearest value of that one gene (others fixed) at which box k overlaps no other box:
   a grid scan over the gene's range, then bisection to the boundary. Distances are measured
   as fractions of the range, circularly for angles. Where no such value exists, the
   nearest value that lowers k's overlap count is a (weaker) candidate;
3. apply the candidate leaving the fewest overlapping pairs, then the smallest change.

Every move strictly lowers the number of overlapping pairs, so the repair ends after at most
n(n-1)/2 moves, or earlier when no single-gene move helps any more: then (or beyond
`max_moves`) the genome is unrepairable and the caller redraws it. The procedure uses no
random numbers, so it is a pure function of the genome: deterministic for any seed.
Motor axes and spin directions are never changed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hexsitl.evolution.operators import GeneChange
from hexsitl.models.airframe import motor_geometry
from hexsitl.models.collision import box_half_extents, overlapping_pairs
from hexsitl.models.genome import GENES, GENOME_HIGH, GENOME_LOW, normalise_genome

#: genes a repair may move: arm length and the two arm angles
POSITION_GENES = (0, 1, 2)
GRID = 720  # scan points per gene (0.5 deg for angles, 0.43 mm for l)
REFINE, REFINE_ROUNDS = 64, 5  # refinement: 64 points per round, 5 rounds (64^5 ~ 1e9)


#: one repair move: arm, gene, value before and after
RepairMove = GeneChange


@dataclass(frozen=True)
class RepairResult:
    """A repaired genome (n, 6) and the moves made (empty if it was already valid)."""

    genome: np.ndarray
    moves: tuple[RepairMove, ...]


def _overlaps_of(rows: np.ndarray, others: np.ndarray, diameter: float) -> np.ndarray:
    """(G,) number of boxes among `others` (m, 3 positions) overlapped by each candidate arm row."""
    r, _, _ = motor_geometry(rows)  # (G, 3)
    gap = np.abs(r[:, None, :] - others[None, :, :])  # (G, m, 3)
    hit = np.all(gap < 2 * box_half_extents(diameter) - 1e-12, axis=-1)
    return hit.sum(axis=1)


def _distance(gene: int, a, b):
    """Distance between gene values as a fraction of the range (circular for angles)."""
    span = GENOME_HIGH[gene] - GENOME_LOW[gene]
    d = np.abs(np.asarray(a) - b)
    if gene != 0:
        d = np.minimum(d, 2 * math.pi - d)
    return d / span


def _toward(gene: int, start: float, target: float, t):
    """Values a fraction t (scalar or array) of the way from start to target (short way for angles)."""
    delta = target - start
    if gene != 0:
        delta = (delta + math.pi) % (2 * math.pi) - math.pi
    value = start + np.asarray(t, dtype=float) * delta
    if gene != 0:
        value = (value + math.pi) % (2 * math.pi) - math.pi
    return value


def _candidate(g: np.ndarray, k: int, gene: int, diameter: float):
    """Best single-gene move of arm k: (new value, overlaps of k after, cost) or None."""
    others = motor_geometry(np.delete(g, k, axis=0))[0]
    current = float(g[k, gene])
    now = int(_overlaps_of(g[k : k + 1], others, diameter)[0])
    if gene == 0:
        grid = np.linspace(GENOME_LOW[0], GENOME_HIGH[0], GRID)
    else:
        grid = np.linspace(-math.pi, math.pi, GRID, endpoint=False)
    rows = np.repeat(g[k : k + 1], grid.size, axis=0)
    rows[:, gene] = grid
    counts = _overlaps_of(rows, others, diameter)
    best_count = int(counts.min())
    if best_count >= now:
        return None
    cost = _distance(gene, grid, current)
    pick = int(np.flatnonzero(counts == best_count)[np.argmin(cost[counts == best_count])])
    # refine toward the current value: the closest value that is as good, to ~1e-9 of a grid step
    start, step = float(grid[pick]), min(1.0, 1.0 / (cost[pick] * GRID))
    good, row = 0.0, np.repeat(g[k : k + 1], REFINE + 1, axis=0)
    for _ in range(REFINE_ROUNDS):
        t = good + np.linspace(0.0, step, REFINE + 1)
        t = t[t <= 1.0]
        rows = row[: t.size].copy()
        rows[:, gene] = _toward(gene, start, current, t)
        ok = np.flatnonzero(_overlaps_of(rows, others, diameter) <= best_count)
        good = float(t[ok[-1]])
        step /= REFINE
    value = float(_toward(gene, start, current, good))
    return value, best_count, float(_distance(gene, value, current))


def repair(genome, diameter: float, max_moves: int = 32) -> RepairResult | None:
    """Repair a genome so that no two motor boxes overlap.

    Args:
        genome: (n, 6) genome (canonicalised first: angles wrapped, dir in {0, 1}).
        diameter: propeller diameter H (m); boxes are H x H x 2H.
        max_moves: most single-gene moves (a bound; the procedure needs at most n(n-1)/2).
    Returns:
        RepairResult, or None when the genome cannot be repaired (redraw it).
    """
    g = normalise_genome(genome)
    moves: list[RepairMove] = []
    while True:
        pairs = overlapping_pairs(motor_geometry(g)[0], diameter)
        if not pairs:
            g.setflags(write=False)
            return RepairResult(g, tuple(moves))
        if len(moves) >= max_moves:
            return None
        i, j = pairs[0]
        best = None
        for k in (i, j):
            others_pairs = sum(1 for p in pairs if k not in p)
            for gene in POSITION_GENES:
                cand = _candidate(g, k, gene, diameter)
                if cand is None:
                    continue
                value, left, cost = cand
                score = (others_pairs + left, cost)
                if best is None or score < best[0]:
                    best = (score, k, gene, value)
        if best is None:
            return None
        _, k, gene, value = best
        moves.append(RepairMove(k, GENES[gene], float(g[k, gene]), value))
        g[k, gene] = value


def is_valid(genome, diameter: float) -> bool:
    """True when no two motor boxes of the genome overlap."""
    return not overlapping_pairs(motor_geometry(normalise_genome(genome))[0], diameter)


__all__ = ["RepairMove", "RepairResult", "is_valid", "repair"]
