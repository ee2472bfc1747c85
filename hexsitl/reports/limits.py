"""Learned vs limit: each run's policies' gates beside their bodies' optimal fitness, and the ratio.

For every run: its final best body, generation 0's best (when it is another body) and the
baseline. The policies are the run's PPO trainings of that body: its training during the run
(a PPO-fitness run's own fitness) and the cold fresh-seed retrainings of the verdict. The limit
is the body's optimal fitness (`hexsitl.reports.optimum`: an optimal-fitness run's store, the
run's cache, or solved and cached).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hexsitl import layout
from hexsitl.evolution.task import TaskKind
from hexsitl.reports.optimum import Optimum, OptimumCache, OptimumMode, body_optimum, gates_summary, stored_optimum
from hexsitl.tracks import Track


@dataclass(frozen=True)
class LimitRow:
    """One body of one run: its policies' gates against its optimal fitness.

    Attributes:
        run, track, body: run name, its track, and which body ("final best", "generation-0 best", baseline name).
        individual: its id (None for the baseline).
        optimum: its Optimum, None when not known (mode cached without a cached value, or off).
        run_gates: gates of its PPO training during the run (None in an optimal-fitness run or untrained).
        fresh: (K,) gates of its cold fresh-seed retrainings.
        median, best: of `fresh` (NaN without any).
    """

    run: str
    track: str
    body: str
    individual: int | None
    optimum: Optimum | None
    run_gates: float | None
    fresh: tuple[float, ...]
    median: float
    best: float

    @property
    def optimal_fitness(self) -> int | None:
        return None if self.optimum is None else self.optimum.fitness

    def ratio(self, gates) -> float:
        """gates / optimal fitness (NaN when either is missing)."""
        return math.nan if self.optimum is None else self.optimum.ratio(gates)

    def to_dict(self) -> dict:
        f = lambda v: None if v is None or not math.isfinite(v) else float(v)  # noqa: E731
        return {"run": self.run, "track": self.track, "body": self.body, "individual": self.individual,
                "optimum": None if self.optimum is None else self.optimum.to_dict(),
                "run_gates": self.run_gates, "fresh": list(self.fresh), "median": f(self.median),
                "best": f(self.best), "median_ratio": f(self.ratio(self.median)),
                "best_ratio": f(self.ratio(self.best)), "run_ratio": f(self.ratio(self.run_gates))}


def _fresh(run, kind: TaskKind) -> tuple[float, ...]:
    rows = sorted((t for t in run.trainings.values() if t.kind == kind.value and t.trained),
                  key=lambda t: t.replicate)
    return tuple(float(t.fitness) for t in rows)


def run_limits(run, mode: OptimumMode | str = OptimumMode.CACHED) -> list[LimitRow]:
    """The learned-vs-limit rows of one run (hexsitl.reports.data.RunData); [] before generation 0 closes
    or with mode off."""
    mode = OptimumMode.parse(mode)
    if mode is OptimumMode.OFF or not run.generations:
        return []
    frozen = run.path / layout.TRACK  # the run's own copy; the config's track where it has none
    track_toml = Track.load(frozen if frozen.is_file() else run.config.track).to_toml()
    cfg, cache = run.config, OptimumCache()
    physics = cfg.physics

    def limit(genome, propeller, name, training) -> Optimum | None:
        return stored_optimum(training) or body_optimum(genome, propeller, track_toml, physics, cache, mode, name)

    def row(label, individual, genome, propeller, training, fresh_kind) -> LimitRow:
        fresh = _fresh(run, fresh_kind)
        _, median, best = gates_summary(fresh)
        ppo = training is not None and training.trained and stored_optimum(training) is None
        return LimitRow(run.name, cfg.track, label, individual, limit(genome, propeller, label, training),
                        float(training.fitness) if ppo else None, fresh, median, best)

    final = run.best_id
    first = run.generations[0].population[0]
    rows = [row("final best", final, run.individuals[final].genome, cfg.propeller, run.training_of(final),
                TaskKind.FRESH_BEST)]
    if first != final:
        rows.append(row("generation-0 best", first, run.individuals[first].genome, cfg.propeller,
                        run.training_of(first), TaskKind.FRESH_FIRST))
    base = run.baseline
    if base.get("genome") is not None:
        rows.append(row(base.get("name", "baseline"), None, base["genome"], base.get("propeller", cfg.propeller),
                        run.trainings.get(f"{TaskKind.BASELINE.value}/0"), TaskKind.FRESH_BASELINE))
    return rows


__all__ = ["LimitRow", "run_limits"]
