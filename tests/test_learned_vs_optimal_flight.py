"""benchmarks/learned_vs_optimal_flight.py: its env flight, reward split and helpers against the env."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
POLICY = ROOT / "tests/fixtures/hexacopter_circle_paper_51gates.onnx"


@pytest.fixture(scope="module")
def lvo():
    spec = importlib.util.spec_from_file_location("learned_vs_optimal_flight",
                                                  ROOT / "benchmarks/learned_vs_optimal_flight.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # its dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def test_expected_clipped_matches_sampling(lvo):
    rng = np.random.default_rng(0)
    mu = np.array([-1.5, -0.3, 0.0, 0.9, 2.0])
    sigma = np.array([0.2, 0.65, 1.0, 0.65, 0.4])
    samples = np.clip(mu + sigma * rng.standard_normal((200_000, 5)), -1, 1).mean(axis=0)
    assert np.allclose(lvo.expected_clipped(mu, sigma), samples, atol=5e-3)
    # far inside the range the clip never acts: the mean is the mean
    assert lvo.expected_clipped(np.array([0.1]), np.array([1e-3]))[0] == pytest.approx(0.1, abs=1e-9)


def test_opening_distance(lvo):
    g, n = np.zeros(3), np.array([1.0, 0.0, 0.0])
    assert lvo.opening_distance(np.array([0.0, 0.3, -0.2]), g, n, 1.0, 0.1) == pytest.approx(0.0)
    assert lvo.opening_distance(np.array([-2.0, 0.0, 0.0]), g, n, 1.0, 0.1) == pytest.approx(2.0)
    # beside the opening (shrunk to 0.9): the distance to its edge
    assert lvo.opening_distance(np.array([0.0, 1.5, 0.0]), g, n, 1.0, 0.1) == pytest.approx(0.6)


def test_env_flight_is_the_fitness_flight_and_the_reward_splits(lvo):
    pytest.importorskip("onnxruntime")
    from hexsitl.learning.evaluate import evaluate

    pol = lvo.Policy(POLICY)
    airframe, track, physics = pol.body_track_physics(None)
    f = lvo.fly_env(lvo.policy_controller(pol), airframe, track, physics)
    ref = evaluate(POLICY)
    assert len(f.passes) == ref.gates and len(f.commands) == ref.steps
    assert f.rewards.sum() == pytest.approx(ref.episode_return, abs=1e-9)
    m = lvo.flight_measures(f, track, physics, 0.999)
    assert m["reward_terms_max_error"] < 1e-9  # progress - rate penalty, from the states alone, is the env's reward
    assert m["gates"] == ref.gates and sum(m["lap_times"]) <= 12.0
    other = lvo.other_rewards(f, track, 0.999)
    # progress in gates sums to the gates passed plus the share of the segment flown at the end
    assert ref.gates <= other["gate_progress"] < ref.gates + 1
