"""Ground contact and setpoint ramps of the SITL vehicle (pure functions over one state vector).

Ground: the world's ground is the plane z = 0 (home altitude, NED). A body at or below it is put
back on it at rest, level (its yaw kept), so that it rests instead of falling through; it leaves
the ground as soon as its thrust lifts it (the next step then ends above z = 0).
"""

from __future__ import annotations

import math

import numpy as np

from hexsitl.models.dynamics import Physics


def rest_on_ground(state: np.ndarray, physics: Physics) -> bool:
    """Clamp `state` (nx,) in place onto the ground if it is at or below z = 0; returns whether it was."""
    if not state[2] >= 0.0:
        return False
    state[2] = 0.0
    if state[5] >= 0.0:  # not climbing: the ground stops it (and friction stops it sliding)
        state[3:6] = 0.0
    if physics is Physics.PAPER:
        state[6:8] = 0.0
        state[9:12] = 0.0
    else:
        w, x, y, z = state[6:10]
        yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        state[6:10] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        state[10:13] = 0.0
    return True


def ramp(setpoint: np.ndarray, goal: np.ndarray, dt: float, v_xy: float, v_up: float, v_down: float) -> np.ndarray:
    """Move `setpoint` (3,) NED towards `goal` (3,) by at most v_xy dt horizontally and
    v_up dt upwards / v_down dt downwards; returns the new setpoint."""
    d = goal - setpoint
    h = d[:2]
    norm = float(np.hypot(h[0], h[1]))
    step = v_xy * dt
    if norm > step:
        h = h * (step / norm)
    dz = min(max(d[2], -v_up * dt), v_down * dt)
    return setpoint + np.array([h[0], h[1], dz])


def inside(position, lo, hi, margin: float = 0.0) -> bool:
    """Whether `position` (3,) lies in the box [lo + margin, hi - margin] (edges included)."""
    p = np.asarray(position)
    return bool(np.all(p >= np.asarray(lo) + margin) and np.all(p <= np.asarray(hi) - margin))


def euler_to_quat(euler) -> np.ndarray:
    """(4,) quaternion (w, x, y, z) of ZYX Euler angles (roll, pitch, yaw) rad."""
    r, p, y = (0.5 * float(a) for a in euler)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])
