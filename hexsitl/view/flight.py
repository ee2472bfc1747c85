"""The flight a 3-D view shows: time, NED position, attitude and motor commands, from states or flight logs.

`ViewFlight` is what the replay and the live view draw; it is built from a simulated state array
(`from_states`), a ULog file (`from_ulog`, read with pyulog: vehicle_local_position,
vehicle_attitude, actuator_motors), or the SITL's JSON-lines log (`from_jsonl`: pos, euler and u
at 10 Hz). Frames are hexsitl's and PX4's: world NED about home, body FRD, quaternions w-first
from body to world.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hexsitl.env.starts import euler_to_quat
from hexsitl.errors import ConfigError, FileFormatError


@dataclass(frozen=True)
class ViewFlight:
    """A flight to draw.

    times: (T,) s, non-decreasing; positions: (T, 3) NED m; quaternions: (T, 4) w, x, y, z body ->
    NED; commands: (T, n) normalised thrust U in [0, 1], or None where unknown; labels: (T,) short
    texts shown beside the body (mode, pilot), or None.
    """

    times: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray
    commands: np.ndarray | None = None
    labels: tuple[str, ...] | None = None

    def __post_init__(self):
        t = np.asarray(self.times, float)
        p = np.asarray(self.positions, float)
        q = np.asarray(self.quaternions, float)
        if t.ndim != 1 or len(t) < 1 or p.shape != (len(t), 3) or q.shape != (len(t), 4):
            raise ConfigError(f"a flight needs times (T,), positions (T, 3) and quaternions (T, 4); got "
                              f"{t.shape}, {p.shape}, {q.shape}")
        if np.any(np.diff(t) < 0) or not np.all(np.isfinite(t)):
            raise ConfigError("flight times must be finite and non-decreasing")
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "positions", p)
        object.__setattr__(self, "quaternions", q / np.linalg.norm(q, axis=1, keepdims=True))
        if self.commands is not None:
            u = np.asarray(self.commands, float)
            if u.ndim != 2 or len(u) != len(t):
                raise ConfigError(f"flight commands must be (T, n) with T = {len(t)}, got {u.shape}")
            object.__setattr__(self, "commands", u)
        if self.labels is not None and len(self.labels) != len(t):
            raise ConfigError("flight labels need one text per instant")

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0])

    @property
    def speeds(self) -> np.ndarray:
        """(T,) m/s, from the positions (central differences)."""
        if len(self.times) < 2:
            return np.zeros(len(self.times))
        dt = np.diff(self.times)
        if np.any(dt <= 0):
            keep = np.concatenate([[True], dt > 0])
            t, p = self.times[keep], self.positions[keep]
            v = np.gradient(p, t, axis=0) if len(t) > 1 else np.zeros_like(p)
            return np.interp(self.times, t, np.linalg.norm(v, axis=1))
        return np.linalg.norm(np.gradient(self.positions, self.times, axis=0), axis=1)

    @classmethod
    def from_states(cls, times, states, physics, commands=None, labels=None) -> ViewFlight:
        """From simulator states (T, nx) of `physics` ("paper": ZYX Euler at 6:9; "realistic":
        quaternion at 6:10)."""
        s = np.atleast_2d(np.asarray(states, float))
        name = str(getattr(physics, "physics", physics))
        name = str(getattr(name, "value", name))
        q = euler_to_quat(s[:, 6], s[:, 7], s[:, 8]) if name.endswith("paper") else s[:, 6:10]
        return cls(np.asarray(times, float), s[:, 0:3], q, commands, labels)

    @classmethod
    def from_euler(cls, times, positions, euler, commands=None, labels=None) -> ViewFlight:
        e = np.atleast_2d(np.asarray(euler, float))
        return cls(np.asarray(times, float), positions, euler_to_quat(e[:, 0], e[:, 1], e[:, 2]), commands, labels)

    @classmethod
    def from_ulog(cls, path) -> ViewFlight:
        """From a ULog file: vehicle_local_position (x, y, z), vehicle_attitude (q) and, where
        logged, actuator_motors (control, NaN slots dropped), sampled at the position's times."""
        try:
            from pyulog import ULog  # type: ignore[import-untyped]  # loaded only to read a ULog
        except ImportError:
            raise ConfigError("reading a ULog needs pyulog: pip install pyulog") from None
        try:
            log = ULog(str(path), ["vehicle_local_position", "vehicle_attitude", "actuator_motors"])
        except Exception as exc:  # pyulog raises its own and struct errors for foreign files
            raise FileFormatError(path, None, f"not a readable ULog file ({exc})") from None
        data = {d.name: d.data for d in log.data_list}
        for need in ("vehicle_local_position", "vehicle_attitude"):
            if need not in data:
                raise FileFormatError(path, need, "the log has no such topic")
        pos = data["vehicle_local_position"]
        t = pos["timestamp"].astype(float) * 1e-6
        p = np.stack([pos[k].astype(float) for k in ("x", "y", "z")], 1)
        att = data["vehicle_attitude"]
        ta = att["timestamp"].astype(float) * 1e-6
        qa = np.stack([att[f"q[{i}]"].astype(float) for i in range(4)], 1)
        q = qa[_nearest(ta, t)]
        u = None
        if "actuator_motors" in data:
            m = data["actuator_motors"]
            cols = [m[f"control[{i}]"].astype(float) for i in range(12) if f"control[{i}]" in m]
            ctrl = np.stack(cols, 1)
            n = int(np.sum(np.any(np.isfinite(ctrl), axis=0)))
            u = np.nan_to_num(ctrl[:, :n])[_nearest(m["timestamp"].astype(float) * 1e-6, t)] if n else None
        return cls(t - t[0], p, q, u)

    @classmethod
    def from_jsonl(cls, path) -> ViewFlight:
        """From the SITL's JSON-lines log (hexsitl.sitl.flightlog): its state lines (pos, euler, u, mode)."""
        times, pos, euler, cmds, labels = [], [], [], [], []
        with Path(path).open(encoding="utf-8") as f:
            for i, line in enumerate(f, 1):
                if not line.strip():
                    continue
                try:
                    rec = json.loads(line)
                except json.JSONDecodeError as exc:
                    raise FileFormatError(path, f"line {i}", f"not JSON ({exc.msg})") from None
                if "pos" not in rec:
                    continue  # an event line
                try:
                    times.append(float(rec["t"]))
                    pos.append([float(v) for v in rec["pos"]])
                    euler.append([float(v) for v in rec["euler"]])
                    cmds.append([float(v) for v in rec.get("u", [])])
                except (KeyError, TypeError, ValueError):
                    raise FileFormatError(path, f"line {i}", "a state line needs t, pos [3] and euler [3]") from None
                pilot = rec.get("pilot")
                labels.append(str(rec.get("mode", "")) + (f" / {pilot}" if pilot else ""))
        if not times:
            raise FileFormatError(path, None, "no state lines (t, pos, euler) in this log")
        n = {len(c) for c in cmds}
        u = np.array(cmds) if len(n) == 1 and n != {0} else None
        return cls.from_euler(times, pos, euler, u, tuple(labels))

    @classmethod
    def read(cls, path) -> ViewFlight:
        """A flight log by its content: ULog (magic bytes) or JSON lines."""
        path = Path(path)
        with path.open("rb") as f:
            head = f.read(7)
        return cls.from_ulog(path) if head == b"ULog\x01\x12\x35" else cls.from_jsonl(path)


def _nearest(source_t: np.ndarray, target_t: np.ndarray) -> np.ndarray:
    """Index into source_t of the sample at or just before each target time (the first one before it starts)."""
    idx = np.searchsorted(source_t, target_t + 1e-9, side="right") - 1
    return np.clip(idx, 0, len(source_t) - 1)


def resample(flight: ViewFlight, fps: float) -> np.ndarray:
    """Indices of the flight's samples shown at `fps` frames per second of flight time (first and last included)."""
    if not (math.isfinite(fps) and fps > 0):
        raise ConfigError(f"frames per second must be positive, got {fps!r}")
    t = flight.times
    if flight.duration == 0:
        return np.array([0])
    grid = t[0] + np.arange(0.0, flight.duration, 1.0 / fps)
    idx = np.unique(np.concatenate([_nearest(t, grid), [len(t) - 1]]))
    return idx
