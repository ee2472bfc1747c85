"""The data behind the reward-curve figure: episodic returns of a run's best body and baseline, smoothed and banded.

Pure functions of a `hexsitl.reports.data.RunData` snapshot; the curves' episode returns and
episode-end steps are the run store's, bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hexsitl.evolution.task import TaskKind
from hexsitl.reports.stats import Band, t_band


def curve_window(n_episodes: int, window: int) -> int:
    """Smoothing window of a plotted curve: the run's window, capped at a tenth of the episodes.

    A window longer than the curve would flatten it into its median, so short (quick-preset)
    curves keep their shape; at the paper's scale (10^5 episodes) the cap never binds.
    """
    return max(1, min(int(window), int(n_episodes) // 10))


@dataclass(frozen=True)
class Curve:
    """One training's episodic reward curve. steps, rewards, smoothed: (T,) (env steps, reward)."""

    key: str
    steps: np.ndarray
    rewards: np.ndarray
    smoothed: np.ndarray
    window: int


@dataclass(frozen=True)
class CurveGroup:
    """The curves of one body (its trainings over seeds) on a common step grid.

    Attributes:
        label: "best body" or "baseline".
        curves: the trainings' curves.
        grid: (M,) env steps spanning the overlap of the full-length curves (all of them if
            they do not overlap); values: (C, M) smoothed rewards interpolated onto it (NaN
            outside a curve, and the whole row NaN for a short curve).
        band: t_band(values): mean and 95 % band over the full-length trainings.
        short: keys of the curves left out of the grid, values and band because they end
            before 90 % of the longest curve's last step (e.g. a warm-started offspring's short
            training beside cold retrainings at the full budget): a mean over the overlap of
            such curves would be a mean of different budgets over the shortest one's span.
    """

    label: str
    curves: tuple[Curve, ...]
    grid: np.ndarray
    values: np.ndarray
    band: Band
    short: tuple[str, ...] = ()


def make_curve(key: str, rewards, steps, window: int) -> Curve:
    from hexsitl.metrics.learning import smooth

    r, s = np.asarray(rewards, dtype=float), np.asarray(steps, dtype=float)
    w = curve_window(r.size, window)
    return Curve(key, s, r, smooth(r, w), w)


#: a curve ending before this fraction of the group's longest curve is left out of its mean and band
SHORT_FRACTION = 0.9


def curve_group(label: str, curves, points: int = 200) -> CurveGroup:
    """Interpolate the full-length curves onto a shared grid of `points` env steps and band them.

    Curves ending before SHORT_FRACTION of the longest one's last step keep their place in
    `curves` but get NaN rows and are named in `short`.
    """
    curves = tuple(c for c in curves if c.steps.size)
    if not curves:
        return CurveGroup(label, (), np.zeros(0), np.zeros((0, 0)), t_band(np.zeros((0, 0))))
    longest = max(float(c.steps[-1]) for c in curves)
    full = [c.steps[-1] >= SHORT_FRACTION * longest for c in curves]
    kept = [c for c, f in zip(curves, full) if f]
    lo = max(c.steps[0] for c in kept)
    hi = min(c.steps[-1] for c in kept)
    if hi < lo:
        lo, hi = min(c.steps[0] for c in kept), max(c.steps[-1] for c in kept)
    grid = np.linspace(lo, hi, points) if hi > lo else np.array([lo])
    values = np.array([np.interp(grid, c.steps, c.smoothed, left=np.nan, right=np.nan) if f
                       else np.full(grid.size, np.nan) for c, f in zip(curves, full)])
    return CurveGroup(label, curves, grid, values, t_band(values),
                      tuple(c.key for c, f in zip(curves, full) if not f))


@dataclass(frozen=True)
class RewardCurves:
    """Episodic reward curves of a run's best body against its baseline (same budget)."""

    run: str
    best: CurveGroup
    baseline: CurveGroup
    #: the smoothing window asked for (episodes), before each curve's cap (`curve_window`)
    window: int | None = None


def reward_curves(run, window: int | None = None, points: int = 200) -> RewardCurves | None:
    """The best body's trainings (its own and fresh-seed ones) against the baseline's.

    window: smoothing window in episodes (default: the run's dynamics_window), capped by
    `curve_window`. None when no generation has closed.
    """
    best = run.best_id
    if best is None:
        return None
    window = run.config.dynamics_window if window is None else window

    def curves(keys):
        return [make_curve(k, *run.curves[k], window) for k in sorted(keys) if k in run.curves]

    best_keys = [f"ind/{best:05d}"] + [k for k, t in run.trainings.items() if t.kind == TaskKind.FRESH_BEST.value]
    base_keys = [k for k, t in run.trainings.items()
                 if t.kind in (TaskKind.BASELINE.value, TaskKind.FRESH_BASELINE.value)]
    return RewardCurves(run.name, curve_group("best body", curves(best_keys), points),
                        curve_group(f"baseline ({run.baseline.get('name', 'baseline')})",
                                    curves(base_keys), points), int(window))


__all__ = ["Curve", "CurveGroup", "RewardCurves", "curve_group", "curve_window", "make_curve", "reward_curves"]
