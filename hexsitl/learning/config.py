"""Training configuration: one frozen dataclass, saved as TOML next to every trained policy."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, replace
from typing import ClassVar

from hexsitl.configfile import ConfigFile
from hexsitl.errors import ConfigError

#: (m) the widest out-of-bounds margin a training may add (the bundled tracks' boxes span 2-85 m)
MAX_BOUNDS_MARGIN = 100.0


def _is_int(value) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _is_real(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


@dataclass(frozen=True)
class TrainConfig(ConfigFile):
    """PPO on the racing env. Defaults are tuned for a 2-core CPU (docs/learning.md says why).

    Attributes:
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
    n_envs: int = 512
    n_steps: int = 64
    batch_size: int = 8192
    n_epochs: int = 5
    learning_rate: float = 1e-3
    final_learning_rate: float | None = 1e-4
    gamma: float = 0.999
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    net_arch: tuple[int, ...] = (64, 64, 64)
    log_std_init: float = 0.0
    hover_bias: bool = False
    normalize_obs: bool = True
    start_random: bool | None = True
    random_gate: float = 1.0
    bounds_margin: tuple[float, float, float] = (2.0, 2.0, 4.5)
    threads: int | str = "auto"
    keep_best_every: int | None = None
    tensorboard: str | None = None
    backend: str = "auto"

    def __post_init__(self):
        try:
            object.__setattr__(self, "net_arch", tuple(int(v) for v in self.net_arch))
            object.__setattr__(self, "bounds_margin", tuple(float(v) for v in self.bounds_margin))
            float(self.random_gate)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"net_arch, bounds_margin and random_gate must be numbers ({exc})") from None
        if len(self.bounds_margin) != 3:
            raise ConfigError(f"bounds_margin must be 3 margins (x, y, z) in m, got {list(self.bounds_margin)}")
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
        return replace(self, **kw)
