"""Static hover feasibility of an arbitrary multirotor: exact test, minimum-effort hover command, attitude.

Decided in docs/conventions.md ("Static hover test"). With force rows Bf (3, n) and moment rows Bm (3, n)
per unit normalised thrust u in [lo, 1]^n:

- free (default): the body hovers at some attitude iff max |Bf u| over the zero-moment polytope
  {lo <= u <= 1, Bm u = 0} is at least m g. That maximum sits at a vertex and is found exactly
  (`hover_vertices`). The hover command is the minimum-effort one, min u.u subject to Bm u = 0
  and |Bf u| = m g, solved by CasADi's SQP method (qrqp) from deterministic starts, each answer
  checked against the tolerances; the attitude turns the body-frame force direction to world
  up (-z, NED) with yaw 0.
- level: the force must point straight up in the body frame, Bf u = (0, 0, -m g), Bm u = 0: a
  linear feasibility problem (exact by the vertices of {Bm u = 0, (Bf u)_xy = 0}), then a convex QP.
- reference: the test that filtered the paper's initial population, made deterministic: the
  simpler mass model m = 0.25 + 0.05 n + 0.01 sum l, moments about the geometry origin,
  eta = w^2 with w in [0.02, 1] (u >= 0.0004), and only the force magnitude |Bf u| = m g checked
  (scaling Bf by 1/m and Bm by I^-1 as the paper did changes neither condition).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from functools import cache
from typing import Any

import casadi as ca
import numpy as np

from hexsitl.enums import ParseEnum
from hexsitl.errors import ConfigError, HoverError
from hexsitl.models.airframe import GRAVITY, Airframe
from hexsitl.models.genome import MAX_ARMS, MIN_ARMS, random_genome
from hexsitl.models.hover_vertices import level_vertices, moment_margins, zero_moment_vertices

#: tolerances a returned hover command meets (docs/conventions.md, "Static hover test")
MOMENT_TOL = 1e-6  # N m
FORCE_TOL = 1e-6  # relative error of |Bf u| against m g
#: the reference test's idle: w >= 0.02, eta = w^2
REFERENCE_IDLE = 0.02**2


class HoverMode(ParseEnum, what="hover mode"):
    """Which hover the test asks for: any attitude, level, or the paper's reference test."""

    FREE = "free"
    LEVEL = "level"
    REFERENCE = "reference"
    default = "free"


@dataclass(frozen=True)
class HoverResult:
    """The answer of the static hover test for one body.

    Attributes:
        mode: the HoverMode tested.
        feasible: True when a hover command exists.
        u: (n,) minimum-effort hover command in [lo, 1] (zeros when infeasible).
        thrust_to_weight: max_force / (m g): torque-balanced maximum thrust-to-weight ratio
            (level mode: of straight-up thrust).
        max_force: largest force magnitude (N) a zero-moment command gives (level: straight up).
        mass: mass (kg) of the model used (the reference mode's simpler model there).
        attitude: (4,) quaternion (w, x, y, z), body to world, at which the body hovers with yaw 0;
            when infeasible, the attitude that points the strongest zero-moment force up.
        euler: (3,) roll, pitch, yaw (rad) of `attitude` (ZYX, yaw 0).
        force_direction: (3,) unit hover force direction in the body frame (FRD).
        margin: {"roll", "pitch", "yaw"} N m: for each body axis the smallest over both signs of
            the largest pure moment about that axis reachable with the force held at its hover
            value (see `hover_vertices.moment_margins`); zeros when infeasible.
        input_cost: u.u (the paper's eta.eta).
    """

    mode: HoverMode
    feasible: bool
    u: np.ndarray = field(repr=False)
    thrust_to_weight: float
    max_force: float
    mass: float
    attitude: np.ndarray = field(repr=False)
    euler: np.ndarray = field(repr=False)
    force_direction: np.ndarray = field(repr=False)
    margin: dict = field(repr=False)
    input_cost: float

    def __post_init__(self):
        for name in ("u", "attitude", "euler", "force_direction"):
            value = np.array(getattr(self, name), dtype=float)
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    def require(self, what: str = "body") -> HoverResult:
        """Return self, or raise HoverError when the body cannot hover."""
        if not self.feasible:
            raise HoverError(f"{what} cannot hover ({self.mode.value} mode): torque-balanced "
                             f"thrust-to-weight {self.thrust_to_weight:.3f} < 1")
        return self

    def to_dict(self) -> dict:
        """JSON-friendly view (lists and floats; angles also in degrees)."""
        return {
            "mode": self.mode.value,
            "feasible": bool(self.feasible),
            "u": [float(v) for v in self.u],
            "thrust_to_weight": float(self.thrust_to_weight),
            "max_force": float(self.max_force),
            "mass": float(self.mass),
            "input_cost": float(self.input_cost),
            "force_direction": [float(v) for v in self.force_direction],
            "attitude": {
                "quaternion": [float(v) for v in self.attitude],
                "euler_rad": [float(v) for v in self.euler],
                "euler_deg": [math.degrees(float(v)) for v in self.euler],
            },
            "margin": {k: float(v) for k, v in self.margin.items()},
        }


