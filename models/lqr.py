"""Linearisation at hover in minimal error coordinates, and the discrete LQR gain built on it.

The linear model comes from the one CasADi model (`hexsitl.models.dynamics`): the jacobians of
the continuous dynamics (A, B) and of the discrete control step (Ad, Bd) at the hover
equilibrium (x*, U*) with yaw 0, mapped into an error state z by fixed linear maps.

Error state z (nz,), expressed in the reference yaw frame (world rotated by -yaw_ref about z):
    paper (nz = 12): position error (3, m), velocity (3, m/s), Euler-angle error
        (phi - phi*, theta - theta*, psi - psi*) (3, rad), body rates (3, rad/s).
    realistic (nz = 12 + n): position error, velocity, attitude error delta = 2 vec(q*^-1 q)
        (3, rad, body frame, the rotation vector to first order), body rates,
        rotor speed error omega - omega* (n, rad/s).
Input v (n,), both physics: s = sqrt(U), the normalised commanded rotor speed. In realistic physics
it enters the model linearly (omega' = (omega_max s - omega) / tau, omega_c = omega_max s), so the
motor nonlinearity is inverted exactly. In both physics a motor's thrust sensitivity dU/ds = 2 s*
vanishes at idle, so the LQR does not lean on motors that sit at zero at hover and could only
push one way (with U itself as input it does, and the clip at 0 destabilises such bodies).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np
import scipy.linalg

from hexsitl.errors import HoverError
from hexsitl.models.airframe import Airframe
from hexsitl.models.dynamics import (
    Physics,
    PhysicsConfig,
    continuous_dynamics,
    discrete_step,
    param_vector,
    state_size,
)

#: the hover equilibrium must balance to this (m/s^2, rad/s^2) in the model, else HoverError
ACC_TOLERANCE = 1e-3
ANGULAR_TOLERANCE = 1e-2
#: paper physics' ZYX Euler angles are singular at pitch +-pi/2; refuse hover pitches beyond this
MAX_PAPER_PITCH = 1.4
#: U is linearised inside (0, 1) so that the clip and the square root have one-sided derivatives
_U_LIN_LOW, _U_LIN_HIGH = 1e-8, 1.0 - 1e-9


# ---- quaternion helpers (numpy, batched over leading axes; q = (w, x, y, z)) ------------------
def quat_mul(a, b):
    """Hamilton product a (x) b of quaternions (..., 4)."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=float), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=float), -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def quat_conj(q):
    """Conjugate (inverse of a unit quaternion), (..., 4)."""
    return np.asarray(q, dtype=float) * np.array([1.0, -1.0, -1.0, -1.0])


def yaw_quat(yaw):
    """Quaternions (..., 4) of rotations by `yaw` (rad) about the world z axis."""
    yaw = np.asarray(yaw, dtype=float)
    zero = np.zeros_like(yaw)
    return np.stack([np.cos(yaw / 2), zero, zero, np.sin(yaw / 2)], axis=-1)


def quat_yaw(q):
    """ZYX yaw (rad) of quaternions (..., 4)."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def quat_to_euler(q):
    """ZYX Euler angles (roll, pitch, yaw) (..., 3) rad of unit quaternions (..., 4)."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    return np.stack([roll, pitch, quat_yaw(q)], axis=-1)


def quat_to_matrix(q):
    """Rotation matrix (3, 3) body to world of one unit quaternion (4,)."""
    w, x, y, z = np.asarray(q, dtype=float)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _left_matrix(q):
    """L(q) (4, 4) with q (x) b = L(q) b."""
    w, x, y, z = q
    return np.array([[w, -x, -y, -z], [x, w, -z, y], [y, z, w, -x], [z, -y, x, w]])


