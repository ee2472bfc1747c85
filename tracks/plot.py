"""Top-view drawings of tracks as on a NED map (east to the right, north up), optionally with a flown path.

matplotlib is imported only when a drawing is made, and no pyplot state is touched: figures are
built with matplotlib.figure.Figure and written with the Agg renderer, so this works headless.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from hexsitl.plane import segments_distance
from hexsitl.tracks.track import Track

_GATE_COLOUR = "tab:orange"
_START_COLOUR = "tab:green"


def _new_axes(track: Track, height_panel: bool = False):
    """The map axes of a new figure; with `height_panel` also a strip below it for the height over time."""
    from matplotlib.figure import Figure

    north = track.bounds_max[0] - track.bounds_min[0] + 1.0
    east = track.bounds_max[1] - track.bounds_min[1] + 1.0
    if north >= east:  # tall: fix the height, fit the width (+ room for legend and colour bar)
        height = float(np.clip(6.0 * north / east, 4.0, 16.0))
        width = float(np.clip(height * east / north + 3.0, 5.0, 10.0))
    else:
        width = float(np.clip(6.0 * east / north, 6.0, 16.0))
        height = float(np.clip(width * north / east + 1.0, 3.0, 9.0))
    strip = 2.4 if height_panel else 0.0
    fig = Figure(figsize=(max(width, 7.0) if height_panel else width, height + strip), layout="constrained")
    if not height_panel:
        return fig.add_subplot(), None
    top, bottom = fig.subplots(2, 1, height_ratios=[height, strip])
    return top, bottom


def _gate_bars(track: Track) -> np.ndarray:
    """(G, 2, 2) ends of each gate's bar across its opening, in plot coordinates (east, north)."""
    north, east = track.gate_positions[:, 0], track.gate_positions[:, 1]
    half = 0.5 * track.gate_sizes
    cos, sin = np.cos(track.gate_yaws), np.sin(track.gate_yaws)
    # the bar runs along (-sin yaw, cos yaw) in (north, east), i.e. (cos yaw, -sin yaw) in (east, north)
    return np.stack([np.stack([east - half * cos, north + half * sin], axis=1),
                     np.stack([east + half * cos, north - half * sin], axis=1)], axis=1)


def _gate_order(track: Track) -> np.ndarray:
    """(M, 2) gate centres in flying order (east, north), closed for a loop."""
    order = track.gate_positions[:, [1, 0]]
    return np.concatenate([order, order[:1]]) if track.loop else order


def _gate_arrows(track: Track) -> np.ndarray:
    """(G, 2, 2) normal arrows (direction of flight) from each gate's centre, in (east, north)."""
    start = track.gate_positions[:, [1, 0]]
    return np.stack([start, start + 0.4 * track.gate_sizes[:, None] * track.gate_normals[:, [1, 0]]], axis=1)


