"""Tests of the paper's repair operator: no overlapping motor boxes afterwards, determinism, minimal moves."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hexsitl.evolution.repair import is_valid, repair
from hexsitl.models.airframe import Airframe, motor_geometry
from hexsitl.models.collision import overlapping_pairs
from hexsitl.models.genome import random_genome, standard_genome
from hexsitl.models.propellers import PROPELLERS

H = PROPELLERS["5in"].diameter  # 0.127 m

angle = st.floats(-math.pi, math.pi, allow_nan=False, exclude_max=True)
arm = st.tuples(st.floats(0.09, 0.4), angle, angle, angle, angle, st.sampled_from([0.0, 1.0]))
genomes = st.integers(3, 8).flatmap(lambda n: st.lists(arm, min_size=n, max_size=n))


def _check_repaired(genome, fixed):
    g = np.array(genome, dtype=float)
    out = fixed.genome
    assert not overlapping_pairs(motor_geometry(out)[0], H)
    assert not Airframe.from_genome(out).collisions  # the airframe's own check agrees
    n = g.shape[0]
    assert len(fixed.moves) <= n * (n - 1) // 2
    # only arm positions move: motor axes and spins are untouched
    assert np.array_equal(out[:, 3:], g[:, 3:])
    assert np.all((out[:, 0] >= 0.09) & (out[:, 0] <= 0.4))
    assert np.all((out[:, 1:3] >= -math.pi) & (out[:, 1:3] < math.pi))


def test_repair_leaves_no_overlapping_boxes():
    outcomes = []  # True per genome repaired, False per genome given up on

    @settings(max_examples=150, deadline=None, database=None)
    @given(genomes)
    def check(genome):
        fixed = repair(genome, H)
        outcomes.append(fixed is not None)
        if fixed is None:
            assert not is_valid(np.array(genome, dtype=float), H)  # a valid genome is never given up on
            return
        _check_repaired(genome, fixed)
        again = repair(genome, H)  # deterministic
        assert np.array_equal(again.genome, fixed.genome) and again.moves == fixed.moves

    check()
    # hypothesis favours extreme genomes (every arm at one place), so fewer repair than random ones
    assert len(outcomes) >= 100 and sum(outcomes) >= 0.8 * len(outcomes), \
        f"{sum(outcomes)} of {len(outcomes)} genomes repaired"


@pytest.mark.parametrize("n_arms", [3, 4, 6, 8])
def test_random_genomes_are_nearly_always_repairable(n_arms):
    rng = np.random.default_rng(n_arms)
    results = [(g, repair(g, H)) for g in (random_genome(rng, n_arms) for _ in range(100))]
    failed = sum(fixed is None for _, fixed in results)
    assert failed <= 2, f"{failed} of 100 random {n_arms}-arm genomes unrepairable"
    for g, fixed in results:
        if fixed is not None:
            _check_repaired(g, fixed)


def test_valid_genomes_are_returned_unchanged():
    g = standard_genome()
    assert is_valid(g, H)
    fixed = repair(g, H)
    assert fixed.moves == () and np.array_equal(fixed.genome, g)


def test_coincident_motors_are_pushed_apart_by_one_minimal_move():
    g = standard_genome()
    g[1, :3] = g[0, :3]  # arm 1 on top of arm 0
    fixed = repair(g, H)
    assert len(fixed.moves) == 1
    move = fixed.moves[0]
    r = motor_geometry(fixed.genome)[0]
    gap = np.abs(r[0] - r[1])
    # just separated: one axis at exactly the box size (bisection to ~1e-12 of the range)
    assert gap[0] >= H - 1e-9 or gap[1] >= H - 1e-9 or gap[2] >= 2 * H - 1e-9
    assert not overlapping_pairs(r, H)
    # the cheapest single-gene move: moving psi_a of an arm at l = 0.24 m sideways by H
    # (sin(d psi) * 0.24 = 0.127) costs ~0.089 of the angle range; lengthening the arm by H
    # costs 0.127 / 0.31 = 0.41 of the length range
    assert move.gene == "psi_a"
    d = abs((move.new - move.old + math.pi) % (2 * math.pi) - math.pi)
    assert 0.24 * math.sin(d) == pytest.approx(H, abs=1e-6)


def test_unrepairable_genome_is_reported():
    # eight motors all at the same short arm and tilt: no single-gene move of one of a
    # pair can clear its box, and max_moves = 1 stops after one move anyway
    g = np.tile([0.09, 0.0, 0.0, 0.0, 0.0, 1.0], (8, 1))
    assert repair(g, H, max_moves=1) is None
