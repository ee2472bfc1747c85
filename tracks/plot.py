"""Top-view drawings of tracks as on a NED map (east to the right, north up), optionally with a flown path.

matplotlib is imported only when a drawing is made, and no pyplot state is touched: figures are
built with matplotlib.figure.Figure and written with the Agg renderer, so this works headless.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from hexsitl.tracks.track import Track

_GATE_COLOUR = "tab:orange"
_START_COLOUR = "tab:green"


def _new_axes(track: Track):
    from matplotlib.figure import Figure

    north = track.bounds_max[0] - track.bounds_min[0] + 1.0
    east = track.bounds_max[1] - track.bounds_min[1] + 1.0
    if north >= east:  # tall: fix the height, fit the width (+ room for legend and colour bar)
        height = float(np.clip(6.0 * north / east, 4.0, 16.0))
        width = float(np.clip(height * east / north + 3.0, 5.0, 10.0))
    else:
        width = float(np.clip(6.0 * east / north, 6.0, 16.0))
        height = float(np.clip(width * north / east + 1.0, 3.0, 9.0))
    fig = Figure(figsize=(width, height), layout="constrained")
    return fig.add_subplot()


def _gate_labels(track: Track) -> dict[tuple[float, float], list[int]]:
    """Gate numbers keyed by label position (east, north): just past one end of each gate's bar,
    on the gate's line and away from the path joining the gates (which runs through the centre).

    Gates sharing a label position (the same gate flown twice) share one label, e.g. "1,5".
    """
    labels: dict[tuple[float, float], list[int]] = {}
    normal = track.gate_normals[:, :2]  # (G, 2) in (north, east)
    tangent = np.stack([-normal[:, 1], normal[:, 0]], axis=1)
    size = track.gate_sizes[:, None]
    end = track.gate_positions[:, :2] + (0.5 * size + 0.2) * tangent
    for i, (north, east) in enumerate(end):
        labels.setdefault((round(float(east), 6), round(float(north), 6)), []).append(i)
    return labels


def plot_track(track: Track, ax=None, trajectory=None, speeds=None, subtitle: str | None = None):
    """Draw `track` from above on `ax` (a new figure when None) and return the axes.

    Horizontal axis: east y [m]; vertical axis: north x [m]. Gates are drawn as bars across their
    opening with an arrow along the normal (direction of flight) and their number at one end;
    the dotted line joins the gates in order; the dashed box is the bounds; the star is the start.
    trajectory: optional (M, 3) NED positions in metres, drawn as a line over the start marker and
        ending in a cross (where the flight ended).
    speeds: optional (M,) speeds in m/s colouring the trajectory (adds a colour bar).
    subtitle: optional second title line (e.g. the result of the flight).
    """
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Rectangle

    if ax is None:
        ax = _new_axes(track)
    lo, hi = track.bounds_min, track.bounds_max
    ax.add_patch(Rectangle((lo[1], lo[0]), hi[1] - lo[1], hi[0] - lo[0], fill=False,
                           linestyle="--", edgecolor="0.5", label="bounds"))

    # gate order, then the gates themselves
    order = track.gate_positions[:, :2]
    if track.loop:
        order = np.concatenate([order, order[:1]])
    ax.plot(order[:, 1], order[:, 0], ":", color="0.6", linewidth=1, label="gate order")
    north, east = track.gate_positions[:, 0], track.gate_positions[:, 1]
    half = 0.5 * track.gate_sizes
    cos, sin = np.cos(track.gate_yaws), np.sin(track.gate_yaws)
    # the bar runs along (-sin yaw, cos yaw) in (north, east), i.e. (cos yaw, -sin yaw) in (east, north)
    bars = np.stack([np.stack([east - half * cos, north + half * sin], axis=1),
                     np.stack([east + half * cos, north - half * sin], axis=1)], axis=1)
    ax.add_collection(LineCollection(bars, colors=_GATE_COLOUR, linewidths=3, label="gates"))
    ax.quiver(east, north, 0.4 * track.gate_sizes * sin, 0.4 * track.gate_sizes * cos,
              angles="xy", scale_units="xy", scale=1, color=_GATE_COLOUR, width=0.004)
    for (e, n), indices in _gate_labels(track).items():
        ax.annotate(",".join(map(str, indices)), (e, n), ha="center", va="center", fontsize=8,
                    color=_GATE_COLOUR, fontweight="bold", annotation_clip=False,
                    bbox=dict(boxstyle="round,pad=0.2", facecolor="white", edgecolor=_GATE_COLOUR, alpha=0.9))

    x0, y0, _ = track.start_position
    ax.plot([y0], [x0], marker="*", markersize=14, color=_START_COLOUR, linestyle="none", label="start",
            alpha=0.6 if trajectory is not None else 1.0, zorder=2)

    if trajectory is not None:
        _draw_trajectory(ax, trajectory, speeds)

    pad = 0.5
    ax.set_xlim(lo[1] - pad, hi[1] + pad)
    ax.set_ylim(lo[0] - pad, hi[0] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("east y [m]")
    ax.set_ylabel("north x [m]")
    ax.set_title(f"{track.name}: {track.n_gates} gates{' (loop)' if track.loop else ''}, z = "
                 f"{_z_range(track)} m (NED)" + (f"\n{subtitle}" if subtitle else ""))
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7)
    return ax


def _z_range(track: Track) -> str:
    z = track.gate_positions[:, 2]
    return f"{z.min():g}" if z.min() == z.max() else f"{z.min():g}..{z.max():g}"


def _draw_trajectory(ax, trajectory, speeds) -> None:
    from matplotlib.collections import LineCollection

    path = np.asarray(trajectory, dtype=np.float64)
    if path.ndim != 2 or path.shape[1] != 3:
        raise ValueError(f"trajectory must have shape (M, 3), got {path.shape}")
    if len(path):
        ax.plot([path[-1, 1]], [path[-1, 0]], marker="X", markersize=9, color="tab:red", linestyle="none",
                label="end of flight", zorder=5)
    if speeds is None:
        ax.plot(path[:, 1], path[:, 0], color="tab:blue", linewidth=1.5, label="trajectory", zorder=4)
        return
    speeds = np.asarray(speeds, dtype=np.float64)
    if speeds.shape != (len(path),):
        raise ValueError(f"speeds must have shape ({len(path)},) to match the trajectory, got {speeds.shape}")
    points = path[:, [1, 0]]
    segments = np.stack([points[:-1], points[1:]], axis=1)
    line = LineCollection(segments, cmap="viridis", linewidths=2, label="trajectory", zorder=4)
    line.set_array(0.5 * (speeds[:-1] + speeds[1:]))
    ax.add_collection(line)
    ax.figure.colorbar(line, ax=ax, label="speed [m/s]", shrink=0.8)


def save_track_png(track: Track, path: str | os.PathLike, *, dpi: int = 120, **kwargs) -> Path:
    """Draw `track` (keyword arguments as for plot_track) into a new figure and write it as PNG to `path`."""
    ax = plot_track(track, **kwargs)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ax.figure.savefig(path, format="png", dpi=dpi)
    return path
