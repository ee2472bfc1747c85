"""PPO training and evaluation of a body on a track (the per-individual step of evolution)."""

from hexsitl.learning.config import TrainConfig
from hexsitl.learning.evaluate import EvalResult, evaluate
from hexsitl.learning.train import TrainResult, train

__all__ = ["TrainConfig", "TrainResult", "EvalResult", "train", "evaluate"]
