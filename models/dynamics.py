"""The one symbolic (CasADi) flight-dynamics model of an arbitrary-geometry multirotor.

Everything numeric in hexsitl is generated from the functions built here: the compiled batched
simulator, the linearisation for LQR, and the FMU. The airframe enters as a parameter vector p
(see `ParamLayout`), so one compiled function serves every body with the same rotor count.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from functools import cache

import casadi as ca
import numpy as np

from hexsitl.enums import ParseEnum
from hexsitl.errors import ConfigError
from hexsitl.models.airframe import GRAVITY, Airframe

#: realistic physics constants (docs/conventions.md, "Paper and realistic physics")
MOTOR_TAU = 0.04  # s, first-order motor time constant
DRAG_X = 4.85e-5  # 1/(rad/s) * 1/s: body-x specific drag per unit of sum(omega) and speed
DRAG_Y = 7.28e-5


class Physics(ParseEnum, what="physics"):
    """Physics setting. `paper` reproduces the paper's public code; `realistic` is hexsitl's."""

    PAPER = "paper"
    REALISTIC = "realistic"
    default = "realistic"


class Integrator(str, Enum):
    EULER = "euler"
    RK4 = "rk4"


@dataclass(frozen=True)
class PhysicsConfig:
    """How bodies are simulated.

    Attributes:
        physics: paper (12-state Euler angles, thrust linear in U, explicit Euler) or realistic
            (quaternion, first-order motors, rotor drag, RK4).
        dt: control step (s); one `step` call advances this much.
        substeps: integrator steps per control step.
        inertia_clamp: apply the public code's 0.01 kg m^2 diagonal floor; None means the
            physics default (on for paper, off for realistic).
        (The inertia model follows the physics and has no switch: paper uses the public code's
        mass model, realistic the full tensor; see `inertia_model` and docs/physics.md.)
        motor_tau: motor time constant (s), realistic only.
        drag: (k_x, k_y) body rotor-drag coefficients, realistic only.
    """

    physics: Physics = Physics.REALISTIC
    dt: float = 0.01
    substeps: int = 1
    inertia_clamp: bool | None = None
    motor_tau: float = MOTOR_TAU
    drag: tuple[float, float] = (DRAG_X, DRAG_Y)

    def __post_init__(self):
        object.__setattr__(self, "physics", Physics.parse(self.physics))
        object.__setattr__(self, "drag", tuple(float(v) for v in self.drag))
        if not (self.dt > 0 and math.isfinite(self.dt)):
            raise ConfigError(f"dt must be a positive number of seconds, got {self.dt}")
        if int(self.substeps) != self.substeps or self.substeps < 1:
            raise ConfigError(f"substeps must be a positive integer, got {self.substeps}")
        if not self.motor_tau > 0:
            raise ConfigError(f"motor_tau must be positive, got {self.motor_tau}")

    @property
    def clamp(self) -> bool:
        """Whether the inertia clamp applies."""
        if self.inertia_clamp is None:
            return self.physics is Physics.PAPER
        return bool(self.inertia_clamp)

    @property
    def inertia_model(self) -> str:
        """The body's inertia model: "paper" (the public code's, each rod's products of inertia
        dropped) for paper physics, "full" (the whole tensor) for realistic."""
        return "paper" if self.physics is Physics.PAPER else "full"

    @property
    def integrator(self) -> Integrator:
        return Integrator.EULER if self.physics is Physics.PAPER else Integrator.RK4

    def to_dict(self) -> dict:
        return {"physics": self.physics.value, "dt": self.dt, "substeps": int(self.substeps),
                "inertia_clamp": self.inertia_clamp, "motor_tau": self.motor_tau,
                "drag": list(self.drag)}


# ---- state and parameter layouts ------------------------------------------------------------
PAPER_STATE = ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r")
REALISTIC_BASE = ("x", "y", "z", "vx", "vy", "vz", "qw", "qx", "qy", "qz", "p", "q", "r")


def state_names(physics, n_rotors: int) -> tuple[str, ...]:
    """Names of the state entries, in order.

    paper: (x, y, z, vx, vy, vz, phi, theta, psi, p, q, r): NED position (m), world velocity
    (m/s), ZYX Euler angles (rad), body rates (rad/s).
    realistic: (x, y, z, vx, vy, vz, qw, qx, qy, qz, p, q, r, omega1..omegan): quaternion body to
    world (w first), rotor speeds (rad/s).
    """
    if Physics.parse(physics) is Physics.PAPER:
        return PAPER_STATE
    return REALISTIC_BASE + tuple(f"omega{i + 1}" for i in range(n_rotors))


def state_size(physics, n_rotors: int) -> int:
    return len(state_names(physics, n_rotors))


@dataclass(frozen=True)
class ParamLayout:
    """Slices of the parameter vector p (length 6 n + 24) for n rotors.

    alloc: (6, n) allocation, column-major; mass (kg); g (m/s^2); inertia (3, 3) and its inverse,
    row-major (kg m^2); omega_max (rad/s); tau (s); k_x, k_y drag.
    """

    n_rotors: int
    names: tuple = field(default=("alloc", "mass", "g", "inertia", "inertia_inv", "omega_max", "tau", "kx", "ky"))

    def sizes(self) -> dict:
        n = self.n_rotors
        return {"alloc": 6 * n, "mass": 1, "g": 1, "inertia": 9, "inertia_inv": 9,
                "omega_max": 1, "tau": 1, "kx": 1, "ky": 1}

    def slices(self) -> dict:
        out, start = {}, 0
        for key, size in self.sizes().items():
            out[key] = slice(start, start + size)
            start += size
        return out

    @property
    def size(self) -> int:
        return sum(self.sizes().values())


def body_inertia(airframe: Airframe, config: PhysicsConfig = PhysicsConfig()) -> np.ndarray:
    """The inertia (3, 3, kg m^2 about the CG) that `config` simulates `airframe` with: its
    physics' inertia model, clamped if the clamp applies."""
    return airframe.inertia_for(config.clamp, config.inertia_model)


