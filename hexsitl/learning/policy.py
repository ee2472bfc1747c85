"""Policies as plain callables: raw observations (N, 16) -> motor commands (N, n) in [0, 1]."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hexsitl.actions import ACTION_RANGE, actions_to_commands
from hexsitl.errors import TrainingError
from hexsitl.learning import artifacts as art
from hexsitl.observation import OBS_SIZE


class SB3Policy:
    """The deterministic action of a trained SB3 model with its observation normalisation."""

    def __init__(self, run_dir):
        from stable_baselines3 import PPO

        run_dir = art.check_run_dir(run_dir)
        try:
            self.model = PPO.load(run_dir / art.MODEL, device="cpu")
        except Exception as exc:  # SB3 raises many types for a damaged zip
            raise TrainingError(f"{run_dir / art.MODEL}: cannot load the model ({exc})") from None
        self.norm = self._normalisation(run_dir)
        self.run_dir = Path(run_dir)

    def _normalisation(self, run_dir: Path):
        """The folder's normalisation.npz, checked against the model's observation size."""
        path = run_dir / art.NORMALISATION
        if not path.is_file():
            raise TrainingError(f"{run_dir}: not a trained policy folder (missing {art.NORMALISATION})")
        norm = art.Normalisation.load(path)
        size = self.model.observation_space.shape
        if size != (OBS_SIZE,) or norm.mean.shape != size:
            raise TrainingError(f"{run_dir}: the model observes {size} and the normalisation has "
                                f"{norm.mean.shape}; hexsitl policies observe ({OBS_SIZE},)")
        return norm

    def actions(self, obs: np.ndarray) -> np.ndarray:
        """Raw observations (N, 16) -> deterministic actions (N, n) in [-1, 1] (clipped)."""
        import torch

        x = self.norm.apply(obs) if self.norm is not None else obs
        with torch.no_grad():
            t = torch.as_tensor(np.asarray(x, dtype=np.float32))
            a = self.model.policy._predict(t, deterministic=True).numpy()
        return np.clip(a, *ACTION_RANGE)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Raw observations (N, 16) -> motor commands (N, n) in [0, 1] (hexsitl.actions)."""
        return actions_to_commands(self.actions(obs))


def load_policy(path):
    """A training folder (SB3) or an .onnx file, as a commands callable."""
    path = Path(path)
    if path.suffix == ".onnx":
        from hexsitl.exporters.onnx_policy import OnnxPolicy

        return OnnxPolicy(path)
    return SB3Policy(path)
