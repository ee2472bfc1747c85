"""The generational loop of the (mu + lambda) evolution, resumable at any point from its run store.

The loop is a pure function of the configuration and the records already in the store:

1. generation 0: mu hover-feasible bodies (random, or mutants of a given airframe), trained,
   plus the baseline trainings;
2. generation g = 1..G: lambda offspring bred from the population of g-1 (tournament,
   mutation, repair), trained (or fitness 0 untrained when they fail the hover test; with
   inheritance warm from the parent's kept policy), then truncation of parents + offspring
   to the mu best (ties on gates broken by the evaluation flight's return);
3. the best body of the last population and the baseline (and, with fresh_initial_best, the
   best body of generation 0), each retrained from scratch with K fresh seeds.

Bodies of a generation are written in one transaction before training; each training result
is written in one transaction after its artefact folder is complete; a generation's
population after all its trainings. A resumed run skips everything recorded and reruns the
rest, and because every random draw is keyed by (generation, slot, attempt) or by individual
id, it ends with exactly the result of an uninterrupted run.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hexsitl import layout
from hexsitl.errors import ConfigError, RunStoreError
from hexsitl.evolution.backends import TrainingBackend, make_backend
from hexsitl.evolution.config import DEFAULT_EVALUATOR, OPTIMAL_EVALUATOR, EvolutionConfig, ExecutionConfig
from hexsitl.evolution.evaluator import SECONDARY, check_plugins, load_plugin
from hexsitl.evolution.lock import hold_lock
from hexsitl.evolution.operators import truncation
from hexsitl.evolution.population import breed, draw_initial, individual_id, init_genome
from hexsitl.evolution.records import GenerationRecord
from hexsitl.evolution.seeds import Stream, derive_seed
from hexsitl.evolution.store import RunStore, now, store_path
from hexsitl.evolution.task import IndividualTask, TaskKind
from hexsitl.metrics.morphology import diversity, novelty


@dataclass(frozen=True)
class Progress:
    """A progress report, sent after every recorded training and every closed generation.

    Attributes:
        phase: "initial", "generation", "fresh" or "finished".
        generation: generation being worked on (0 = initial population).
        generations: generations in the run.
        done: trainings recorded (fitness-0 verdicts included); total: the planned maximum.
        best_fitness, mean_fitness: of the last closed generation's population (None before).
        key: the training just recorded, if any.
    """

    phase: str
    generation: int
    generations: int
    done: int
    total: int
    best_fitness: float | None
    mean_fitness: float | None
    key: str | None = None


def _preflight(config: EvolutionConfig) -> None:
    """Fail early: plugins importable, and the real trainer present with valid options."""
    check_plugins(config.evaluator, config.hover_test)
    if config.optimal:
        check_plugins(OPTIMAL_EVALUATOR)
    init_genome(config)  # the airframe of init around:AIRFRAME loads and fits the run
    if config.evaluator == DEFAULT_EVALUATOR:
        from hexsitl.learning import TrainConfig

        try:
            TrainConfig(steps=config.steps, seed=0, physics=config.physics, threads=config.threads,
                        **config.train_options_dict)
        except TypeError as exc:
            raise ConfigError(f"train_options: {exc}") from None


#: which inertia model each physics flies, as recorded in a run's store, checked on resume. Runs made
#: before hexsitl 0.2.0 have no record: their `paper` inertia kept the rods' products of inertia.
STORE_INERTIA_MODELS = {"paper": "public-code, rods' own products dropped", "realistic": "full tensor"}


def _check_inertia_model(store: RunStore) -> None:
    """RunStoreError when resuming would mix two inertia models in one paper-physics run."""
    if store.config.physics != "paper" or store.meta("inertia_model") == STORE_INERTIA_MODELS:
        return
    raise RunStoreError(f"{store.run_dir} was started by a hexsitl older than 0.2.0, whose paper physics "
                        "kept each arm rod's products of inertia; resuming would mix two inertia models in "
                        "one run: start a new run (its records stay readable by report and runs)")


def _check_solver_stack(store: RunStore) -> None:
    """RunStoreError when resuming an optimal-fitness search on another numeric stack than it started
    on: IPOPT's local optima move with the CasADi build (docs/optimal.md, "Determinism"), so its
    fitnesses would mix two solvers. A finished search (only the PPO verdict left) resumes anywhere."""
    recorded = store.meta("stack")
    if not store.config.optimal or recorded is None:
        return
    from hexsitl.optimal.stack import same_stack, solver_stack

    here = solver_stack()
    if same_stack(recorded, here) or len(store.generations()) > store.config.generations:
        return
    raise RunStoreError(f"{store.run_dir}: its optimal-fitness search started on casadi {recorded.get('casadi')}, "
                        f"numpy {recorded.get('numpy')}; this environment has casadi {here['casadi']}, numpy "
                        f"{here['numpy']}, whose solves differ: resume it where those versions are installed "
                        "(pip install casadi==...), or start a new run")


def _check_outcome_stack(store: RunStore, key: str, outcome) -> None:
    """RunStoreError, before it is recorded, for an optimal-fitness outcome solved on another numeric stack
    than the run's (a Ray worker with another CasADi build): one search must not mix two solvers."""
    solved = ((getattr(outcome, "extra", None) or {}).get("optimal") or {}).get("stack")
    recorded = store.meta("stack")
    if solved is None or recorded is None:
        return
    from hexsitl.optimal.stack import same_stack

    if not same_stack(recorded, solved):
        raise RunStoreError(f"{key} was solved on {solved}, but the run records {recorded}: every worker of an "
                            "optimal-fitness search needs the same CasADi and numpy (docs/evolution.md); nothing "
                            "of this solve was recorded, and --resume goes on once the workers match")