def param_vector(airframe: Airframe, config: PhysicsConfig = PhysicsConfig()) -> np.ndarray:
    """The parameter vector p (6 n + 24,) of one body under `config`."""
    layout = ParamLayout(airframe.n_rotors)
    sl = layout.slices()
    inertia = body_inertia(airframe, config)
    p = np.empty(layout.size)
    p[sl["alloc"]] = airframe.allocation.flatten(order="F")
    p[sl["mass"]] = airframe.mass
    p[sl["g"]] = GRAVITY
    p[sl["inertia"]] = inertia.flatten()
    p[sl["inertia_inv"]] = np.linalg.inv(inertia).flatten()
    p[sl["omega_max"]] = airframe.propeller.omega_max
    p[sl["tau"]] = config.motor_tau
    p[sl["kx"]], p[sl["ky"]] = config.drag
    return p


def unpack(p, n_rotors: int) -> dict:
    """Symbolic (or numeric) views of p: alloc (6, n), mass, g, inertia, inertia_inv (3, 3), ..."""
    sl = ParamLayout(n_rotors).slices()
    out = {k: p[s] for k, s in sl.items()}
    out["alloc"] = ca.reshape(out["alloc"], 6, n_rotors)
    out["inertia"] = ca.reshape(out["inertia"], 3, 3).T
    out["inertia_inv"] = ca.reshape(out["inertia_inv"], 3, 3).T
    return out


# ---- kinematics helpers (symbolic) ----------------------------------------------------------
def euler_to_rotation(phi, theta, psi):
    """R = Rz(psi) Ry(theta) Rx(phi), body to world."""
    cf, sf, ct, st, cp, sp = ca.cos(phi), ca.sin(phi), ca.cos(theta), ca.sin(theta), ca.cos(psi), ca.sin(psi)
    return ca.vertcat(
        ca.horzcat(ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp),
        ca.horzcat(ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp),
        ca.horzcat(-st, sf * ct, cf * ct),
    )


