"""Stand-ins for the evolution tests: a deterministic fake trainer and hover test (plugin hooks).

Selected with ``--evaluator test_evolution_standin:evaluate --hover-test
test_evolution_standin:hover`` (the tests folder on PYTHONPATH). Environment variables:
HEXSITL_STANDIN_SLEEP (seconds per training, split around a half-written artefact) and
HEXSITL_STANDIN_LOG (a file each training appends "start KEY PID" and "end KEY PID" to),
HEXSITL_STANDIN_FAIL (the key of a training that raises).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hexsitl.evolution.task import IndividualOutcome, IndividualTask


@dataclass(frozen=True)
class StandinHover:
    feasible: bool
    mode: str
    uprightness: float

    def to_dict(self) -> dict:
        return {"feasible": self.feasible, "mode": self.mode, "uprightness": self.uprightness}


def uprightness(axes: np.ndarray) -> float:
    """Mean of the upward (-z) components of the thrust axes: 1 for a flat multirotor."""
    return float(-np.asarray(axes)[:, 2].mean())


def hover(airframe, mode: str = "free") -> StandinHover:
    """Feasible when the thrust axes point up on average by at least 0.2."""
    u = uprightness(airframe.motor_axes)
    return StandinHover(u >= 0.2, mode, u)


def hover_lottery(airframe, mode: str = "free") -> StandinHover:
    """Feasible for about two bodies in three, by a checksum of the genome (deterministic)."""
    import zlib

    lucky = zlib.crc32(np.ascontiguousarray(airframe.genome).tobytes()) % 3 != 0
    return StandinHover(bool(lucky), mode, uprightness(airframe.motor_axes))


def _log(line: str) -> None:
    path = os.environ.get("HEXSITL_STANDIN_LOG")
    if path:
        with open(path, "a") as fh:
            fh.write(line + "\n")
            fh.flush()


def evaluate(task: IndividualTask) -> IndividualOutcome:
    """Fitness = a deterministic function of the genome and the seed (a few gates)."""
    from hexsitl.models.airframe import motor_geometry

    _log(f"start {task.key} {os.getpid()}")
    if task.key == os.environ.get("HEXSITL_STANDIN_FAIL"):
        raise RuntimeError(f"stand-in told to fail on {task.key}")
    sleep = float(os.environ.get("HEXSITL_STANDIN_SLEEP", "0"))
    out = Path(task.out_dir)
    (out / "model.zip").write_bytes(b"half")  # a half-written artefact until the end
    time.sleep(sleep)
    g = task.genome_array()
    _, axes, _ = motor_geometry(g)
    rng = np.random.default_rng(task.seed)
    score = 12.0 * uprightness(axes) + 4.0 * (g[:, 0].mean() - 0.09) / 0.31 + rng.normal(0.0, 1.0)
    inherited = b""
    if task.warm_start is not None:  # inheritance: the parent's policy is worth one gate
        inherited = (Path(task.warm_start) / "model.zip").read_bytes()
        score += 1.0
    gates = int(max(0.0, round(score)))
    n = 60
    rewards = gates * np.minimum(np.arange(n) / 20.0, 1.0) + rng.normal(0.0, 0.1, n)
    steps = np.cumsum(rng.integers(100, 1200, n))
    policy = f"policy {task.key} seed {task.seed}".encode()
    (out / "model.zip").write_bytes(policy + (b" warm from " + inherited if inherited else b""))
    np.savez(out / "normalisation.npz", mean=np.zeros(16), var=np.ones(16))
    (out / "episodes.csv").write_text("reward,step\n" + "".join(f"{r!r},{s}\n" for r, s in zip(rewards, steps)))
    _log(f"end {task.key} {os.getpid()}")
    return IndividualOutcome(
        fitness=float(gates), gates=gates, lap_time=None, max_reward=float(rewards.max()),
        crashed=bool(gates < 3), steps=int(steps[-1]), train_seconds=sleep, eval_seconds=0.0,
        episode_rewards=rewards, episode_steps=steps, model_path=str(out / "model.zip"),
        normalisation_path=str(out / "normalisation.npz"),
        extra={"standin": True, "secondary": float(score), "task_steps": task.steps,
               "warm_start": task.warm_start is not None, "warm_from": task.warm_from})


def test_standin_is_deterministic(tmp_path):
    from hexsitl.models.genome import standard_genome

    def task(folder):
        folder.mkdir()
        genome = tuple(map(tuple, standard_genome()))
        return IndividualTask("ind/00000", "individual", 0, genome, "5in", "x", 7, 100, "realistic", 1,
                              "", str(folder))

    a, b = evaluate(task(tmp_path / "a")), evaluate(task(tmp_path / "b"))
    assert a.fitness == b.fitness and np.array_equal(a.episode_rewards, b.episode_rewards)
    assert (tmp_path / "a" / "model.zip").read_bytes() == b"policy ind/00000 seed 7"
