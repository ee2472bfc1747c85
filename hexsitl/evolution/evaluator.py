"""Evaluating one individual: the production evaluator (PPO training + 12 s rollout) and the worker wrapper.

Plugin hook: an evaluator is any importable ``module:function`` taking an `IndividualTask` and
returning an `IndividualOutcome`; select it with ``hexsitl evolve --evaluator module:function``
(it is saved with the run, so a resumed run uses it too). It must be deterministic given the
task (seed and threads included) and write its artefacts only into ``task.out_dir``.
"""

from __future__ import annotations

import importlib
import io
import math
import os
import shutil
import socket
import sys
import tempfile
import time
import traceback
import zipfile
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib as _toml
else:  # pragma: no cover
    import tomli as _toml

from hexsitl import layout
from hexsitl.errors import ConfigError, HexsitlError, TrainingError
from hexsitl.evolution.task import Finished, IndividualOutcome, IndividualTask, to_jsonable

if TYPE_CHECKING:  # the learning package imports torch; the trainer imports it when it runs
    from hexsitl.learning import EvalResult, TrainResult

_THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


def load_plugin(spec: str, what: str = "plugin"):
    """Import the callable named by "module:function" (attribute paths with dots allowed)."""
    module_name, _, attr = str(spec).partition(":")
    if not module_name or not attr:
        raise ConfigError(f"{what} must be 'module:function', got {spec!r}")
    try:
        obj = importlib.import_module(module_name)
    except ImportError as exc:
        raise ConfigError(f"{what} {spec!r}: cannot import {module_name!r} ({exc})") from None
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ConfigError(f"{what} {spec!r}: {module_name!r} has no attribute {attr!r}") from None
    if not callable(obj):
        raise ConfigError(f"{what} {spec!r} is not callable")
    return obj


def check_plugin_call(fn, spec: str, what: str, *args, **kwargs) -> None:
    """ConfigError when the plugin `fn` cannot be called with these arguments (a function of the
    wrong kind, e.g. ``--evaluator os:getcwd``), before a run folder exists."""
    import inspect

    try:
        inspect.signature(fn).bind(*args, **kwargs)
    except TypeError as exc:
        raise ConfigError(f"{spec!r} cannot serve as the {what} plugin ({exc})") from None
    except ValueError:  # no signature to inspect (some builtins): the call will tell
        pass


def check_plugins(evaluator: str, hover_test: str | None = None) -> None:
    """Import the evaluator (and hover-test) plugins and check that they take their arguments."""
    check_plugin_call(load_plugin(evaluator, "evaluator"), evaluator, "evaluator", object())
    if hover_test is not None:
        check_plugin_call(load_plugin(hover_test, "hover test"), hover_test, "hover test", object(), mode="free")


#: key of the tie-break score in IndividualOutcome.extra
SECONDARY = "secondary"


def train_and_evaluate(task: IndividualTask) -> IndividualOutcome:
    """The production evaluator: `hexsitl.learning.train` then `evaluate` (gates in 12 s).

    The evaluation rollout is deterministic (fixed start, deterministic policy), so one
    rollout is the fitness. Its return (progress toward the gates minus the rate penalty and
    the crash penalty) is the secondary score that breaks ties on gates. With
    `task.repeats` = R > 1 the body is trained R times (folders repeat0..; seeds
    `task.repeat_seed(r)`): fitness and secondary score are the means, and the policy of the
    best repeat (gates, then return) is the one kept and inherited. With `task.warm_start`
    every repeat starts from that policy folder.

    Writes model.zip, normalisation.npz, config.toml, airframe.toml, track.toml and
    episodes.csv into task.out_dir (into task.out_dir/repeatK with repeats).
    """
    from hexsitl.learning import TrainConfig
    from hexsitl.models.airframe import Airframe
    from hexsitl.tracks import Track

    airframe = Airframe.from_genome(task.genome_array(), task.propeller, name=task.name)
    track = Track.from_dict(_toml.loads(task.track_toml), source=f"{task.key} track")
    base = TrainConfig(**task.train_config_kwargs())
    runs = [_train_once(task, airframe, track, base, r) for r in range(task.repeats)]
    best = max(range(len(runs)), key=lambda i: (runs[i].ev.gates, runs[i].ev.episode_return))
    kept = runs[best]
    result, ev = kept.result, kept.ev
    out = Path(result.out_dir)
    extra = {"crash": ev.crash, "episode_return": float(ev.episode_return), "eval_steps": int(ev.steps),
             SECONDARY: float(np.mean([r.ev.episode_return for r in runs])),
             "warm_start": task.warm_start is not None, "warm_from": task.warm_from}
    if task.repeats > 1:
        extra["repeats"] = [{"seed": task.repeat_seed(i), "gates": int(r.ev.gates),
                             "episode_return": float(r.ev.episode_return), "steps": int(r.result.steps)}
                            for i, r in enumerate(runs)]
        extra["kept_repeat"] = best
    return IndividualOutcome(
        fitness=float(np.mean([r.ev.gates for r in runs])), gates=int(ev.gates),
        lap_time=None if ev.lap_time is None else float(ev.lap_time),
        max_reward=None if ev.max_reward is None else float(ev.max_reward),
        crashed=bool(ev.crashed), steps=int(sum(r.result.steps for r in runs)),
        train_seconds=float(sum(r.train_seconds for r in runs)),
        eval_seconds=float(sum(r.eval_seconds for r in runs)),
        episode_rewards=np.asarray(result.episode_rewards, dtype=float),
        episode_steps=np.asarray(result.episode_steps, dtype=np.int64),
        model_path=str(out / layout.MODEL), normalisation_path=str(out / layout.NORMALISATION),
        extra=extra)


