"""The last stage's NLP on the simulator's own grid: one node per control step dt, the simulator's discrete step.

Segment k has a whole number of steps; the gate is crossed by the env's rule within the step that
ends it: the step before ends at least `crossing_eps` before the gate plane (n . (p - g) < 0),
the crossing step at least `crossing_eps` past it, inside the opening. The dynamics are
`step.grid_step` (= `models.dynamics.discrete_step`, the function hexsitl's Simulator is
generated from), so the result replays in the Simulator to rounding. The times are fixed, so
the objective keeps the flight close to the free-time stage's (states and commands, scaled).
Not expanded: the step counts differ from body to body, so this NLP is built per solve and a
symbolic expansion would cost more than it saves.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from hexsitl.models.dynamics import ParamLayout, PhysicsConfig, state_size
from hexsitl.optimal.config import OptimalConfig
from hexsitl.optimal.plan import Plan, fitness_env
from hexsitl.optimal.problem import NodeMap, ipopt_options, node_map
from hexsitl.optimal.scaling import state_bounds, state_scale
from hexsitl.optimal.step import grid_step


class GridProblem:
    """The fixed-time NLP on the dt grid for `steps[k]` steps in segment k (see the module doc)."""

    def __init__(self, track, physics: PhysicsConfig, n_rotors: int, omega_max: float, plan: Plan,
                 steps: tuple[int, ...], config: OptimalConfig):
        start = time.perf_counter()
        self.track, self.physics, self.n, self.plan, self.config = track, physics, n_rotors, plan, config
        nx = state_size(physics.physics, n_rotors)
        self.nodes: NodeMap = node_map(plan, nx, n_rotors, steps)
        nm = self.nodes
        self.xs = state_scale(physics.physics, n_rotors, omega_max)
        npar = ParamLayout(n_rotors).size
        size_x = nm.nx * (nm.M + 1) + nm.n * nm.M
        w = ca.MX.sym("w", size_x)
        par = ca.MX.sym("par", npar + size_x)
        p_body, ref = par[:npar], par[npar:]
        a = nx * (nm.M + 1)
        Xs, V = ca.reshape(w[:a], nx, nm.M + 1), ca.reshape(w[a:], n_rotors, nm.M)
        X = ca.diag(ca.DM(self.xs)) @ Xs
        F = grid_step(physics, n_rotors).map(nm.M)
        x_next = F(X[:, :nm.M], V, ca.repmat(p_body, 1, nm.M))
        g = [ca.vec(ca.diag(ca.DM(1.0 / self.xs)) @ (X[:, 1:] - x_next))]
        lbg, ubg = [np.zeros(nx * nm.M)], [np.zeros(nx * nm.M)]
        eps = config.crossing_eps
        for k, gate in enumerate(plan.gates):
            j = int(nm.ends[k])
            nrm, c = ca.DM(track.gate_normals[gate]), ca.DM(track.gate_positions[gate])
            g += [ca.dot(nrm, X[0:3, j - 1] - c), ca.dot(nrm, X[0:3, j] - c)]
            lbg += [np.full(1, -np.inf), np.full(1, eps)]
            ubg += [np.full(1, -eps), np.full(1, np.inf)]
        if nm.steady_start is not None:
            g.append(Xs[:, nm.M] - Xs[:, nm.steady_start])
            lbg.append(np.zeros(nx))
            ubg.append(np.zeros(nx))
        f = ca.sumsqr(w - ref) / max(nm.M, 1)
        opts = ipopt_options(config)
        opts["expand"] = False
        self.solver = ca.nlpsol("hexsitl_optimal_grid", "ipopt", {"x": w, "p": par, "f": f, "g": ca.vertcat(*g)}, opts)
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        t_lo, t_hi = fitness_env(physics).bounds(track)
        s_lo, s_hi = state_bounds(physics.physics, n_rotors, t_lo, t_hi, config.max_tilt, config.max_rate)
        X_lo = np.tile(s_lo[:, None], (1, nm.M + 1))
        X_hi = np.tile(s_hi[:, None], (1, nm.M + 1))
        half = track.gate_sizes / 2 - config.gate_margin
        for k, gate in enumerate(plan.gates):
            j = int(nm.ends[k])
            c = track.gate_positions[gate]
            X_lo[0:3, j] = np.maximum(X_lo[0:3, j], c - half[gate])
            X_hi[0:3, j] = np.minimum(X_hi[0:3, j], c + half[gate])
        self._lo = np.concatenate([(X_lo / self.xs[:, None]).T.ravel(), np.zeros(nm.n * nm.M)])
        self._hi = np.concatenate([(X_hi / self.xs[:, None]).T.ravel(), np.ones(nm.n * nm.M)])
        self.build_seconds = time.perf_counter() - start

    def bounds(self, x0) -> tuple[np.ndarray, np.ndarray]:
        """(lbx, ubx) with the start state fixed to x0 (nx,)."""
        lo, hi = self._lo.copy(), self._hi.copy()
        lo[:self.nodes.nx] = hi[:self.nodes.nx] = np.asarray(x0, dtype=float) / self.xs
        return lo, hi

    def scale_in(self, X, V) -> np.ndarray:
        return np.concatenate([(np.asarray(X) / self.xs[:, None]).T.ravel(), np.asarray(V).T.ravel()])

    def scale_out(self, w) -> tuple[np.ndarray, np.ndarray]:
        w = np.asarray(w, dtype=float).ravel()
        nm = self.nodes
        a = nm.nx * (nm.M + 1)
        return w[:a].reshape(nm.M + 1, nm.nx).T * self.xs[:, None], w[a:].reshape(nm.M, nm.n).T


def crossing_steps(segment_times, dt: float, slack: float) -> tuple[int, ...]:
    """Steps per segment on the dt grid for free-time segment durations (S,) s, each crossing at or
    after its free-time instant (times `1 + slack`), every segment at least one step."""
    ends = np.cumsum(np.asarray(segment_times, dtype=float)) * (1.0 + slack)
    steps, prev = [], 0
    for t in ends:
        j = max(int(np.ceil(t / dt - 1e-9)), prev + 1)
        steps.append(j - prev)
        prev = j
    return tuple(steps)
