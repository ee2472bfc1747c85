"""Tests of hexsitl.metrics against hand-computed answers (paper section "Metrics for Analysis")."""

from __future__ import annotations

import dataclasses
import itertools
import json
import math

import numpy as np
import pytest

from hexsitl.metrics import (
    GENOME_HIGH,
    GENOME_LOW,
    LearningDynamics,
    distance_matrix,
    diversity,
    edit_distance,
    learning_dynamics,
    normalise_genome,
    novelty,
    smooth,
)

PI = math.pi


def hexacopter() -> np.ndarray:
    """Standard hexacopter: l = 0.24 m, arms every 60 deg, vertical thrust, alternating spin."""
    g = np.zeros((6, 6))
    g[:, 0] = 0.24
    g[:, 1] = (np.arange(6) * PI / 3 + PI) % (2 * PI) - PI
    g[:, 5] = np.arange(6) % 2 == 0
    return g


def random_genome(rng, n_arms=6) -> np.ndarray:
    g = rng.uniform(GENOME_LOW, GENOME_HIGH, size=(n_arms, 6))
    g[:, 5] = rng.integers(0, 2, size=n_arms)
    return g


def one_arm(l=0.09, dir=0.0) -> np.ndarray:
    """A one-arm genome whose angles are all 0 (normalised 0.5)."""
    return np.array([[l, 0.0, 0.0, 0.0, 0.0, dir]])


# ---------------------------------------------------------------- normalisation


def test_normalise_maps_ranges_and_wraps_angles():
    g = np.array([[0.09, PI, -PI, 0.0, PI / 2, 0.7], [0.4, 3 * PI / 2, 0.0, 2 * PI, -PI / 2, 0.2]])
    n = normalise_genome(g)
    np.testing.assert_allclose(n[0], [0.0, 0.0, 0.0, 0.5, 0.75, 1.0], atol=1e-12)
    # 3pi/2 wraps to -pi/2 (0.25), 2pi wraps to 0 (0.5)
    np.testing.assert_allclose(n[1], [1.0, 0.25, 0.5, 0.5, 0.25, 0.0], atol=1e-12)
    assert n.min() >= 0.0 and n.max() <= 1.0


@pytest.mark.parametrize(
    "bad",
    [np.zeros((6, 5)), np.zeros((0, 6)), np.zeros(36), np.full((2, 6), np.nan), one_arm(l=0.5)],
)
def test_normalise_rejects_invalid_genomes(bad):
    with pytest.raises(ValueError):
        normalise_genome(bad)


# ---------------------------------------------------------------- edit distance


def test_arm_permutation_gives_zero_distance():
    g = random_genome(np.random.default_rng(0))
    for perm in ([5, 4, 3, 2, 1, 0], [1, 2, 3, 4, 5, 0], [2, 0, 1, 5, 3, 4]):
        assert edit_distance(g, g[perm]) == pytest.approx(0.0, abs=1e-12)
    assert edit_distance(hexacopter(), hexacopter()[::-1]) == pytest.approx(0.0, abs=1e-12)


def test_angle_wrapping_gives_zero_distance():
    g = hexacopter()
    shifted = g.copy()
    shifted[:, 1] += 2 * PI  # the paper's [0, 2pi] convention for psi_a
    shifted[:, 3] -= 4 * PI
    assert edit_distance(g, shifted) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize(
    "column, new_value, expected",
    [
        (0, 0.24 + 0.031, 0.1),  # 0.031 m of a 0.31 m range
        (4, PI / 2, 0.25),  # a quarter turn of a full-turn range
        (2, -PI / 2, 0.25),
        (5, None, 1.0),  # spin direction flipped
    ],
)
def test_single_parameter_difference_gives_its_normalised_distance(column, new_value, expected):
    a = hexacopter()
    b = a.copy()
    b[2, column] = 1 - b[2, column] if new_value is None else new_value
    assert edit_distance(a, b) == pytest.approx(expected, abs=1e-12)


def test_distance_is_symmetric_and_a_metric():
    rng = np.random.default_rng(1)
    gs = [random_genome(rng) for _ in range(6)]
    d = distance_matrix(gs)
    assert d.shape == (6, 6)
    np.testing.assert_allclose(d, d.T)
    np.testing.assert_allclose(np.diag(d), 0.0)
    assert np.all(d[~np.eye(6, dtype=bool)] > 0)
    for i, j in itertools.product(range(6), repeat=2):
        assert d[i, j] == pytest.approx(edit_distance(gs[i], gs[j]))
    for i, j, k in itertools.product(range(6), repeat=3):
        assert d[i, k] <= d[i, j] + d[j, k] + 1e-12
    assert d.max() <= 6 * math.sqrt(6)