class _Repeat(NamedTuple):
    """One training of a body and its evaluation flight, with their wall times (s)."""

    result: TrainResult
    ev: EvalResult
    train_seconds: float
    eval_seconds: float


def _train_once(task: IndividualTask, airframe, track, base, repeat: int) -> _Repeat:
    """Repeat `repeat` of the task's training (its own folder when there are several)."""
    from hexsitl.learning import evaluate, train

    out = Path(task.out_dir) if task.repeats == 1 else Path(task.out_dir) / f"repeat{repeat}"
    t0 = time.perf_counter()
    result = train(airframe, track, base.replace(seed=task.repeat_seed(repeat)), out, init_from=task.warm_start)
    t1 = time.perf_counter()
    ev = evaluate(result.out_dir, track, crash_means_zero=task.crash_means_zero)
    return _Repeat(result, ev, float(result.seconds if result.seconds else t1 - t0), time.perf_counter() - t1)


def set_thread_count(threads: int) -> None:
    """Pin BLAS/OpenMP threads (effective before torch loads) and torch's, if already loaded."""
    for name in _THREAD_VARIABLES:
        os.environ[name] = str(threads)
    if "torch" in sys.modules:
        torch = sys.modules["torch"]
        if torch.get_num_threads() != threads:
            torch.set_num_threads(threads)


def clean_dir(path) -> Path:
    """Remove a (possibly half-written) artefact folder and create it empty."""
    path = Path(path)
    if path.exists():
        shutil.rmtree(path)
    path.mkdir(parents=True)
    return path


def _relative(path, root: Path, key: str) -> str | None:
    if path is None:
        return None
    p = Path(path)
    p = p if p.is_absolute() else root / p
    try:
        return p.resolve().relative_to(root.resolve()).as_posix()
    except ValueError:
        raise TrainingError(f"{key}: evaluator wrote {p} outside its folder {root}") from None


def zip_dir(root: Path) -> bytes:
    """Every file under `root`, zipped (names relative to root)."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as zf:
        for file in sorted(root.rglob("*")):
            if file.is_file():
                zf.write(file, file.relative_to(root).as_posix())
    return buffer.getvalue()


def unpack_artefacts(data: bytes, out_dir) -> None:
    """Write shipped artefacts into a clean out_dir."""
    root = clean_dir(out_dir)
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        for name in zf.namelist():
            if name.startswith("/") or ".." in Path(name).parts:
                raise TrainingError(f"shipped artefact with an unsafe name: {name!r}")
        zf.extractall(root)


def run_task(evaluator: str, task: IndividualTask, window: int = 1000, ship: bool = False) -> Finished:
    """Worker entry point: run the evaluator on a clean folder and compute the learning metrics.

    Args:
        evaluator: "module:function" of the evaluator (`task.evaluator` instead, when it names one).
        task: the training to run.
        window: sliding-median window of the learning-dynamics metrics (episodes).
        ship: train in a temporary folder and return it zipped (workers on other machines).
    Returns:
        Finished, its outcome paths relative to the out_dir.
    """
    try:
        return _run_task(evaluator, task, window, ship)
    except HexsitlError as exc:
        raise TrainingError(f"training {task.key} failed: {exc}") from None
    except Exception as exc:  # a bug in the evaluator: name it and where it happened
        frame = traceback.extract_tb(exc.__traceback__)[-1]
        raise TrainingError(f"training {task.key} failed: {type(exc).__name__}: {exc} "
                            f"({Path(frame.filename).name}:{frame.lineno})") from None


def _run_task(evaluator: str, task: IndividualTask, window: int, ship: bool) -> Finished:
    from hexsitl.metrics.learning import learning_dynamics

    set_thread_count(task.threads)
    evaluator = task.evaluator or evaluator
    fn = load_plugin(evaluator, "evaluator")
    t0 = time.perf_counter()
    tmp = tempfile.mkdtemp(prefix="hexsitl-") if ship else None
    try:
        work = clean_dir(tmp if ship else task.out_dir)
        outcome = fn(replace(task, out_dir=str(work)) if ship else task)
        if not isinstance(outcome, IndividualOutcome):
            raise TrainingError(f"{task.key}: evaluator {evaluator} returned "
                                f"{type(outcome).__name__}, not an IndividualOutcome")
        rewards = np.asarray(outcome.episode_rewards, dtype=float).reshape(-1)
        steps = np.asarray(outcome.episode_steps, dtype=np.int64).reshape(-1)
        if rewards.shape != steps.shape:
            raise TrainingError(f"{task.key}: {rewards.size} episode rewards but {steps.size} episode steps")
        if not _finite(outcome.fitness):
            raise TrainingError(f"{task.key}: fitness is not finite ({outcome.fitness})")
        dynamics = (to_jsonable(learning_dynamics(rewards, steps, window).to_dict())
                    if rewards.size else None)
        outcome = replace(outcome, episode_rewards=rewards, episode_steps=steps,
                          model_path=_relative(outcome.model_path, work, task.key),
                          normalisation_path=_relative(outcome.normalisation_path, work, task.key),
                          extra=to_jsonable(outcome.extra or {}))
        artefacts = zip_dir(work) if ship else None
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    return Finished(outcome=outcome, dynamics=dynamics, host=socket.gethostname(), pid=os.getpid(),
                    seconds=time.perf_counter() - t0, artefacts=artefacts)


def _finite(x) -> bool:
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


__all__ = ["SECONDARY", "check_plugin_call", "check_plugins", "clean_dir", "load_plugin", "run_task",
           "set_thread_count", "train_and_evaluate", "unpack_artefacts"]