def quat_to_rotation(q):
    """Rotation matrix body to world of the unit quaternion q = (w, x, y, z)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        ca.horzcat(2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def _clip01(u):
    return ca.fmin(ca.fmax(u, 0), 1)


# ---- continuous dynamics --------------------------------------------------------------------
def paper_rhs(x, u, p, n_rotors: int):
    """xdot of paper physics: thrust linear in U, no motor lag, no drag, ZYX Euler kinematics."""
    P = unpack(p, n_rotors)
    U = _clip01(u)
    wrench = ca.mtimes(P["alloc"], U)
    phi, theta, psi = x[6], x[7], x[8]
    rates = x[9:12]
    R = euler_to_rotation(phi, theta, psi)
    acc = ca.mtimes(R, wrench[0:3]) / P["mass"] + ca.vertcat(0, 0, P["g"])
    pr, qr, rr = rates[0], rates[1], rates[2]
    sf, cf, tt, ct = ca.sin(phi), ca.cos(phi), ca.tan(theta), ca.cos(theta)
    euler_dot = ca.vertcat(pr + sf * tt * qr + cf * tt * rr, cf * qr - sf * rr, (sf * qr + cf * rr) / ct)
    I, Iinv = P["inertia"], P["inertia_inv"]
    rates_dot = ca.mtimes(Iinv, wrench[3:6] - ca.cross(rates, ca.mtimes(I, rates)))
    return ca.vertcat(x[3:6], acc, euler_dot, rates_dot)


def realistic_rhs(x, u, p, n_rotors: int):
    """xdot of realistic physics: quaternion, first-order motors, thrust ~ omega^2, rotor drag."""
    P = unpack(p, n_rotors)
    U = _clip01(u)
    vel, q, rates, omega = x[3:6], x[6:10], x[10:13], x[13:13 + n_rotors]
    wmax = P["omega_max"]
    omega_c = wmax * ca.sqrt(U)
    omega_dot = (omega_c - omega) / P["tau"]
    thrust = (omega / wmax) ** 2  # normalised thrust per rotor, same meaning as U
    wrench = ca.mtimes(P["alloc"], thrust)
    R = quat_to_rotation(q)
    v_body = ca.mtimes(R.T, vel)
    spin_sum = ca.sum1(omega)
    drag_body = ca.vertcat(-P["kx"] * v_body[0] * spin_sum, -P["ky"] * v_body[1] * spin_sum, 0)
    acc = ca.mtimes(R, wrench[0:3] / P["mass"] + drag_body) + ca.vertcat(0, 0, P["g"])
    pr, qr, rr = rates[0], rates[1], rates[2]
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    q_dot = 0.5 * ca.vertcat(
        -qx * pr - qy * qr - qz * rr,
        qw * pr + qy * rr - qz * qr,
        qw * qr - qx * rr + qz * pr,
        qw * rr + qx * qr - qy * pr,
    )
    I, Iinv = P["inertia"], P["inertia_inv"]
    rates_dot = ca.mtimes(Iinv, wrench[3:6] - ca.cross(rates, ca.mtimes(I, rates)))
    return ca.vertcat(vel, acc, q_dot, rates_dot, omega_dot)


def _symbols(physics: Physics, n_rotors: int):
    nx = state_size(physics, n_rotors)
    return ca.SX.sym("x", nx), ca.SX.sym("u", n_rotors), ca.SX.sym("p", ParamLayout(n_rotors).size)


@cache
def continuous_dynamics(physics, n_rotors: int) -> ca.Function:
    """f(x, u, p) -> xdot as a CasADi Function (SX), for `n_rotors` rotors."""
    physics = Physics.parse(physics)
    x, u, p = _symbols(physics, n_rotors)
    rhs = paper_rhs if physics is Physics.PAPER else realistic_rhs
    return ca.Function(f"hexsitl_{physics.value}_f{n_rotors}", [x, u, p], [rhs(x, u, p, n_rotors)],
                       ["x", "u", "p"], ["xdot"])


def integrate(f: ca.Function, x, u, p, h, substeps: int, integrator: Integrator):
    """The state after `substeps` integrator steps of length h of xdot = f(x, u, p), u held (symbolic).

    EULER: explicit Euler. RK4: classic Runge-Kutta, the quaternion x[6:10] renormalised after each
    substep. The simulator's step (`discrete_step`) and the time-optimal planner's free-length
    interval (hexsitl.optimal.step) are both this, so they integrate alike.
    """
    xk = x
    for _ in range(int(substeps)):
        if integrator is Integrator.EULER:
            xk = xk + h * f(xk, u, p)
        else:
            k1 = f(xk, u, p)
            k2 = f(xk + h / 2 * k1, u, p)
            k3 = f(xk + h / 2 * k2, u, p)
            k4 = f(xk + h * k3, u, p)
            xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            q = xk[6:10]
            xk = ca.vertcat(xk[0:6], q / ca.sqrt(ca.sumsqr(q)), xk[10:])
    return xk


@cache
def discrete_step(config: PhysicsConfig, n_rotors: int) -> ca.Function:
    """F(x, u, p) -> x_next advancing one control step dt (substeps inside), for n rotors.

    paper: explicit Euler. realistic: RK4, quaternion renormalised after each substep.
    The command u is held constant over the step and clipped to [0, 1].
    """
    physics = config.physics
    x, u, p = _symbols(physics, n_rotors)
    xk = integrate(continuous_dynamics(physics, n_rotors), x, u, p, config.dt / config.substeps,
                   int(config.substeps), config.integrator)
    name = f"hexsitl_{physics.value}_step{n_rotors}"
    return ca.Function(name, [x, u, p], [xk], ["x", "u", "p"], ["x_next"])


def initial_state(physics, n_rotors: int) -> np.ndarray:
    """At rest at the origin, level, rotors stopped: (nx,)."""
    physics = Physics.parse(physics)
    x0 = np.zeros(state_size(physics, n_rotors))
    if physics is Physics.REALISTIC:
        x0[6] = 1.0
    return x0