def test_hungarian_matches_brute_force_minimum():
    rng = np.random.default_rng(2)
    for _ in range(10):
        a, b = random_genome(rng, 4), random_genome(rng, 4)
        na, nb = normalise_genome(a), normalise_genome(b)
        best = min(
            sum(np.linalg.norm(na[i] - nb[p[i]]) for i in range(4))
            for p in itertools.permutations(range(4))
        )
        assert edit_distance(a, b) == pytest.approx(best, rel=1e-12)


def test_unequal_arm_counts_raise():
    rng = np.random.default_rng(3)
    with pytest.raises(ValueError, match="equal arm counts"):
        edit_distance(random_genome(rng, 6), random_genome(rng, 4))


def test_distance_matrix_accepts_a_3d_array():
    rng = np.random.default_rng(4)
    stack = np.stack([random_genome(rng) for _ in range(3)])
    np.testing.assert_allclose(distance_matrix(stack), distance_matrix(list(stack)))
    with pytest.raises(ValueError):
        distance_matrix([])


# ---------------------------------------------------------------- novelty and diversity
# E1 -> (0, .5, .5, .5, .5, 0), E2 -> (1, .5, .5, .5, .5, 0), E3 -> (0, .5, .5, .5, .5, 1):
# D12 = D13 = 1, D23 = sqrt(2).
E1, E2, E3 = one_arm(), one_arm(l=0.4), one_arm(dir=1)
SET = [E1, E2, E3]


def test_diversity_of_a_known_set_is_the_paper_double_sum_over_mu():
    expected = 2 * (1 + 1 + math.sqrt(2)) / 3  # both orders of each pair, divided by mu = 3
    assert diversity(SET) == pytest.approx(expected)


def test_diversity_edge_cases():
    assert diversity([E1]) == 0.0
    g = hexacopter()
    assert diversity([g, g[::-1], g[[1, 0, 2, 3, 4, 5]]]) == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError):
        diversity([])


def test_novelty_of_a_member_of_a_known_set():
    # mean(0, 1, 1) / D_max with D_max = sqrt(2)
    assert novelty(E1, SET) == pytest.approx((2 / 3) / math.sqrt(2))
    assert novelty(E2, SET) == pytest.approx((1 + math.sqrt(2)) / 3 / math.sqrt(2))


def test_novelty_of_an_outsider_can_exceed_one():
    a = one_arm(l=0.4, dir=1)  # distances sqrt(2), 1, 1 to E1, E2, E3
    assert novelty(a, SET) == pytest.approx((2 + math.sqrt(2)) / 3 / math.sqrt(2))
    assert novelty(a, SET, d_max=2.0) == pytest.approx((2 + math.sqrt(2)) / 6)
    assert novelty(a, [E1, E2]) == pytest.approx((math.sqrt(2) + 1) / 2)  # D_max = 1 > 1


def test_novelty_with_degenerate_reference_set():
    assert novelty(E1, [E1]) == 0.0
    assert novelty(E1, [E1, E1]) == 0.0
    assert novelty(E2, [E1, E1]) == 1.0
    with pytest.raises(ValueError):
        novelty(E1, [])
    with pytest.raises(ValueError):
        novelty(E1, SET, d_max=-1.0)


# ---------------------------------------------------------------- smoothing


