"""The records that travel between the run and its workers: one training task and its outcome.

Both are plain data (picklable, no callables), so they cross process and Ray boundaries and
a plugin evaluator (`--evaluator module:function`) needs nothing but this module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import numpy as np

from hexsitl.evolution.seeds import Stream, derive_seed


class TaskKind(str, Enum):
    """What a training is for."""

    INDIVIDUAL = "individual"  #: an evolved body (initial population or offspring)
    BASELINE = "baseline"  #: the standard body, same budget, during the run
    FRESH_BEST = "fresh-best"  #: the best body retrained from scratch with a fresh seed
    FRESH_BASELINE = "fresh-baseline"  #: the baseline retrained with the same fresh seed
    FRESH_FIRST = "fresh-first"  #: the best body of generation 0 retrained with the same fresh seed


@dataclass(frozen=True)
class IndividualTask:
    """One training plus evaluation to run.

    Attributes:
        key: unique name in the run, e.g. "ind/00017", "baseline/0", "fresh-best/2".
        kind: TaskKind value.
        individual: individual id (None for the baseline).
        genome: (n, 6) as nested tuples (m, rad, {0, 1}).
        propeller: propeller table key.
        name: airframe name to give the body.
        seed: training seed (derived from the run seed and the key).
        steps: PPO environment-step budget.
        physics: "realistic" or "paper".
        threads: torch/simulator threads of this training.
        track_toml: the run's track as TOML text (workers on other machines need no file).
        out_dir: empty folder the training writes its artefacts into.
        train_options: extra TrainConfig fields as (name, value) pairs.
        crash_means_zero: a crash scores 0 gates (the public code's rule).
        repeats: independent trainings of the body (seeds: `repeat_seed`); the fitness is
            the mean of their gates, the kept policy the best of them.
        warm_start: a trained policy folder to start PPO from (inheritance), or None (cold); for
            an optimal-fitness solve, the parent's solve folder its solve starts from.
        warm_from: the run key of the training that folder belongs to (e.g. "ind/00003").
        evaluator: "module:function" that runs this task instead of the run's evaluator (the
            optimal-fitness solve of a search task), or None.
    """

    key: str
    kind: str
    individual: int | None
    genome: tuple
    propeller: str
    name: str
    seed: int
    steps: int
    physics: str
    threads: int
    track_toml: str
    out_dir: str
    train_options: tuple = ()
    crash_means_zero: bool = False
    repeats: int = 1
    warm_start: str | None = None
    warm_from: str | None = None
    evaluator: str | None = None

    def repeat_seed(self, repeat: int) -> int:
        """Training seed of repeat `repeat` (repeat 0 uses the task's own seed)."""
        if repeat == 0:
            return self.seed
        return derive_seed(self.seed, Stream.REPEAT, repeat)

    def genome_array(self) -> np.ndarray:
        """The genome as a (n, 6) float64 array."""
        return np.array(self.genome, dtype=float)

    def train_config_kwargs(self) -> dict:
        """Keyword arguments of hexsitl.learning.TrainConfig for this training."""
        extra = {k: list(v) if isinstance(v, tuple) else v for k, v in self.train_options}
        return {"steps": self.steps, "seed": self.seed, "physics": self.physics,
                "threads": self.threads, **extra}


@dataclass(frozen=True)
class IndividualOutcome:
    """What an evaluator returns for one task.

    Attributes:
        fitness: gates passed in the evaluation rollout (the paper's fitness); with
            repeats, their mean.
        gates: gates passed.
        lap_time: s, None when no lap was completed.
        max_reward: best training-episode return (None if unknown).
        crashed: the evaluation rollout ended in a crash.
        steps: environment steps actually trained.
        train_seconds, eval_seconds: wall time (s).
        episode_rewards: (T,) training episode returns in the order the episodes ended.
        episode_steps: (T,) env step at which each training episode ended.
        model_path, normalisation_path: artefact files (inside the task's out_dir) or None.
        extra: JSON-ready evaluator-specific details. The production evaluator puts the
            tie-break score there as "secondary" (the evaluation flight's return, mean over
            repeats; see hexsitl.evolution.operators).
    """

    fitness: float
    gates: int
    lap_time: float | None
    max_reward: float | None
    crashed: bool
    steps: int
    train_seconds: float
    eval_seconds: float
    episode_rewards: np.ndarray
    episode_steps: np.ndarray
    model_path: str | None = None
    normalisation_path: str | None = None
    extra: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Finished:
    """An outcome as the worker wrapper returns it: plus metrics, host and shipped artefacts.

    Paths in `outcome` are relative to the task's out_dir. `artefacts` holds the zipped
    out_dir when the worker trained on another machine (Ray), else None.
    """

    outcome: IndividualOutcome
    dynamics: dict | None
    host: str
    pid: int
    seconds: float
    artefacts: bytes | None = None


def to_jsonable(value: Any) -> Any:
    """Plain JSON data from nested dicts/lists/tuples/numpy values; NaN and inf become None."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, Enum):
        return to_jsonable(value.value)
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if value is None or isinstance(value, str):
        return value
    return str(value)


__all__ = ["Finished", "IndividualOutcome", "IndividualTask", "TaskKind", "to_jsonable"]
