"""Configuration of an evolution run: the frozen EvolutionConfig, presets quick/paper, TOML I/O.

Two records:

* `EvolutionConfig` fixes the *result* of a run (algorithm, budget, seeds, plugins). It is
  saved with the run and cannot change on resume.
* `ExecutionConfig` says *how* it runs (backend, workers, Ray address). It never changes the
  result and may differ between the sessions of one run.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from enum import Enum
from typing import Any, ClassVar

from hexsitl.configfile import ConfigFile
from hexsitl.enums import ParseEnum
from hexsitl.errors import ConfigError
from hexsitl.models.dynamics import Physics
from hexsitl.models.genome import MAX_ARMS, MIN_ARMS
from hexsitl.models.propellers import PROPELLERS

#: the production evaluator: real PPO training then the 12 s evaluation rollout
DEFAULT_EVALUATOR = "hexsitl.evolution.evaluator:train_and_evaluate"
#: the production hover-feasibility test
DEFAULT_HOVER_TEST = "hexsitl.models.hover:hover"
#: the evaluator of the search with fitness "optimal": the body's time-optimal flight, no training
OPTIMAL_EVALUATOR = "hexsitl.evolution.optimal_fitness:solve_and_score"
#: fresh-seed retrainings (the verdict) of an optimal-fitness run unless given: its search is cheap
OPTIMAL_VERDICT_REPEATS = 10
HOVER_MODES = ("free", "level", "reference")


class Preset(str, Enum):
    """Named starting points for EvolutionConfig; every field stays overridable."""

    QUICK = "quick"
    LAB = "lab"
    PAPER = "paper"
    OPTIMAL = "optimal"
    default = "quick"


class Fitness(ParseEnum, what="fitness"):
    """What a body's fitness is during the search.

    ppo: the paper's method, gates of one PPO training's 12 s fitness flight. optimal: the body's
    optimal fitness (gates of its time-optimal flight in 12 s, `hexsitl.optimal`), no training;
    the verdict at the end retrains by PPO either way.
    """

    PPO = "ppo"
    OPTIMAL = "optimal"


class Backend(str, Enum):
    """Where individuals train: a local process pool, Ray tasks, or inline in this process."""

    LOCAL = "local"
    RAY = "ray"
    INLINE = "inline"
    default = "local"


def _check_plugin(spec: str, name: str) -> None:
    module, sep, attr = str(spec).partition(":")
    if not sep or not module or not attr:
        raise ConfigError(f"{name} must be 'module:function', got {spec!r}")


def _freeze_options(options) -> tuple[tuple[str, Any], ...]:
    if isinstance(options, tuple) and all(isinstance(p, tuple) and len(p) == 2 for p in options):
        options = dict(options)
    if not isinstance(options, dict):
        raise ConfigError(f"train_options must be a table of TrainConfig fields, got {options!r}")
    options = dict(options)
    for key, value in options.items():
        if not isinstance(key, str) or key in ("steps", "seed", "physics", "threads"):
            raise ConfigError(f"train_options cannot set {key!r}: it is an evolution field")
        if isinstance(value, (list, tuple)):
            value = tuple(value)
            items = value
        else:
            items = (value,)
        if any(v is None or not isinstance(v, (bool, int, float, str)) for v in items):
            raise ConfigError(f"train_options.{key} must be a number, string, boolean or a list of them")
        options[key] = value
    return tuple(sorted(options.items()))


@dataclass(frozen=True)
class EvolutionConfig(ConfigFile):
    """Everything that determines the result of an evolution run (saved as config.toml).

    The algorithm is the paper's (mu + lambda) evolution strategy; see docs/evolution.md.
    """

    KIND: ClassVar[str] = "evolution"
    HEADER: ClassVar[str] = "# hexsitl evolution config\n"
    FILE_KEYS: ClassVar[dict[str, str]] = {"lambda_": "lambda"}

    #: race track, a bundled name (circle, figure8, shuttlerun, slalom) or a track file
    track: str = "circle"
    #: preset this configuration started from (informational)
    preset: str = "quick"
    #: parents kept per generation (paper 24)
    mu: int = 4
    #: offspring per generation (paper 24); "lambda" in files and on the command line
    lambda_: int = 4
    #: generations after the initial population (paper 40)
    generations: int = 2
    #: environment steps of PPO per training (paper 2.5e8); 3.5 M is about 50 s on one core, the
    #: onset of learning: the hexacopter on circle passes 0-45 gates there, by seed (docs/lab/results.md)
    steps: int = 3_500_000
    #: physics of the training environment: "paper" (the paper's model, fast) or "realistic"
    physics: str = "paper"
    #: torch/simulator threads of every training; fixed so results do not depend on workers
    threads: int = 1
    #: run seed; every random draw derives from it plus a key (see hexsitl.evolution.seeds)
    seed: int = 0
    #: arms per body
    n_arms: int = 6
    #: propeller of every arm (table key), which also sets the repair boxes (H x H x 2H)
    propeller: str = "5in"
    #: tournament size (sampling with replacement)
    tournament_size: int = 3
    #: mutation noise, fraction of each parameter's range (paper 0.05)
    mutation_sigma: float = 0.05
    #: most single-parameter moves the repair may make before a genome counts as unrepairable
    repair_max_moves: int = 32
    #: most redraws (initial genomes, or offspring mutations) before the run gives up
    max_redraws: int = 2000
    #: hover test mode used to filter bodies: "free" (paper), "level" or "reference"
    hover_mode: str = "free"
    #: train offspring that fail the hover test anyway (reference behaviour: False, fitness 0)
    train_infeasible: bool = False
    #: baseline body, an airframe name or file, trained with the same budget
    baseline: str = "hexacopter"
    #: baseline trainings during the run (seeds keyed "baseline", 0..k-1)
    baseline_replicates: int = 1
    #: retrainings from scratch of the best body and the baseline at the end (fresh seeds)
    fresh_seeds: int = 3
    #: the public code's rule: a crash in the evaluation rollout scores 0 gates
    crash_means_zero: bool = False
    #: sliding-median window (episodes) of the learning-dynamics metrics (paper 1000)
    dynamics_window: int = 1000
    #: extra TrainConfig fields (PPO knobs), as sorted (name, value) pairs; a table in TOML
    train_options: tuple = ()
    #: where the search starts: "random" (the paper: hover-feasible random bodies) or
    #: "around:AIRFRAME" (mutants of a bundled airframe or airframe file, e.g. around:hexacopter)
    init: str = "random"
    #: with init around:AIRFRAME, one-gene mutations applied to the airframe per initial body
    init_mutations: int = 3
    #: warm-start inheritance (not in the paper): an offspring starts PPO from its parent's
    #: kept policy and normalisation and trains inherit_steps; initial bodies, the baseline
    #: and every fresh-seed retraining stay cold (steps)
    inherit: bool = False
    #: environment steps of a warm-started offspring's training
    inherit_steps: int = 2_000_000
    #: independent trainings per body; fitness = the mean of their gates (fresh-seed
    #: retrainings are single trainings)
    repeats: int = 1
    #: at the end also retrain the best body of generation 0 with the fresh seeds (the test
    #: that evolution progressed), when it is not the final best body
    fresh_initial_best: bool = False
    #: a body's fitness during the search: "ppo" (the paper: one PPO training's gates) or "optimal"
    #: (gates of its time-optimal flight, no training; tie-break: the shorter solved flight). The
    #: baseline and fresh-seed verdict retrainings train by PPO (`evaluator`) either way
    fitness: str = "ppo"
    #: plugin: "module:function" taking an IndividualTask and returning an IndividualOutcome (with
    #: fitness "optimal" it runs the verdict's retrainings only)
    evaluator: str = DEFAULT_EVALUATOR
    #: plugin: "module:function" with hover(airframe, mode=...) -> result with .feasible
    hover_test: str = DEFAULT_HOVER_TEST

    def __post_init__(self):
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        set_("physics", Physics.parse(self.physics).value)
        set_("fitness", Fitness.parse(self.fitness).value)
        set_("train_options", _freeze_options(self.train_options))
        ints = dict(mu=1, lambda_=1, generations=0, steps=1, threads=1, tournament_size=1,
                    repair_max_moves=1, max_redraws=1, baseline_replicates=0, fresh_seeds=0,
                    dynamics_window=1, init_mutations=1, inherit_steps=1, repeats=1)
        for name, low in ints.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                if isinstance(value, float) and value.is_integer():
                    value = int(value)
                    set_(name, value)
                else:
                    raise ConfigError(f"{_key(name)} must be an integer, got {value!r}")
            if value < low:
                raise ConfigError(f"{_key(name)} must be >= {low}, got {value}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed < 2**63:
            raise ConfigError(f"seed must be an integer in [0, 2^63), got {self.seed!r}")
        if not MIN_ARMS <= self.n_arms <= MAX_ARMS:
            raise ConfigError(f"n_arms must be in {MIN_ARMS}..{MAX_ARMS}, got {self.n_arms}")
        if self.propeller not in PROPELLERS:
            raise ConfigError(f"unknown propeller {self.propeller!r}; choose one of {sorted(PROPELLERS)}")
        if not (isinstance(self.mutation_sigma, (int, float)) and math.isfinite(self.mutation_sigma)
                and 0 < self.mutation_sigma <= 1):
            raise ConfigError(f"mutation_sigma must be in (0, 1], got {self.mutation_sigma!r}")
        if self.hover_mode not in HOVER_MODES:
            raise ConfigError(f"hover_mode must be one of {HOVER_MODES}, got {self.hover_mode!r}")
        if self.preset not in [p.value for p in Preset if p.name != "default"] + ["custom"]:
            raise ConfigError(f"unknown preset {self.preset!r}; choose quick, lab, paper or optimal")
        for name in ("inherit", "fresh_initial_best", "train_infeasible", "crash_means_zero"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"{name} must be true or false, got {getattr(self, name)!r}")
        if not isinstance(self.init, str) or not (
                self.init == "random" or (self.init.startswith("around:") and len(self.init) > 7)):
            raise ConfigError(f"init must be 'random' or 'around:AIRFRAME', got {self.init!r}")
        if self.fitness == Fitness.OPTIMAL.value:
            if self.inherit:
                raise ConfigError("inherit warm-starts PPO; with fitness optimal nothing trains during the search "
                                  "(a child's solve always starts from its parent's flight)")
            if self.repeats != 1:
                raise ConfigError("repeats must be 1 with fitness optimal (the solve is deterministic)")
        _check_plugin(self.evaluator, "evaluator")
        _check_plugin(self.hover_test, "hover_test")
        for name in ("track", "baseline"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise ConfigError(f"{name} must be a non-empty string")

    # ---- derived -------------------------------------------------------------------------
    @property
    def train_options_dict(self) -> dict:
        """The extra TrainConfig fields as a dict (list values as lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in self.train_options}

    @property
    def init_airframe(self) -> str | None:
        """The airframe of init around:AIRFRAME, else None."""
        return self.init.split(":", 1)[1] if self.init.startswith("around:") else None

    @property
    def optimal(self) -> bool:
        """The search scores bodies by their optimal fitness (no training until the verdict)."""
        return self.fitness == Fitness.OPTIMAL.value

    @property
    def total_trainings(self) -> int:
        """Upper bound of trainings (and solves) in the run (offspring failing the hover test skip theirs)."""
        return (self.mu + self.baseline_replicates + self.generations * self.lambda_
                + (3 if self.fresh_initial_best else 2) * self.fresh_seeds)

    @property
    def total_steps(self) -> int:
        """Upper bound of environment steps the run trains (before rounding to whole rollouts)."""
        offspring = self.inherit_steps if self.inherit else self.steps
        verdict = (3 if self.fresh_initial_best else 2) * self.fresh_seeds * self.steps
        if self.optimal:  # the search solves, only the verdict trains
            return verdict
        return (self.repeats * ((self.mu + self.baseline_replicates) * self.steps
                                + self.generations * self.lambda_ * offspring)
                + (3 if self.fresh_initial_best else 2) * self.fresh_seeds * self.steps)

    def replace(self, **changes) -> EvolutionConfig:
        """A copy with some fields changed (validated again); "lambda" is accepted for lambda_."""
        if "lambda" in changes:
            changes["lambda_"] = changes.pop("lambda")
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ConfigError(f"unknown evolution setting(s): {', '.join(sorted(unknown))}")
        return dataclasses.replace(self, **changes)

    # ---- serialisation (ConfigFile: from_dict, to_toml, save, load) ----------------------
    def to_dict(self) -> dict:
        """Plain dict with file keys ("lambda", train_options as a table)."""
        out = super().to_dict()
        out["train_options"] = self.train_options_dict
        return out

    @classmethod
    def preset_config(cls, preset: str | Preset = Preset.QUICK, **overrides) -> EvolutionConfig:
        """The named preset with some fields overridden (None values are ignored)."""
        try:
            p = Preset(preset.value if isinstance(preset, Preset) else str(preset))
        except ValueError:
            raise ConfigError(f"unknown preset {preset!r}; choose quick, lab, paper or optimal") from None
        base = PRESETS[p.value]
        overrides = {k: v for k, v in overrides.items() if v is not None}
        if Fitness.parse(overrides.get("fitness", base.fitness)) is Fitness.OPTIMAL and not base.optimal:
            # the search is cheap: the verdict gets K >= 10 fresh seeds and generation 0's best
            overrides.setdefault("fresh_seeds", max(base.fresh_seeds, OPTIMAL_VERDICT_REPEATS))
            overrides.setdefault("fresh_initial_best", True)
        return base.replace(**overrides)


