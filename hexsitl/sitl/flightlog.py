"""The SITL flight log: JSON lines of events and of the vehicle state at 10 Hz of simulated time.

Lines: {"t": s, "event": text} and {"t": s, "mode": ..., "armed": ..., "pos": [x, y, z] NED m,
"vel": [...] m/s, "euler": [...] rad, "u": [...] motor commands, "target": seq, "pilot":
"policy" | "model-based" | null (who flies the vehicle in Mission; null outside)}. Written through a
buffered file, flushed at most once per second of wall time and at close.
"""

from __future__ import annotations

import json
import time
from pathlib import Path


class FlightLog:
    def __init__(self, path, sample_period: float = 0.1):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.file = self.path.open("w", encoding="utf-8", buffering=1 << 16)
        self.period = sample_period
        self._next = 0.0
        self._flushed = time.monotonic()

    def _write(self, record: dict) -> None:
        self.file.write(json.dumps(record) + "\n")
        now = time.monotonic()
        if now - self._flushed > 1.0:
            self.file.flush()
            self._flushed = now

    def event(self, t: float, event) -> None:
        text = getattr(event, "text", None) or (f"gate {event.gate} (item {event.seq}) passed"
                                                if hasattr(event, "gate") else str(event))
        self._write({"t": round(t, 4), "event": text})

    def sample(self, v) -> None:
        if v.time + 1e-9 < self._next:
            return
        self._next = v.time + self.period
        pos, vel, euler, _ = v.kin
        self._write({"t": round(v.time, 4), "mode": v.mode.label, "armed": v.armed,
                     "pos": [round(float(x), 4) for x in pos], "vel": [round(float(x), 4) for x in vel],
                     "euler": [round(float(x), 4) for x in euler],
                     "u": [round(float(x), 4) for x in v.commands], "target": v.target_seq,
                     "pilot": None if v.flying_now is None else v.flying_now.value})

    def close(self) -> None:
        self.file.close()