def naive_centred_median(r, w):
    n = len(r)
    return np.array([np.median(r[max(0, t - w // 2) : min(n, t + (w - 1) // 2 + 1)]) for t in range(n)])


@pytest.mark.parametrize("n", [1, 2, 5, 50, 2500])
@pytest.mark.parametrize("w", [1, 2, 3, 4, 7, 1000])
def test_smooth_equals_a_naive_centred_median(n, w):
    r = np.random.default_rng(n * 1000 + w).normal(size=n)
    np.testing.assert_allclose(smooth(r, w), naive_centred_median(r, w), rtol=0, atol=0)


def test_smooth_short_series_and_identity_window():
    np.testing.assert_array_equal(smooth([5.0, 1.0, 3.0]), [3.0, 3.0, 3.0])  # window 1000
    r = np.array([3.0, -1.0, 2.0, 8.0])
    np.testing.assert_array_equal(smooth(r, 1), r)
    # window 3 at the ends uses the two available episodes
    np.testing.assert_array_equal(smooth(r, 3), [1.0, 2.0, 2.0, 5.0])


@pytest.mark.parametrize("bad", [[], [[1.0, 2.0]], [1.0, np.nan], [np.inf]])
def test_smooth_rejects_bad_series(bad):
    with pytest.raises(ValueError):
        smooth(bad, 3)


@pytest.mark.parametrize("window", [0, -3, 2.5, True, "10"])
def test_smooth_rejects_bad_window(window):
    with pytest.raises(ValueError):
        smooth([1.0, 2.0], window)


# ---------------------------------------------------------------- learning dynamics

STEP = np.r_[np.zeros(50), np.ones(50)]  # the jump happens between episodes 49 and 50


def test_step_curve_odd_window():
    # a centred median of 5 leaves the step unchanged: biggest difference r[50] - r[49]
    ld = learning_dynamics(STEP, window=5)
    assert (ld.t_b, ld.t_c) == (49, 50)
    assert ld.learning_speed == pytest.approx(1.0)  # max over [49, 50] is 1, over 1 episode
    assert ld.max_reward == 1.0
    assert ld.stability == pytest.approx(1 / 99)
    assert ld.t_b_steps is None and ld.t_c_steps is None


def test_step_curve_even_window():
    # window 4 covers t-2..t+1: r~_49 = med(0,0,0,1) = 0, r~_50 = med(0,0,1,1) = 0.5, r~_51 = 1
    s = smooth(STEP, 4)
    np.testing.assert_array_equal(s[48:53], [0, 0, 0.5, 1, 1])
    ld = learning_dynamics(STEP, window=4)
    assert (ld.t_b, ld.t_c) == (49, 51)  # ties (0.5, 0.5): the first
    assert ld.learning_speed == pytest.approx(1.0 / 2)


def test_step_curve_paper_window():
    r = np.r_[np.zeros(2000), np.ones(2000)]
    ld = learning_dynamics(r)  # window 1000: 500 episodes behind, 499 ahead
    assert (ld.t_b, ld.t_c) == (1999, 2001)
    assert ld.learning_speed == pytest.approx(0.5)
    assert ld.stability == pytest.approx(1 / 3999)


def test_steps_map_episode_indices_to_env_steps():
    steps = 100 * (np.arange(100) + 1)  # each episode 100 steps long
    ld = learning_dynamics(STEP, steps=list(steps), window=5)
    assert (ld.t_b_steps, ld.t_c_steps) == (5000, 5100)
    assert type(ld.t_b_steps) is int


@pytest.mark.parametrize("steps", [np.arange(99), np.arange(100)[::-1], np.arange(100) + 0.5])
def test_bad_steps_raise(steps):
    with pytest.raises(ValueError):
        learning_dynamics(STEP, steps=steps, window=5)


def test_flat_series():
    ld = learning_dynamics(np.full(100, 2.0), steps=np.arange(1, 101), window=10)
    assert (ld.t_b, ld.t_c, ld.stability, ld.max_reward) == (0, 0, 0.0, 2.0)
    assert ld.learning_speed is None  # no mid stage: t_c - t_b = 0
    assert (ld.t_b_steps, ld.t_c_steps) == (1, 1)


def test_single_episode():
    ld = learning_dynamics([3.0], steps=[7])
    assert ld == LearningDynamics(
        t_b=0, t_c=0, t_b_steps=7, t_c_steps=7, learning_speed=None, max_reward=3.0, stability=0.0
    )


def test_empty_series_raises():
    with pytest.raises(ValueError, match="empty"):
        learning_dynamics([])


def test_no_convergence_gives_none():
    # oscillates 0, 1 to the end: only the final episode lies in its own band
    ld = learning_dynamics([0.0, 1.0] * 5, steps=np.arange(10), window=1)
    assert ld.t_c is None and ld.t_c_steps is None and ld.learning_speed is None
    assert ld.t_b == 0 and ld.stability == 1.0
    d = ld.to_dict()
    assert d["t_c"] is None and d["learning_speed"] is None


def test_final_value_zero_uses_absolute_tolerance():
    ld = learning_dynamics(np.r_[np.ones(10), np.zeros(10)], window=1)
    assert ld.t_c == 10  # band of 0 is |r| <= abs_tol = 1e-6, not empty
    assert ld.t_b == 0  # the only change is a drop; all other differences are 0
    assert ld.learning_speed == pytest.approx(1.0 / 10)
    noisy = np.r_[np.ones(10), [0.001, -0.001] * 5]
    assert learning_dynamics(noisy, window=1).t_c is None  # 10 % of 0.001 excludes -0.001
    assert learning_dynamics(noisy, window=1, abs_tol=0.01).t_c == 10


def test_negative_rewards_use_the_magnitude_of_the_final_value():
    ld = learning_dynamics(np.r_[np.full(10, -10.0), np.full(10, -1.0)], window=1)
    assert (ld.t_b, ld.t_c) == (9, 10)
    assert ld.learning_speed == pytest.approx(-1.0)
    # -1.05 and -0.95 lie within +-10 % of |-1|
    assert learning_dynamics(np.r_[np.full(5, -10.0), [-1.05, -0.95, -1.0]], window=1).t_c == 5


def test_to_dict_is_json_ready_and_record_is_frozen():
    ld = learning_dynamics(STEP, steps=np.arange(100), window=5)
    d = ld.to_dict()
    assert list(d) == [f.name for f in dataclasses.fields(LearningDynamics)]
    assert json.loads(json.dumps(d, allow_nan=False)) == d
    assert LearningDynamics(**d) == ld
    with pytest.raises(dataclasses.FrozenInstanceError):
        ld.t_b = 3  # type: ignore[misc]
