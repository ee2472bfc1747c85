"""Shared fixtures: a tiny trained policy folder (seconds of PPO) reused across test modules."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("OMP_NUM_THREADS", "1")


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory):
    """A real but tiny training folder: 4096 PPO steps of the hexacopter on circle (paper physics)."""
    from hexsitl.learning import TrainConfig, train

    out = tmp_path_factory.mktemp("tiny_run") / "run"
    cfg = TrainConfig(steps=4096, n_envs=32, n_steps=64, batch_size=512, n_epochs=1, physics="paper", seed=3)
    train("hexacopter", "circle", cfg, out)
    return out
