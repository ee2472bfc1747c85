"""Episode start states (nominal and randomised) for the racing env, as pure functions over arrays."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from hexsitl.env import rng
from hexsitl.env.config import EnvConfig
from hexsitl.models.dynamics import Physics

# draw indices of the counter-based RNG (shared with the C core)
D_GATE, D_GATE_PICK, D_POS, D_VEL, D_ATT, D_RATES = 0, 1, 2, 5, 8, 11
# draw indices of the start extras (hexsitl.env.extras, over either core; the cores never draw them)
D_REST, D_GATE_SPEED = 32, 33


def quat_mul(a, b):
    """Hamilton product of quaternions (..., 4) w-first."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def euler_to_quat(roll, pitch, yaw):
    """Quaternions (N, 4) of ZYX Euler angles (rad)."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.stack([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy], axis=-1)


def start_states(config: EnvConfig, track, env_ids, episodes, seed: int, hover_quat, hover_omega,
                 nx: int):
    """Start states (M, nx) and target gates (M,) for envs `env_ids` (M,) at episode `episodes`.

    Args:
        hover_quat: (M, 4) hover attitude of each env's body (yaw 0); realistic physics.
        hover_omega: (M, n) rotor speeds at the hover command (rad/s); realistic physics.
    """
    env_ids = np.asarray(env_ids, dtype=np.int64)
    episodes = np.asarray(episodes, dtype=np.int64)
    m = env_ids.shape[0]
    pos = np.tile(np.asarray(track.start_position, float), (m, 1))
    yaw = np.full(m, float(track.start_yaw))
    target = np.zeros(m, dtype=np.int64)
    vel = np.zeros((m, 3))
    att = np.zeros((m, 3))
    rates = np.zeros((m, 3))
    if config.randomise:
        s = config.start
        u = lambda k: rng.uniform(seed, env_ids, episodes, k)  # noqa: E731
        sym = lambda k, width: (2 * u(k) - 1) * width  # noqa: E731
        at_gate = u(D_GATE) < s.random_gate
        n_gates = track.gate_positions.shape[0]
        k = np.minimum((u(D_GATE_PICK) * n_gates).astype(np.int64), n_gates - 1)
        before = track.gate_positions[k] - s.gate_offset * track.gate_normals[k]  # aimed at gate k
        pos = np.where(at_gate[:, None], before, pos)
        yaw = np.where(at_gate, track.gate_yaws[k], yaw)
        target = np.where(at_gate, k, 0)
        pos = pos + np.stack([sym(D_POS + i, s.position[i]) for i in range(3)], 1)
        vel = np.stack([sym(D_VEL + i, s.velocity[i]) for i in range(3)], 1)
        att = np.stack([sym(D_ATT + i, s.attitude[i]) for i in range(3)], 1)
        rates = np.stack([sym(D_RATES + i, s.rates[i]) for i in range(3)], 1)
    x = np.zeros((m, nx))
    x[:, 0:3] = pos
    x[:, 3:6] = vel
    if config.physics.physics is Physics.PAPER:
        x[:, 6] = att[:, 0]
        x[:, 7] = att[:, 1]
        x[:, 8] = yaw + att[:, 2]
        x[:, 9:12] = rates
    else:
        q_yaw = euler_to_quat(np.zeros(m), np.zeros(m), yaw + att[:, 2])
        q_tilt = euler_to_quat(att[:, 0], att[:, 1], np.zeros(m))
        base = hover_quat if config.hover_start else np.tile([1.0, 0, 0, 0], (m, 1))
        q = quat_mul(quat_mul(q_yaw, q_tilt), base)
        x[:, 6:10] = q / np.linalg.norm(q, axis=1, keepdims=True)
        x[:, 10:13] = rates
        x[:, 13:] = hover_omega if config.hover_start else 0.0
    return x, target


def rest_starts(config: EnvConfig, track, env_ids, episodes, seed: int, share: float, hover_quat,
                hover_omega, nx: int):
    """Which of envs `env_ids` (M,) at episode `episodes` start as the fitness flight does, and how.

    With probability `share` (draw D_REST) an episode starts at the track's start, at rest and
    level, without noise: the state `start_states` gives with randomisation off (the fitness
    flight's start). Returns (mask (M,) bool, states (K, nx) and targets (K,) of the K masked).
    """
    env_ids = np.asarray(env_ids, dtype=np.int64)
    episodes = np.asarray(episodes, dtype=np.int64)
    mask = rng.uniform(seed, env_ids, episodes, D_REST) < share
    fixed = config.replace(start=replace(config.start, enabled=False))
    x, target = start_states(fixed, track, env_ids[mask], episodes[mask], seed, hover_quat[mask],
                             hover_omega[mask], nx)
    return mask, x, target


def gate_start_speeds(config: EnvConfig, track, env_ids, episodes, seed: int, speed):
    """Velocities (M, 3) m/s to add to the starts of envs `env_ids` at episode `episodes`.

    An episode that `start_states` started before a random gate (the same draw D_GATE) flies
    into it: a speed uniform in [low, high] (draw D_GATE_SPEED) along the gate's normal. Other
    starts (the track's start; randomisation off) get zeros.
    """
    env_ids = np.asarray(env_ids, dtype=np.int64)
    episodes = np.asarray(episodes, dtype=np.int64)
    out = np.zeros((env_ids.shape[0], 3))
    if not config.randomise:
        return out
    low, high = float(speed[0]), float(speed[1])
    at_gate = rng.uniform(seed, env_ids, episodes, D_GATE) < config.start.random_gate
    n_gates = track.gate_positions.shape[0]
    k = np.minimum((rng.uniform(seed, env_ids, episodes, D_GATE_PICK) * n_gates).astype(np.int64), n_gates - 1)
    v = low + (high - low) * rng.uniform(seed, env_ids, episodes, D_GATE_SPEED)
    out[at_gate] = v[at_gate, None] * track.gate_normals[k[at_gate]]
    return out
