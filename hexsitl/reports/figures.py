"""Report figures of evolution runs as matplotlib Figure objects (Agg, no pyplot state), and PNG output.

Every function takes the data objects of `hexsitl.reports.data` and returns a new
`matplotlib.figure.Figure`; matplotlib is imported only when a figure is made. Bands are the
95 % t-intervals carried by the data; where a band is undefined (one sample) only the line
is drawn and the legend says so.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np

#: one colour per run / design, in order
COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink",
           "tab:gray", "tab:olive", "tab:cyan")


def colour(i: int) -> str:
    return COLOURS[i % len(COLOURS)]


def new_figure(width: float, height: float):
    """A Figure with constrained layout, not registered with pyplot."""
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), layout="constrained")


def png_bytes(fig, dpi: int = 100) -> bytes:
    """The figure rendered as PNG by the Agg renderer (no metadata, so equal data give equal bytes)."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi, metadata={"Software": None})
    return buffer.getvalue()


def save_png(fig, path, dpi: int = 100) -> Path:
    """Write the figure as a PNG file; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(png_bytes(fig, dpi))
    return path


#: one line under a learning-dynamics panel's title saying what is plotted (hexsitl.metrics.learning;
#: r~ is a training's episode returns smoothed by a centred sliding median of the run's window)
DYNAMICS_NOTES = {
    "max_reward": "highest smoothed return r~ of each training",
    "learning_speed": "max r~ on [t_b, t_c] / (t_c - t_b), t_c: r~ stays within 10 % of its end\n"
                      "(none for a training whose r~ never settles after t_b)",
    "stability": "mean |r~(t+1) - r~(t)| over episodes t; lower is steadier",
    "t_b_steps": "env step t_b of the largest one-episode rise of r~",
}


def _band_plot(ax, x, band, c, label: str, floor: float | None = None) -> None:
    """The mean line (points marked, so a value between gaps shows) and its band; `floor` clips the band
    of a quantity that cannot go below it."""
    isolated = _isolated(band.mean)
    ax.plot(x, band.mean, color=c, linewidth=2.0, label=label, marker="o" if isolated.any() else None,
            markersize=4, markevery=None if not isolated.any() else np.flatnonzero(isolated).tolist())
    if np.isfinite(band.low).any():
        low = band.low if floor is None else np.maximum(band.low, floor)
        label = f"{int(100 * band.level)} % band" + ("" if floor is None else f" (>= {floor:g})")
        lone = _isolated(low)  # a band column between undefined ones: fill_between draws nothing there
        spans = np.isfinite(low).sum() > lone.sum()
        if spans:
            ax.fill_between(x, low, band.high, color=c, alpha=0.2, linewidth=0, label=label)
        if lone.any():
            ax.vlines(np.asarray(x)[lone], low[lone], band.high[lone], color=c, alpha=0.2, linewidth=8,
                      label=None if spans else label)


def _isolated(y) -> np.ndarray:
    """(N,) True where a finite value has no finite neighbour, so a line through it draws nothing."""
    f = np.isfinite(np.asarray(y, dtype=float))
    left = np.concatenate([[False], f[:-1]])
    right = np.concatenate([f[1:], [False]])
    return f & ~left & ~right


def _series_axes(ax, series, c: str = "tab:blue", note: str | None = None) -> None:
    """Thin line per row, the mean over rows, and the band (if defined); `note` is a line under the title."""
    x = series.generations
    ax.set_title(series.title + (f"\n{note}" if note else ""), fontsize=10 if not note else 9)
    ax.set_xlabel("generation")
    ax.set_ylabel(series.unit)
    if x.size:
        ax.set_xticks(x if x.size <= 12 else np.linspace(0, x[-1], 6).round())
        ax.set_xlim(x[0] - 0.2, x[-1] + 0.2)
    ax.grid(True, linewidth=0.3, alpha=0.5)
    finite = series.values[np.isfinite(series.values)]
    if not finite.size:  # say so rather than draw an empty panel with a legend or a made-up value axis
        ax.text(0.5, 0.5, "no value in any generation\n(undefined for these trainings)", ha="center",
                va="center", transform=ax.transAxes, fontsize=9, color="0.4")
        ax.set_yticks([])
        return
    if series.values.shape[0] > 1:
        for row in series.values:
            lone = _isolated(row)
            ax.plot(x, row, color=c, linewidth=0.7, alpha=0.35, marker="o" if lone.any() else None,
                    markersize=2.5, markevery=np.flatnonzero(lone).tolist() if lone.any() else None)
    n = int(series.band.n.max()) if series.band.n.size else 0
    floor = 0.0 if finite.min() >= 0 else None  # a non-negative quantity's band stops at 0
    if series.values.shape[0] == 1:
        label = series.rows[0] if series.rows else ""
    elif n > 1:
        label = f"mean over {n} {series.across}"
    else:  # several rows, but at most one value per generation: say so, not one row's name
        label = f"the one of {series.values.shape[0]} {series.across} with a value"
    _band_plot(ax, x, series.band, c, label, floor)
    if floor is not None:
        _floor_limits(ax, finite)
    missing = [int(g) for g, m in zip(x, series.band.mean) if not np.isfinite(m)]
    if missing:
        ax.text(0.99, 0.01, f"no value in generation{'s' * (len(missing) > 1)} {_ranges(missing)}",
                transform=ax.transAxes, ha="right", va="bottom", fontsize=7, color="0.4")
    ax.legend(fontsize=7, loc="best")


def _floor_limits(ax, finite) -> None:
    """Value limits of a non-negative quantity: where matplotlib's margin would show negative values
    (data at or near 0), start just below 0 (so points at 0 stay visible); an all-zero quantity
    reaches 1 (matplotlib would centre a +-0.05 range on it). Data far from 0 keep their range."""
    bottom, top = ax.get_ylim()
    if float(np.max(finite)) <= 0.0:
        top = 1.0
    if bottom < 0.0:
        ax.set_ylim(-0.03 * top, top)


def _ranges(values) -> str:
    """Sorted integers as "0-2, 5"."""
    out, start = [], None
    for i, v in enumerate(values):
        if start is None:
            start = v
        if i + 1 == len(values) or values[i + 1] != v + 1:
            out.append(f"{start}" if start == v else f"{start}-{v}")
            start = None
    return ", ".join(out)


def fitness_figure(fitness: dict, diversity, title: str):
    """Mean fitness, max fitness and diversity over generations (three panels).

    The title adds the result: the max fitness (mean over runs) of the first and last generation.
    """
    fig = new_figure(13.0, 4.0)
    axes = fig.subplots(1, 3)
    for ax, s, c in zip(axes, (fitness["mean_fitness"], fitness["max_fitness"], diversity),
                        ("tab:blue", "tab:red", "tab:green")):
        _series_axes(ax, s, c)
    fig.suptitle(f"{title}; {_progress(fitness['max_fitness'])}", fontsize=11)
    return fig


def _progress(series) -> str:
    """The max fitness from the first to the last generation with a value, in words."""
    mean = series.band.mean
    have = np.flatnonzero(np.isfinite(mean))
    if not have.size:
        return "no generation closed"
    first, last = int(have[0]), int(have[-1])
    runs = series.values.shape[0]
    what = "max fitness" + (f" (mean of {runs} runs)" if runs > 1 else "")
    if first == last:
        return f"{what} {mean[first]:.3g} {series.unit} in generation {first}"
    return (f"{what} {mean[first]:.3g} {series.unit} in generation {series.generations[first]}, "
            f"{mean[last]:.3g} in generation {series.generations[last]}")


def dynamics_figure(series: dict, title: str):
    """The learning-dynamics metrics over generations, one panel each (2 x 2), each with a line saying
    what it is (DYNAMICS_NOTES)."""
    fig = new_figure(11.0, 7.8)
    axes = fig.subplots(2, 2).ravel()
    for ax, (name, s), c in zip(axes, series.items(), ("tab:purple", "tab:blue", "tab:brown", "tab:olive")):
        _series_axes(ax, s, c, DYNAMICS_NOTES.get(name))
        if name == "t_b_steps" and np.isfinite(s.values).any():
            ax.ticklabel_format(axis="y", style="sci", scilimits=(0, 3))
    fig.suptitle(title, fontsize=11)
    return fig


def body_figure(airframe, title: str):
    """Top and isometric views of a body (hexsitl.models.plot.draw_airframe)."""
    from hexsitl.models.plot import draw_airframe

    top, _ = draw_airframe(airframe)
    fig = top.figure
    fig.suptitle(title, fontsize=11, y=0.985, va="top")
    return fig


def reward_figure(curves, title: str):
    """Episodic reward of the best body vs the baseline over training env steps.

    Raw episode returns are faint dots, each training's smoothed curve a thin line, the mean
    over trainings on the shared grid a thick line with its 95 % band. A training much shorter
    than the others of its body (CurveGroup.short) is a dashed line of its own, not in the mean.
    The title adds where each mean ends.
    """
    fig = new_figure(9.0, 5.2)
    ax = fig.subplots()
    ends = []
    for group, c in ((curves.best, "tab:red"), (curves.baseline, "tab:blue")):
        short = set(group.short)
        for curve in group.curves:
            ax.plot(curve.steps, curve.rewards, ".", color=c, markersize=1.5, alpha=0.15)
            if curve.key in short:
                ax.plot(curve.steps, curve.smoothed, color=c, linewidth=1.2, linestyle="--", alpha=0.9,
                        label=f"{group.label}: {_training_name(curve.key)}, {curve.steps[-1]:.3g} env steps "
                              "(shorter; not in the mean)")
            else:
                ax.plot(curve.steps, curve.smoothed, color=c, linewidth=0.8, alpha=0.5)
        n = len(group.curves) - len(short)
        if group.grid.size and n:
            _band_plot(ax, group.grid, group.band, c, f"{group.label}, mean of {n} training{'s' * (n > 1)}")
            finite = group.band.mean[np.isfinite(group.band.mean)]
            if finite.size:
                ends.append(f"{group.label.split(' (')[0]} ends at {finite[-1]:.3g}")
    windows = sorted({cv.window for g in (curves.best, curves.baseline) for cv in g.curves})
    ax.set_xlabel("env steps")
    ax.set_ylabel("episode return")
    ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 3))
    lines = [title] + ([f"mean smoothed return: {', '.join(ends)}"] if ends else [])
    lines += _smoothing(windows, curves.window).split("\n")
    ax.set_title("\n".join(_wrap(line, 100) for line in lines), fontsize=10)
    ax.grid(True, linewidth=0.3, alpha=0.5)
    ax.legend(fontsize=8, loc="best")
    return fig


def _wrap(text: str, width: int) -> str:
    """Text wrapped at spaces to lines of at most `width` characters."""
    import textwrap

    return "\n".join(textwrap.wrap(text, width)) or text


def _training_name(key: str) -> str:
    """A run-store training key in words."""
    kind = key.split("/")[0]
    return {"ind": "its training in the run", "baseline": "training in the run"}.get(kind, key)


def _smoothing(windows, asked: int | None = None) -> str:
    """What the thin lines are: each training's returns smoothed by a centred sliding median, and why the
    windows may differ between trainings."""
    if not windows:
        return "(dots: episode returns)"
    span = f"{windows[0]} episodes" if len(windows) == 1 else f"{windows[0]} to {windows[-1]} episodes"
    if asked is None:
        why = "at most a tenth of each training's episodes"
    elif windows == [asked]:
        why = "the run's dynamics_window, or the report's --window"
    else:
        why = f"the {asked}-episode window (dynamics_window or --window), at most a tenth of each training"
    return f"dots: episode returns; thin lines: each training's centred sliding median over {span}\n({why})"


# ---- cross-task comparison ---------------------------------------------------------------------
def radar_figure(tasks, values: dict, title: str, unit: str = "gates"):
    """A radar plot: one spoke per task, one closed polygon per design.

    Args:
        tasks: (T,) task names (spokes).
        values: design label -> (T,) values, NaN where unknown (drawn at 0, marked open).
    The radius starts at 0 and reaches at least 1 (so an all-zero result reads as 0 of 1, not as a
    tiny made-up scale).
    """
    fig = new_figure(6.5, 6.0)
    ax = fig.add_subplot(projection="polar")
    t = len(tasks)
    angles = np.linspace(0.0, 2.0 * math.pi, t, endpoint=False)
    closed = np.append(angles, angles[:1]) if t else angles
    top = 0.0
    for i, (label, v) in enumerate(values.items()):
        v = np.asarray(v, dtype=float)
        shown = np.where(np.isfinite(v), v, 0.0)
        top = max(top, float(shown.max()) if shown.size else 0.0)
        ax.plot(closed, np.append(shown, shown[:1]), color=colour(i), linewidth=1.8, marker="o", label=label,
                linestyle=("-", "--", ":", "-.")[i % 4])  # equal polygons stay visible
        ax.fill(closed, np.append(shown, shown[:1]), color=colour(i), alpha=0.08)
        unknown = ~np.isfinite(v)
        if unknown.any():  # open markers where the value is unknown
            ax.plot(angles[unknown], shown[unknown], "o", markerfacecolor="white", markeredgecolor=colour(i))
    ax.set_xticks(angles)
    ax.set_xticklabels(list(tasks))
    ax.set_rlabel_position(180.0 / max(t, 1))  # between the first two spokes
    ax.set_ylim(0.0, max(1.0, 1.15 * top))
    ax.set_title(f"{title} [{unit}]", fontsize=11)
    ax.legend(fontsize=8, loc="upper right", bbox_to_anchor=(1.25, 1.1))
    return fig


def _tick_label(label: str, d, width: int = 14) -> str:
    """A design's box label: its name wrapped to `width` characters, its sample count and median."""
    import textwrap

    name = "\n".join(textwrap.wrap(str(label), width, break_on_hyphens=False)) or str(label)
    return f"{name}\nn = {d.size}" + (f"\nmedian {np.median(d):.3g}" if d.size else "")


