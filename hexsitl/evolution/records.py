"""Read-only views of run-store rows: individuals, trainings and generations, with shapes and units."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class IndividualRecord:
    """One body of the run.

    Attributes:
        id: individual id (0..mu-1 initial, then lambda per generation).
        generation: generation it was born in (0 = initial population).
        slot: index among the bodies of its generation.
        parent: parent id, None for the initial population.
        genome: (n, 6) genome (m, rad, {0, 1}).
        attempts: draws used to make it.
        mutation: {arm, gene, old, new} of an offspring, else None.
        repair: list of repair moves {arm, gene, old, new}.
        feasible: hover test verdict.
        hover: the hover test's result (JSON data).
        novelty: novelty against the population it was born into (dimensionless).
    """

    id: int
    generation: int
    slot: int
    parent: int | None
    genome: np.ndarray
    attempts: int
    mutation: dict | None
    repair: list
    feasible: bool
    hover: dict
    novelty: float | None


@dataclass(frozen=True)
class TrainingRecord:
    """One finished training (or a fitness-0 verdict without training).

    Attributes:
        key: "ind/00017", "baseline/0", "fresh-best/2", "fresh-baseline/2".
        kind: TaskKind value.
        individual: individual id or None (baseline).
        replicate: replicate index (baseline and fresh-seed trainings), else None.
        genome: (n, 6) genome trained.
        seed: training seed.
        trained: False when the body failed the hover test and got fitness 0 untrained.
        fitness: gates passed in the 12 s evaluation.
        gates, lap_time (s or None), max_reward, crashed: evaluation details.
        steps: env steps trained.
        out_dir, model_path, normalisation_path: paths relative to the run folder (or None).
        dynamics: learning-dynamics metrics (hexsitl.metrics.learning) or None.
        extra: evaluator-specific JSON data.
        train_seconds, eval_seconds, seconds: wall times (s); host, pid: where it ran.
        finished: UTC timestamp of the record.
    """

    key: str
    kind: str
    individual: int | None
    replicate: int | None
    genome: np.ndarray
    seed: int
    trained: bool
    fitness: float
    gates: int | None
    lap_time: float | None
    max_reward: float | None
    crashed: bool | None
    steps: int | None
    out_dir: str | None
    model_path: str | None
    normalisation_path: str | None
    dynamics: dict | None
    extra: dict
    train_seconds: float | None
    eval_seconds: float | None
    seconds: float | None
    host: str | None
    pid: int | None
    finished: str


@dataclass(frozen=True)
class GenerationRecord:
    """The surviving population after one generation.

    Attributes:
        generation: 0 = initial population, then 1..generations.
        population: (mu,) individual ids, best first.
        fitness: (mu,) their fitness, same order.
        best_fitness, mean_fitness: of the population (gates).
        diversity: the paper's Div of the population (dimensionless).
        novelty: mean novelty of the generation's new bodies against the parents.
        finished: UTC timestamp.
    """

    generation: int
    population: tuple[int, ...]
    fitness: tuple[float, ...]
    best_fitness: float
    mean_fitness: float
    diversity: float
    novelty: float | None
    finished: str


__all__ = ["GenerationRecord", "IndividualRecord", "TrainingRecord"]
