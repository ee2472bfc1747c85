"""Writing a solved flight: trajectory.csv (one row per sample) and optimal.json (the summary)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from hexsitl.optimal.result import OptimalResult

TRAJECTORY = "trajectory.csv"
SUMMARY = "optimal.json"
FIGURE = "optimal.png"


def trajectory_header(result: OptimalResult) -> list[str]:
    """`t`, the simulator's state names, then u1..un."""
    n = result.commands.shape[1] if result.commands is not None else 0
    return ["t", *result.state_names, *(f"u{i + 1}" for i in range(n))]


def write_trajectory(result: OptimalResult, path: str | os.PathLike) -> Path:
    """trajectory.csv: one row per sample; each row's command is held until the next row (the last
    row, the end state, repeats the last command). Floats written with repr precision."""
    f = result.flight()
    U = np.vstack([f.commands, f.commands[-1:]])
    rows = np.column_stack([f.t, f.states, U])
    path = Path(path)
    with path.open("w", encoding="utf-8", newline="\n") as fh:
        fh.write(",".join(trajectory_header(result)) + "\n")
        for row in rows:
            fh.write(",".join(repr(float(v)) for v in row) + "\n")
    return path


def read_trajectory(path: str | os.PathLike) -> tuple[list[str], np.ndarray]:
    """(header, rows (T + 1, columns)) of a trajectory.csv."""
    path = Path(path)
    with path.open(encoding="utf-8") as fh:
        header = fh.readline().strip().split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def write_summary(result: OptimalResult, path: str | os.PathLike, extra: dict | None = None) -> Path:
    path = Path(path)
    data = {**result.to_dict(), **(extra or {})}
    path.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    return path
