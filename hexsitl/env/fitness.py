"""The fitness flight's env and start state: what `evaluate`, the optimum and the SITL's preflight share.

The paper's fitness is one deterministic 12 s flight from the track's start, at rest (level in
paper physics; at the hover attitude and rotor speeds in realistic physics, as the racing env
starts an episode with randomisation off), inside the track's own crash box (docs/conventions.md).
"""

from __future__ import annotations

import numpy as np

from hexsitl.env.config import EnvConfig, StartConfig
from hexsitl.env.core import body_hover_starts
from hexsitl.env.starts import start_states
from hexsitl.models.dynamics import PhysicsConfig, state_size


def fitness_env(physics: PhysicsConfig) -> EnvConfig:
    """The env of the fitness flight: the track's fixed start (no randomisation) and its own bounds."""
    return EnvConfig(physics=physics, start=StartConfig(enabled=False))


def fitness_start(airframe, track, physics: PhysicsConfig) -> np.ndarray:
    """(nx,) the fitness flight's start state: at rest at the track start, as the racing env starts it."""
    env = fitness_env(physics)
    quat, omega = body_hover_starts([airframe], env)
    x, _ = start_states(env, track, np.array([0]), np.array([0]), 0, quat, omega,
                        state_size(physics.physics, airframe.n_rotors))
    return x[0]
