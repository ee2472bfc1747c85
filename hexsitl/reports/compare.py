"""The cross-task comparison: every design trained K times on every task, through the evolution run store and backends.

A comparison folder holds one evolution run store per task, so it is exactly as robust as an
evolution run (WAL, one transaction per finished training, kill -9 safe, resume never
retrains what is recorded) and trains on the same backends (local pool, Ray, inline):

    OUT/compare.toml              the CompareConfig (designs with their genomes, tasks, budget)
    OUT/compare.lock              held by the process running the comparison
    OUT/tasks/<task>/run.sqlite   a RunStore whose config is the task's EvolutionConfig
    OUT/tasks/<task>/track.toml   the track, frozen at the start
    OUT/tasks/<task>/<design>/<r>/  training folder of replicate r (kind "compare", key "<design>/<r>")

Replicate r of every design on every task trains with the same seed, derived from the
comparison seed (paired seeds, as the evolution's fresh-seed retrainings).
"""

from __future__ import annotations

import os
import shutil
import socket
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from hexsitl import layout
from hexsitl.errors import ConfigError, RunStoreError
from hexsitl.evolution.config import DEFAULT_EVALUATOR, ExecutionConfig
from hexsitl.evolution.lock import hold_lock
from hexsitl.evolution.seeds import derive_seed
from hexsitl.evolution.store import RunStore
from hexsitl.evolution.task import IndividualTask
from hexsitl.reports.compare_config import CompareConfig, Design, resolve_design, safe_label

#: the TrainingRecord.kind of comparison trainings
COMPARE_KIND = "compare"
#: the keyed random stream of comparison seeds (after the evolution's streams 1..5)
COMPARE_STREAM = 16
_LOCK = "compare.lock"


@dataclass(frozen=True)
class CompareProgress:
    """Sent after every recorded training: done of total trainings, the key and task just recorded."""

    done: int
    total: int
    key: str | None = None
    task: str | None = None


def task_dir(out, config: CompareConfig, task: str) -> Path:
    return Path(out) / layout.TASKS / config.task_folder(task)


def replicate_seed(config: CompareConfig, replicate: int) -> int:
    """The training seed of replicate r (the same for every design and task)."""
    return derive_seed(config.seed, COMPARE_STREAM, replicate)


def _preflight(config: CompareConfig) -> None:
    from hexsitl.evolution.evaluator import check_plugins
    from hexsitl.tracks import Track

    check_plugins(config.evaluator)
    if config.evaluator == DEFAULT_EVALUATOR:
        from hexsitl.learning import TrainConfig

        try:
            TrainConfig(steps=config.steps, seed=0, physics=config.physics, threads=config.threads,
                        **config.evolution_config(config.tasks[0]).train_options_dict)
        except TypeError as exc:
            raise ConfigError(f"train_options: {exc}") from None
    for task in config.tasks:
        Track.load(task)
    for design in config.designs:
        design.airframe()


def _open_task_store(out, config: CompareConfig, task: str) -> RunStore:
    """Open (creating if needed) the store of one task; idempotent, so a kill at any point is safe."""
    from hexsitl.tracks import Track

    folder = task_dir(out, config, task)
    expected = config.evolution_config(task)
    if not folder.exists():
        # built aside and renamed into place, so readers never see a half-made store
        tmp = folder.with_name(f".{folder.name}.creating")
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir(parents=True)
        Track.load(task).save(tmp / layout.TRACK)
        expected.save(tmp / layout.RUN_CONFIG)
        base = config.baseline_design
        with RunStore.create(tmp, expected) as store:
            store.set_meta("baseline", {"name": base.label, "propeller": base.propeller,
                                        "genome": [list(a) for a in base.genome]})
            store.set_meta("compare", {"task": task, "designs": [d.label for d in config.designs],
                                       "repeats": config.repeats, "baseline": base.label})
        os.replace(tmp, folder)
    store = RunStore.open(folder, readonly=False, check=True)
    if store.config != expected or store.meta("compare") is None:
        store.close()
        raise RunStoreError(f"{folder}: not the store of the comparison in {Path(out) / layout.COMPARE_CONFIG}")
    return store


def _task(config: CompareConfig, folder: Path, track_toml: str, design: Design, r: int) -> IndividualTask:
    return IndividualTask(
        key=f"{design.label}/{r}", kind=COMPARE_KIND, individual=None, genome=design.genome,
        propeller=design.propeller, name=design.label, seed=replicate_seed(config, r), steps=config.steps,
        physics=config.physics, threads=config.threads, track_toml=track_toml,
        out_dir=str(folder / design.label / str(r)), train_options=config.train_options,
        crash_means_zero=config.crash_means_zero)


