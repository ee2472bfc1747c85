"""The free-time NLP: built once per (track, physics, rotor count, plan, grid) and cached; the body is a parameter.

Direct multiple shooting: segment k (ending at gate plan.gates[k]) has N intervals of one free
length h_k each, integrated by `step.interval_step` (the physics' own integrator). Variables
(all scaled, see `scaling`): states X (nx, M + 1), command variables V (n, M) in [0, 1], and
H (S,) the interval length per segment. Parameters: the body's parameter vector (as the
simulator takes it), the objective weights (time, effort) and the effort's reference command.

Constraints: the dynamics; at each segment's last node the gate plane (n . (p - g) = 0), a
forward crossing (n . v >= 0) and the opening (|p - g| < size/2 - margin on every axis, as
variable bounds); the periodic steady lap (its last state equals its first). The start state,
the track's bounds, the tilt and rate bounds and the command range are variable bounds (lbx/ubx).
The same NLP serves both stages: fixed slow times (lbx = ubx on H) with minimum effort, then
free times with minimum time.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from hexsitl.models.dynamics import ParamLayout, Physics, PhysicsConfig, state_size
from hexsitl.optimal.config import OptimalConfig
from hexsitl.optimal.plan import Plan, fitness_env
from hexsitl.optimal.scaling import INTERVAL, state_bounds, state_scale
from hexsitl.optimal.step import interval_step

#: the largest free-time NLP (decision variables) whose expression graph is expanded to one SX graph
#: (CasADi's `expand`: the fastest evaluation). Larger ones keep the interval step's SX function
#: mapped over the intervals (an MX graph): expanding realistic slalom's 20 000-24 000 variables held
#: several GB within a minute of the build (docs/optimal.md has the measurements), and with two such
#: NLPs in one process the kernel killed it at 23.9 GB. Every paper-physics track (at most 13 918, slalom) and
#: realistic circle, figure8 and shuttlerun (at most 3 235) stay expanded, so their solves are as before.
EXPAND_MAX_VARS = 16_000


#: MUMPS's working space beyond its own estimate, per cent (IPOPT's default, 1000, allocates eleven
#: times the estimate for every factorisation): 100 gives bit-identical solves with 40-100x fewer page
#: faults and 7-18 % less CPU on slalom's NLP, no change on the smaller tracks
#: (benchmarks/bench_ipopt_memory.py, docs/optimal.md); IPOPT enlarges it itself where it is short
MUMPS_MEM_PERCENT = 100


def ipopt_options(config: OptimalConfig, expand: bool = True) -> dict:
    """IPOPT settings: quiet, bounded in iterations and CPU time, deterministic (one thread, MUMPS)."""
    return {"expand": bool(expand), "print_time": False, "error_on_fail": False,
            "ipopt": {"print_level": 0, "sb": "yes", "max_iter": int(config.max_iter),
                      "max_cpu_time": float(config.max_cpu_s), "tol": float(config.tol),
                      "mu_strategy": "adaptive", "bound_relax_factor": 0.0,
                      "linear_solver": "mumps", "mumps_mem_percent": MUMPS_MEM_PERCENT}}


@dataclass(frozen=True, eq=False)
class NodeMap:
    """Where things sit in the decision vector w = (vec X (nx, M + 1), vec V (n, M), H (S,)).

    nx, n, M (intervals), S (segments); segment_of (M,) segment of each interval; ends (S,) node
    index of each segment's last node; steady_start: node index where the periodic lap starts.
    """

    nx: int
    n: int
    M: int
    S: int
    segment_of: np.ndarray
    ends: np.ndarray
    steady_start: int | None

    @property
    def size(self) -> int:
        return self.nx * (self.M + 1) + self.n * self.M + self.S

    def split(self, w):
        """(X (nx, M + 1), V (n, M), H (S,)) of a decision vector (numpy or CasADi)."""
        a = self.nx * (self.M + 1)
        b = a + self.n * self.M
        if isinstance(w, np.ndarray):
            return (w[:a].reshape(self.M + 1, self.nx).T, w[a:b].reshape(self.M, self.n).T, w[b:])
        return ca.reshape(w[:a], self.nx, self.M + 1), ca.reshape(w[a:b], self.n, self.M), w[b:]

    def join(self, X, V, H) -> np.ndarray:
        return np.concatenate([np.asarray(X).T.ravel(), np.asarray(V).T.ravel(), np.asarray(H).ravel()])


def node_map(plan: Plan, nx: int, n: int, intervals: tuple[int, ...]) -> NodeMap:
    """The NodeMap of `plan` with `intervals[k]` intervals in segment k."""
    counts = np.asarray(intervals, dtype=np.int64)
    ends = np.cumsum(counts)
    seg = np.repeat(np.arange(plan.n_segments), counts)
    steady = None if plan.steady_from is None else int(ends[plan.steady_from - 1])
    return NodeMap(nx, n, int(counts.sum()), plan.n_segments, seg, ends, steady)


class FreeTimeProblem:
    """The cached free-time NLP of one (track, physics, rotor count, plan, intervals, config).

    Attributes: solver (CasADi nlpsol, IPOPT), nodes (NodeMap), xs (nx,) state scale,
    lbx/ubx parts that depend only on the track (`bounds(x0, h_lo, h_hi)` finishes them),
    lbg/ubg, build_seconds.
    """

    def __init__(self, track, physics: PhysicsConfig, n_rotors: int, omega_max: float, plan: Plan,
                 intervals: tuple[int, ...], config: OptimalConfig):
        start = time.perf_counter()
        self.track, self.physics, self.n, self.plan, self.config = track, physics, n_rotors, plan, config
        nx = state_size(physics.physics, n_rotors)
        self.nodes = nm = node_map(plan, nx, n_rotors, intervals)
        self.xs = state_scale(physics.physics, n_rotors, omega_max)
        npar = ParamLayout(n_rotors).size
        w = ca.MX.sym("w", nm.size)
        par = ca.MX.sym("par", npar + 2 + n_rotors + plan.n_segments)
        p_body = par[:npar]
        w_time, w_effort = par[npar], par[npar + 1]
        v_ref = par[npar + 2: npar + 2 + n_rotors]
        t_weight = par[npar + 2 + n_rotors:]
        Xs, V, Hs = nm.split(w)
        X = ca.diag(ca.DM(self.xs)) @ Xs
        H = Hs * INTERVAL
        F = interval_step(physics.physics, n_rotors, config.substeps).map(nm.M)
        h_nodes = H[ca.DM(nm.segment_of.tolist())] if nm.M else H
        x_next = F(X[:, :nm.M], V, ca.repmat(p_body, 1, nm.M), h_nodes.T)
        g = [ca.vec(ca.diag(ca.DM(1.0 / self.xs)) @ (X[:, 1:] - x_next))]
        lbg, ubg = [np.zeros(nx * nm.M)], [np.zeros(nx * nm.M)]
        normals, gates = track.gate_normals, track.gate_positions
        for k, gate in enumerate(plan.gates):
            j = int(nm.ends[k])
            nrm = ca.DM(normals[gate])
            g += [ca.dot(nrm, X[0:3, j] - ca.DM(gates[gate])), ca.dot(nrm, X[3:6, j]) / 5.0]
            lbg += [np.zeros(1), np.zeros(1)]
            ubg += [np.zeros(1), np.full(1, np.inf)]
        if nm.steady_start is not None:
            g.append(Xs[:, nm.M] - Xs[:, nm.steady_start])
            lbg.append(np.zeros(nx))
            ubg.append(np.zeros(nx))
        counts = ca.DM(np.bincount(nm.segment_of, minlength=nm.S).astype(float))
        seg_time = counts * H
        time_cost = ca.dot(t_weight, seg_time)
        effort = ca.sumsqr(V - ca.repmat(v_ref, 1, nm.M)) / max(nm.M, 1)
        f = w_time * time_cost + w_effort * effort
        nlp = {"x": w, "p": par, "f": f, "g": ca.vertcat(*g)}
        self.expanded = nm.size <= EXPAND_MAX_VARS
        self.solver = ca.nlpsol("hexsitl_optimal_free", "ipopt", nlp, ipopt_options(config, self.expanded))
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        self._lo, self._hi = self._track_bounds(config.gate_margin)
        self.build_seconds = time.perf_counter() - start

    def _track_bounds(self, gate_margin: float):
        """(lo, hi) of the scaled decision vector without the start state and the interval lengths,
        each crossing `gate_margin` (m) inside its opening."""
        nm, cfg, track = self.nodes, self.config, self.track
        t_lo, t_hi = fitness_env(self.physics).bounds(track)
        s_lo, s_hi = state_bounds(self.physics.physics, self.n, t_lo, t_hi, cfg.max_tilt, cfg.max_rate)
        X_lo = np.tile(s_lo[:, None], (1, nm.M + 1))
        X_hi = np.tile(s_hi[:, None], (1, nm.M + 1))
        half = track.gate_sizes / 2 - gate_margin
        for k, gate in enumerate(self.plan.gates):
            j = int(nm.ends[k])
            c = track.gate_positions[gate]
            X_lo[0:3, j] = np.maximum(X_lo[0:3, j], c - half[gate])
            X_hi[0:3, j] = np.minimum(X_hi[0:3, j], c + half[gate])
        X_lo, X_hi = X_lo / self.xs[:, None], X_hi / self.xs[:, None]
        V_lo, V_hi = np.zeros((self.n, nm.M)), np.ones((self.n, nm.M))
        return nm.join(X_lo, V_lo, np.zeros(nm.S)), nm.join(X_hi, V_hi, np.zeros(nm.S))

    def bounds(self, x0, h_lo, h_hi, gate_margin: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(lbx, ubx) with the start state fixed to x0 (nx,) and segment k's interval in [h_lo[k], h_hi[k]] s;
        `gate_margin` (m, default the config's) keeps each crossing that far inside its opening."""
        nm = self.nodes
        if gate_margin is None or gate_margin == self.config.gate_margin:
            lo, hi = self._lo.copy(), self._hi.copy()
        else:
            lo, hi = self._track_bounds(gate_margin)
        lo[:nm.nx] = hi[:nm.nx] = np.asarray(x0, dtype=float) / self.xs
        lo[-nm.S:] = np.broadcast_to(h_lo, (nm.S,)) / INTERVAL
        hi[-nm.S:] = np.broadcast_to(h_hi, (nm.S,)) / INTERVAL
        return lo, hi

    def parameters(self, p_body, w_time: float, w_effort: float, v_ref, time_weights) -> np.ndarray:
        return np.concatenate([p_body, [w_time, w_effort], v_ref, time_weights])

    def scale_in(self, X, V, H) -> np.ndarray:
        """Decision vector of unscaled X (nx, M + 1), V (n, M), H (S,) s."""
        return self.nodes.join(np.asarray(X) / self.xs[:, None], V, np.asarray(H) / INTERVAL)

    def scale_out(self, w) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unscaled (X, V, H) of a decision vector."""
        Xs, V, Hs = self.nodes.split(np.asarray(w, dtype=float).ravel())
        return Xs * self.xs[:, None], V, Hs * INTERVAL


#: free-time NLPs kept per process (one per track, physics, rotor count, plan, intervals, config): an
#: evolution run or a benchmark over one kind of body uses one; a sweep over many drops the oldest
PROBLEM_CACHE = 8


@lru_cache(maxsize=PROBLEM_CACHE)
def free_time_problem(track, physics: PhysicsConfig, n_rotors: int, omega_max: float, plan: Plan,
                      intervals: tuple[int, ...], config: OptimalConfig) -> FreeTimeProblem:
    """The cached FreeTimeProblem (tracks and configs are frozen, so they key the cache)."""
    return FreeTimeProblem(track, physics, n_rotors, omega_max, plan, intervals, config)


def is_paper(physics: PhysicsConfig) -> bool:
    return physics.physics is Physics.PAPER
