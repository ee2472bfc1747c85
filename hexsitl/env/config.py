"""Configuration of the racing environment (frozen dataclasses) and the crash reasons it reports."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from enum import IntEnum
from typing import Any

from hexsitl.errors import ConfigError
from hexsitl.models.dynamics import Physics, PhysicsConfig


class CrashReason(IntEnum):
    """Why an episode ended (info["crash"] holds the name, lower case)."""

    NONE = 0
    OUT_OF_BOUNDS = 1
    NONFINITE = 2
    TIMEOUT = 3  # not a crash: the 12 s episode ended
    FINISHED = 4  # not a crash: the last gate of a non-looping track was passed


@dataclass(frozen=True)
class StartConfig:
    """Start randomisation. All ranges are half-widths of uniform draws around the nominal start.

    Attributes:
        enabled: None = physics default (off for paper, on for realistic).
        position: (m) per axis (x, y, z) around the start point.
        velocity: (m/s) per axis.
        attitude: (rad) roll, pitch, yaw perturbation.
        rates: (rad/s) per axis.
        random_gate: probability of starting before a random gate k (aimed at it) instead of
            at the track start; the paper's public code trained with 1.0.
        gate_offset: (m) distance before gate k, against its normal, of such a start.
    Defaults follow the public code's training starts (v +-0.5 m/s, roll/pitch +-20 deg, yaw
    +-180 deg, rates +-0.1 rad/s, 1 m before a random gate) plus 0.2 m of position noise.
    """

    enabled: bool | None = None
    position: tuple[float, float, float] = (0.2, 0.2, 0.2)
    velocity: tuple[float, float, float] = (0.5, 0.5, 0.5)
    attitude: tuple[float, float, float] = (math.pi / 9, math.pi / 9, math.pi)
    rates: tuple[float, float, float] = (0.1, 0.1, 0.1)
    random_gate: float = 1.0
    gate_offset: float = 1.0

    def active(self, physics: Physics) -> bool:
        if self.enabled is None:
            return physics is Physics.REALISTIC
        return bool(self.enabled)


@dataclass(frozen=True)
class EnvConfig:
    """The racing task.

    Attributes:
        physics: the simulation (paper or realistic, dt, substeps, ...).
        episode_steps: steps per episode (1200 = 12 s at 100 Hz).
        crash_reward: reward on leaving the bounds or diverging.
        rate_penalty: weight of |Omega| (body-rate norm, rad/s) in the reward.
        start: start randomisation.
        hover_start: realistic physics only: rotors start at the hover command's speed and the
            body at its hover attitude, so it does not drop while the rotors spin up.
        bounds_margin: (m) x, y, z widening of the track's out-of-bounds box (training room for
            exploration; evaluation uses the track's own bounds). Downwards the box never goes
            below the ground (z = 0) unless the track's own box does.
    """

    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    episode_steps: int = 1200
    crash_reward: float = -10.0
    rate_penalty: float = 0.001
    start: StartConfig = field(default_factory=StartConfig)
    hover_start: bool = True
    bounds_margin: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        object.__setattr__(self, "bounds_margin", tuple(float(v) for v in self.bounds_margin))
        if len(self.bounds_margin) != 3 or min(self.bounds_margin) < 0:
            raise ConfigError("bounds_margin needs three non-negative widths (m)")
        if isinstance(self.physics, (str, Physics)):
            object.__setattr__(self, "physics", PhysicsConfig(Physics.parse(self.physics)))
        if self.episode_steps < 1:
            raise ConfigError("episode_steps must be at least 1")

    def bounds(self, track):
        """The out-of-bounds box (lo (3,), hi (3,)) of `track` under this config."""
        import numpy as np

        lo = np.asarray(track.bounds_min, float) - self.bounds_margin
        hi = np.asarray(track.bounds_max, float) + self.bounds_margin
        hi[2] = min(hi[2], max(float(track.bounds_max[2]), 0.0))
        return lo, hi

    @property
    def randomise(self) -> bool:
        return self.start.active(self.physics.physics)

    def replace(self, **kw) -> EnvConfig:
        return replace(self, **kw)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["physics"] = self.physics.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict) -> EnvConfig:
        d = dict(d)
        phys = dict(d.pop("physics"))
        phys["drag"] = tuple(phys.get("drag", (4.85e-5, 7.28e-5)))
        start: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in d.pop("start").items()}
        if "bounds_margin" in d:
            d["bounds_margin"] = tuple(d["bounds_margin"])
        return cls(physics=PhysicsConfig(**phys), start=StartConfig(**start), **d)