def attitude_from_force(direction) -> tuple[np.ndarray, np.ndarray]:
    """The yaw-0 attitude that turns a body-frame force direction to world up (-z, NED).

    With R = Ry(theta) Rx(phi) (ZYX Euler, psi = 0), R^T (0, 0, -1) = (sin th, -sin ph cos th,
    -cos ph cos th), so theta = asin(d_x), phi = atan2(-d_y, -d_z).
    Args:
        direction: (3,) body-frame vector (any length > 0).
    Returns:
        (quaternion (4,) w, x, y, z body to world; euler (3,) roll, pitch, yaw rad).
    """
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    theta = math.asin(min(1.0, max(-1.0, d[0])))
    phi = math.atan2(-d[1], -d[2])
    cf, sf, ct, st = math.cos(phi / 2), math.sin(phi / 2), math.cos(theta / 2), math.sin(theta / 2)
    quat = np.array([cf * ct, sf * ct, cf * st, -sf * st]) + 0.0  # + 0.0: no -0.0 in reports
    return quat, np.array([phi, theta, 0.0]) + 0.0


# ---- the NLP, built once per rotor count ---------------------------------------------------
@cache
def _solver(n: int) -> ca.Function:
    """SQP solver (CasADi sqpmethod + qrqp) for n rotors, built once; the body is a parameter.

    p = (vec Bf/F (3n, column-major), vec Bm/F (3n), w0, w1); minimise w0 u.u + w1 |Bf u/F|^2
    over lo <= u <= 1 with g = (Bm u/F (3, m), |Bf u/F|^2 (1), Bf u/F (3)); the bounds on g
    passed per call select the problem. The Hessian is eigen-clipped so that every QP is convex.
    """
    u = ca.SX.sym("u", n)
    p = ca.SX.sym("p", 6 * n + 2)
    bf = ca.reshape(p[: 3 * n], 3, n)
    bm = ca.reshape(p[3 * n: 6 * n], 3, n)
    f = bf @ u
    obj = p[6 * n] * ca.dot(u, u) + p[6 * n + 1] * ca.dot(f, f)
    g = ca.vertcat(bm @ u, ca.dot(f, f), f)
    quiet = {"print_time": False, "print_header": False, "print_iteration": False,
             "print_status": False}
    opts: dict[str, Any] = {**quiet, "qpsol": "qrqp", "convexify_strategy": "eigen-clip", "max_iter": 50,
            "tol_pr": 1e-12, "tol_du": 1e-10, "error_on_fail": False,
            "qpsol_options": {"print_iter": False, "print_header": False, "error_on_fail": False}}
    return ca.nlpsol(f"hexsitl_hover_{n}", "sqpmethod", {"x": u, "p": p, "f": obj, "g": g}, opts)


def _solve(Bf, Bm, F, start, lo, weights, g_force, g_vec) -> np.ndarray:
    """One deterministic SQP solve; returns u (n,) clipped to [lo, 1] (not yet verified)."""
    n = Bf.shape[1]
    p = np.concatenate([(Bf / F).ravel(order="F"), (Bm / F).ravel(order="F"), weights])
    lbg = np.concatenate([[0.0, 0.0, 0.0], [g_force[0]], g_vec[0]])
    ubg = np.concatenate([[0.0, 0.0, 0.0], [g_force[1]], g_vec[1]])
    if np.count_nonzero(lbg == ubg) > n:  # more equalities than rotors (level mode below 6 rotors):
        # one ulp of room on the force rows, so CasADi does not warn the NLP is overconstrained
        eq = lbg[4:] == ubg[4:]
        ubg[4:] = np.where(eq, np.nextafter(ubg[4:], np.inf), ubg[4:])
    sol = _solver(n)(x0=start, p=p, lbx=np.broadcast_to(lo, (n,)), ubx=np.ones(n), lbg=lbg, ubg=ubg)
    return np.clip(np.asarray(sol["x"]).ravel(), lo, 1.0)


