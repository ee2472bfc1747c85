"""Checks of a solved flight in hexsitl's own simulator: replay row by row, and in the racing env.

`replay_errors` steps each row's state with that row's command in a `hexsitl.simulator.Simulator`
(the compiled C generated from the same CasADi step the grid stage used) and compares with the
next row. `env_gates` flies the solved commands open loop in the racing env from the fitness
start and counts the gates by the env itself. `fitness_commands` is the 12 s command sequence
with the steady lap repeated (the tracker's reference; flown open loop it holds on some bodies
only: the solver's residual, ~1e-7 per step, grows along an unstable flight).
"""

from __future__ import annotations

import numpy as np

from hexsitl.actions import commands_to_actions
from hexsitl.env.factory import make_core
from hexsitl.errors import ConfigError
from hexsitl.models.dynamics import Physics, PhysicsConfig
from hexsitl.optimal.config import FITNESS_SECONDS
from hexsitl.optimal.gates import gate_passes, tile_steady
from hexsitl.optimal.plan import fitness_env
from hexsitl.optimal.result import OptimalResult
from hexsitl.simulator import Simulator


def _attitude_error(physics: Physics, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(T,) rotation angle (rad) between the attitudes of state rows a and b (T, nx)."""
    if physics is Physics.PAPER:
        d = np.abs(a[:, 6:9] - b[:, 6:9])
        return np.max(np.minimum(d, 2 * np.pi - d), axis=1)
    qa = a[:, 6:10] / np.linalg.norm(a[:, 6:10], axis=1, keepdims=True)
    qb = b[:, 6:10] / np.linalg.norm(b[:, 6:10], axis=1, keepdims=True)
    return 2 * np.arccos(np.clip(np.abs(np.sum(qa * qb, axis=1)), 0.0, 1.0))


def replay_errors(result: OptimalResult, airframe, physics: PhysicsConfig) -> tuple[float, float]:
    """(max position error m, max attitude error rad) of one simulator step from each row against the next."""
    f = result.flight()
    if f.dt is None or abs(f.dt - physics.dt) > 1e-12:
        raise ConfigError(f"the result's samples ({f.dt} s) are not the simulator's grid ({physics.dt} s)")
    X, U = f.states, f.commands
    sim = Simulator([airframe] * U.shape[0], physics)
    nxt = sim.step(np.ascontiguousarray(X[:-1]), np.ascontiguousarray(U))
    pos = float(np.abs(nxt[:, 0:3] - X[1:, 0:3]).max())
    att = float(_attitude_error(physics.physics, nxt, X[1:]).max())
    return pos, att


def fitness_commands(result: OptimalResult) -> np.ndarray:
    """(1200, n) the commands of the 12 s fitness flight: the flight, then its steady lap's commands
    (U[steady_start:]) repeated; without a steady lap the solved flight's own (T, n)."""
    f = result.flight()
    if f.dt is None:
        raise ConfigError("a free-time result has no fixed command period")
    steps = int(round(FITNESS_SECONDS / f.dt))
    U = f.commands
    steady = f.steady_start
    if steady is None:
        return U[:steps]
    # command i leads from state row i to row i + 1; the last state row T is the steady lap's
    # first (row steady_start), so the command flown from it is U[steady_start], not U[T - 1]:
    # the commands past the solved flight are U[steady_start:] repeated
    padded = np.vstack([U, U[steady:steady + 1]])
    return tile_steady(padded, steady, steps + 1)[:steps]


def env_gates(result: OptimalResult, airframe, track, physics: PhysicsConfig) -> tuple[int, int]:
    """(gates the racing env counts, gates the env's rule finds in the result's own samples) when the
    solved flight's commands (start-up laps and one steady lap, not repeated) are flown open loop
    in the racing env from the fitness start.

    Open loop only over the solved flight: an aggressive flight is unstable, and the solver's
    constraint residual (~1e-7 per step in velocity and attitude) grows along it. Over the solved
    flight it usually stays inside the solver's margins (crossing_eps past each gate plane, the
    box), but not always: on shuttlerun two of the benchmark's ten bodies drift 1e-6 m past the box's
    floor that the optimum skims by 1.3e-6 m (5 of 8 gates), or 1.4e-4 m short of the last crossing
    (7 of 8). A tracker holds them (`tracker`).
    """
    env = fitness_env(physics)
    core = make_core(airframe, track, env, n_envs=1, seed=0, backend="numpy")
    core.reset(0)
    gates = 0
    f = result.flight()
    for u in f.commands:
        out = core.step(commands_to_actions(u[None]))
        if out.done_idx.size:
            gates = int(out.ep_gates[0])
            break
        gates = int(core.gates[0])
    lo, hi = env.bounds(track)
    own, _ = gate_passes(track, f.states[:, 0:3], lo, hi)
    return gates, int(own.size)
