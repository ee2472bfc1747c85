"""Tests of the evolutionary operators (mutation, tournament, truncation) and the keyed seeds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexsitl.evolution.operators import mutate, tournament, truncation
from hexsitl.evolution.seeds import Stream, derive_seed, rng_for
from hexsitl.models.genome import GENES, GENOME_HIGH, GENOME_LOW, random_genome, standard_genome


class ScriptedRng:
    """A random source returning scripted values, to put a mutation exactly where a test needs it."""

    def __init__(self, integers, normals=()):
        self._integers, self._normals = list(integers), list(normals)

    def integers(self, high, size=None):
        value = self._integers.pop(0)
        assert 0 <= np.min(value) and np.max(value) < high
        return np.asarray(value) if size is not None else value

    def normal(self, loc, scale):
        return loc + scale * self._normals.pop(0)


def test_mutation_changes_one_gene_within_bounds():
    rng = np.random.default_rng(1)
    parent = random_genome(rng)
    changed_genes = []
    for _ in range(3000):
        child, m = mutate(parent, rng)
        diff = np.argwhere(child != parent)
        assert len(diff) <= 1
        if len(diff):
            assert tuple(diff[0]) == (m.arm, GENES.index(m.gene))
            changed_genes.append(m.gene)
        assert np.all(child[:, 0] >= GENOME_LOW[0]) and np.all(child[:, 0] <= GENOME_HIGH[0])
        assert np.all(child[:, 1:5] >= -math.pi) and np.all(child[:, 1:5] < math.pi)
        assert set(np.unique(child[:, 5])) <= {0.0, 1.0}
        assert child[m.arm, GENES.index(m.gene)] == m.new and parent[m.arm, GENES.index(m.gene)] == m.old
    # one of the 6 parameters uniformly: each about 1/6 of 3000 = 500
    counts = np.array([changed_genes.count(g) for g in GENES])
    assert np.all(np.abs(counts - 500) < 100), counts


def test_mutation_picks_arms_uniformly_and_uses_five_percent_sigma():
    rng = np.random.default_rng(2)
    parent = standard_genome()
    arms, deltas = np.zeros(6), {g: [] for g in GENES[:5]}
    for _ in range(12000):
        child, m = mutate(parent, rng)
        arms[m.arm] += 1
        if m.gene in deltas:
            d = m.new - m.old
            if m.gene != "l":
                d = (d + math.pi) % (2 * math.pi) - math.pi
            deltas[m.gene].append(d)
    assert np.all(np.abs(arms - 2000) < 200), arms
    # l = 0.24 sits mid-range, so clipping is rare: sigma = 0.05 * 0.31 m
    assert np.std(deltas["l"]) == pytest.approx(0.05 * 0.31, rel=0.1)
    for gene in ("psi_a", "theta_a", "psi_m", "theta_m"):  # sigma = 0.05 * 2 pi rad
        assert np.std(deltas[gene]) == pytest.approx(0.05 * 2 * math.pi, rel=0.1)


def test_mutation_wraps_angles_clips_lengths_flips_spin():
    g = standard_genome()
    g[2, 1] = 3.0  # psi_a of arm 2 close to +pi
    sigma_angle = 0.05 * 2 * math.pi
    child, m = mutate(g, ScriptedRng([2, 1], [0.5 / sigma_angle]))  # +0.5 rad
    assert m.gene == "psi_a" and child[2, 1] == pytest.approx(3.5 - 2 * math.pi)
    child, m = mutate(g, ScriptedRng([4, 4], [-1.0 / sigma_angle]))  # theta_m 0 -> -1 rad
    assert child[4, 4] == pytest.approx(-1.0)
    child, m = mutate(g, ScriptedRng([1, 0], [20.0]))  # l far above the range: clipped
    assert child[1, 0] == GENOME_HIGH[0]
    child, m = mutate(g, ScriptedRng([1, 0], [-20.0]))
    assert child[1, 0] == GENOME_LOW[0]
    child, m = mutate(g, ScriptedRng([0, 5]))  # spin: flipped, no noise drawn
    assert (m.old, m.new) == (1.0, 0.0) and child[0, 5] == 0.0
    assert np.array_equal(np.delete(child, 0, axis=0), np.delete(g, 0, axis=0))
    assert g[2, 1] == 3.0 and g[0, 5] == 1.0  # the parent is not modified


def test_tournament_keeps_fittest_of_three_drawn_with_replacement():
    fitness = np.array([1.0, 5.0, 3.0, 2.0])
    for seed in range(50):
        drawn = np.random.default_rng(seed).integers(4, size=3)
        assert tournament(fitness, np.random.default_rng(seed)) == drawn[np.argmax(fitness[drawn])]
    assert tournament(fitness, ScriptedRng([[0, 3, 2]])) == 2
    assert tournament(fitness, ScriptedRng([[0, 0, 0]])) == 0  # with replacement
    rng = np.random.default_rng(0)
    wins = np.bincount([tournament(fitness, rng) for _ in range(20000)], minlength=4) / 20000
    # P(index with rank r from the bottom wins) = (r/4)^3 - ((r-1)/4)^3
    expected = np.array([1, 64 - 27, 27 - 8, 8 - 1]) / 64
    assert np.allclose(wins, expected, atol=0.015)


def test_tournament_ties_go_to_the_first_drawn_so_tied_members_win_equally():
    fitness = np.array([4.0, 4.0, 4.0, 1.0])
    assert tournament(fitness, ScriptedRng([[3, 2, 1]])) == 2
    assert tournament(fitness, ScriptedRng([[1, 2, 0]])) == 1
    rng = np.random.default_rng(0)
    wins = np.bincount([tournament(fitness, rng) for _ in range(30000)], minlength=4) / 30000
    # index 3 wins only when drawn three times: (1/4)^3; the others share the rest equally
    expected = np.array([(1 - 1 / 64) / 3] * 3 + [1 / 64])
    assert np.allclose(wins, expected, atol=0.01)


def test_truncation_keeps_the_best_mu_best_first():
    fitness = [1.0, 7.0, 7.0, 3.0, 9.0, 0.0]
    assert truncation(fitness, 3).tolist() == [4, 2, 1]
    assert truncation(fitness, 6).tolist() == [4, 2, 1, 3, 0, 5]
    # complete ties: younger individuals (larger ids) survive, so offspring replace equal parents
    assert truncation([2.0, 2.0, 2.0], 2, ids=[9, 4, 6]).tolist() == [0, 2]
    with pytest.raises(ValueError):
        truncation([1.0], 2)


def test_truncation_breaks_gate_ties_with_the_secondary_score_before_age():
    fitness = [3.0, 3.0, 3.0, 5.0]
    ids = [1, 2, 3, 4]
    # the older individual 1 flew farther toward its next gate: it beats the younger 2 and 3
    assert truncation(fitness, 3, ids, secondary=[12.5, 4.0, 9.0, -3.0]).tolist() == [3, 0, 2]
    # the primary fitness always dominates the secondary score
    assert truncation(fitness, 1, ids, secondary=[100.0, 0, 0, -100.0]).tolist() == [3]
    # a missing secondary (untrained body: None) ranks below any number
    assert truncation([0.0, 0.0], 1, [7, 8], secondary=[-50.0, None]).tolist() == [0]


def test_tournament_breaks_gate_ties_with_the_secondary_score():
    fitness = np.array([4.0, 4.0, 4.0, 1.0])
    secondary = np.array([1.0, 7.0, 3.0, 99.0])
    assert tournament(fitness, ScriptedRng([[0, 2, 1]]), secondary=secondary) == 1
    assert tournament(fitness, ScriptedRng([[0, 2, 3]]), secondary=secondary) == 2
    assert tournament(fitness, ScriptedRng([[3, 3, 3]]), secondary=secondary) == 3
    # equal secondary scores: still the first drawn
    assert tournament(fitness, ScriptedRng([[2, 0, 1]]), secondary=[5.0, 5.0, 5.0, 0.0]) == 2
    with pytest.raises(ValueError):
        tournament(fitness, ScriptedRng([[0, 1, 2]]), secondary=[1.0, 2.0])


def test_keyed_seeds_are_stable_and_independent():
    a = derive_seed(0, Stream.TRAIN, 5)
    assert a == derive_seed(0, Stream.TRAIN, 5) and 0 <= a < 2**31
    others = {derive_seed(0, Stream.TRAIN, 6), derive_seed(1, Stream.TRAIN, 5),
              derive_seed(0, Stream.BASELINE, 5), derive_seed(0, Stream.FRESH, 5)}
    assert a not in others and len(others) == 4
    x = rng_for(3, Stream.BREED, 2, 1, 0).random(4)
    rng_for(3, Stream.BREED, 2, 0, 0).random(100)  # drawing from another stream changes nothing
    assert np.array_equal(x, rng_for(3, Stream.BREED, 2, 1, 0).random(4))