def _lock(out: Path):
    return hold_lock(out / _LOCK, out)


def start_compare(out, config: CompareConfig) -> Path:
    """Create a comparison folder: check everything, write compare.toml and the task stores."""
    out = Path(out)
    if (out / layout.COMPARE_CONFIG).exists():
        raise RunStoreError(f"{out} already holds a comparison; continue it with --resume {out}")
    _preflight(config)
    out.mkdir(parents=True, exist_ok=True)
    config.save(out / layout.COMPARE_CONFIG)
    for task in config.tasks:
        _open_task_store(out, config, task).close()
    return out


def run_compare(out, execution: ExecutionConfig | None = None,
                on_progress: Callable[[CompareProgress], None] | None = None) -> Path:
    """Train every (design, task, replicate) not yet recorded; Ctrl-C or errors leave a resumable folder.

    Trainings are ordered replicate by replicate, so a stopped comparison has about as many
    results for every design and task.
    """
    from hexsitl.evolution.backends import make_backend

    out = Path(out)
    if not (out / layout.COMPARE_CONFIG).is_file():
        raise RunStoreError(f"no comparison at {out} (missing {layout.COMPARE_CONFIG})")
    execution = execution or ExecutionConfig()
    config = CompareConfig.load(out / layout.COMPARE_CONFIG)
    report = on_progress or (lambda p: None)
    lock = _lock(out)
    stores: dict[str, RunStore] = {}
    try:
        for task in config.tasks:
            stores[task] = _open_task_store(out, config, task)
        todo, owner = [], {}
        tracks = {t: (task_dir(out, config, t) / layout.TRACK).read_text(encoding="utf-8") for t in config.tasks}
        for r in range(config.repeats):
            for t in config.tasks:
                known = stores[t].training_keys()
                for design in config.designs:
                    if f"{design.label}/{r}" not in known:
                        job = _task(config, task_dir(out, config, t), tracks[t], design, r)
                        todo.append(job)
                        owner[job.out_dir] = t
        total = config.repeats * len(config.tasks) * len(config.designs)
        done = total - len(todo)
        report(CompareProgress(done, total))
        if todo:
            _train(config, stores, todo, owner, execution, make_backend, report, done, total)
        for store in stores.values():
            store.set_meta("status", "finished")
    finally:
        for store in stores.values():
            store.close()
        lock.close()
    return out


def _train(config, stores, todo, owner, execution, make_backend, report, done, total) -> None:
    backend = make_backend(execution, config.evaluator, config.dynamics_window, config.threads)
    sessions = {t: s.begin_session(execution.to_dict(), socket.gethostname(), os.getpid())
                for t, s in stores.items()}
    for s in stores.values():
        s.set_meta("status", "running")
    outcome = "failed"
    try:
        for job, finished in backend.run(todo):
            t = owner[job.out_dir]
            rel = Path(job.out_dir).relative_to(stores[t].run_dir).as_posix()
            stores[t].add_training(job, finished, rel)
            done += 1
            report(CompareProgress(done, total, job.key, t))
        outcome = "finished"
    except KeyboardInterrupt:
        outcome = "interrupted"
        backend.abort()
        raise
    except BaseException:
        backend.abort()
        raise
    finally:
        backend.close()
        for t, s in stores.items():
            s.end_session(sessions[t], outcome)
            if outcome != "finished":
                s.set_meta("status", outcome)


def compare(config: CompareConfig, out, execution: ExecutionConfig | None = None,
            on_progress: Callable[[CompareProgress], None] | None = None) -> Path:
    """Start a comparison in `out` and run it to completion."""
    start_compare(out, config)
    return run_compare(out, execution, on_progress)


def resume_compare(out, execution: ExecutionConfig | None = None,
                   on_progress: Callable[[CompareProgress], None] | None = None) -> Path:
    """Continue a stopped comparison (kill -9 included); a finished one returns at once."""
    return run_compare(out, execution, on_progress)


__all__ = ["COMPARE_KIND", "COMPARE_STREAM", "CompareConfig", "CompareProgress", "Design", "compare",
           "replicate_seed", "resolve_design", "resume_compare", "run_compare", "safe_label",
           "start_compare", "task_dir"]
