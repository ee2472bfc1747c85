"""A closed-loop tracker of a solved flight: time-varying discrete LQR along it, flown in the racing env.

The reference is the 12 s fitness flight (`validate.fitness_commands` and the states tiled the same
way). Along it the simulator's own step (`step.grid_step`, in the solver's command variable v)
is linearised at every sample, A_k = dF/dx, B_k = dF/dv, and a finite-horizon Riccati recursion
gives gains K_k. The command is v = v_ref_k - K_k (x - x_ref_k), clipped to [0, 1] (paper: U = v,
realistic: U = v^2). State errors are plain differences (angles wrapped; the quaternion's norm
direction is removed by the step's renormalisation, so the redundant coordinate is harmless).
Weights follow Bryson's rule on the solver's state scale.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np

from hexsitl.actions import commands_to_actions
from hexsitl.env.config import CrashReason
from hexsitl.env.factory import make_core
from hexsitl.models.dynamics import Physics, PhysicsConfig, param_vector
from hexsitl.optimal.gates import tile_steady
from hexsitl.optimal.plan import fitness_env
from hexsitl.optimal.result import OptimalResult
from hexsitl.optimal.scaling import state_scale
from hexsitl.optimal.step import from_command, grid_step, to_command
from hexsitl.optimal.validate import fitness_commands

#: Bryson weights relative to the state scale: position, velocity, attitude, rates, rotor speeds
WEIGHTS = {"position": 30.0, "velocity": 1.0, "attitude": 3.0, "rates": 0.1, "rotors": 0.01}
#: command weight (per unit of the command variable)
COMMAND_WEIGHT = 10.0


@cache
def _jacobians(config: PhysicsConfig, n: int, samples: int) -> ca.Function:
    F = grid_step(config, n)
    x, v, p = (ca.SX.sym(k, F.size1_in(i)) for i, k in enumerate(("x", "v", "p")))
    y = F(x, v, p)
    J = ca.Function("hexsitl_opt_trackjac", [x, v, p], [ca.jacobian(y, x), ca.jacobian(y, v)])
    return J.map(samples)


def _weights(physics: Physics, nx: int, xs: np.ndarray) -> np.ndarray:
    w = np.empty(nx)
    w[0:3], w[3:6] = WEIGHTS["position"], WEIGHTS["velocity"]
    if physics is Physics.PAPER:
        w[6:9], w[9:12] = WEIGHTS["attitude"], WEIGHTS["rates"]
    else:
        w[6:10], w[10:13], w[13:] = WEIGHTS["attitude"], WEIGHTS["rates"], WEIGHTS["rotors"]
    return w / xs**2


def gains(result: OptimalResult, airframe, physics: PhysicsConfig):
    """(x_ref (T + 1, nx), v_ref (T, n), K (T, n, nx)) of the 12 s reference."""
    f = result.flight()
    v_ref = from_command(physics.physics, fitness_commands(result))
    steps = v_ref.shape[0]  # 1200, or the solved flight's own steps without a steady lap
    x_ref = tile_steady(f.states, f.steady_start, steps + 1)
    n, nx = v_ref.shape[1], x_ref.shape[1]
    p = param_vector(airframe, physics)
    J = _jacobians(physics, n, steps)
    A_all, B_all = J(x_ref[:-1].T, v_ref.T, np.tile(p[:, None], (1, steps)))
    A = np.array(A_all).reshape(nx, steps, nx).transpose(1, 0, 2)
    B = np.array(B_all).reshape(nx, steps, n).transpose(1, 0, 2)
    Q = np.diag(_weights(physics.physics, nx, state_scale(physics.physics, n, airframe.propeller.omega_max)))
    R = COMMAND_WEIGHT * np.eye(n)
    P = Q.copy()
    K = np.empty((steps, n, nx))
    for k in range(steps - 1, -1, -1):
        a, b = A[k], B[k]
        bp = b.T @ P
        K[k] = np.linalg.solve(R + bp @ b, bp @ a)
        P = Q + a.T @ P @ (a - b @ K[k])
        P = 0.5 * (P + P.T)
    return x_ref, v_ref, K


@dataclass(frozen=True, eq=False)
class TrackedFlight:
    """The tracker's flight in the env: gates the env counted, how it ended ("timeout": the whole 12 s),
    states (K + 1, nx) from the start (the last one before an auto-reset), x_ref (K + 1, nx) the
    reference at the same steps, commands (K, n) U flown, clipped (K,) whether the feedback command
    was clipped to [0, 1] on any rotor at that step."""

    gates: int
    end: str
    states: np.ndarray
    x_ref: np.ndarray
    commands: np.ndarray
    clipped: np.ndarray

    def position_error(self) -> np.ndarray:
        """(K + 1,) largest per-axis distance (m) of the flown position from the reference's."""
        return np.abs(self.states[:, 0:3] - self.x_ref[:, 0:3]).max(axis=1)


def fly(result: OptimalResult, airframe, track, physics: PhysicsConfig) -> TrackedFlight:
    """The tracker flying the fitness flight in the racing env from its start, recorded."""
    x_ref, v_ref, K = gains(result, airframe, physics)
    env = fitness_env(physics)
    core = make_core(airframe, track, env, n_envs=1, seed=0, backend="numpy")
    core.reset(0)
    paper = physics.physics is Physics.PAPER
    states, commands, clipped = [core.states[0].copy()], [], []
    gates, end = None, "running"
    for k in range(v_ref.shape[0]):
        err = core.states[0] - x_ref[k]
        if paper:
            err[6:9] = (err[6:9] + np.pi) % (2 * np.pi) - np.pi
        raw = v_ref[k] - K[k] @ err
        v = np.clip(raw, 0.0, 1.0)
        u = to_command(physics.physics, v)
        before = core.states.copy()
        out = core.step(commands_to_actions(u[None]))
        commands.append(u)
        clipped.append(bool(np.any(v != raw)))
        if out.done_idx.size:  # the env reset itself: its last state is the step from the one before
            states.append(core.sim.step(before, u[None])[0])
            gates, end = int(out.ep_gates[0]), CrashReason(int(out.ep_crash[0])).name.lower()
            break
        states.append(core.states[0].copy())
    if gates is None:  # pragma: no cover - the env truncates at 12 s
        gates = int(core.gates[0])
    n = len(commands)
    return TrackedFlight(gates, end, np.array(states), x_ref[:n + 1], np.array(commands), np.array(clipped))


def track_flight(result: OptimalResult, airframe, track, physics: PhysicsConfig) -> tuple[int, str]:
    """(gates, end reason: "timeout" when it flew the whole 12 s) of the tracker flying the fitness
    flight in the racing env from its start."""
    flight = fly(result, airframe, track, physics)
    return flight.gates, flight.end
