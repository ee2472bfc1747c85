"""The data behind the report figures of evolution runs, extracted from run stores by pure functions.

`load_run` takes one snapshot of a run store (it works while the run is still going); every
other function here is a pure function of such snapshots, so the numbers each figure plots
can be tested exactly. Generation-indexed series are (R, G) matrices with NaN where a row has
no value (a run that has not reached generation g, an untrained body, an undefined metric),
plus a 95 % t-band over the rows (`hexsitl.reports.stats.t_band`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from pathlib import Path

import numpy as np

from hexsitl import layout
from hexsitl.errors import RunStoreError
from hexsitl.evolution.config import EvolutionConfig
from hexsitl.evolution.records import GenerationRecord, IndividualRecord, TrainingRecord
from hexsitl.evolution.task import TaskKind
from hexsitl.reports.stats import Band, t_band

#: learning-dynamics metrics plotted over generations: field -> (title, unit)
DYNAMICS_METRICS = {
    "max_reward": ("maximum reward", "reward"),
    "learning_speed": ("learning speed", "reward / episode"),
    "stability": ("stability (mean |first difference|)", "reward / episode"),
    "t_b_steps": ("time of fastest learning progress", "env steps"),
}


@dataclass(frozen=True)
class RunData:
    """A snapshot of one evolution run store.

    Attributes:
        name: label of the run in reports (its folder name, made unique by `load_runs`).
        path: the run folder.
        config: the run's EvolutionConfig.
        status: the store's status ("running", "finished", ...).
        generations: closed generations, in order.
        individuals: id -> IndividualRecord.
        trainings: key -> TrainingRecord ("ind/00017", "baseline/0", "fresh-best/2", ...).
        curves: key -> (episode rewards (T,), episode-end env steps (T,)) of the trainings
            the reward-curve figure needs (best body and baselines).
        baseline: the baseline body's meta data (name, propeller, genome).
    """

    name: str
    path: Path
    config: EvolutionConfig
    status: str | None
    generations: tuple[GenerationRecord, ...]
    individuals: dict
    trainings: dict
    curves: dict
    baseline: dict

    @property
    def best_id(self) -> int | None:
        """Id of the best body of the last closed generation, None before generation 0 closes."""
        return self.generations[-1].population[0] if self.generations else None

    def training_of(self, individual: int) -> TrainingRecord | None:
        return self.trainings.get(f"ind/{individual:05d}")


def load_run(run_dir, name: str | None = None) -> RunData:
    """Read one run store (read-only) into a RunData."""
    from hexsitl.evolution.store import RunStore

    run_dir = Path(run_dir)
    with RunStore.open(run_dir, readonly=True) as store:
        gens = tuple(store.generations())
        individuals = {r.id: r for r in store.individuals()}
        trainings = {t.key: t for t in store.trainings()}
        best = gens[-1].population[0] if gens else None
        wanted = [k for k, t in trainings.items() if t.kind != TaskKind.INDIVIDUAL.value
                  or (best is not None and t.individual == best)]
        curves = {k: store.curve(k) for k in wanted if trainings[k].trained}
        curves = {k: c for k, c in curves.items() if c[0].size}  # an optimal-fitness solve has no episodes
        return RunData(name=name or run_dir.resolve().name, path=store.run_dir, config=store.config,
                       status=store.meta("status"), generations=gens, individuals=individuals,
                       trainings=trainings, curves=curves, baseline=store.meta("baseline") or {})


def load_runs(run_dirs) -> list[RunData]:
    """Load several runs, naming each by its folder (parent/folder where folder names repeat)."""
    paths = [Path(p).resolve() for p in run_dirs]
    if not paths:
        raise RunStoreError("no run given")
    if len(set(paths)) != len(paths):
        raise RunStoreError("the same run is given twice")
    for p in paths:
        if (p / layout.COMPARE_CONFIG).is_file():
            report = p / layout.REPORT_DIR / layout.REPORT_HTML
            raise RunStoreError(f"{p} is a comparison, not an evolution run; its report is "
                                f"{report} (rewrite it with: hexsitl compare --resume {p})")
    names = [p.name for p in paths]
    names = [f"{p.parent.name}/{p.name}" if names.count(p.name) > 1 else p.name for p in paths]
    return [load_run(p, n) for p, n in zip(paths, names)]


def group_by_track(runs) -> dict[str, list[RunData]]:
    """Runs grouped by their track setting, in first-seen order (series mix no tracks)."""
    groups: dict[str, list[RunData]] = {}
    for run in runs:
        groups.setdefault(run.config.track, []).append(run)
    return groups


# ---- per-generation series ---------------------------------------------------------------------
@dataclass(frozen=True)
class GenerationSeries:
    """One quantity per generation over several sample rows, with its 95 % band over the rows.

    Attributes:
        title, unit: what is plotted.
        generations: (G,) generation numbers 0..G-1.
        values: (R, G) one row per sample (a run, or an individual), NaN where missing.
        rows: (R,) label of each row ("run" or "run#slot").
        across: "runs" or "individuals": what the rows (and so the band) are.
        band: t_band(values).
    """

    title: str
    unit: str
    generations: np.ndarray
    values: np.ndarray
    rows: tuple[str, ...]
    across: str
    band: Band

    def to_dict(self) -> dict:
        return {"title": self.title, "unit": self.unit, "generations": self.generations.tolist(),
                "values": [[None if not math.isfinite(v) else float(v) for v in row] for row in self.values],
                "rows": list(self.rows), "across": self.across, "band": self.band.to_dict()}


class Across(str, Enum):
    """What the rows of a dynamics series are: one per run (population mean) or one per body."""

    RUNS = "runs"
    INDIVIDUALS = "individuals"
    default = "runs"


class Members(str, Enum):
    """Which bodies of generation g a dynamics value describes."""

    POPULATION = "population"  #: the mu survivors after generation g (those of the fitness curves)
    NEWBORN = "newborn"  #: the bodies born in generation g (initial population, then offspring)
    default = "population"


def _series(title, unit, rows, labels, across) -> GenerationSeries:
    width = max((len(r) for r in rows), default=0)
    values = np.full((len(rows), width), np.nan)
    for i, row in enumerate(rows):
        values[i, : len(row)] = row
    return GenerationSeries(title, unit, np.arange(width), values, tuple(labels), across, t_band(values))


def fitness_series(runs) -> dict[str, GenerationSeries]:
    """Mean and max fitness (gates) of the population after each generation, one row per run.

    Returns {"mean_fitness": ..., "max_fitness": ...}; the values are the generation records'
    mean_fitness and best_fitness.
    """
    runs = list(runs)
    labels = [r.name for r in runs]
    return {
        "mean_fitness": _series("mean fitness of the population", "gates",
                                [[g.mean_fitness for g in r.generations] for r in runs], labels, "runs"),
        "max_fitness": _series("max fitness of the population", "gates",
                               [[g.best_fitness for g in r.generations] for r in runs], labels, "runs"),
    }


def diversity_series(runs) -> GenerationSeries:
    """The paper's diversity Div of the population after each generation, one row per run."""
    runs = list(runs)
    return _series("diversity of the population", "edit distance",
                   [[g.diversity for g in r.generations] for r in runs], [r.name for r in runs], "runs")


