"""The solver's ladder of first-stage guesses: a body that hovers inverted starts level (as the
fitness flight starts it); when the level guess fails for it, the guess at its hover attitude solves.

Whether IPOPT fails from the level guess for a given body depends on the CasADi/IPOPT build
(this body's level guess failed on shuttlerun with CasADi 3.8.1 and solves with 3.8.2), so the
ladder's test makes the level guess's first stage fail by construction and checks what follows.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from hexsitl.env.starts import euler_to_quat
from hexsitl.models.airframe import Airframe
from hexsitl.models.dynamics import PhysicsConfig
from hexsitl.models.hover import hover
from hexsitl.optimal import OptimalConfig, solve_optimal
from hexsitl.optimal.guess import at_attitude
from hexsitl.optimal.plan import start_state
from hexsitl.optimal.validate import env_gates, replay_errors
from hexsitl.tracks import Track

#: random body 14 of bench_optimal's seed 0: hovers at roll -168 degrees
INVERTED = Path(__file__).parent / "fixtures" / "inverted_hover.toml"
PAPER = PhysicsConfig("paper")


def rotate(q, v):
    """v (3,) turned by the unit quaternion q (4,) w-first (body to world)."""
    w, x, y, z = q
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    return R @ v


@pytest.fixture(scope="module")
def inverted():
    return Airframe.load(INVERTED)


def test_at_attitude_turns_the_nodes_to_the_hover_attitude(inverted):
    hv = hover(inverted)
    assert abs(np.degrees(hv.euler[0])) > 150  # inverted
    yaw = 0.4
    x0 = np.zeros(12)  # paper physics: level at the start, ZYX Euler angles
    x0[8] = yaw
    X = at_attitude(np.tile(x0[:, None], (1, 4)), x0, hv.euler)
    np.testing.assert_array_equal(X[:, 0], x0)  # the start stays level
    np.testing.assert_allclose(X[6:9, 1:], np.tile([[hv.euler[0]], [hv.euler[1]], [yaw + hv.euler[2]]], (1, 3)))
    # at those angles the hover force points up (NED -z)
    q = euler_to_quat(*(np.array(a) for a in X[6:9, 1]))
    np.testing.assert_allclose(rotate(q, hv.force_direction), [0.0, 0.0, -1.0], atol=1e-9)


def test_realistic_physics_starts_at_the_hover_attitude(inverted):
    """Why the hover attitude's guess is paper physics' only: the realistic start is at it already."""
    x0 = start_state(inverted, Track.load("circle"), PhysicsConfig("realistic"))
    np.testing.assert_allclose(rotate(x0[6:10], hover(inverted).force_direction), [0.0, 0.0, -1.0], atol=1e-6)
    level = start_state(inverted, Track.load("circle"), PAPER)
    np.testing.assert_array_equal(level[6:8], [0.0, 0.0])  # paper physics: level


def test_an_inverted_body_solves_from_its_hover_attitude(inverted, monkeypatch):
    import hexsitl.optimal.solve as solve

    real = solve._run

    def level_guess_fails(solver, name, **kw):  # the level guess's stage 1 reports IPOPT's infeasibility
        stage, w = real(solver, name, **kw)
        if name == "fixed times, minimum effort":
            stage = dataclasses.replace(stage, status="Infeasible_Problem_Detected")
        return stage, w

    monkeypatch.setattr(solve, "_run", level_guess_fails)
    track = Track.load("shuttlerun")
    r = solve_optimal(inverted, track, PAPER, OptimalConfig())
    names = [s.name for s in r.stages]
    assert names[0] == "fixed times, minimum effort" and not r.stages[0].acceptable  # the level guess failed
    assert names[1] == "fixed times, minimum effort (hover attitude)"  # so the next guess ran, and led on
    assert r.converged and r.fitness is not None and r.fitness > 0
    pos, att = replay_errors(r, inverted, PAPER)
    assert pos < 1e-6 and att < 1e-6  # the simulator's own step, as for every solve
    env, own = env_gates(r, inverted, track, PAPER)
    assert env == own == len(r.crossings)
    again = solve_optimal(inverted, track, PAPER, OptimalConfig())  # deterministic through the ladder
    assert again.fitness == r.fitness and again.total_time == r.total_time


def test_the_ladder_is_not_used_when_the_level_guess_solves():
    """A solve that converges from the first guess never runs the later ones (the hexacopter on
    circle: its level guess converges on every CasADi build measured, docs/optimal.md)."""
    r = solve_optimal(Airframe.load("hexacopter"), Track.load("circle"), PAPER, OptimalConfig())
    assert r.converged and r.stages[0].name.startswith("fixed times")
    assert not [s.name for s in r.stages if "hover attitude" in s.name or "half speed" in s.name]
