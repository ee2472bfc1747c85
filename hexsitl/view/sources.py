"""What `hexsitl view` replays: a run's evaluation flight or a flight log, with the body and track to draw around it."""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hexsitl.env.factory import resolve_inputs
from hexsitl.errors import FileFormatError
from hexsitl.view.flight import ViewFlight, resample


@dataclass(frozen=True)
class ReplayInputs:
    """flight, airframe, track (None: none known), title (beside the body), kind ("run" | "ulog" | "jsonl")."""

    flight: ViewFlight
    airframe: object
    track: object
    title: str | None
    kind: str

    def frames(self, fps: float) -> int:
        return int(len(resample(self.flight, fps)))


def is_run(source: Path) -> bool:
    """A training folder or a policy .onnx (what `hexsitl evaluate` flies)."""
    return source.is_dir() or source.suffix == ".onnx"


def replay_inputs(source, *, track=None, model=None) -> ReplayInputs:
    """The flight to replay from `source`: a run is flown (its evaluation flight); a log is read."""
    source = Path(source)
    if is_run(source):
        from hexsitl.view.evaluation import evaluation_flight, race_title

        ev = evaluation_flight(source, track, model)
        return ReplayInputs(ev.flight, ev.airframe, ev.track, race_title(ev.result), "run")
    flight = ViewFlight.read(source)
    kind = "ulog" if source.read_bytes()[:4] == b"ULog" else "jsonl"
    logged_body = logged_track = None
    if kind == "ulog":
        from hexsitl.ulog_flight import read_body_and_track

        logged_body, logged_track = read_body_and_track(source)
    airframe, trk = resolve_inputs(model or logged_body or "hexacopter", track or logged_track or "circle")
    trk = trk if (track or logged_track) else None
    if flight.commands is not None and flight.commands.shape[1] != airframe.n_rotors:
        raise FileFormatError(source, "motor commands", f"the log commands {flight.commands.shape[1]} motors, "
                              f"the body '{airframe.name}' has {airframe.n_rotors} (pass --model)")
    return ReplayInputs(flight, airframe, trk, None, kind)


def read_optimal(path) -> tuple[np.ndarray, np.ndarray]:
    """(times (K,), positions (K, 3) NED) from an .npz ('times', 'positions') or a CSV (t,x,y,z)."""
    path = Path(path)
    try:
        if path.suffix == ".npz":
            with np.load(path) as data:
                t, p = np.asarray(data["times"], float), np.asarray(data["positions"], float)
        else:
            with path.open(newline="", encoding="utf-8") as f:
                rows = [r for r in csv.DictReader(f)]
            t = np.array([float(r["t"]) for r in rows])
            p = np.array([[float(r[k]) for k in ("x", "y", "z")] for r in rows])
    except (KeyError, ValueError, OSError) as exc:
        raise FileFormatError(path, None, f"expected 'times' and 'positions' (.npz) or columns t,x,y,z (.csv): "
                              f"{exc}") from None
    if t.ndim != 1 or p.shape != (len(t), 3) or len(t) < 2:
        raise FileFormatError(path, None, "a trajectory needs K >= 2 times and (K, 3) positions")
    return t, p


def replay_run(run, out, *, track=None, model=None, optimal=None, fps: float = 25.0) -> Path:
    """Fly `run` (training folder or policy .onnx) as `hexsitl evaluate` does and write its replay to `out`
    (what `evaluate --html` and the demo write). optimal: (times (K,), positions (K, 3)) or None."""
    from hexsitl.view.replay import write_replay  # viser: the optional view extra

    inputs = replay_inputs(Path(run), track=track, model=model)
    return write_replay(inputs.flight, inputs.airframe, inputs.track, out, optimal=optimal, fps=fps,
                        title=inputs.title)
