"""The figure of a solved flight: the top view coloured by speed, the height strip and the commands over time.

matplotlib is imported only when a figure is drawn (the `plot` extra, as for the other figures).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from hexsitl.optimal.result import OptimalResult
from hexsitl.tracks.plot import plot_track


def title(result: OptimalResult) -> str:
    """Two short lines: fitness and lap times; peaks."""
    laps = ", ".join(f"{x:.2f}" for x in result.lap_times)
    return (f"optimal fitness {result.fitness} gates in 12 s; laps {laps} s (last: steady)\n"
            f"peak speed {result.peak_speed or 0.0:.1f} m/s, tilt {math.degrees(result.peak_tilt or 0.0):.0f} deg")


def save_optimal_png(result: OptimalResult, track, path: str | os.PathLike, *, dpi: int = 120) -> Path:
    """Draw the converged `result` on `track` into a new PNG at `path`."""
    from matplotlib.figure import Figure

    f = result.flight()
    north = track.bounds_max[0] - track.bounds_min[0] + 1.0
    east = track.bounds_max[1] - track.bounds_min[1] + 1.0
    map_h = float(np.clip(7.0 * north / east, 3.5, 9.0))
    fig = Figure(figsize=(9.0, map_h + 4.6), layout="constrained")
    top, height, cmd = fig.subplots(3, 1, height_ratios=[map_h, 2.0, 2.6])
    X, t = f.states, f.t
    speeds = np.linalg.norm(X[:, 3:6], axis=1)
    plot_track(track, ax=top, trajectory=X[:, 0:3], speeds=speeds,
               subtitle=f"{result.body}, {result.physics} physics\n{title(result)}")
    height.plot(t, -X[:, 2], color="tab:blue", linewidth=1.5, label="height")
    for z in (track.bounds_min[2], track.bounds_max[2]):
        height.axhline(-z, color="0.5", linestyle="--", linewidth=1)
    for i in f.crossings:
        height.axvline(t[i], color="tab:orange", linewidth=0.6, alpha=0.6)
    if f.steady_start is not None:
        height.axvspan(t[f.steady_start], t[-1], color="tab:green", alpha=0.08, linewidth=0)
    height.set_ylabel("height -z [m]")
    height.set_title("height over time (dashed: bounds; orange: gate crossings; green: steady lap)", fontsize=9)
    height.set_xlim(0.0, t[-1])
    height.grid(True, linewidth=0.3, alpha=0.5)
    U = f.commands
    edges = t[: U.shape[0] + 1]
    for i in range(U.shape[1]):
        cmd.stairs(U[:, i], edges, label=f"u{i + 1}", linewidth=1.0)
    cmd.set_ylim(-0.05, 1.05)
    cmd.set_xlim(0.0, t[-1])
    cmd.set_xlabel("time [s]")
    cmd.set_ylabel("command U")
    cmd.set_title("rotor commands (each held until the next sample)", fontsize=9, loc="right")
    cmd.legend(ncol=min(U.shape[1], 8), fontsize=7, loc="lower left", bbox_to_anchor=(0.0, 1.08), frameon=False)
    cmd.grid(True, linewidth=0.3, alpha=0.5)
    path = Path(path)
    fig.savefig(path, format="png", dpi=dpi)
    return path