def _key(name: str) -> str:
    return "lambda" if name == "lambda_" else name


#: the presets; quick finishes on a 2-core machine in about 9 minutes for one track
#: (19 trainings of 3.5 M steps, two at a time)
PRESETS: dict[str, EvolutionConfig] = {
    "quick": EvolutionConfig(preset="quick"),
    "paper": EvolutionConfig(preset="paper", mu=24, lambda_=24, generations=40,
                             steps=250_000_000),
    # one task on one 2-core machine in under 2 hours (docs/evolution.md, "The lab preset"):
    # 8 M steps is where the hexacopter learns circle and figure8; the training starts a
    # quarter of its episodes at the track's start and keeps the best evaluated policy, so
    # the fitness is what training learned
    "lab": EvolutionConfig(preset="lab", mu=4, lambda_=4, generations=4, steps=8_000_000,
                           inherit_steps=2_000_000, fresh_seeds=6, fresh_initial_best=True,
                           train_options=(("keep_best_every", 1_000_000), ("random_gate", 0.75))),
    # the cheap fitness (docs/evolution.md, "Optimal fitness"): 8 + 8 bodies for 20 generations are
    # 168 solves of about 1-10 CPU-s each on circle; the verdict is the lab preset's PPO training
    # (8 M steps, keep-best, a quarter of the starts at the fitness start) with 10 fresh seeds
    # for the final best, generation 0's best and the hexacopter
    "optimal": EvolutionConfig(preset="optimal", fitness="optimal", mu=8, lambda_=8, generations=20,
                               steps=8_000_000, fresh_seeds=OPTIMAL_VERDICT_REPEATS, fresh_initial_best=True,
                               train_options=(("keep_best_every", 1_000_000), ("random_gate", 0.75))),
}


