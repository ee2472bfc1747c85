"""The SB3 policy loader: a trained PPO model and its observation normalisation as a commands callable.

A policy is a plain callable: raw observations (N, 16) -> motor commands (N, n) in [0, 1]. This
module knows the two files of an SB3 policy (the model zip and the normalisation it observes
through) but not the training folder they lie in: hexsitl.learning opens a folder
(`hexsitl.learning.evaluate.trained_policy`, `load_policy`). stable-baselines3 and torch (the
"train" extra) are imported only when a model is loaded or run.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

import numpy as np

from hexsitl.actions import ACTION_RANGE, actions_to_commands
from hexsitl.errors import TrainingError
from hexsitl.observation import OBS_SIZE


class ObservationNormalisation(Protocol):
    """clip((obs - mean) / sqrt(var + eps), -clip, clip): hexsitl.learning.artifacts.Normalisation."""

    @property
    def mean(self) -> np.ndarray: ...  # (16,)

    @property
    def var(self) -> np.ndarray: ...  # (16,)

    @property
    def clip(self) -> float: ...

    @property
    def eps(self) -> float: ...

    def apply(self, obs: np.ndarray) -> np.ndarray: ...


def load_model(model_path):
    """The PPO model in the zip at `model_path`, on the CPU (TrainingError naming the file if damaged)."""
    from stable_baselines3 import PPO  # lazy: the "train" extra (torch)

    try:
        return PPO.load(Path(model_path), device="cpu")
    except Exception as exc:  # SB3 raises many types for a damaged zip
        raise TrainingError(f"{model_path}: cannot load the model ({exc})") from None


class SB3Policy:
    """The deterministic action of a trained SB3 model with its observation normalisation.

    Args:
        model: a PPO model (`load_model`).
        norm: the normalisation the model observes through (checked against its observation size).
        source: the folder or file to name in errors.
    """

    def __init__(self, model, norm: ObservationNormalisation, source):
        self.model, self.source = model, Path(source)
        size = self.model.observation_space.shape
        if size != (OBS_SIZE,) or norm.mean.shape != size:
            raise TrainingError(f"{self.source}: the model observes {size} and the normalisation has "
                                f"{norm.mean.shape}; hexsitl policies observe ({OBS_SIZE},)")
        self.norm = norm

    @property
    def n_act(self) -> int:
        """Motor commands per observation (the model's action size)."""
        shape = self.model.action_space.shape
        assert shape is not None  # a Box action space
        return int(shape[0])

    def actions(self, obs: np.ndarray) -> np.ndarray:
        """Raw observations (N, 16) -> deterministic actions (N, n) in [-1, 1] (clipped)."""
        import torch  # lazy: the "train" extra

        x = self.norm.apply(obs)
        with torch.no_grad():
            t = torch.as_tensor(np.asarray(x, dtype=np.float32))
            a = self.model.policy._predict(t, deterministic=True).numpy()
        return np.clip(a, *ACTION_RANGE)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Raw observations (N, 16) -> motor commands (N, n) in [0, 1] (hexsitl.actions)."""
        return actions_to_commands(self.actions(obs))
