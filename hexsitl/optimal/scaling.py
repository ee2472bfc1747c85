"""Scales of the solver's variables (so that IPOPT sees numbers of order one) and their bounds."""

from __future__ import annotations

import numpy as np

from hexsitl.models.dynamics import Physics, state_size

#: typical magnitudes: position (m), velocity (m/s), attitude (rad or quaternion), rates (rad/s)
POSITION, VELOCITY, ATTITUDE, RATES = 1.0, 5.0, 1.0, 5.0
#: typical interval length (s) of the free-time stages
INTERVAL = 0.03


def state_scale(physics, n_rotors: int, omega_max: float) -> np.ndarray:
    """(nx,) scale of each state entry; realistic rotor speeds scale by omega_max."""
    physics = Physics.parse(physics)
    nx = state_size(physics, n_rotors)
    s = np.empty(nx)
    s[0:3], s[3:6] = POSITION, VELOCITY
    if physics is Physics.PAPER:
        s[6:9], s[9:12] = ATTITUDE, RATES
    else:
        s[6:10], s[10:13], s[13:] = ATTITUDE, RATES, omega_max
    return s


def state_bounds(physics, n_rotors: int, track_lo, track_hi, max_tilt: float, max_rate: float):
    """(lo (nx,), hi (nx,)) simple bounds of every node's state (unscaled).

    Position inside the track's out-of-bounds box; paper physics: pitch within +-max_tilt (its
    ZYX Euler angles are singular at pitch +-pi/2 only; roll and yaw stay free); body rates
    within +-max_rate; the rest free (rotor speeds >= 0).
    """
    physics = Physics.parse(physics)
    nx = state_size(physics, n_rotors)
    lo, hi = np.full(nx, -np.inf), np.full(nx, np.inf)
    lo[0:3], hi[0:3] = track_lo, track_hi
    if physics is Physics.PAPER:
        lo[7], hi[7] = -max_tilt, max_tilt
        lo[9:12], hi[9:12] = -max_rate, max_rate
    else:
        lo[6:10], hi[6:10] = -1.0, 1.0
        lo[10:13], hi[10:13] = -max_rate, max_rate
        lo[13:] = 0.0
    return lo, hi
