"""Learning-dynamics metrics of the paper, computed from one controller's episode-reward series.

Paper section "Metrics for Analysis", "Learning Dynamics Evaluation Metrics". The input is
the sequence of episode returns in the order the episodes ended, ``(T,)``, and optionally the
environment step at which each episode ended, ``(T,)``. Times are episode indices into the
smoothed curve (0-based); ``*_steps`` fields translate them to env steps.

Readings of the paper made here (each is tested):

* Smoothing is a *centred* sliding median of ``window`` episodes (paper: 1000), so a step in
  the raw rewards stays where it happened instead of lagging by half a window. The window at
  index t covers ``t - window//2 .. t + (window-1)//2``; near the ends, and for series shorter
  than the window, it is truncated to the episodes that exist. An even window takes the mean
  of its two middle values (``numpy.median``).
* t_b = argmax_t (r~_{t+1} - r~_t), the first index on ties; so a flat curve gives t_b = 0.
* t_c = the earliest t such that every r~_s, s >= t, lies within the band
  ``|r~_s - r~_T| <= max(rel_tol * |r~_T|, abs_tol)``. The band uses |r~_T| so it has a
  positive width for negative finals; ``abs_tol`` keeps a width when r~_T is 0 (a relative
  band of 0 is empty). The last point is always inside its own band, so that alone is not
  convergence: when only the final episode is inside (T >= 2), t_c is None.
* learning speed s = max(r~_t for t_b <= t <= t_c) / (t_c - t_b), in reward per episode;
  None when t_c is None or t_c <= t_b (no mid stage).
* stability = mean |r~_{t+1} - r~_t|; 0 for a single episode.
"""

from __future__ import annotations

import dataclasses
import math
import numbers

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

#: the paper's smoothing window, in episodes
PAPER_WINDOW = 1000
_CHUNK_ELEMENTS = 4_000_000  # bounds the memory np.median copies per chunk (~32 MB)


def _as_series(values, name: str) -> np.ndarray:
    x = np.asarray(values, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"{name} must be a 1-D series, got shape {x.shape}")
    if x.size == 0:
        raise ValueError(f"{name} is empty")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} contains non-finite values")
    return x


def _check_window(window) -> int:
    if isinstance(window, bool) or not isinstance(window, numbers.Integral) or window < 1:
        raise ValueError(f"window must be a positive integer, got {window!r}")
    return int(window)


def smooth(rewards, window: int = PAPER_WINDOW) -> np.ndarray:
    """Centred sliding median of an episode-reward series.

    Args:
        rewards: ``(T,)`` episode returns in episode order, T >= 1.
        window: episodes per window (paper: 1000); truncated at the ends of the series.
    Returns:
        ``(T,)`` float64 smoothed rewards r~_t, in reward units.
    Raises:
        ValueError: empty, non-1-D or non-finite rewards; window not a positive integer.
    """
    r = _as_series(rewards, "rewards")
    w = _check_window(window)
    n = r.size
    before, after = w // 2, (w - 1) // 2
    out = np.empty(n)
    first_full, last_full = before, n - 1 - after  # indices whose window fits entirely
    if last_full >= first_full:
        rows = sliding_window_view(r, w)  # row k is r[k : k + w], centred at k + before
        chunk = max(1, _CHUNK_ELEMENTS // w)
        for k in range(0, rows.shape[0], chunk):
            block = rows[k : k + chunk]
            out[first_full + k : first_full + k + block.shape[0]] = np.median(block, axis=1)
        edges = [*range(0, first_full), *range(last_full + 1, n)]
    else:
        edges = range(n)
    for t in edges:
        out[t] = np.median(r[max(0, t - before) : min(n, t + after + 1)])
    return out


@dataclasses.dataclass(frozen=True)
class LearningDynamics:
    """The paper's learning-dynamics descriptors of one training run (see module docstring)."""

    #: episode index of fastest learning progress, argmax of the first difference
    t_b: int
    #: episode index of convergence into the +-10 % band of the final value; None if never
    t_c: int | None
    #: env step at which episode t_b ended; None without steps
    t_b_steps: int | None
    #: env step at which episode t_c ended; None without steps or without t_c
    t_c_steps: int | None
    #: max smoothed reward over [t_b, t_c] / (t_c - t_b), reward per episode; None if undefined
    learning_speed: float | None
    #: max of the smoothed curve, reward units
    max_reward: float
    #: mean absolute first difference of the smoothed curve, reward per episode
    stability: float

    def to_dict(self) -> dict:
        """JSON-ready dict of plain Python numbers; undefined values are None, never NaN."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not math.isfinite(v):
                v = None
            out[f.name] = v
        return out


def _as_steps(steps, n: int) -> np.ndarray:
    s = _as_series(steps, "steps")
    if s.size != n:
        raise ValueError(f"steps has {s.size} entries for {n} episodes")
    if np.any(np.diff(s) < 0):
        raise ValueError("steps must be non-decreasing (the env step at which each episode ended)")
    if np.any(s != np.round(s)):
        raise ValueError("steps must be whole numbers of env steps")
    return s


def convergence_index(smoothed, *, rel_tol: float = 0.1, abs_tol: float = 1e-6) -> int | None:
    """t_c of a smoothed curve ``(T,)``: see the module docstring for the band and the None case."""
    s = _as_series(smoothed, "smoothed")
    final = s[-1]
    half_width = max(rel_tol * abs(final), abs_tol)
    outside = np.flatnonzero(np.abs(s - final) > half_width)
    t_c = 0 if outside.size == 0 else int(outside[-1]) + 1
    if s.size > 1 and t_c == s.size - 1:
        return None
    return t_c


def learning_dynamics(
    rewards,
    steps=None,
    window: int = PAPER_WINDOW,
    *,
    rel_tol: float = 0.1,
    abs_tol: float = 1e-6,
) -> LearningDynamics:
    """The paper's learning-dynamics descriptors of an episode-reward series.

    Args:
        rewards: ``(T,)`` episode returns in episode order, T >= 1.
        steps: optional ``(T,)`` env step at which each episode ended (non-decreasing whole
            numbers, e.g. the cumulative sum of episode lengths).
        window: smoothing window in episodes (paper: 1000).
        rel_tol: half-width of the convergence band relative to |final| (paper: 10 %).
        abs_tol: smallest half-width of the band, reward units (matters when final ~ 0).
    Returns:
        LearningDynamics.
    Raises:
        ValueError: empty or invalid rewards, steps or window; negative tolerances.
    """
    if rel_tol < 0 or abs_tol < 0:
        raise ValueError("rel_tol and abs_tol must be >= 0")
    s = smooth(rewards, window)
    step_of = None if steps is None else _as_steps(steps, s.size)
    diff = np.diff(s)  # (T-1,)
    t_b = int(np.argmax(diff)) if diff.size else 0
    t_c = convergence_index(s, rel_tol=rel_tol, abs_tol=abs_tol)
    speed = None
    if t_c is not None and t_c > t_b:
        speed = float(s[t_b : t_c + 1].max() / (t_c - t_b))
    return LearningDynamics(
        t_b=t_b,
        t_c=t_c,
        t_b_steps=None if step_of is None else int(step_of[t_b]),
        t_c_steps=None if step_of is None or t_c is None else int(step_of[t_c]),
        learning_speed=speed,
        max_reward=float(s.max()),
        stability=float(np.abs(diff).mean()) if diff.size else 0.0,
    )
