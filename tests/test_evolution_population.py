"""Tests of the initial population (hover filter, repair) and of breeding: keyed, deterministic, valid."""

from __future__ import annotations

import numpy as np
import pytest

from hexsitl.evolution.config import EvolutionConfig
from hexsitl.evolution.evaluator import load_plugin
from hexsitl.evolution.population import breed, draw_initial, individual_id
from hexsitl.evolution.repair import is_valid
from hexsitl.models.airframe import Airframe
from hexsitl.models.genome import GENES

H = 0.127


@pytest.fixture(scope="module")
def real_hover():
    return load_plugin(EvolutionConfig().hover_test)


def test_initial_bodies_pass_the_real_hover_test_and_are_collision_free(real_hover):
    cfg = EvolutionConfig(seed=3)
    bodies = [draw_initial(cfg, slot, real_hover) for slot in range(6)]
    for b in bodies:
        assert b.feasible and b.hover["feasible"] and b.hover["mode"] == "free"
        assert real_hover(Airframe.from_genome(b.genome)).feasible
        assert is_valid(b.genome, H) and b.parent is None and b.mutation is None
    assert len({b.genome.tobytes() for b in bodies}) == 6
    assert any(b.attempts > 1 for b in bodies)  # about half the random bodies fail: redrawn
    again = draw_initial(cfg, 4, real_hover)  # keyed by (seed, slot): order does not matter
    assert np.array_equal(again.genome, bodies[4].genome) and again.attempts == bodies[4].attempts
    other = draw_initial(cfg.replace(seed=4), 4, real_hover)
    assert not np.array_equal(other.genome, bodies[4].genome)


def test_breeding_is_keyed_and_mutates_one_gene_of_a_tournament_winner(real_hover):
    cfg = EvolutionConfig(seed=3)
    parents = [draw_initial(cfg, slot, real_hover) for slot in range(4)]
    ids, genomes, fitness = [0, 1, 2, 3], [p.genome for p in parents], [3.0, 9.0, 1.0, 4.0]
    kids = [breed(cfg, 1, slot, ids, genomes, fitness, real_hover) for slot in range(8)]
    for kid in kids:
        parent = genomes[kid.parent]
        m = kid.mutation
        assert parent[m["arm"], GENES.index(m["gene"])] == m["old"]
        assert is_valid(kid.genome, H)
        assert kid.hover["feasible"] == kid.feasible
    assert [k.parent for k in kids].count(1) >= 3  # the fittest wins most tournaments
    again = breed(cfg, 1, 5, ids, genomes, fitness, real_hover)
    assert np.array_equal(again.genome, kids[5].genome) and again.mutation == kids[5].mutation
    assert not np.array_equal(breed(cfg, 2, 5, ids, genomes, fitness, real_hover).genome, kids[5].genome)


def test_individual_ids():
    cfg = EvolutionConfig(mu=24, lambda_=24)
    assert [individual_id(cfg, 0, s) for s in (0, 23)] == [0, 23]
    assert [individual_id(cfg, 1, 0), individual_id(cfg, 40, 23)] == [24, 24 + 40 * 24 - 1]


def test_hover_failures_are_redrawn_until_the_limit():
    from hexsitl.errors import HoverError

    class Never:
        feasible = False

        def to_dict(self):
            return {"feasible": False}

    cfg = EvolutionConfig(max_redraws=5)
    with pytest.raises(HoverError, match="no hover-feasible random body among 5 draws"):
        draw_initial(cfg, 0, lambda airframe, mode: Never())
