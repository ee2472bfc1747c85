"""hexsitl <-> MuJoCo frames and states for the MJCF export (pure numpy; MuJoCo itself is not needed).

hexsitl flies in a NED world (x north, y east, z down) with an FRD body (x forward, y right,
z down). MuJoCo models are z-up, so the exported model uses the NWU world (x north, y west,
z up) and the FLU body (x forward, y left, z up). Both are hexsitl's frames turned by 180 deg
about their x axis, so one proper rotation F = diag(1, -1, -1) maps both:

    vector (position, velocity, force, body rate):  v_mj = F v
    rotation matrix body to world:                   R_mj = F R F
    quaternion (w, x, y, z):                         q_mj = (w, x, -y, -z)
    inertia tensor:                                  I_mj = F I F   (Ixy, Ixz change sign)
    yaw about the vertical:                          yaw_mj = -yaw

MuJoCo state of the exported free body (its frame origin is the CG):
    qpos (7,) = (F p, q_mj): CG position (m), orientation body to world;
    qvel (6,) = (F v, F w): CG velocity in the world frame (m/s), body rates in the body frame (rad/s);
    act (n,) (realistic only) = (omega / omega_max)^2, each rotor's normalised thrust.
"""

from __future__ import annotations

import numpy as np

from hexsitl.models.dynamics import Physics
from hexsitl.observation import quat_to_euler

#: the rotation (180 deg about x) taking NED to NWU and FRD to FLU; it is its own inverse
FRAME = np.diag([1.0, -1.0, -1.0])


def vector(v) -> np.ndarray:
    """F v for vectors (..., 3): positions, velocities, forces, body rates (either direction)."""
    return np.asarray(v, dtype=float) * np.array([1.0, -1.0, -1.0])


def quaternion(q) -> np.ndarray:
    """(w, x, -y, -z) of quaternions (..., 4) w-first: hexsitl body-to-world <-> MuJoCo (either direction)."""
    return np.asarray(q, dtype=float) * np.array([1.0, 1.0, -1.0, -1.0])


def tensor(inertia) -> np.ndarray:
    """F I F of a (3, 3) tensor (either direction)."""
    return FRAME @ np.asarray(inertia, dtype=float) @ FRAME


def euler_to_quat(euler) -> np.ndarray:
    """Unit quaternions (..., 4) (w, x, y, z) of ZYX Euler angles (..., 3) (roll, pitch, yaw), rad."""
    e = np.asarray(euler, dtype=float) / 2
    cr, sr = np.cos(e[..., 0]), np.sin(e[..., 0])
    cp, sp = np.cos(e[..., 1]), np.sin(e[..., 1])
    cy, sy = np.cos(e[..., 2]), np.sin(e[..., 2])
    return np.stack([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy], axis=-1)


def z_to_axis_quat(axis) -> np.ndarray:
    """Unit quaternion (4,) of the shortest rotation taking (0, 0, 1) to the unit vector `axis` (3,).

    Built as the half-way quaternion normalise(1 + z.a, z x a), which stays accurate for small
    angles; an axis opposite to z turns by 180 deg about x.
    """
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    w = 1.0 + a[2]
    if w < 1e-12:
        return np.array([0.0, 1.0, 0.0, 0.0])
    q = np.array([w, -a[1], a[0], 0.0])
    return q / np.linalg.norm(q)


def to_mujoco(state, physics, omega_max: float):
    """(qpos (7,), qvel (6,), act (n,)) of one hexsitl state (nx,) of `physics` ("paper"|"realistic").

    The paper state's Euler angles become a quaternion; act is empty for paper physics (no
    rotor state), else (omega / omega_max)^2 of the rotor speeds.
    """
    x = np.asarray(state, dtype=float)
    if Physics.parse(physics) is Physics.PAPER:
        q, rates, act = euler_to_quat(x[6:9]), x[9:12], np.zeros(0)
    else:
        q, rates, act = x[6:10] / np.linalg.norm(x[6:10]), x[10:13], (x[13:] / omega_max) ** 2
    qpos = np.concatenate([vector(x[0:3]), quaternion(q)])
    qvel = np.concatenate([vector(x[3:6]), vector(rates)])
    return qpos, qvel, act


def from_mujoco(qpos, qvel, act, physics, omega_max: float) -> np.ndarray:
    """The hexsitl state (nx,) of MuJoCo's qpos (7,), qvel (6,) and act (n,) of the exported body.

    paper: (x, y, z, vx, vy, vz, phi, theta, psi, p, q, r), Euler angles from the quaternion
    (hexsitl.observation.quat_to_euler). realistic: (x, y, z, vx, vy, vz, qw, qx, qy, qz, p, q,
    r, omega_1..n) with omega = omega_max sqrt(act) (act clipped at 0).
    """
    qpos, qvel = np.asarray(qpos, dtype=float), np.asarray(qvel, dtype=float)
    q = quaternion(qpos[3:7])
    q = q / np.linalg.norm(q)
    head = [vector(qpos[0:3]), vector(qvel[0:3])]
    rates = vector(qvel[3:6])
    if Physics.parse(physics) is Physics.PAPER:
        return np.concatenate(head + [quat_to_euler(q), rates])
    omega = omega_max * np.sqrt(np.clip(np.asarray(act, dtype=float), 0.0, None))
    return np.concatenate(head + [q, rates, omega])


__all__ = ["FRAME", "euler_to_quat", "from_mujoco", "quaternion", "tensor", "to_mujoco", "vector",
           "z_to_axis_quat"]