def start_run(run_dir, config: EvolutionConfig) -> RunStore:
    """Create a run folder: the store, config.toml, the track and the baseline body."""
    from hexsitl.models.airframe import Airframe
    from hexsitl.tracks import Track

    run_dir = Path(run_dir)
    if store_path(run_dir).exists():
        raise RunStoreError(f"{run_dir} already holds a run; resume it with --resume {run_dir}")
    _preflight(config)
    track = Track.load(config.track)
    baseline = Airframe.load(config.baseline)
    run_dir.mkdir(parents=True, exist_ok=True)
    track.save(run_dir / layout.TRACK)
    baseline.save(run_dir / layout.BASELINE)
    if config.init_airframe is not None:  # the start body travels with the run (resumes elsewhere)
        Airframe.load(config.init_airframe).save(run_dir / layout.INIT_AIRFRAME)
    config.save(run_dir / layout.RUN_CONFIG)
    store = RunStore.create(run_dir, config)
    store.set_meta("inertia_model", STORE_INERTIA_MODELS)
    store.set_meta("baseline", {"name": baseline.name, "propeller": baseline.propeller.name,
                                "genome": baseline.genome.tolist()})
    return store


class _Loop:
    """One session of a run: drives the store to completion through a backend."""

    #: where the trainings run (set by run_evolution before `drive`)
    backend: TrainingBackend

    def __init__(self, store: RunStore, execution: ExecutionConfig, on_progress):
        self.store, self.cfg, self.execution = store, store.config, execution
        self.on_progress = on_progress or (lambda p: None)
        self.run_dir = store.run_dir
        self.track_toml = (self.run_dir / layout.TRACK).read_text(encoding="utf-8")
        self.baseline = store.meta("baseline")
        self._hover = None
        self.phase, self.generation = "initial", 0
        self.done = len(store.training_keys())

    @property
    def hover_fn(self):
        if self._hover is None:
            self._hover = load_plugin(self.cfg.hover_test, "hover test")
        return self._hover

    # ---- progress ------------------------------------------------------------------------
    def report(self, key: str | None = None) -> None:
        gens = self.store.generations()
        last = gens[-1] if gens else None
        self.on_progress(Progress(self.phase, self.generation, self.cfg.generations, self.done,
                                  self.cfg.total_trainings, None if last is None else last.best_fitness,
                                  None if last is None else last.mean_fitness, key))

    # ---- tasks ---------------------------------------------------------------------------
    def task(self, kind: TaskKind, key: str, genome, individual: int | None, seed: int,
             propeller: str, name: str, warm: tuple[str, str] | None = None) -> IndividualTask:
        """One training. Fresh-seed retrainings are single cold trainings at the cold budget;
        the others train `repeats` times, warm ones (warm = (parent key, its policy folder))
        for inherit_steps."""
        cfg = self.cfg
        fresh = kind in (TaskKind.FRESH_BEST, TaskKind.FRESH_BASELINE, TaskKind.FRESH_FIRST)
        solve = cfg.optimal and not fresh  # the search's tasks solve; the verdict trains
        return IndividualTask(
            key=key, kind=kind.value, individual=individual,
            genome=tuple(tuple(float(v) for v in arm) for arm in np.asarray(genome)),
            propeller=propeller, name=name, seed=seed,
            steps=cfg.inherit_steps if warm else cfg.steps, physics=cfg.physics,
            threads=cfg.threads, track_toml=self.track_toml, out_dir=str(self.run_dir.resolve() / key),
            train_options=cfg.train_options, crash_means_zero=cfg.crash_means_zero,
            repeats=1 if fresh else cfg.repeats,
            warm_from=warm[0] if warm else None, warm_start=warm[1] if warm else None,
            evaluator=OPTIMAL_EVALUATOR if solve else None)

    def warm_source(self, rec, recorded: dict) -> tuple[str, str] | None:
        """(parent's training key, its kept policy folder) for an inheriting offspring, else None.

        `recorded`: {individual id: TrainingRecord} of the bodies trained so far. None also when
        the parent has no policy (it failed the hover test, fitness 0): the child then trains
        cold at the cold budget. With fitness optimal every child's solve starts from its
        parent's solve folder (its free-time solution), when the parent's solve converged.
        """
        if rec.parent is None:
            return None
        parent = recorded.get(rec.parent)
        if self.cfg.optimal:
            if parent is None or not parent.trained or parent.out_dir is None \
                    or not ((parent.extra or {}).get("optimal") or {}).get("converged"):
                return None
            return parent.key, str(self.run_dir.resolve() / parent.out_dir)
        if not self.cfg.inherit:
            return None
        if parent is None or not parent.trained or parent.model_path is None:
            return None
        return parent.key, str(self.run_dir.resolve() / Path(parent.model_path).parent)

    def recorded(self) -> dict:
        """{individual id: TrainingRecord} of every body trained (or judged untrained) so far."""
        return {t.individual: t for t in self.store.trainings(TaskKind.INDIVIDUAL.value)}

    def individual_task(self, rec, recorded: dict) -> IndividualTask:
        return self.task(TaskKind.INDIVIDUAL, f"ind/{rec.id:05d}", rec.genome, rec.id,
                         derive_seed(self.cfg.seed, Stream.TRAIN, rec.id), self.cfg.propeller,
                         f"ind{rec.id:05d}", self.warm_source(rec, recorded))

    def baseline_task(self, kind: TaskKind, replicate: int, stream: Stream) -> IndividualTask:
        b = self.baseline
        return self.task(kind, f"{kind.value}/{replicate}", b["genome"], None,
                         derive_seed(self.cfg.seed, stream, replicate), b["propeller"], b["name"])

    def scores(self) -> tuple[dict, dict]:
        """({individual: fitness}, {individual: secondary score or None}) of every recorded body."""
        rows = self.recorded().values()
        # a trained body without a secondary score (a plugin evaluator's) ranks above untrained ones
        return ({t.individual: t.fitness for t in rows},
                {t.individual: (t.extra or {}).get(SECONDARY, 0.0) if t.trained else None for t in rows})

    def train(self, tasks: list[IndividualTask], untrained: Sequence[IndividualTask] = ()) -> None:
        """Record the fitness-0 verdicts, then run the tasks not yet recorded."""
        known = self.store.training_keys()
        for task in untrained:
            if task.key not in known:
                self.store.add_training(task, None, reason=f"fails the hover test ({self.cfg.hover_mode})")
                self.done += 1
                self.report(task.key)
        todo = [t for t in tasks if t.key not in known]
        if not todo:
            return
        for task, finished in self.backend.run(todo):
            _check_outcome_stack(self.store, task.key, finished)
            self.store.add_training(task, finished,
                                    Path(task.out_dir).relative_to(self.run_dir.resolve()).as_posix())
            self.done += 1
            self.report(task.key)

    # ---- generations ---------------------------------------------------------------------
    def bodies(self, generation: int, parents: GenerationRecord | None):
        """The individuals of a generation, made and stored first if needed."""
        cfg = self.cfg
        count = cfg.mu if generation == 0 else cfg.lambda_
        existing = self.store.individuals(generation)
        if len(existing) == count:
            return existing
        if existing:
            raise RunStoreError(f"{self.store.path}: generation {generation} holds {len(existing)} "
                                f"of {count} bodies")
        if parents is None:
            start = init_genome(cfg, self.run_dir)
            made = [draw_initial(cfg, slot, self.hover_fn, start) for slot in range(count)]
            reference = [b.genome for b in made]
        else:
            by_id = {r.id: r for r in self.store.individuals()}
            genomes = [by_id[i].genome for i in parents.population]
            _, secondary = self.scores()
            made = [breed(cfg, generation, slot, parents.population, genomes, parents.fitness,
                          self.hover_fn, [secondary.get(i) for i in parents.population])
                    for slot in range(count)]
            reference = genomes
        d_max = float(_max_distance(reference))
        rows = [(individual_id(cfg, generation, slot), slot, b, novelty(b.genome, reference, d_max=d_max))
                for slot, b in enumerate(made)]
        self.store.add_bodies(generation, rows)
        return self.store.individuals(generation)

    def run_generation(self, generation: int, parents: GenerationRecord | None) -> GenerationRecord:
        self.generation = generation
        bodies = self.bodies(generation, parents)
        trains = [b.feasible or self.cfg.train_infeasible for b in bodies]
        recorded = self.recorded()  # one read of the store for the whole generation
        tasks = [self.individual_task(b, recorded) for b, t in zip(bodies, trains) if t]
        skipped = [self.individual_task(b, recorded) for b, t in zip(bodies, trains) if not t]
        if generation == 0:
            tasks += [self.baseline_task(TaskKind.BASELINE, r, Stream.BASELINE)
                      for r in range(self.cfg.baseline_replicates)]
        self.train(tasks, skipped)
        fitness, secondary = self.scores()
        ids = list(parents.population if parents else ()) + [b.id for b in bodies]
        f = np.array([fitness[i] for i in ids])
        keep = truncation(f, self.cfg.mu, np.array(ids), [secondary.get(i) for i in ids])
        population = tuple(int(ids[k]) for k in keep)
        by_id = {r.id: r for r in self.store.individuals()}
        rec = GenerationRecord(
            generation=generation, population=population,
            fitness=tuple(float(f[k]) for k in keep), best_fitness=float(f[keep].max()),
            mean_fitness=float(f[keep].mean()),
            diversity=diversity([by_id[i].genome for i in population]),
            novelty=float(np.mean([b.novelty for b in bodies])), finished=now())
        self.store.add_generation(rec)
        self.report()
        return rec

    def run_fresh(self, final: GenerationRecord, first: GenerationRecord) -> None:
        """Cold retrainings with the fresh seeds: the final best body, the baseline and (with
        fresh_initial_best, when it is another body) the best body of generation 0."""
        self.phase, k = "fresh", self.cfg.fresh_seeds
        by_id = {r.id: r for r in self.store.individuals()}

        def body_tasks(kind: TaskKind, rec):
            return [self.task(kind, f"{kind.value}/{r}", rec.genome, rec.id,
                              derive_seed(self.cfg.seed, Stream.FRESH, r), self.cfg.propeller,
                              f"ind{rec.id:05d}") for r in range(k)]

        trainable = lambda rec: rec.feasible or self.cfg.train_infeasible  # noqa: E731
        best = by_id[final.population[0]]
        groups = [(best, body_tasks(TaskKind.FRESH_BEST, best))]
        initial = by_id[first.population[0]]
        if self.cfg.fresh_initial_best and initial.id != best.id:
            groups.append((initial, body_tasks(TaskKind.FRESH_FIRST, initial)))
        columns = [[self.baseline_task(TaskKind.FRESH_BASELINE, r, Stream.FRESH) for r in range(k)]]
        untrained: list[IndividualTask] = []
        for rec, group in groups:
            if trainable(rec):
                columns.append(group)
            else:
                untrained.extend(group)
        # replicate by replicate: a verdict stopped part-way has every body within one replicate of the
        # others (exactly the same K with one worker)
        tasks = [column[r] for r in range(k) for column in columns]
        self.train(tasks, untrained)

    def drive(self) -> None:
        done = {g.generation: g for g in self.store.generations()}
        previous = first = None
        for generation in range(self.cfg.generations + 1):
            self.phase = "initial" if generation == 0 else "generation"
            previous = done.get(generation) or self.run_generation(generation, previous)
            first = first or previous
        assert previous is not None and first is not None  # generation 0 always runs
        self.run_fresh(previous, first)
        self.phase = "finished"
        self.store.set_meta("status", "finished")
        self.report()