def _gate_labels(track: Track, radius: float | None = None, avoid=None) -> dict[tuple[float, float], list[int]]:
    """Gate numbers keyed by label position (east, north), next to each gate's centre.

    Each label sits at `radius` (default 0.3 of the gate size, at least 0.3 m) from its gate's
    centre, in whichever of 16 directions keeps it farthest from what is drawn there: the
    dotted path joining the gates, the gate bars and arrows, the start, the labels placed before
    it and the optional `avoid` (M, 2) polyline in (east, north), e.g. a flown path.
    Gates at the same place (the same gate flown twice, in either direction) share one label,
    e.g. "1,5".
    """
    centres: dict[tuple[float, float], list[int]] = {}
    for i, (north, east) in enumerate(track.gate_positions[:, :2]):
        centres.setdefault((round(float(east), 6), round(float(north), 6)), []).append(i)
    order = _gate_order(track)
    obstacles = np.concatenate([np.stack([order[:-1], order[1:]], axis=1), _gate_bars(track),
                                _gate_arrows(track), np.array([[track.start_position[1::-1]] * 2])])
    if avoid is not None and len(avoid) > 1:
        path = np.asarray(avoid, dtype=float)[:: max(1, len(avoid) // 400)]
        obstacles = np.concatenate([obstacles, np.stack([path[:-1], path[1:]], axis=1)])
    angles = np.linspace(0.0, 2.0 * np.pi, 16, endpoint=False) + np.pi / 16  # never exactly on an axis
    directions = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    placed: list[np.ndarray] = []
    labels: dict[tuple[float, float], list[int]] = {}
    for (east, north), indices in centres.items():
        r = radius if radius is not None else max(0.3, 0.3 * float(track.gate_sizes[indices[0]]))
        candidates = np.array([east, north]) + r * directions
        clearance = segments_distance(candidates, obstacles)
        if placed:
            others = np.linalg.norm(candidates[:, None, :] - np.array(placed)[None], axis=2).min(axis=1)
            clearance = np.minimum(clearance, 0.5 * others)  # a label is wider than a line
        best = candidates[int(np.argmax(clearance))]
        placed.append(best)
        labels[(round(float(best[0]), 6), round(float(best[1]), 6))] = indices
    return labels


def plot_track(track: Track, ax=None, trajectory=None, speeds=None, subtitle: str | None = None,
               dt: float | None = None):
    """Draw `track` from above on `ax` (a new figure when None) and return the axes.

    Horizontal axis: east y [m]; vertical axis: north x [m]. Gates are drawn as bars across their
    opening with an arrow along the normal (direction of flight) and their number next to the
    centre; the dotted line joins the gates in order; the dashed box is the bounds; the star is
    the start.
    trajectory: optional (M, 3) NED positions in metres, drawn as a line over the (hollow) start
        marker and ending in a cross (where the flight ended). On a new figure a strip below the
        map shows the height above ground over time with the bounds, so a flight that leaves
        the bounds vertically, which the top view cannot show, is seen too.
    speeds: optional (M,) speeds in m/s colouring the trajectory (adds a colour bar).
    subtitle: optional second title line (e.g. the result of the flight).
    dt: seconds per trajectory sample, for the height strip's time axis (default: samples).
    """
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Rectangle

    height_ax = None
    if ax is None:
        ax, height_ax = _new_axes(track, height_panel=trajectory is not None)
    lo, hi = track.bounds_min, track.bounds_max
    ax.add_patch(Rectangle((lo[1], lo[0]), hi[1] - lo[1], hi[0] - lo[0], fill=False,
                           linestyle="--", edgecolor="0.5", label="bounds"))

    # gate order, then the gates themselves
    order = _gate_order(track)
    ax.plot(order[:, 0], order[:, 1], ":", color="0.6", linewidth=1, label="gate order")
    ax.add_collection(LineCollection(_gate_bars(track), colors=_GATE_COLOUR, linewidths=3, label="gates"))
    arrows = _gate_arrows(track)
    ax.quiver(arrows[:, 0, 0], arrows[:, 0, 1], *(arrows[:, 1] - arrows[:, 0]).T,
              angles="xy", scale_units="xy", scale=1, color=_GATE_COLOUR, width=0.004)
    flown_path = None if trajectory is None else _checked_path(trajectory, speeds)[:, [1, 0]]
    for (e, n), indices in _gate_labels(track, avoid=flown_path).items():
        ax.annotate(",".join(map(str, indices)), (e, n), ha="center", va="center", fontsize=8,
                    color=_GATE_COLOUR, fontweight="bold", annotation_clip=False, zorder=6,
                    bbox=dict(boxstyle="round,pad=0.2", facecolor="white", edgecolor=_GATE_COLOUR, alpha=0.9))

    x0, y0, _ = track.start_position
    flown = trajectory is not None
    ax.plot([y0], [x0], marker="*", markersize=14, color=_START_COLOUR, linestyle="none", label="start",
            markerfacecolor="none" if flown else _START_COLOUR, markeredgewidth=1.5 if flown else 1.0, zorder=3)

    if flown:
        _draw_trajectory(ax, trajectory, speeds)
        if height_ax is not None:
            _draw_height(height_ax, track, trajectory, dt)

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

    path = _checked_path(trajectory, speeds)
    if speeds is not None:
        speeds = np.asarray(speeds, dtype=np.float64)
    across = _horizontal_extent(path)
    label = f"trajectory ({across:.2f} m across)" if across < 1.0 else "trajectory"
    if len(path):
        ax.plot([path[-1, 1]], [path[-1, 0]], marker="X", markersize=9, color="tab:red", linestyle="none",
                label="end of flight", zorder=5, alpha=0.8)
    if speeds is None or len(path) < 2:
        ax.plot(path[:, 1], path[:, 0], color="tab:blue", linewidth=1.5, label=label, zorder=4)
        return
    points = path[:, [1, 0]]
    segments = np.stack([points[:-1], points[1:]], axis=1)
    line = LineCollection(segments, cmap="viridis", linewidths=2, label=f"{label}, coloured by speed", zorder=4)
    line.set_array(0.5 * (speeds[:-1] + speeds[1:]))
    ax.add_collection(line)
    ax.figure.colorbar(line, ax=ax, label="speed [m/s]", shrink=0.8)


def _checked_path(trajectory, speeds) -> np.ndarray:
    """The trajectory as an (M, 3) float array; ValueError unless it and `speeds` have the right shapes."""
    path = np.asarray(trajectory, dtype=np.float64)
    if path.ndim != 2 or path.shape[1] != 3:
        raise ValueError(f"trajectory must have shape (M, 3), got {path.shape}")
    if speeds is not None and np.shape(speeds) != (len(path),):
        raise ValueError(f"speeds must have shape ({len(path)},) to match the trajectory, got {np.shape(speeds)}")
    return path


def _horizontal_extent(path: np.ndarray) -> float:
    """The largest horizontal distance of the path from its first point, in metres (0 when empty)."""
    if not len(path):
        return 0.0
    return float(np.linalg.norm(path[:, :2] - path[0, :2], axis=1).max())


def _draw_height(ax, track: Track, trajectory, dt: float | None) -> None:
    """Height above ground (-z) of the flight over time, with the bounds and the gates' heights."""
    path = np.asarray(trajectory, dtype=np.float64)
    t = np.arange(len(path)) * (dt if dt else 1.0)
    ax.plot(t, -path[:, 2], color="tab:blue", linewidth=1.5, label="height")
    if len(path):
        ax.plot([t[-1]], [-path[-1, 2]], marker="X", markersize=8, color="tab:red", linestyle="none", alpha=0.8)
    ax.axhspan(-track.bounds_max[2], -track.bounds_min[2], color="0.5", alpha=0.08, linewidth=0)
    for z, style in ((track.bounds_min[2], "--"), (track.bounds_max[2], "--")):
        ax.axhline(-z, color="0.5", linestyle=style, linewidth=1)
    for z in np.unique(track.gate_positions[:, 2]):
        ax.axhline(-z, color=_GATE_COLOUR, linestyle=":", linewidth=1.2)
    ax.set_xlabel("time [s]" if dt else "sample")
    ax.set_ylabel("height -z [m]")
    if len(path) > 1:
        ax.set_xlim(0.0, 1.02 * t[-1])
    heights = np.concatenate([-path[:, 2], [-track.bounds_min[2], -track.bounds_max[2]]])
    span = max(float(heights.max() - heights.min()), 1.0)
    ax.set_ylim(min(0.0, float(heights.min()) - 0.1 * span), float(heights.max()) + 0.1 * span)
    ax.set_title("height over time (dashed: bounds; dotted: gate height)", fontsize=9)
    ax.grid(True, linewidth=0.3, alpha=0.5)


def save_track_png(track: Track, path: str | os.PathLike, *, dpi: int = 120, **kwargs) -> Path:
    """Draw `track` (keyword arguments as for plot_track) into a new figure and write it as PNG to `path`."""
    ax = plot_track(track, **kwargs)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ax.figure.savefig(path, format="png", dpi=dpi)
    return path