@dataclass(frozen=True)
class ExecutionConfig:
    """How a run executes; changing it never changes the result.

    Attributes:
        backend: local (process pool), ray (Ray tasks) or inline (this process, for debugging).
        workers: concurrent trainings for the local backend; 0 = cores // threads.
        address: Ray cluster address (None starts or reuses a local Ray instance).
    """

    backend: Backend = Backend.LOCAL
    workers: int = 0
    address: str | None = None

    def __post_init__(self):
        try:
            object.__setattr__(self, "backend", Backend(getattr(self.backend, "value", self.backend)))
        except ValueError:
            raise ConfigError(f"unknown backend {self.backend!r}; choose local, ray or inline") from None
        if isinstance(self.workers, bool) or not isinstance(self.workers, int) or self.workers < 0:
            raise ConfigError(f"workers must be an integer >= 0, got {self.workers!r}")
        if self.address is not None and self.backend is not Backend.RAY:
            raise ConfigError("--address needs --backend ray")

    def resolved_workers(self, threads: int) -> int:
        """Workers to start: the given count, or cores // threads (at least 1)."""
        import os

        if self.workers:
            return self.workers
        return max(1, (os.cpu_count() or 1) // max(1, threads))

    def to_dict(self) -> dict:
        return {"backend": self.backend.value, "workers": self.workers, "address": self.address}


__all__ = ["Backend", "DEFAULT_EVALUATOR", "DEFAULT_HOVER_TEST", "EvolutionConfig", "ExecutionConfig",
           "Fitness", "OPTIMAL_EVALUATOR", "OPTIMAL_VERDICT_REPEATS", "PRESETS", "Preset"]
