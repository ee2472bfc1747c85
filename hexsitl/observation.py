"""The racing observation (16 values) from a vehicle state and a track: the policy's input contract.

Dependency-free apart from numpy, so flight stacks can ship it next to an exported ONNX policy.
Layout (all in the target gate's yaw frame, NED world, SI units):
  0-2   drone position minus target-gate position, rotated by -gate_yaw about z (z a plain difference), m
  3-5   world velocity rotated the same way, m/s
  6-8   roll, pitch, yaw - gate_yaw, wrapped to (-pi, pi], rad
  9-11  body rates p, q, r, rad/s
  12-14 position of the gate after the target minus the target, rotated the same way, m
  15    yaw of the gate after the target minus the target's yaw, wrapped, rad
On a track that does not loop, while the last gate is the target, 12-15 are zeros.
"""

from __future__ import annotations

import numpy as np

OBS_SIZE = 16
OBS_NAMES = ("dx", "dy", "dz", "vx", "vy", "vz", "roll", "pitch", "dyaw", "p", "q", "r",
             "next_dx", "next_dy", "next_dz", "next_dyaw")
OBS_UNITS = ("m",) * 3 + ("m/s",) * 3 + ("rad",) * 3 + ("rad/s",) * 3 + ("m",) * 3 + ("rad",)
OBS_FRAMES = ("NED world; positions and velocities rotated by -target_gate_yaw about z (z untouched); "
              "angles ZYX Euler; rates body FRD")
#: names this layout in exported policies (hexsitl.policy.contract): change it whenever an
#: entry's meaning, order, unit or frame changes, so that readers refuse policies of the old one
OBS_LAYOUT = "hexsitl-gate-race-16/1"


def wrap_pi(a):
    """Wrap angles (rad) to (-pi, pi]."""
    a = np.asarray(a, dtype=float)
    return np.pi - np.mod(np.pi - a, 2 * np.pi)


def quat_to_euler(q):
    """ZYX Euler angles (roll, pitch, yaw) rad of unit quaternions q (..., 4) = (w, x, y, z)."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


def kinematics(states, physics: str):
    """(position (N,3), velocity (N,3), euler (N,3), rates (N,3)) from states (N, nx) of `physics`."""
    s = np.atleast_2d(np.asarray(states, dtype=float))
    if str(getattr(physics, "value", physics)) == "paper":
        return s[:, 0:3], s[:, 3:6], s[:, 6:9], s[:, 9:12]
    return s[:, 0:3], s[:, 3:6], quat_to_euler(s[:, 6:10]), s[:, 10:13]


def gate_observation(position, velocity, euler, rates, gate_pos, gate_yaw, next_pos, next_yaw,
                     has_next):
    """The 16 observations, batched.

    Args:
        position, velocity, euler, rates: (N, 3) each (m, m/s, rad, rad/s).
        gate_pos (N, 3), gate_yaw (N,): the target gate of each env.
        next_pos (N, 3), next_yaw (N,): the gate after it; has_next (N,) bool (False: zeros).
    Returns:
        (N, 16) float64.
    """
    c, s = np.cos(gate_yaw), np.sin(gate_yaw)

    def rot(v):  # world -> gate yaw frame: Rz(-yaw) v, z untouched
        return np.stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1], v[:, 2]], axis=1)

    obs = np.empty((position.shape[0], OBS_SIZE))
    obs[:, 0:3] = rot(position - gate_pos)
    obs[:, 3:6] = rot(velocity)
    obs[:, 6] = wrap_pi(euler[:, 0])
    obs[:, 7] = wrap_pi(euler[:, 1])
    obs[:, 8] = wrap_pi(euler[:, 2] - gate_yaw)
    obs[:, 9:12] = rates
    nxt = np.where(np.asarray(has_next)[:, None], rot(next_pos - gate_pos), 0.0)
    obs[:, 12:15] = nxt
    obs[:, 15] = np.where(has_next, wrap_pi(next_yaw - gate_yaw), 0.0)
    return obs


def observe(states, physics, gate_positions, gate_yaws, target, loop: bool = True):
    """Observations (N, 16) of states (N, nx) flying a track with gates (G, 3) / yaws (G,).

    Args:
        target: (N,) int index of each env's target gate.
        loop: whether the track loops (after the last gate comes the first).
    """
    gate_positions = np.asarray(gate_positions, dtype=float)
    gate_yaws = np.asarray(gate_yaws, dtype=float)
    target = np.atleast_1d(np.asarray(target, dtype=int))
    n_gates = gate_positions.shape[0]
    nxt = (target + 1) % n_gates
    has_next = np.ones(target.shape, bool) if loop else target + 1 < n_gates
    pos, vel, eul, rates = kinematics(states, physics)
    return gate_observation(pos, vel, eul, rates, gate_positions[target], gate_yaws[target],
                            gate_positions[nxt], gate_yaws[nxt], has_next)
