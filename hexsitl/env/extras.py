"""Training extras over either env core: fitness starts at rest, gate-start speeds, a gate bonus.

`ExtrasCore` wraps a batched core (`NumpyRaceCore` or `CompiledRaceCore`) and, after the
core's own reset and auto-reset, rewrites some of the new episodes' starts through the env
state both cores expose (`states`, `target`, `d_prev`, `episode`), then re-observes them; it adds
the gate bonus to the reward. The cores' step, reward and start draws are untouched, so both
cores under the same extras stay identical (tests/test_recipes.py), and with `Extras()` (all
off) `wrap` returns the core itself: today's env exactly. The episode results the core reports
(`ep_return` and the rest) are the paper's reward, without the bonus.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from hexsitl.env.starts import gate_start_speeds, rest_starts
from hexsitl.errors import ConfigError


@dataclass(frozen=True)
class Extras:
    """What the wrapper adds (all off by default).

    Attributes:
        rest_start: share of episodes (with start randomisation on) that start exactly as the
            fitness flight: the track's start, at rest, level, no noise.
        gate_speed: (m/s) (low, high): random-gate starts fly into their gate at a speed drawn
            uniformly in this range, along the gate's normal, on top of the velocity noise.
        gate_bonus: reward added on each step per gate passed.
    """

    rest_start: float = 0.0
    gate_speed: tuple[float, float] = (0.0, 0.0)
    gate_bonus: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "gate_speed", tuple(float(v) for v in self.gate_speed))
        if not 0.0 <= self.rest_start <= 1.0:
            raise ConfigError(f"rest_start must be a share in [0, 1], got {self.rest_start!r}")
        if len(self.gate_speed) != 2 or not 0.0 <= self.gate_speed[0] <= self.gate_speed[1]:
            raise ConfigError(f"gate_speed must be (low, high) with 0 <= low <= high, got {self.gate_speed!r}")
        if not self.gate_bonus >= 0.0:
            raise ConfigError(f"gate_bonus must be >= 0, got {self.gate_bonus!r}")

    @property
    def starts(self) -> bool:
        """Whether any start is rewritten."""
        return self.rest_start > 0 or self.gate_speed[1] > 0

    @property
    def active(self) -> bool:
        return self.starts or self.gate_bonus > 0


def wrap(core, extras: Extras):
    """`core` itself when `extras` does nothing, else an ExtrasCore over it."""
    return ExtrasCore(core, extras) if extras.active else core


class ExtrasCore:
    """A batched core with `extras` applied; the core's interface (other attributes pass through)."""

    def __init__(self, core, extras: Extras):
        self.core, self.extras = core, extras
        if extras.starts and not core.config.randomise:
            raise ConfigError("rest_start and gate_speed need start randomisation (start_random)")
        self._restart(np.arange(core.n_envs), None)  # the first episodes, which the core started already

    def __getattr__(self, name):
        return getattr(self.core, name)

    def reset(self, seed: int | None = None) -> np.ndarray:
        obs = np.array(self.core.reset(seed))
        self._restart(np.arange(self.core.n_envs), obs)
        return obs

    def observe(self, idx=None) -> np.ndarray:
        return self.core.observe(idx)

    def step(self, actions):
        core, extras = self.core, self.extras
        before = np.array(core.gates)
        out = core.step(actions)
        changes = {}
        if extras.gate_bonus > 0:
            after = np.array(core.gates)
            after[out.done_idx] = out.ep_gates  # the ended episodes' counts, before their reset
            changes["reward"] = out.reward + extras.gate_bonus * (after - before)
        if extras.starts and out.done_idx.size:
            obs = np.array(out.obs)
            self._restart(out.done_idx, obs)
            changes["obs"] = obs
        return dataclasses.replace(out, **changes) if changes else out

    def _restart(self, idx: np.ndarray, obs: np.ndarray | None) -> None:
        """Rewrite the starts of envs `idx` (just reset by the core) and their rows of `obs` (if given)."""
        core, extras = self.core, self.extras
        if not extras.starts:
            return
        episodes, seed = np.array(core.episode[idx]), core.seed
        changed = np.zeros(idx.shape[0], bool)
        if extras.gate_speed[1] > 0:
            v = gate_start_speeds(core.config, core.track, idx, episodes, seed, extras.gate_speed)
            moving = np.any(v != 0, axis=1)
            core.states[idx[moving], 3:6] += v[moving]
            changed |= moving
        if extras.rest_start > 0:
            mask, x, target = rest_starts(core.config, core.track, idx, episodes, seed, extras.rest_start,
                                          core.hover_quat[idx], core.hover_omega[idx], core.nx)
            rest = idx[mask]
            core.states[rest] = x
            core.target[rest] = target
            core.d_prev[rest] = np.linalg.norm(x[:, 0:3] - core.track.gate_positions[target], axis=1)
            changed |= mask
        if obs is not None and changed.any():
            obs[idx[changed]] = core.observe(idx[changed])
