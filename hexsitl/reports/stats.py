"""Statistics of the reports: t-distribution confidence bands, the Mann-Whitney U test, Holm's correction.

All functions are pure and take plain arrays. Missing values are NaN and are left out
column by column (a run that has not reached generation g simply contributes nothing there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np

from hexsitl.errors import ConfigError


@dataclass(frozen=True)
class Band:
    """Mean and two-sided t confidence interval of each column of a sample matrix.

    Attributes:
        mean: (G,) column means over the finite samples; NaN where a column has none.
        low, high: (G,) interval bounds, mean -+ t_{(1+level)/2, n-1} s / sqrt(n), s the
            sample standard deviation (ddof 1); NaN where a column has fewer than 2 samples.
        n: (G,) finite samples per column.
        level: confidence level (0.95 for the reports' 95 % bands).
    """

    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray
    n: np.ndarray
    level: float

    def to_dict(self) -> dict:
        """JSON-ready lists; NaN becomes None."""
        return {"mean": _list(self.mean), "low": _list(self.low), "high": _list(self.high),
                "n": [int(v) for v in self.n], "level": self.level}


def _list(a) -> list:
    return [None if not math.isfinite(v) else float(v) for v in np.asarray(a, dtype=float)]


def t_band(samples, level: float = 0.95) -> Band:
    """Column-wise mean and t-distribution confidence interval.

    Args:
        samples: (R, G) samples (rows: runs or individuals, columns: generations or grid
            points), NaN for missing; a 1-D (R,) array is one column.
        level: confidence level in (0, 1).
    Returns:
        Band with (G,) arrays.
    Raises:
        ConfigError: level outside (0, 1) or samples with more than 2 dimensions.
    """
    from scipy import stats

    if not 0.0 < level < 1.0:
        raise ConfigError(f"confidence level must be in (0, 1), got {level!r}")
    x = np.asarray(samples, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2:
        raise ConfigError(f"samples must be (rows, columns), got shape {x.shape}")
    finite = np.isfinite(x)
    n = finite.sum(axis=0)
    total = np.where(finite, x, 0.0).sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(n > 0, total / np.maximum(n, 1), np.nan)
        dev = np.where(finite, x - mean, 0.0)
        var = np.where(n > 1, (dev**2).sum(axis=0) / np.maximum(n - 1, 1), np.nan)
        t = np.where(n > 1, stats.t.ppf(0.5 + level / 2.0, np.maximum(n - 1, 1)), np.nan)
        half = t * np.sqrt(var / np.maximum(n, 1))
    return Band(mean=mean, low=mean - half, high=mean + half, n=n.astype(int), level=float(level))


class Alternative(str, Enum):
    """Alternative hypothesis of the Mann-Whitney U test (x against y)."""

    TWO_SIDED = "two-sided"
    GREATER = "greater"  #: x tends to be larger than y
    LESS = "less"
    default = "two-sided"


@dataclass(frozen=True)
class MannWhitney:
    """Result of a Mann-Whitney U test of sample x against sample y.

    Attributes:
        u: U statistic of x: the number of pairs (x_i, y_j) with x_i > y_j, ties counting 1/2.
        p: p-value (scipy.stats.mannwhitneyu, method "auto": exact for small samples without
            ties, else the normal approximation with tie and continuity correction); 1.0 when
            every value in both samples is equal; NaN when a sample is empty.
        n_x, n_y: sample sizes.
        effect: U / (n_x n_y), the probability that a random x beats a random y (ties 1/2);
            0.5 means no tendency. NaN when a sample is empty.
        alternative: the alternative hypothesis tested.
    """

    u: float
    p: float
    n_x: int
    n_y: int
    effect: float
    alternative: str

    def to_dict(self) -> dict:
        f = lambda v: None if not math.isfinite(v) else float(v)  # noqa: E731
        return {"u": f(self.u), "p": f(self.p), "n_x": self.n_x, "n_y": self.n_y,
                "effect": f(self.effect), "alternative": self.alternative}


def u_statistic(x, y) -> float:
    """U of x against y by direct pair counting: #(x_i > y_j) + 0.5 #(x_i = y_j)."""
    a, b = np.asarray(x, dtype=float)[:, None], np.asarray(y, dtype=float)[None, :]
    return float((a > b).sum() + 0.5 * (a == b).sum())


def mann_whitney(x, y, alternative: str | Alternative = Alternative.TWO_SIDED) -> MannWhitney:
    """Mann-Whitney U test of x against y (NaN values are dropped first).

    Args:
        x, y: (n_x,), (n_y,) samples, e.g. the fitness of K trainings of a design and of the
            standard hexacopter.
        alternative: "two-sided", "greater" (x larger) or "less".
    """
    from scipy import stats

    alt = Alternative(getattr(alternative, "value", alternative))
    a = np.asarray(x, dtype=float).reshape(-1)
    b = np.asarray(y, dtype=float).reshape(-1)
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    if a.size == 0 or b.size == 0:
        return MannWhitney(math.nan, math.nan, int(a.size), int(b.size), math.nan, alt.value)
    u = u_statistic(a, b)
    if np.all(np.concatenate([a, b]) == a[0]):
        p = 1.0  # no information at all: scipy's normal approximation would divide by zero
    else:
        p = float(stats.mannwhitneyu(a, b, alternative=alt.value).pvalue)
    return MannWhitney(u, p, int(a.size), int(b.size), u / (a.size * b.size), alt.value)


def holm(pvalues) -> np.ndarray:
    """Holm-Bonferroni adjusted p-values (same order as given; NaN stays NaN).

    The k-th smallest of m p-values becomes max over j <= k of min(1, (m - j + 1) p_(j)).
    """
    p = np.asarray(pvalues, dtype=float).reshape(-1)
    out = np.full(p.shape, np.nan)
    valid = np.flatnonzero(np.isfinite(p))
    m = valid.size
    if m == 0:
        return out
    order = valid[np.argsort(p[valid], kind="stable")]
    adjusted = np.minimum(1.0, (m - np.arange(m)) * p[order])
    out[order] = np.maximum.accumulate(adjusted)
    return out


__all__ = ["Alternative", "Band", "MannWhitney", "holm", "mann_whitney", "t_band", "u_statistic"]