_FREE_VEC = (np.full(3, -np.inf), np.full(3, np.inf))
_FREE_MAG = (-np.inf, np.inf)
_UP = np.array([0.0, 0.0, -1.0])


def _distinct(starts) -> list:
    """The starts without near-duplicates (order kept)."""
    out: list[np.ndarray] = []
    for s in starts:
        if all(np.max(np.abs(s - t)) > 1e-9 for t in out):
            out.append(s)
    return out


def _valid(u, Bf, Bm, F, target=None) -> bool:
    """u meets the tolerances: zero moment, force magnitude m g (and direction when given)."""
    f = Bf @ u
    if not np.all(np.abs(Bm @ u) < MOMENT_TOL):
        return False
    if target is not None:
        return bool(np.linalg.norm(f - target) < FORCE_TOL * F)
    return bool(abs(np.linalg.norm(f) - F) < FORCE_TOL * F)


def _best(candidates, Bf, Bm, F, target=None) -> np.ndarray:
    """The valid candidate of least effort; the first one is exact by construction (a scaled
    vertex), so it is kept even if round-off alone were to push it past a tolerance."""
    ok = [u for u in candidates if _valid(u, Bf, Bm, F, target)] or [candidates[0]]
    return min(ok, key=lambda u: float(u @ u))


def _segment_point(u0, f0, V, FV, F):
    """Least-effort point on the segments u0 -> V_k where |force| = F (FV rows have |.| >= F)."""
    d = FV - f0
    a = np.einsum("ij,ij->i", d, d)
    b = d @ f0
    c = f0 @ f0 - F * F
    t = np.where(a > 0, (-b + np.sqrt(np.maximum(b * b - a * c, 0.0))) / np.where(a > 0, a, 1.0), 1.0)
    pts = u0 + t[:, None] * (V - u0)
    return pts[np.argmin(np.einsum("ij,ij->i", pts, pts))]


# ---- the problem data of each mode ---------------------------------------------------------
def _model(airframe: Airframe, mode: HoverMode):
    """(mass kg, Bf (3, n) N, Bm (3, n) N m, lo) of the mode's mass model."""
    if mode is HoverMode.REFERENCE:
        mass, alloc = airframe.reference_hover_model()
        return mass, alloc[:3], alloc[3:], REFERENCE_IDLE
    return airframe.mass, airframe.allocation[:3], airframe.allocation[3:], 0.0


def _vertices(airframe: Airframe, mode: HoverMode):
    """(mass, Bf, Bm, lo, V (K, n), FV (K, 3), strength (K,)) with strength |force| or up-force."""
    mass, Bf, Bm, lo = _model(airframe, mode)
    scale = airframe.propeller.max_thrust
    enum = level_vertices if mode is HoverMode.LEVEL else zero_moment_vertices
    V = enum(Bf, Bm, lo, 1.0, scale)
    FV = V @ Bf.T
    strength = -FV[:, 2] if mode is HoverMode.LEVEL else np.linalg.norm(FV, axis=1)
    return mass, Bf, Bm, lo, V, FV, strength


def hover_feasible(airframe: Airframe, mode="free") -> bool:
    """Only the exact feasibility answer of `hover` (no command, attitude or margins): fast."""
    mode = HoverMode.parse(mode)
    mass, Bf, Bm, lo, V, FV, strength = _vertices(airframe, mode)
    F = mass * GRAVITY
    if V.shape[0] == 0 or strength.max() < F:
        return False
    return mode is not HoverMode.REFERENCE or _reference_floor(Bf, Bm, lo, V, FV, F) is not None


def _reference_floor(Bf, Bm, lo, V, FV, F):
    """A zero-moment command with |force| <= F, or None (then magnitude F is unreachable)."""
    k = int(np.argmin(np.linalg.norm(FV, axis=1)))
    if np.linalg.norm(FV[k]) <= F:
        return V[k]
    u = _solve(Bf, Bm, F, V[k], lo, (0.0, 1.0), _FREE_MAG, _FREE_VEC)  # convex: min |Bf u|
    return u if np.all(np.abs(Bm @ u) < MOMENT_TOL) and np.linalg.norm(Bf @ u) <= F else None