def _members(run: RunData, generation: GenerationRecord, members: Members) -> list[int]:
    if members is Members.POPULATION:
        return list(generation.population)
    return sorted(i for i, r in run.individuals.items() if r.generation == generation.generation)


def _metric(run: RunData, individual: int, metric: str) -> float:
    t = run.training_of(individual)
    value = None if t is None or not t.trained or not t.dynamics else t.dynamics.get(metric)
    return math.nan if value is None else float(value)


def dynamics_series(runs, metric: str, across: Across | str = Across.RUNS,
                    members: Members | str = Members.POPULATION) -> GenerationSeries:
    """A learning-dynamics metric (DYNAMICS_METRICS) of the bodies of each generation.

    across="runs": one row per run, the mean over the generation's members (members without
    a value, e.g. untrained bodies or an undefined learning speed, are left out; NaN if none).
    across="individuals": one row per member slot of each run (slot k of the population is its
    k-th best body; of newborns, the k-th born), for a band when there is a single run.
    """
    if metric not in DYNAMICS_METRICS:
        raise KeyError(f"unknown learning-dynamics metric {metric!r}; choose from {sorted(DYNAMICS_METRICS)}")
    across, members = Across(getattr(across, "value", across)), Members(getattr(members, "value", members))
    title, unit = DYNAMICS_METRICS[metric]
    rows, labels = [], []
    for run in runs:
        per_gen = [[_metric(run, i, metric) for i in _members(run, g, members)] for g in run.generations]
        if across is Across.RUNS:
            rows.append([float(np.nanmean(v)) if np.isfinite(v).any() else math.nan
                         for v in map(np.array, per_gen)])
            labels.append(run.name)
        else:
            slots = max((len(v) for v in per_gen), default=0)
            for k in range(slots):
                rows.append([v[k] if k < len(v) else math.nan for v in per_gen])
                labels.append(f"{run.name}#{k}")
    return _series(title, unit, rows, labels, across.value)