def box_figure(tasks, samples: dict, title: str, unit: str):
    """Box plots of a metric: one panel per task, one box per design (every sample as a dot).

    Args:
        tasks: (T,) task names.
        samples: task -> {design label -> (K,) samples, NaN for missing (left out)}.
    Each box is labelled (horizontally, under its own tick) with the design, its number of
    samples and their median; a non-negative metric's axis starts at 0.
    """
    t = max(1, len(tasks))
    designs = max([len(samples.get(task, {})) for task in tasks] + [1])
    fig = new_figure(max(5.0, max(3.6, 1.2 * designs + 0.6) * t), 4.4)
    axes = np.atleast_1d(fig.subplots(1, t, squeeze=False)[0])
    for ax, task in zip(axes, tasks):
        per = samples.get(task, {})
        labels = list(per)
        data = [np.asarray(per[k], dtype=float) for k in labels]
        data = [d[np.isfinite(d)] for d in data]
        positions = np.arange(1, len(labels) + 1)
        kept = [(p, d) for p, d in zip(positions, data) if d.size]
        if kept:
            box = ax.boxplot([d for _, d in kept], positions=[p for p, _ in kept], widths=0.6,
                             patch_artist=True, showfliers=False, medianprops={"color": "black"})
            for patch, (p, _) in zip(box["boxes"], kept):
                patch.set_facecolor(colour(int(p) - 1))
                patch.set_alpha(0.35)
        else:  # no sample at all: no made-up value axis
            ax.set_yticks([])
        for p, d in zip(positions, data):
            jitter = np.linspace(-0.12, 0.12, d.size) if d.size > 1 else np.zeros(d.size)
            ax.plot(p + jitter, d, "o", color=colour(int(p) - 1), markersize=3.5)
            if not d.size:
                ax.text(p, 0.5, "none", transform=ax.get_xaxis_transform(), ha="center", fontsize=8)
        finite = np.concatenate(data) if data else np.zeros(0)
        if finite.size and finite.min() >= 0:
            _floor_limits(ax, finite)
        ax.set_xticks(positions)
        ax.set_xlim(0.4, len(labels) + 0.6)
        ax.set_xticklabels([_tick_label(k, d) for k, d in zip(labels, data)], fontsize=8)
        ax.set_title(task, fontsize=10)
        ax.set_ylabel(f"{title} [{unit}]" if len(unit) <= 3 else unit)  # a bare "s" says little
        ax.grid(True, axis="y", linewidth=0.3, alpha=0.5)
    fig.suptitle(title, fontsize=11)
    return fig


__all__ = ["COLOURS", "DYNAMICS_NOTES", "body_figure", "box_figure", "dynamics_figure", "fitness_figure", "new_figure",
           "png_bytes", "radar_figure", "reward_figure", "save_png"]