def _max_distance(genomes) -> float:
    from hexsitl.metrics.morphology import distance_matrix

    return float(distance_matrix(genomes).max()) if len(genomes) > 1 else 0.0


def run(run_dir, execution: ExecutionConfig | None = None,
        on_progress: Callable[[Progress], None] | None = None) -> Path:
    """Drive an existing run to completion (a fresh run after `start_run`, or a resume).

    Ctrl-C (KeyboardInterrupt) and errors stop the workers and leave a resumable store.
    Returns the run folder.
    """
    execution = execution or ExecutionConfig()
    lock = _lock(run_dir)
    try:
        store = RunStore.open(run_dir, readonly=False, check=True)
    except BaseException:
        lock.close()
        raise
    try:
        if store.meta("status") == "finished":
            return store.run_dir
        _check_inertia_model(store)
        _check_solver_stack(store)
        loop = _Loop(store, execution, on_progress)
        loop.backend = make_backend(execution, store.config.evaluator, store.config.dynamics_window,
                                    store.config.threads)
        session = store.begin_session(execution.to_dict(), socket.gethostname(), os.getpid())
        store.set_meta("status", "running")
        outcome = "failed"
        try:
            loop.report()
            loop.drive()
            outcome = "finished"
        except KeyboardInterrupt:
            outcome = "interrupted"
            loop.backend.abort()
            raise
        except BaseException:
            loop.backend.abort()
            raise
        finally:
            loop.backend.close()
            store.end_session(session, outcome)
            if outcome != "finished":
                store.set_meta("status", outcome)
    finally:
        store.close()
        lock.close()
    return Path(run_dir)


def _lock(run_dir):
    """Hold RUN/run.lock (released when the process ends, kill -9 included): one writer per run."""
    path = store_path(run_dir)
    if not path.is_file():
        raise RunStoreError(f"no run store at {path}")
    return hold_lock(path.parent / "run.lock", path.parent)


def evolve(config: EvolutionConfig, run_dir, execution: ExecutionConfig | None = None,
           on_progress: Callable[[Progress], None] | None = None) -> Path:
    """Start a new run in `run_dir` and drive it to completion."""
    start_run(run_dir, config).close()
    return run(run_dir, execution, on_progress)


def resume(run_dir, execution: ExecutionConfig | None = None,
           on_progress: Callable[[Progress], None] | None = None) -> Path:
    """Continue a run that was stopped (kill -9 included); a finished run returns at once."""
    return run(run_dir, execution, on_progress)


__all__ = ["Progress", "evolve", "resume", "run", "start_run"]
