"""Configuration of a cross-task comparison: the designs (resolved to genomes) and the budget, as compare.toml."""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from hexsitl import layout
from hexsitl.configfile import ConfigFile
from hexsitl.errors import ConfigError, RunStoreError
from hexsitl.evolution.config import DEFAULT_EVALUATOR, EvolutionConfig

#: the paper's four tasks
DEFAULT_TASKS = ("circle", "slalom", "shuttlerun", "figure8")
_LABEL = re.compile(r"^[A-Za-z0-9_.-]+$")


def safe_label(text: str) -> str:
    """A design label usable as a folder name (letters, digits, _ . -)."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", str(text)).strip("-.") or "design"


@dataclass(frozen=True)
class Design:
    """One body of the comparison.

    Attributes:
        label: its name in tables, figures and folders (letters, digits, _ . -).
        source: where it came from (a run folder, a training folder, an airframe name or file).
        genome: (n, 6) as nested tuples (m, rad, {0, 1}).
        propeller: propeller table key.
    """

    label: str
    source: str
    genome: tuple
    propeller: str = "5in"

    def __post_init__(self):
        if not isinstance(self.label, str) or not _LABEL.match(self.label) or self.label in (".", ".."):
            raise ConfigError(f"design label {self.label!r}: use letters, digits, '_', '.' or '-'")
        g = np.asarray(self.genome, dtype=float)
        if g.ndim != 2 or g.shape[1] != 6:
            raise ConfigError(f"design {self.label}: genome must be (n, 6), got shape {g.shape}")
        object.__setattr__(self, "genome", tuple(tuple(float(v) for v in arm) for arm in g))

    def airframe(self):
        from hexsitl.models.airframe import Airframe

        return Airframe.from_genome(np.array(self.genome), self.propeller, name=self.label)

    def same_body(self, other: Design) -> bool:
        return self.propeller == other.propeller and self.genome == other.genome

    def to_dict(self) -> dict:
        return {"label": self.label, "source": self.source, "propeller": self.propeller,
                "genome": [list(a) for a in self.genome]}


def _best_of_run(folder: Path) -> tuple[np.ndarray, str, int]:
    from hexsitl.evolution.store import RunStore

    with RunStore.open(folder, readonly=True) as store:
        gens = store.generations()
        if not gens:
            raise RunStoreError(f"{folder}: no generation finished yet, so no best body to compare")
        best = gens[-1].population[0]
        record = next(r for r in store.individuals() if r.id == best)
        return record.genome, store.config.propeller, best


def _rows(genome) -> tuple:
    """An (n, 6) genome array as the nested tuples a Design holds."""
    return tuple(tuple(row) for row in np.asarray(genome, dtype=float).tolist())


def resolve_design(spec: str, label: str | None = None) -> Design:
    """A design from "[LABEL=]SOURCE".

    SOURCE is an evolution run folder (its best body: first of the last generation's
    population), a training folder holding airframe.toml (e.g. from `hexsitl runs best`), an
    airframe file or a bundled airframe name. The label defaults to the folder name, the file
    stem or the airframe name.
    """
    from hexsitl.evolution.store import store_path
    from hexsitl.models.airframe import Airframe

    spec = str(spec)
    head, sep, tail = spec.partition("=")
    if sep and _LABEL.match(head) and label is None:
        label, spec = head, tail
    path = Path(spec)
    if path.is_dir() and store_path(path).is_file():
        genome, propeller, best = _best_of_run(path)
        return Design(label or safe_label(path.resolve().name), f"{path.resolve()} (individual {best})",
                      _rows(genome), propeller)
    if path.is_dir() and (path / layout.AIRFRAME).is_file():
        a = Airframe.load(path / layout.AIRFRAME)
        return Design(label or safe_label(path.resolve().name), str(path.resolve()), _rows(a.genome), a.propeller.name)
    if path.is_dir():
        raise ConfigError(f"design {spec!r}: a folder without {layout.RUN_STORE} or {layout.AIRFRAME}")
    a = Airframe.load(spec)
    if path.is_file():
        return Design(label or safe_label(path.stem), str(path.resolve()), _rows(a.genome), a.propeller.name)
    return Design(label or safe_label(a.name), spec, _rows(a.genome), a.propeller.name)


def _task_folder(task: str) -> str:
    from hexsitl.tracks import list_tracks

    return task if task in list_tracks() else safe_label(Path(task).stem)


@dataclass(frozen=True)
class CompareConfig(ConfigFile):
    """Everything that fixes a comparison's result (saved as OUT/compare.toml; fixed on resume).

    Attributes:
        designs: the bodies compared, the baseline among them.
        tasks: tracks (bundled names or track files), the paper's four by default.
        repeats: K trainings of every design on every task (paired seeds across designs).
        steps: PPO env steps per training.
        physics: "realistic" or "paper".
        threads: torch/simulator threads of every training.
        seed: comparison seed; replicate r trains with derive_seed(seed, 16, r).
        baseline: label of the design every other one is tested against.
        evaluator: "module:function" of the trainer (the evolution's plugin hook).
        train_options: extra TrainConfig fields as sorted (name, value) pairs (a table in TOML).
        crash_means_zero: the public code's rule, a crash scores 0 gates.
        dynamics_window: sliding-median window (episodes) of the learning-dynamics metrics.
    """

    KIND: ClassVar[str] = "comparison"
    HEADER: ClassVar[str] = "# hexsitl comparison config\n"

    designs: tuple
    tasks: tuple = DEFAULT_TASKS
    repeats: int = 3
    steps: int = 1_000_000
    physics: str = "realistic"
    threads: int = 1
    seed: int = 0
    baseline: str = "hexacopter"
    evaluator: str = DEFAULT_EVALUATOR
    train_options: tuple = ()
    crash_means_zero: bool = False
    dynamics_window: int = 1000

    def __post_init__(self):
        designs = tuple(d if isinstance(d, Design) else Design(**d) for d in self.designs)
        object.__setattr__(self, "designs", designs)
        object.__setattr__(self, "tasks", tuple(str(t) for t in self.tasks))
        if not designs:
            raise ConfigError("give at least one design")
        labels = [d.label for d in designs]
        if len(set(labels)) != len(labels):
            raise ConfigError(f"design labels must be unique, got {labels}; name them with LABEL=SOURCE")
        if self.baseline not in labels:
            raise ConfigError(f"the baseline {self.baseline!r} is not among the designs {labels}")
        if not self.tasks or len(set(self.tasks)) != len(self.tasks):
            raise ConfigError(f"tasks must be a non-empty list without repeats, got {list(self.tasks)}")
        folders = [_task_folder(t) for t in self.tasks]
        if len(set(folders)) != len(folders):
            raise ConfigError(f"two tasks share the folder name: {folders}")
        if isinstance(self.repeats, bool) or not isinstance(self.repeats, int) or self.repeats < 1:
            raise ConfigError(f"repeats must be an integer >= 1, got {self.repeats!r}")
        evo = self.evolution_config(self.tasks[0])  # validates budget, physics, seed, plugins, options
        object.__setattr__(self, "physics", evo.physics)
        object.__setattr__(self, "train_options", evo.train_options)

    @property
    def baseline_design(self) -> Design:
        return next(d for d in self.designs if d.label == self.baseline)

    def task_folder(self, task: str) -> str:
        """Folder name of a task under OUT/tasks (the track name, or the file's stem)."""
        return _task_folder(task)

    def evolution_config(self, task: str) -> EvolutionConfig:
        """The EvolutionConfig of the task's run store: this budget on that track, no evolution."""
        return EvolutionConfig(
            track=task, preset="custom", mu=1, lambda_=1, generations=0, steps=self.steps,
            physics=self.physics, threads=self.threads, seed=self.seed, baseline_replicates=0,
            fresh_seeds=0, crash_means_zero=self.crash_means_zero, dynamics_window=self.dynamics_window,
            train_options=self.train_options, evaluator=self.evaluator)

    def replace(self, **changes) -> CompareConfig:
        return dataclasses.replace(self, **changes)

    # ---- files (ConfigFile: from_dict, save, load) -----------------------------------------
    def to_dict(self) -> dict:
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["designs"] = [d.to_dict() for d in self.designs]
        out["tasks"] = list(self.tasks)
        out["train_options"] = {k: list(v) if isinstance(v, tuple) else v for k, v in self.train_options}
        return out


def build_config(designs, baseline: str = "hexacopter", **fields) -> CompareConfig:
    """A CompareConfig from design specs ("[LABEL=]SOURCE"); the baseline design comes first.

    A listed design with the baseline's body (same genome and propeller) is the baseline.
    """
    base = resolve_design(baseline)
    resolved = [base]
    for spec in designs:
        d = resolve_design(spec)
        if not d.same_body(base):
            resolved.append(d)
    return CompareConfig(designs=tuple(resolved), baseline=base.label, **fields)


__all__ = ["CompareConfig", "DEFAULT_TASKS", "Design", "build_config", "resolve_design",
           "safe_label"]
