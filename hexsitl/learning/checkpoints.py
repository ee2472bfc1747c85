"""Fitness of the policy being trained, measured at wall-clock checkpoints (learning-curve benchmarks)."""

from __future__ import annotations

import time

import numpy as np


class LivePolicy:
    """The deterministic commands of an SB3 model mid-training, with the live normalisation."""

    def __init__(self, model, venv):
        self.model, self.venv = model, venv

    def __call__(self, obs):
        import torch

        x = self.venv.normalize_obs(obs) if hasattr(self.venv, "normalize_obs") else obs
        with torch.no_grad():
            a = self.model.policy._predict(torch.as_tensor(np.asarray(x, np.float32)), deterministic=True).numpy()
        return np.clip((np.clip(a, -1, 1) + 1.0) / 2.0, 0.0, 1.0)


def checkpoint_callback(airframe, track, physics: str, every_seconds: float, records: list,
                        stop_after_seconds: float | None = None):
    """An SB3 callback appending (train_seconds, steps, gates) every `every_seconds` of training.

    Evaluation time is excluded from the training clock; training stops after
    `stop_after_seconds` of it (None: the step budget decides).
    """
    from stable_baselines3.common.callbacks import BaseCallback

    from hexsitl.env.config import EnvConfig, StartConfig
    from hexsitl.learning.evaluate import rollout
    from hexsitl.models.dynamics import PhysicsConfig

    env_config = EnvConfig(physics=PhysicsConfig(physics), start=StartConfig(enabled=False))

    class Checkpoints(BaseCallback):
        def _on_training_start(self):
            self.t0 = time.time()
            self.paused = 0.0
            self.next = every_seconds

        def _record(self, elapsed):
            t = time.time()
            out, _, _ = rollout(LivePolicy(self.model, self.training_env), airframe, track, env_config)
            records.append((elapsed, int(self.num_timesteps), int(out.ep_gates[0])))
            self.paused += time.time() - t

        def _on_training_end(self):
            self._record(time.time() - self.t0 - self.paused)

        def _on_rollout_end(self):
            elapsed = time.time() - self.t0 - self.paused
            if elapsed >= self.next:
                self._record(elapsed)
                self.next += every_seconds

        def _on_step(self):
            if stop_after_seconds is None or self.n_calls % 8:
                return True
            return time.time() - self.t0 - self.paused < stop_after_seconds

    return Checkpoints()
