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


def _band_plot(ax, x, band, c, label: str, floor: float | None = None) -> None:
    """The mean line and its band; `floor` clips the band of a quantity that cannot go below it."""
    ax.plot(x, band.mean, color=c, linewidth=2.0, label=label)
    if np.isfinite(band.low).any():
        low = band.low if floor is None else np.maximum(band.low, floor)
        ax.fill_between(x, low, band.high, color=c, alpha=0.2, linewidth=0,
                        label=f"{int(100 * band.level)} % band" + ("" if floor is None else f" (>= {floor:g})"))


def _series_axes(ax, series, c: str = "tab:blue") -> None:
    """Thin line per row, the mean over rows, and the band (if defined)."""
    x = series.generations
    ax.set_title(series.title, fontsize=10)
    ax.set_xlabel("generation")
    ax.set_ylabel(series.unit)
    if x.size:
        ax.set_xticks(x if x.size <= 12 else np.linspace(0, x[-1], 6).round())
    ax.grid(True, linewidth=0.3, alpha=0.5)
    finite = series.values[np.isfinite(series.values)]
    if not finite.size:  # say so rather than draw an empty panel with a legend
        ax.text(0.5, 0.5, "no value in any generation\n(undefined for these trainings)", ha="center",
                va="center", transform=ax.transAxes, fontsize=9, color="0.4")
        return
    if series.values.shape[0] > 1:
        for row in series.values:
            ax.plot(x, row, color=c, linewidth=0.7, alpha=0.35)
    n = int(series.band.n.max()) if series.band.n.size else 0
    floor = 0.0 if finite.min() >= 0 else None  # a non-negative quantity's band stops at 0
    _band_plot(ax, x, series.band, c, f"mean over {n} {series.across}" if n > 1 else series.rows[0]
               if series.rows else "", floor)
    ax.legend(fontsize=7, loc="best")


def fitness_figure(fitness: dict, diversity, title: str):
    """Mean fitness, max fitness and diversity over generations (three panels)."""
    fig = new_figure(13.0, 4.0)
    axes = fig.subplots(1, 3)
    for ax, s, c in zip(axes, (fitness["mean_fitness"], fitness["max_fitness"], diversity),
                        ("tab:blue", "tab:red", "tab:green")):
        _series_axes(ax, s, c)
    fig.suptitle(title, fontsize=11)
    return fig


def dynamics_figure(series: dict, title: str):
    """The learning-dynamics metrics over generations, one panel each (2 x 2)."""
    fig = new_figure(11.0, 7.5)
    axes = fig.subplots(2, 2).ravel()
    for ax, (name, s), c in zip(axes, series.items(), ("tab:purple", "tab:blue", "tab:brown", "tab:olive")):
        _series_axes(ax, s, c)
        if name == "t_b_steps":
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
    over trainings on the shared grid a thick line with its 95 % band.
    """
    fig = new_figure(9.0, 5.0)
    ax = fig.subplots()
    for group, c in ((curves.best, "tab:red"), (curves.baseline, "tab:blue")):
        for curve in group.curves:
            ax.plot(curve.steps, curve.rewards, ".", color=c, markersize=1.5, alpha=0.15)
            ax.plot(curve.steps, curve.smoothed, color=c, linewidth=0.8, alpha=0.5)
        if group.grid.size:
            n = len(group.curves)
            _band_plot(ax, group.grid, group.band, c, f"{group.label}, mean of {n} training{'s' * (n > 1)}")
    windows = sorted({cv.window for g in (curves.best, curves.baseline) for cv in g.curves})
    ax.set_xlabel("env steps")
    ax.set_ylabel("episode return")
    ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 3))
    ax.set_title(f"{title}\n{_smoothing(windows)}", fontsize=10)
    ax.grid(True, linewidth=0.3, alpha=0.5)
    ax.legend(fontsize=8, loc="best")
    return fig


def _smoothing(windows) -> str:
    """What the thin lines are: each training's returns smoothed by a sliding median."""
    if not windows:
        return "(dots: episode returns)"
    span = f"{windows[0]}" if len(windows) == 1 else f"{windows[0]} to {windows[-1]}"
    return (f"dots: episode returns; thin lines: each training's sliding median over {span} episodes\n"
            "(the report's window, capped at a tenth of each training's episodes)")


# ---- cross-task comparison ---------------------------------------------------------------------
def radar_figure(tasks, values: dict, title: str, unit: str = "gates"):
    """A radar plot: one spoke per task, one closed polygon per design.

    Args:
        tasks: (T,) task names (spokes).
        values: design label -> (T,) values, NaN where unknown (drawn at 0, marked open).
    """
    fig = new_figure(6.5, 6.0)
    ax = fig.add_subplot(projection="polar")
    t = len(tasks)
    angles = np.linspace(0.0, 2.0 * math.pi, t, endpoint=False)
    closed = np.append(angles, angles[:1]) if t else angles
    for i, (label, v) in enumerate(values.items()):
        v = np.asarray(v, dtype=float)
        shown = np.where(np.isfinite(v), v, 0.0)
        ax.plot(closed, np.append(shown, shown[:1]), color=colour(i), linewidth=1.8, marker="o", label=label,
                linestyle=("-", "--", ":", "-.")[i % 4])  # equal polygons stay visible
        ax.fill(closed, np.append(shown, shown[:1]), color=colour(i), alpha=0.08)
    ax.set_xticks(angles)
    ax.set_xticklabels(list(tasks))
    ax.set_rlabel_position(180.0 / max(t, 1))  # between the first two spokes
    ax.set_ylim(bottom=0.0)
    ax.set_title(f"{title} [{unit}]", fontsize=11)
    ax.legend(fontsize=8, loc="upper right", bbox_to_anchor=(1.25, 1.1))
    return fig


def box_figure(tasks, samples: dict, title: str, unit: str):
    """Box plots of a metric: one panel per task, one box per design (every sample as a dot).

    Args:
        tasks: (T,) task names.
        samples: task -> {design label -> (K,) samples, NaN for missing (left out)}.
    """
    t = max(1, len(tasks))
    fig = new_figure(max(5.0, 3.4 * t), 4.2)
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
        ax.set_xticks(positions)
        ax.set_xlim(0.4, len(labels) + 0.6)
        # anchored at its end, each slanted label ends under its own box
        ax.set_xticklabels(labels, rotation=30, ha="right", rotation_mode="anchor", fontsize=8)
        ax.set_title(task, fontsize=10)
        ax.set_ylabel(unit)
        ax.grid(True, axis="y", linewidth=0.3, alpha=0.5)
    fig.suptitle(title, fontsize=11)
    return fig


__all__ = ["COLOURS", "body_figure", "box_figure", "dynamics_figure", "fitness_figure", "new_figure",
           "png_bytes", "radar_figure", "reward_figure", "save_png"]
