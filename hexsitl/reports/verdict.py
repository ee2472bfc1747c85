"""The verdicts of evolution runs from their cold fresh-seed retrainings: did evolution progress, and does
the best body beat the baseline?

Every number comes from the K cold retrainings with fresh seeds that a run makes at its end
(the final best body, the baseline, and with fresh_initial_best the best body of generation
0), all at the run's cold budget, so neither selection luck in the run nor inheritance can
inflate them. Tests are one-sided Mann-Whitney U tests on the gates; the baseline tests are
Holm-corrected across the runs given (the paper's procedure), the progress test is per run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hexsitl.reports.stats import Alternative, holm, mann_whitney


@dataclass(frozen=True)
class Verdict:
    """One run's two tests.

    Attributes:
        run, track: run name and its track.
        best, baseline, initial: (K,) gates of the fresh retrainings of the final best body, the
            baseline and generation 0's best body (initial empty when not retrained).
        vs_baseline: Mann-Whitney (best > baseline) as a dict (u, p, n_x, n_y, effect).
        vs_baseline_holm: its Holm-adjusted p over the runs of the report.
        vs_initial: Mann-Whitney (best > generation 0's best) dict, or None.
        initial_is_best: generation 0's best body is the final best (no progress to test).
        initial_vs_baseline: Mann-Whitney (generation 0's best > baseline) dict, or None.
        initial_vs_baseline_holm: its Holm-adjusted p over the runs that have one (NaN: none).
    """

    run: str
    track: str
    best: tuple[float, ...]
    baseline: tuple[float, ...]
    initial: tuple[float, ...]
    vs_baseline: dict
    vs_baseline_holm: float
    vs_initial: dict | None
    initial_is_best: bool
    initial_vs_baseline: dict | None = None
    initial_vs_baseline_holm: float = math.nan

    def to_dict(self) -> dict:
        f = lambda v: None if v is None or not math.isfinite(v) else float(v)  # noqa: E731
        return {"run": self.run, "track": self.track, "best": list(self.best), "baseline": list(self.baseline),
                "initial": list(self.initial), "vs_baseline": self.vs_baseline,
                "vs_baseline_holm": f(self.vs_baseline_holm), "vs_initial": self.vs_initial,
                "initial_is_best": self.initial_is_best, "initial_vs_baseline": self.initial_vs_baseline,
                "initial_vs_baseline_holm": f(self.initial_vs_baseline_holm)}


def verdicts(runs) -> list[Verdict]:
    """The verdicts of runs (hexsitl.reports.data.RunData) that have fresh retrainings."""
    from hexsitl.reports.data import best_body

    rows = []
    for run in runs:
        best = best_body(run)
        if best is None or not best.fresh_fitness:
            continue
        first = run.generations[0].population[0] if run.generations else None
        vs_base = mann_whitney(best.fresh_fitness, best.fresh_baseline_fitness, Alternative.GREATER)
        vs_init = (mann_whitney(best.fresh_fitness, best.fresh_initial_fitness, Alternative.GREATER)
                   if best.fresh_initial_fitness else None)
        if first == best.individual:  # generation 0's best is the final best: the same test
            init_base = vs_base
        elif best.fresh_initial_fitness:
            init_base = mann_whitney(best.fresh_initial_fitness, best.fresh_baseline_fitness, Alternative.GREATER)
        else:
            init_base = None
        rows.append((run, best, vs_base, vs_init, first == best.individual, init_base))
    adjusted = holm([r[2].p for r in rows]) if rows else np.zeros(0)
    initial_p = holm([math.nan if r[5] is None else r[5].p for r in rows]) if rows else np.zeros(0)
    return [Verdict(run=run.name, track=run.config.track, best=best.fresh_fitness,
                    baseline=best.fresh_baseline_fitness, initial=best.fresh_initial_fitness,
                    vs_baseline=vb.to_dict(), vs_baseline_holm=float(p),
                    vs_initial=None if vi is None else vi.to_dict(),
                    initial_is_best=same, initial_vs_baseline=None if ib is None else ib.to_dict(),
                    initial_vs_baseline_holm=float(q))
            for (run, best, vb, vi, same, ib), p, q in zip(rows, adjusted, initial_p)]


def samples(rows: list[Verdict], baseline: str = "baseline") -> dict:
    """Box-plot samples: run -> {"final best", "generation-0 best", baseline -> gates}."""
    out = {}
    for v in rows:
        group = {"final best": v.best}
        if v.initial:
            group["generation-0 best"] = v.initial
        group[baseline] = v.baseline
        out[v.run] = group
    return out


def headline(rows: list[Verdict], alpha: float = 0.05) -> str:
    """The verdicts in one line, for the figure's title: in how many runs the final best body (and
    generation 0's best, where it was retrained) beats the baseline at Holm-adjusted p < alpha."""
    final = sum(v.vs_baseline_holm < alpha for v in rows)
    text = f"final best beats the baseline in {final} of {len(rows)} run{'s' if len(rows) != 1 else ''}"
    tested = [v for v in rows if v.initial_vs_baseline is not None]
    if tested:
        initial = sum(v.initial_vs_baseline_holm < alpha for v in tested)
        text += f"; generation 0's best in {initial} of {len(tested)}"
    return f"{text} (one-sided Mann-Whitney, Holm p < {alpha:g})"


__all__ = ["Verdict", "headline", "samples", "verdicts"]
