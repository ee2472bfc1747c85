"""The data behind the comparison figures and table: samples per task and design, radar values, Mann-Whitney rows.

`load_comparison` reads a comparison folder (also while it runs); everything else is a pure
function of the resulting `Comparison`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hexsitl import layout
from hexsitl.reports.compare_config import CompareConfig
from hexsitl.reports.stats import MannWhitney, holm, mann_whitney

#: the per-training metrics compared: name -> (title, unit)
METRICS = {
    "fitness": ("fitness", "gates"),
    "lap_time": ("average lap time", "s"),
    "max_reward": ("maximum training-episode return", "reward"),
}


@dataclass(frozen=True)
class Comparison:
    """The recorded results of a comparison.

    Attributes:
        config: its CompareConfig.
        tasks: (T,) task names; designs: (D,) design labels, the baseline first.
        samples: metric -> task -> design -> (K,) values by replicate, NaN where not trained
            yet, or where there is no value (no lap completed: lap_time; unknown max_reward).
        done, total: trainings recorded and planned.
        seconds: wall time of the recorded trainings summed (s).
    """

    config: CompareConfig
    tasks: tuple[str, ...]
    designs: tuple[str, ...]
    samples: dict
    done: int
    total: int
    seconds: float

    @property
    def baseline(self) -> str:
        return self.config.baseline


def load_comparison(out) -> Comparison:
    """Read a comparison folder's task stores."""
    from hexsitl.evolution.store import RunStore, store_path
    from hexsitl.reports.compare import COMPARE_KIND, task_dir

    out = Path(out)
    config = CompareConfig.load(out / layout.COMPARE_CONFIG)
    base = config.designs[[d.label for d in config.designs].index(config.baseline)]
    labels = (base.label,) + tuple(d.label for d in config.designs if d.label != base.label)
    k = config.repeats
    samples = {m: {t: {d: np.full(k, np.nan) for d in labels} for t in config.tasks} for m in METRICS}
    done, seconds = 0, 0.0
    for task in config.tasks:
        folder = task_dir(out, config, task)
        if not store_path(folder).is_file():
            continue
        with RunStore.open(folder, readonly=True) as store:
            for t in store.trainings(COMPARE_KIND):
                label = t.key.rsplit("/", 1)[0]
                if label not in labels or t.replicate is None or not 0 <= t.replicate < k:
                    continue
                done += 1
                seconds += t.seconds or 0.0
                for metric in METRICS:
                    value = getattr(t, metric)
                    samples[metric][task][label][t.replicate] = math.nan if value is None else float(value)
    return Comparison(config, config.tasks, labels, samples, done, k * len(config.tasks) * len(labels), seconds)


def radar_values(comp: Comparison, stat: str, metric: str = "fitness") -> dict[str, np.ndarray]:
    """design -> (T,) the max or median of a metric over the replicates of each task (NaN if none)."""
    fn = {"max": np.nanmax, "median": np.nanmedian}[stat]
    out = {}
    for d in comp.designs:
        values = [comp.samples[metric][t][d] for t in comp.tasks]
        out[d] = np.array([fn(v) if np.isfinite(v).any() else math.nan for v in values])
    return out


@dataclass(frozen=True)
class ComparisonRow:
    """One design against the baseline on one task (fitness; the other metrics summarised).

    Attributes:
        task, design: what is compared.
        n, n_baseline: trainings recorded.
        median, baseline_median, max, baseline_max: fitness (gates).
        lap_time, baseline_lap_time: mean over trainings that completed a lap (s), NaN if none.
        laps, baseline_laps: trainings that completed a lap.
        max_reward, baseline_max_reward: median over trainings of the max training return.
        test: Mann-Whitney U of the design's fitness against the baseline's (two-sided).
        p_holm: its p-value after Holm's correction over all rows of the table.
        verdict: "better", "worse" (Holm-adjusted p < alpha) or "no significant difference".
    """

    task: str
    design: str
    n: int
    n_baseline: int
    median: float
    baseline_median: float
    max: float
    baseline_max: float
    lap_time: float
    baseline_lap_time: float
    laps: int
    baseline_laps: int
    max_reward: float
    baseline_max_reward: float
    test: MannWhitney
    p_holm: float
    verdict: str

    def to_dict(self) -> dict:
        out = {}
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            if isinstance(v, MannWhitney):
                v = v.to_dict()
            elif isinstance(v, float) and not math.isfinite(v):
                v = None
            out[name] = v
        return out


def _stat(fn, x) -> float:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(fn(x)) if x.size else math.nan


def comparison_table(comp: Comparison, alpha: float = 0.05) -> list[ComparisonRow]:
    """Every non-baseline design against the baseline on every task, in task then design order."""
    rows = []
    base = comp.baseline
    for task in comp.tasks:
        fit, lap, rew = (comp.samples[m][task] for m in ("fitness", "lap_time", "max_reward"))
        for d in comp.designs:
            if d == base:
                continue
            x, y = fit[d], fit[base]
            rows.append(dict(
                task=task, design=d, n=int(np.isfinite(x).sum()), n_baseline=int(np.isfinite(y).sum()),
                median=_stat(np.median, x), baseline_median=_stat(np.median, y),
                max=_stat(np.max, x), baseline_max=_stat(np.max, y),
                lap_time=_stat(np.mean, lap[d]), baseline_lap_time=_stat(np.mean, lap[base]),
                laps=int(np.isfinite(lap[d]).sum()), baseline_laps=int(np.isfinite(lap[base]).sum()),
                max_reward=_stat(np.median, rew[d]), baseline_max_reward=_stat(np.median, rew[base]),
                test=mann_whitney(x, y)))
    adjusted = holm([r["test"].p for r in rows])
    out = []
    for r, p in zip(rows, adjusted):
        verdict = "no significant difference"
        if math.isfinite(p) and p < alpha:
            verdict = "better" if r["test"].effect > 0.5 else "worse"
        out.append(ComparisonRow(**r, p_holm=float(p), verdict=verdict))
    return out


__all__ = ["Comparison", "ComparisonRow", "METRICS", "comparison_table", "load_comparison", "radar_values"]