def wrap_angle(a):
    """Wrap angles (rad) into (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=float), 2 * np.pi)


# ---- the linear model ------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class HoverLinearisation:
    """The error-state linear model of one body at its hover equilibrium (yaw 0).

    Attributes:
        physics: the physics it linearises.
        x_star: (nx,) equilibrium state (origin, at rest, hover attitude, omega* = omega_max sqrt(U*)).
        u_star: (n,) hover command U* in [0, 1].
        v_star: (n,) equilibrium input s* = sqrt(U*).
        q_hover: (4,) hover attitude, body to world. euler_hover: (3,) its ZYX angles (rad).
        to_error: (nz, nx) dz/dx at x*. from_error: (nx, nz) dx/dz at z = 0.
        A: (nz, nz), B: (nz, n) continuous error dynamics, dz/dt = A z + B (v - v*).
        Ad: (nz, nz), Bd: (nz, n) one control step dt of the discrete model.
        world_rotation: (3, nz) world-frame small rotation vector (rad) of an error state.
        dt: control step (s).
    """

    physics: Physics
    x_star: np.ndarray
    u_star: np.ndarray
    v_star: np.ndarray
    q_hover: np.ndarray
    euler_hover: np.ndarray
    to_error: np.ndarray
    from_error: np.ndarray
    A: np.ndarray
    B: np.ndarray
    Ad: np.ndarray
    Bd: np.ndarray
    world_rotation: np.ndarray
    dt: float

    @property
    def nz(self) -> int:
        return self.A.shape[0]


def _jacobian_function(f: ca.Function, name: str) -> ca.Function:
    """J(x, u, p) -> (df/dx, df/du) of a CasADi Function f(x, u, p)."""
    x, u, p = (ca.SX.sym(k, f.size1_in(i)) for i, k in enumerate(("x", "u", "p")))
    y = f(x, u, p)
    return ca.Function(name, [x, u, p], [ca.jacobian(y, x), ca.jacobian(y, u)])


@cache
def _rhs_jacobian(physics: Physics, n_rotors: int) -> ca.Function:
    """(A (nx, nx), B (nx, n)) of the continuous dynamics f(x, u, p)."""
    return _jacobian_function(continuous_dynamics(physics, n_rotors), f"hexsitl_{physics.value}_fjac{n_rotors}")


@cache
def _step_jacobian(config: PhysicsConfig, n_rotors: int) -> ca.Function:
    """(dF/dx (nx, nx), dF/du (nx, n)) of the discrete control step F(x, u, p)."""
    return _jacobian_function(discrete_step(config, n_rotors), f"hexsitl_stepjac{n_rotors}")


def _error_maps(physics: Physics, q_hover: np.ndarray, n: int):
    """(to_error (nz, nx), from_error (nx, nz), world_rotation (3, nz)) at the hover attitude."""
    R = quat_to_matrix(q_hover)
    if physics is Physics.PAPER:
        eye = np.eye(12)
        _, theta, psi = quat_to_euler(q_hover)
        # world rotation of an Euler perturbation: dphi Rz Ry e_x + dtheta Rz e_y + dpsi e_z
        cp, sp = np.cos(psi), np.sin(psi)
        W = np.zeros((3, 12))
        W[:, 6] = [np.cos(theta) * cp, np.cos(theta) * sp, -np.sin(theta)]
        W[:, 7] = [-sp, cp, 0.0]
        W[:, 8] = [0.0, 0.0, 1.0]
        return eye, eye, W
    nx, nz = 13 + n, 12 + n
    to_e, from_e = np.zeros((nz, nx)), np.zeros((nx, nz))
    keep_x = np.r_[0:6, 10:nx]
    keep_z = np.r_[0:6, 9:nz]
    to_e[keep_z, keep_x] = 1.0
    from_e[keep_x, keep_z] = 1.0
    # delta = 2 vec(q*^-1 q): d delta / dq = 2 [0 I] L(q*^-1); q = q* (x) (1, delta / 2)
    to_e[6:9, 6:10] = 2.0 * _left_matrix(quat_conj(q_hover))[1:4]
    from_e[6:10, 6:9] = 0.5 * _left_matrix(q_hover)[:, 1:4]
    W = np.zeros((3, nz))
    W[:, 6:9] = R  # R = R* exp([delta]x): world rotation R* delta
    return to_e, from_e, W


def hover_linearisation(airframe: Airframe, config: PhysicsConfig, u_star, q_hover) -> HoverLinearisation:
    """Linearise the CasADi model of `airframe` at hover with command `u_star` and attitude `q_hover`.

    Args:
        u_star: (n,) hover command U* in [0, 1].
        q_hover: (4,) unit quaternion body to world at which `u_star` balances the body.
    Raises:
        HoverError: (u_star, q_hover) does not balance the body in the model (acceleration above
            1e-3 m/s^2 or angular acceleration above 1e-2 rad/s^2), or, in paper physics, the
            hover pitch is too close to the Euler singularity.
    """
    physics, n = config.physics, airframe.n_rotors
    u_star = np.clip(np.asarray(u_star, dtype=float).reshape(n), 0.0, 1.0)
    q_hover = np.asarray(q_hover, dtype=float).reshape(4)
    q_hover = q_hover / np.linalg.norm(q_hover)
    if q_hover[0] < 0:
        q_hover = -q_hover
    euler = quat_to_euler(q_hover)
    p = param_vector(airframe, config)
    x_star = np.zeros(state_size(physics, n))
    if physics is Physics.PAPER:
        if abs(euler[1]) > MAX_PAPER_PITCH:
            raise HoverError(f"{airframe.name}: hover pitch {euler[1]:.3f} rad is too close to the Euler "
                             "singularity of paper physics; use realistic physics")
        x_star[6:9] = euler
    else:
        x_star[6:10] = q_hover
        x_star[13:] = airframe.propeller.omega_max * np.sqrt(u_star)
    v_star = np.sqrt(u_star)
    xdot = np.array(continuous_dynamics(physics, n)(x_star, u_star, p)).ravel()
    rates_dot = xdot[9:12] if physics is Physics.PAPER else xdot[10:13]
    acc_err, ang_err = np.linalg.norm(xdot[3:6]), np.linalg.norm(rates_dot)
    if not (acc_err < ACC_TOLERANCE and ang_err < ANGULAR_TOLERANCE):
        raise HoverError(f"{airframe.name}: the hover command does not balance the body in the model "
                         f"(residual acceleration {acc_err:.3g} m/s^2, angular {ang_err:.3g} rad/s^2)")

    u_lin = np.clip(u_star, _U_LIN_LOW, _U_LIN_HIGH)
    A, B = (np.array(m) for m in _rhs_jacobian(physics, n)(x_star, u_lin, p))
    Jx, Ju = (np.array(m) for m in _step_jacobian(config, n)(x_star, u_lin, p))
    dU_ds = 2 * np.sqrt(u_lin)  # chain rule: the input is s = sqrt(U)
    B, Ju = B * dU_ds, Ju * dU_ds
    to_e, from_e, W = _error_maps(physics, q_hover, n)
    return HoverLinearisation(
        physics=physics, x_star=x_star, u_star=u_star, v_star=v_star, q_hover=q_hover,
        euler_hover=euler, to_error=to_e, from_error=from_e,
        A=to_e @ A @ from_e, B=to_e @ B, Ad=to_e @ Jx @ from_e, Bd=to_e @ Ju,
        world_rotation=W, dt=config.dt)


# ---- LQR ---------------------------------------------------------------------------------------
def discrete_lqr(Ad, Bd, Q, R) -> tuple[np.ndarray, np.ndarray]:
    """Infinite-horizon discrete LQR: gain K (n, nz) of v - v* = -K z, and the Riccati solution P.

    Raises:
        HoverError: the pair (Ad, Bd) cannot be stabilised (the Riccati equation has no
            stabilising solution or the closed loop is not stable).
    """
    try:
        P = scipy.linalg.solve_discrete_are(Ad, Bd, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise HoverError(f"the body cannot be stabilised at hover: {exc}") from None
    K = np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    rho = np.max(np.abs(np.linalg.eigvals(Ad - Bd @ K)))
    if not (np.all(np.isfinite(K)) and rho < 1.0 - 1e-9):
        raise HoverError(f"the body cannot be stabilised at hover (closed-loop spectral radius {rho:.6f})")
    return K, P


def held_error_peaks(lin: HoverLinearisation, K: np.ndarray, horizon: float) -> tuple[float, float]:
    """Worst-case peak speed and tilt per metre of a constant (saturated) position error.

    Simulates the closed linear loop from rest with the position error held fixed (as it is while
    the controller's error saturation is active) for `horizon` seconds, for unit errors along x, y
    and z, and returns (max_t ||V(t)||_2 in (m/s)/m, max_t ||T(t)||_2 in rad/m), where V(t) (3, 3)
    and T(t) (2, 3) map the held error to velocity and to the horizontal part of the world
    rotation (tilt). By linearity these bound every error direction.
    """
    Acl = lin.Ad - lin.Bd @ K
    rest = np.r_[3:lin.nz]
    z = np.zeros((lin.nz, 3))
    z[0:3, 0:3] = np.eye(3)
    peak_v = peak_t = 0.0
    for _ in range(int(round(horizon / lin.dt))):
        z[rest] = Acl[rest] @ z
        peak_v = max(peak_v, float(np.linalg.norm(z[3:6], 2)))
        peak_t = max(peak_t, float(np.linalg.norm(lin.world_rotation[0:2] @ z, 2)))
    return peak_v, peak_t