def hover(airframe: Airframe, mode="free") -> HoverResult:
    """Static hover test of one body (deterministic; see the module docstring).

    Args:
        airframe: the body.
        mode: "free" (default), "level" or "reference" (a HoverMode or its value).
    Returns:
        HoverResult; an infeasible body gives feasible=False, u zeros (never an exception).
    """
    mode = HoverMode.parse(mode)
    if not isinstance(airframe, Airframe):
        raise ConfigError(f"hover needs an Airframe, got {type(airframe).__name__}")
    mass, Bf, Bm, lo, V, FV, strength = _vertices(airframe, mode)
    n = airframe.n_rotors
    F = mass * GRAVITY
    max_force = float(strength.max()) if V.shape[0] else 0.0
    u0 = None
    if max_force >= F:
        u0 = np.zeros(n) if mode is not HoverMode.REFERENCE else _reference_floor(Bf, Bm, lo, V, FV, F)
    if u0 is None:
        k = int(np.argmax(strength)) if V.shape[0] else 0
        up = mode is HoverMode.LEVEL or max_force <= 0
        direction = np.array([0.0, 0.0, -1.0]) if up else FV[k] / np.linalg.norm(FV[k])
        quat, euler = attitude_from_force(direction)
        zero = {"roll": 0.0, "pitch": 0.0, "yaw": 0.0}
        return HoverResult(mode, False, np.zeros(n), max_force / F, max_force, mass, quat, euler,
                           direction, zero, 0.0)

    strong = strength >= F
    uniform = np.ones(n)
    if mode is HoverMode.LEVEL:  # a convex QP: one extra start is plenty
        target, magnitude, vector = np.array([0.0, 0.0, -F]), _FREE_MAG, (_UP, _UP)
        fz = -(Bf @ uniform)[2]
        extra = [uniform * F / fz] if fz > 0 else []
    else:
        target, magnitude, vector = None, (1.0, 1.0), _FREE_VEC
        k = int(np.argmax(strength))
        fu = np.linalg.norm(Bf @ uniform)
        extra = [_segment_point(u0, Bf @ u0, V[k: k + 1], FV[k: k + 1], F)]
        extra += [np.clip(uniform * F / fu, lo, 1.0)] if fu > 0 else []
    fallback = _segment_point(u0, Bf @ u0, V[strong], FV[strong], F)  # exact, not yet least effort
    starts = _distinct([fallback] + extra)
    cands = [fallback] + [_solve(Bf, Bm, F, s, lo, (1.0, 0.0), magnitude, vector) for s in starts]
    u = _best(cands, Bf, Bm, F, target)
    force = Bf @ u
    quat, euler = attitude_from_force(force)
    margin = moment_margins(Bf, Bm, force, lo, 1.0, airframe.propeller.max_thrust)
    return HoverResult(mode, True, u, max_force / F, max_force, mass, quat, euler,
                       force / np.linalg.norm(force), margin, float(u @ u))


def hover_pass_rate(n: int, seed: int = 0, mode="free", n_arms: int = 6) -> dict:
    """Fraction of n uniformly random genomes (`random_genome`, 5-inch) that pass the hover test.

    Returns:
        {"n", "passed", "pass_fraction", "seconds" (total wall time), "mode", "seed", "n_arms"}.
    """
    mode = HoverMode.parse(mode)
    if n < 1:
        raise ConfigError(f"the number of random genomes must be positive, got {n}")
    if not MIN_ARMS <= n_arms <= MAX_ARMS:
        raise ConfigError(f"random genomes have {MIN_ARMS}..{MAX_ARMS} arms, got {n_arms}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"the seed must be a non-negative whole number, got {seed!r}")
    rng = np.random.default_rng(seed)
    start = time.perf_counter()
    passed = sum(hover_feasible(Airframe.from_genome(random_genome(rng, n_arms)), mode) for _ in range(n))
    seconds = time.perf_counter() - start
    return {"n": int(n), "passed": int(passed), "pass_fraction": passed / n, "seconds": seconds,
            "mode": mode.value, "seed": int(seed), "n_arms": int(n_arms)}


__all__ = ["HoverMode", "HoverResult", "hover", "hover_feasible", "hover_pass_rate",
           "attitude_from_force", "MOMENT_TOL", "FORCE_TOL", "REFERENCE_IDLE"]