# ---- best bodies -------------------------------------------------------------------------------
@dataclass(frozen=True)
class BestBody:
    """The best body of a run (first of the last closed generation's population).

    Attributes:
        run: run name. individual, generation: its id and birth generation.
        genome: (n, 6) genome (m, rad, {0, 1}). propeller: propeller table key.
        fitness: gates in its evaluation during the run.
        fresh_fitness: gates of its fresh-seed retrainings (may be empty).
        baseline_fitness: gates of the baseline trainings during the run.
        fresh_baseline_fitness: gates of the baseline's fresh-seed retrainings.
        hover: the stored hover-test result of the body (JSON data, as the run's test gave it).
        fresh_initial_fitness: gates of the fresh-seed retrainings of generation 0's best body
            (fresh_initial_best; empty when not run or when it is this body).
    """

    run: str
    individual: int
    generation: int
    genome: np.ndarray
    propeller: str
    fitness: float
    fresh_fitness: tuple[float, ...]
    baseline_fitness: tuple[float, ...]
    fresh_baseline_fitness: tuple[float, ...]
    hover: dict
    fresh_initial_fitness: tuple[float, ...] = ()

    def airframe(self):
        from hexsitl.models.airframe import Airframe

        return Airframe.from_genome(self.genome, self.propeller, name=f"{self.run} ind{self.individual:05d}")


def _fitness_of(run: RunData, kind: TaskKind) -> tuple[float, ...]:
    rows = sorted((t for t in run.trainings.values() if t.kind == kind.value), key=lambda t: t.replicate)
    return tuple(float(t.fitness) for t in rows)


def best_body(run: RunData) -> BestBody | None:
    """The run's best body, or None while no generation has closed."""
    best = run.best_id
    if best is None:
        return None
    rec: IndividualRecord = run.individuals[best]
    t = run.training_of(best)
    return BestBody(run=run.name, individual=best, generation=rec.generation, genome=rec.genome,
                    propeller=run.config.propeller, fitness=math.nan if t is None else float(t.fitness),
                    fresh_fitness=_fitness_of(run, TaskKind.FRESH_BEST),
                    baseline_fitness=_fitness_of(run, TaskKind.BASELINE),
                    fresh_baseline_fitness=_fitness_of(run, TaskKind.FRESH_BASELINE), hover=rec.hover or {},
                    fresh_initial_fitness=_fitness_of(run, TaskKind.FRESH_FIRST))


def genome_table(genome) -> list[dict]:
    """One row per arm: l (mm), psi_a, theta_a, psi_m, theta_m (deg) and spin ("cw"/"ccw")."""
    g = np.asarray(genome, dtype=float)
    return [{"arm": i, "l_mm": 1000.0 * a[0], "psi_a_deg": math.degrees(a[1]),
             "theta_a_deg": math.degrees(a[2]), "psi_m_deg": math.degrees(a[3]),
             "theta_m_deg": math.degrees(a[4]), "spin": "cw" if a[5] > 0.5 else "ccw"}
            for i, a in enumerate(g)]


def hover_summary(airframe, mode: str = "free") -> dict:
    """The hover solution of a body as the report shows it (hexsitl.models.hover, JSON data)."""
    from hexsitl.models.hover import hover

    return hover(airframe, mode=mode).to_dict()


__all__ = ["Across", "BestBody", "DYNAMICS_METRICS", "GenerationSeries", "Members", "RunData", "best_body",
           "diversity_series", "dynamics_series", "fitness_series", "genome_table", "group_by_track",
           "hover_summary", "load_run", "load_runs"]
