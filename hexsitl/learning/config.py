"""Training configuration: one frozen dataclass, saved as TOML next to every trained policy."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, replace
from typing import Any, ClassVar

from hexsitl.configfile import ConfigFile
from hexsitl.errors import ConfigError
from hexsitl.learning.recipes import DEFAULT_RECIPE, RECIPES

#: (m) the widest out-of-bounds margin a training may add (the bundled tracks' boxes span 2-85 m)
MAX_BOUNDS_MARGIN = 100.0


class _FromRecipe:
    """The default of a recipe's field: replaced by the recipe's value when the config is made."""

    def __repr__(self) -> str:
        return "<from recipe>"


#: default of every field a recipe sets (hexsitl.learning.recipes)
FROM_RECIPE: Any = _FromRecipe()


def _is_int(value) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _is_real(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


@dataclass(frozen=True)
class TrainConfig(ConfigFile):
    """PPO on the racing env, from a named recipe (docs/learning.md, "Recipes", says why each value).

    Every field but the run's own (steps, minutes, seed, physics, threads, tensorboard,
    backend) defaults to the value of the config's `recipe` (`hexsitl.learning.recipes`):
    `TrainConfig(recipe="race", n_epochs=10)` is the race recipe with 10 epochs. The values are
    resolved when the config is made and saved with it, so config.toml repeats the training
    even if the recipe changes later; a file without a recipe (written before recipes) is
    `paper`, the training hexsitl always had.

    Attributes:
        recipe: the named set of settings the other fields default to ("paper", "race").
        steps: env-step budget (None: use `minutes`). Reproducible to the step.
        minutes: wall-clock budget (None: use `steps`); not reproducible to the step.
        seed: seeds PPO, torch and the env's start draws.
        physics: "realistic" (default) or "paper".
        n_envs: parallel envs in the batched core.
        n_steps: rollout length per env per PPO update.
        batch_size: PPO minibatch size.
        n_epochs: passes over each rollout.
        learning_rate, gamma, gae_lambda, clip_range, ent_coef, vf_coef, max_grad_norm: PPO.
        final_learning_rate: the learning rate decays linearly to this over the budget (steps,
            or wall-clock for a minutes budget); None keeps it constant.
        net_arch: hidden layers of the policy and value MLPs (the paper: 64-64-64 ReLU).
        log_std_init: initial log standard deviation of the Gaussian policy.
        hover_bias: start the policy's mean action at the body's hover command (the action
            layer's bias), so a fresh policy hovers instead of climbing at half throttle.
        normalize_obs: running observation normalisation (folded into ONNX exports).
        start_random: start randomisation during training (before random gates, as the public
            code trained); None = the env's physics default (off paper, on realistic).
        random_gate: with start_random, the probability that an episode starts before a
            random gate (the public code's 1.0); otherwise it starts at the track's start,
            where the fitness flight starts (evolution's lab preset: 0.75).
        bounds_margin: (m) x, y, z widening of the out-of-bounds box during training only (the
            room the public code's current tracks give); evaluation uses the track's bounds.
        threads: torch threads, or "auto" (the default): the cores free when the training
            starts, 1 when the machine is busy, at most 2 (`hexsitl.cpu.auto_threads`). The count used is
            saved in the policy's config.toml and summary.json. Evolution workers use 1.
        gate_offset: (m) how far before the gate a random-gate start is (the public code's 1 m).
        start_position, start_velocity, start_attitude, start_rates: half-widths of the uniform
            start noise (m, m/s, rad roll/pitch/yaw, rad/s), per axis.
        rest_start: with start_random, the share of episodes that start exactly as the fitness
            flight does (the track's start, at rest, level, no noise); 0 in the paper.
        gate_speed: (m/s) (low, high) of a uniform speed along the gate's normal added to
            random-gate starts (flying into the gate); (0, 0) in the paper.
        episode_steps: training episode length in control steps (the fitness flight stays 12 s).
        gate_bonus: reward added for each gate passed in training (shaping on top of the paper's
            reward, which stays the main term; the episode returns recorded stay the paper's).
        keep_best_every: evaluate the paper's fitness (deterministic 12 s rollout from the
            start) every this many env steps, between PPO updates and at the end, and save
            the best policy seen instead of the final one; None saves the final policy, as
            the paper did.
        tensorboard: a TensorBoard log folder, or None.
        backend: env core, "auto" | "compiled" | "numpy".
    """

    KIND: ClassVar[str] = "training"

    steps: int | None = 2_000_000
    minutes: float | None = None
    seed: int = 0
    physics: str = "realistic"
    recipe: str = DEFAULT_RECIPE
    n_envs: int = FROM_RECIPE
    n_steps: int = FROM_RECIPE
    batch_size: int = FROM_RECIPE
    n_epochs: int = FROM_RECIPE
    learning_rate: float = FROM_RECIPE
    final_learning_rate: float | None = FROM_RECIPE
    gamma: float = FROM_RECIPE
    gae_lambda: float = FROM_RECIPE
    clip_range: float = FROM_RECIPE
    ent_coef: float = FROM_RECIPE
    vf_coef: float = FROM_RECIPE
    max_grad_norm: float = FROM_RECIPE
    net_arch: tuple[int, ...] = FROM_RECIPE
    log_std_init: float = FROM_RECIPE
    hover_bias: bool = FROM_RECIPE
    normalize_obs: bool = FROM_RECIPE
    start_random: bool | None = FROM_RECIPE
    random_gate: float = FROM_RECIPE
    gate_offset: float = FROM_RECIPE
    start_position: tuple[float, float, float] = FROM_RECIPE
    start_velocity: tuple[float, float, float] = FROM_RECIPE
    start_attitude: tuple[float, float, float] = FROM_RECIPE
    start_rates: tuple[float, float, float] = FROM_RECIPE
    rest_start: float = FROM_RECIPE
    gate_speed: tuple[float, float] = FROM_RECIPE
    bounds_margin: tuple[float, float, float] = FROM_RECIPE
    episode_steps: int = FROM_RECIPE
    gate_bonus: float = FROM_RECIPE
    threads: int | str = "auto"
    keep_best_every: int | None = FROM_RECIPE
    tensorboard: str | None = None
    backend: str = "auto"

    def __post_init__(self):
        if not isinstance(self.recipe, str) or self.recipe not in RECIPES:
            raise ConfigError(f"unknown recipe {self.recipe!r}; known: {', '.join(RECIPES)}")
        for name, value in RECIPES[self.recipe].settings.items():
            if getattr(self, name) is FROM_RECIPE:
                object.__setattr__(self, name, value)
        try:
            object.__setattr__(self, "net_arch", tuple(int(v) for v in self.net_arch))
            for name in _VECTORS:
                object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))
            float(self.random_gate)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"net_arch, bounds_margin, the start widths and random_gate must be numbers "
                              f"({exc})") from None
        for name, size in _VECTORS.items():
            if len(getattr(self, name)) != size:
                raise ConfigError(f"{name} must be {size} numbers, got {list(getattr(self, name))}")
        if self.steps is None and self.minutes is None:
            raise ConfigError("give a step budget (steps) or a wall-clock budget (minutes)")
        if self.steps is not None and (not _is_int(self.steps) or self.steps < 1):
            raise ConfigError(f"steps must be a positive whole number of env steps, got {self.steps!r}")
        if self.minutes is not None and not (_is_real(self.minutes) and 0 < self.minutes < math.inf):
            raise ConfigError(f"minutes must be a positive finite number, got {self.minutes!r}")
        self._check_sizes()
        self._check_ppo()
        if self.physics not in ("paper", "realistic"):
            raise ConfigError(f"physics must be 'paper' or 'realistic', got {self.physics!r}")
        if (self.n_envs * self.n_steps) % self.batch_size:
            # SB3 warns and truncates; we refuse so runs stay reproducible and exact.
            raise ConfigError(f"n_envs * n_steps ({self.n_envs * self.n_steps}) must be a multiple "
                              f"of batch_size ({self.batch_size})")
        if not 0.0 <= float(self.random_gate) <= 1.0:
            raise ConfigError(f"random_gate must be a probability in [0, 1], got {self.random_gate!r}")
        if self.keep_best_every is not None and self.keep_best_every < 1:
            raise ConfigError("keep_best_every must be a positive number of env steps (or absent)")
        self._check_starts()

    def _check_starts(self) -> None:
        """The start distribution, the episode length and the shaping."""
        for name in ("start_position", "start_velocity", "start_attitude", "start_rates"):
            if not all(math.isfinite(v) and v >= 0 for v in getattr(self, name)):
                raise ConfigError(f"{name} must be non-negative finite half-widths, got {list(getattr(self, name))}")
        if not (_is_real(self.rest_start) and 0.0 <= self.rest_start <= 1.0):
            raise ConfigError(f"rest_start must be a share in [0, 1], got {self.rest_start!r}")
        low, high = self.gate_speed
        if not (math.isfinite(low) and math.isfinite(high) and 0 <= low <= high <= 100):
            raise ConfigError(f"gate_speed must be (low, high) m/s with 0 <= low <= high <= 100, "
                              f"got {list(self.gate_speed)}")
        if not (_is_real(self.gate_offset) and math.isfinite(self.gate_offset) and self.gate_offset >= 0):
            raise ConfigError(f"gate_offset must be a finite distance >= 0 m, got {self.gate_offset!r}")
        if not _is_int(self.episode_steps) or self.episode_steps < 1:
            raise ConfigError(f"episode_steps must be a whole number >= 1, got {self.episode_steps!r}")
        if not (_is_real(self.gate_bonus) and math.isfinite(self.gate_bonus) and self.gate_bonus >= 0):
            raise ConfigError(f"gate_bonus must be a finite number >= 0, got {self.gate_bonus!r}")

    def _check_sizes(self) -> None:
        """Whole-number settings: PPO's sizes, the seed and the threads."""
        for name, low in (("n_envs", 1), ("n_steps", 1), ("batch_size", 2), ("n_epochs", 1)):
            value = getattr(self, name)
            if not _is_int(value) or value < low:
                raise ConfigError(f"{name} must be a whole number >= {low}, got {value!r}")
        if self.n_envs * self.n_steps < 2:
            raise ConfigError("n_envs * n_steps must be at least 2 (one rollout of one env step cannot train PPO)")
        if not _is_int(self.seed) or not 0 <= self.seed < 2**32:
            raise ConfigError(f"seed must be a whole number in [0, 2**32 - 1], got {self.seed!r}")
        if self.threads != "auto" and not (_is_int(self.threads) and int(self.threads) >= 1):
            raise ConfigError(f"threads must be a whole number >= 1 or 'auto', got {self.threads!r}")
        if not self.net_arch or min(self.net_arch) < 1:
            raise ConfigError(f"net_arch must list positive layer widths, got {list(self.net_arch)}")

    def _check_ppo(self) -> None:
        """Real-valued settings: finite, and in the range PPO makes sense of."""
        checks = {"learning_rate": (0, False), "gamma": (0, False), "gae_lambda": (0, True),
                  "clip_range": (0, False), "ent_coef": (0, True), "vf_coef": (0, True),
                  "max_grad_norm": (0, False)}
        values = {name: getattr(self, name) for name in checks}
        if self.final_learning_rate is not None:
            checks["final_learning_rate"], values["final_learning_rate"] = (0, False), self.final_learning_rate
        for name, (low, closed) in checks.items():
            v = values[name]
            if not (_is_real(v) and math.isfinite(v) and (v >= low if closed else v > low)):
                raise ConfigError(f"{name} must be a finite number {'>=' if closed else '>'} {low}, got {v!r}")
        if self.gamma > 1 or self.gae_lambda > 1:
            raise ConfigError(f"gamma and gae_lambda must be at most 1, got {self.gamma!r} and {self.gae_lambda!r}")
        if not (_is_real(self.log_std_init) and math.isfinite(self.log_std_init)):
            raise ConfigError(f"log_std_init must be a finite number, got {self.log_std_init!r}")
        if not all(math.isfinite(m) and 0 <= m <= MAX_BOUNDS_MARGIN for m in self.bounds_margin):
            raise ConfigError(f"bounds_margin must be 3 margins in [0, {MAX_BOUNDS_MARGIN:g}] m, "
                              f"got {list(self.bounds_margin)}")

    def replace(self, **kw) -> TrainConfig:
        """A copy with fields changed. A new `recipe` brings its own values for every field of a
        recipe that `kw` does not give (the run's own fields are kept)."""
        if "recipe" in kw and kw["recipe"] != self.recipe:
            kw = {**{name: FROM_RECIPE for name in RECIPES[DEFAULT_RECIPE].settings}, **kw}
        return replace(self, **kw)

    def recipe_changes(self) -> dict:
        """The fields whose values differ from the config's recipe (field -> value)."""
        base = RECIPES[self.recipe].settings
        return {name: getattr(self, name) for name in base
                if _normal(getattr(self, name)) != _normal(base[name])}


#: vector fields and their sizes
_VECTORS = {"bounds_margin": 3, "start_position": 3, "start_velocity": 3, "start_attitude": 3,
            "start_rates": 3, "gate_speed": 2}


def _normal(value):
    return tuple(value) if isinstance(value, (list, tuple)) else value

