"""The 12 s reference of the optimal flight's tracker: every sample is a simulator step, across each lap's wrap.

The solved flight ends in the state its steady lap starts in (row T = row steady_start), so the
command flown from row T is U[steady_start]. The reference once repeated the last solved command
there instead (one wrong command per lap): a hexacopter mutant's tracker then left the bounds after
16 of its 91 gates on circle.
"""

from __future__ import annotations

import numpy as np
import pytest

from hexsitl.evolution.operators import mutate
from hexsitl.models.airframe import Airframe
from hexsitl.models.dynamics import PhysicsConfig
from hexsitl.optimal import solve_optimal
from hexsitl.optimal.gates import tile_steady
from hexsitl.optimal.result import OptimalResult
from hexsitl.optimal.tracker import fly, gains
from hexsitl.optimal.validate import fitness_commands
from hexsitl.simulator import Simulator
from hexsitl.tracks import Track

PAPER = PhysicsConfig("paper")


@pytest.fixture(scope="module")
def circle():
    return Track.load("circle")


@pytest.fixture(scope="module")
def mutant():
    """The optimal-flight benchmark's first hexacopter mutant (benchmarks/bench_optimal.py, seed 0 + 1)."""
    rng = np.random.default_rng(1)
    genome = Airframe.load("hexacopter").genome.copy()
    for _ in range(int(rng.integers(1, 4))):
        genome, _ = mutate(genome, rng)
    return Airframe.from_genome(genome)


@pytest.fixture(scope="module")
def mutant_circle(mutant, circle):
    r = solve_optimal(mutant, circle, PAPER)
    assert r.converged, r.reason
    return r


def _synthetic(T: int, steady: int, n: int = 2) -> OptimalResult:
    """A result-shaped flight of T commands whose rows steady..T are a periodic lap (row T = row steady)."""
    states = np.arange((T + 1) * 3, dtype=float).reshape(T + 1, 3)
    states[T] = states[steady]
    commands = np.arange(T * n, dtype=float).reshape(T, n)
    return OptimalResult("b", "t", "paper", 1, True, True, "Solve_Succeeded", None, (), 0.0, 0.0, dt=0.01,
                         t=np.arange(T + 1) * 0.01, states=states, commands=commands,
                         crossings=np.array([T]), steady_start=steady, fitness=1)


def test_the_commands_past_the_solved_flight_repeat_the_steady_laps_own():
    r = _synthetic(T=7, steady=3)
    U = fitness_commands(r)
    assert U.shape == (1200, 2)
    lap = r.commands[3:]  # U[3..6]: the steady lap's commands, from its first row
    want = np.concatenate([r.commands, *([lap] * 300)])[:1200]
    np.testing.assert_array_equal(U, want)
    assert U[7].tolist() == r.commands[3].tolist() and U[11].tolist() == r.commands[3].tolist()
    # the state flown from tiled row k is row index(k), and it is flown with command index(k)
    X = tile_steady(r.states, 3, 1201)
    idx = np.r_[np.arange(7), 3 + (np.arange(7, 1200) - 7) % 4]
    np.testing.assert_array_equal(X[:-1], r.states[idx])
    np.testing.assert_array_equal(U, r.commands[idx])


def test_every_reference_sample_is_a_simulator_step(mutant_circle, mutant):
    """Each (x_ref[k], U[k]) of the 12 s reference steps to x_ref[k + 1] in hexsitl's Simulator, to the
    solver's residual, at the laps' wraps too (the wrong command there moved the state by centimetres
    in one step)."""
    f = mutant_circle.flight()
    x_ref, v_ref, _ = gains(mutant_circle, mutant, PAPER)
    U = fitness_commands(mutant_circle)
    assert x_ref.shape[0] == U.shape[0] + 1 == 1201 and np.array_equal(U, v_ref)  # paper: v = U
    nxt = Simulator([mutant] * U.shape[0], PAPER).step(np.ascontiguousarray(x_ref[:-1]), np.ascontiguousarray(U))
    err = np.abs(nxt - x_ref[1:]).max(axis=1)
    T, lap = f.commands.shape[0], f.commands.shape[0] - f.steady_start
    wraps = np.arange(T, 1200, lap)
    assert wraps.size >= 10
    assert err.max() < 1e-5 and err[wraps].max() < 1e-5


def test_the_tracker_flies_the_mutants_optimum(mutant_circle, mutant, circle):
    """The benchmark body whose tracker left the bounds after 16 of 91 gates: now every gate in 12 s,
    never clipped at the laps' wraps, close to the reference all the way."""
    flown = fly(mutant_circle, mutant, circle, PAPER)
    assert flown.end == "timeout" and flown.gates >= 0.95 * mutant_circle.fitness
    assert flown.states.shape == (1201, 12) and flown.commands.shape == (1200, 6)
    assert flown.position_error().max() < 0.05
