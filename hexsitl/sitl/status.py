"""The SITL status line: mode, armed, altitude, gates passed, link peers; and the exit summary."""

from __future__ import annotations

import sys
import time


def status_text(server) -> str:
    v = server.vehicle
    pos = v.kin[0]
    peers = sum(len(link.active_peers()) for link in server.links)
    gates = v.tracker.passed if v.tracker is not None else 0
    state = "TERMINATED" if v.terminated else ("armed" if v.armed else "disarmed")
    speed = server.params["HX_SIM_SPEED"]
    pace = "max" if speed <= 0 else f"{speed:g}x"
    pilot = "" if v.flying_now is None else f" ({v.flying_now.value})"
    text = (f"t {v.time:7.1f} s  {v.mode.label:<7}{pilot} {state:<8} alt {-pos[2] + 0.0:6.2f} m  "
            f"gates {gates:3d}  peers {peers}  speed {pace}")
    if server.handler_errors:
        text += f"  handler errors {server.handler_errors}"
    return text


def summary_text(server) -> str:
    """One line of link statistics, printed when the vehicle stops."""
    parts = []
    for link in server.links:
        s = link.stats
        parts.append(f"{link.endpoint}: {s.datagrams} datagrams, {s.frames} frames, {s.bad_frames} bad, "
                     f"{s.oversized} oversized, {s.unknown_ids} unknown ids, {s.rejected_unsigned} unsigned "
                     f"rejected, {s.sent} sent")
    return f"sitl stopped at t {server.vehicle.time:.2f} s; handler errors {server.handler_errors}; " + "; ".join(parts)


class StatusLine:
    """Writes the status line to `stream`: rewritten in place on a terminal, else a line every `every` s."""

    def __init__(self, stream=None, every: float = 5.0):
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.every = every
        self._last = -1e9

    def __call__(self, server) -> None:
        text = status_text(server)
        if self.tty:
            self.stream.write("\r" + text + "\033[K")
            self.stream.flush()
            return
        now = time.monotonic()
        if now - self._last >= self.every:
            self._last = now
            self.stream.write(text + "\n")
            self.stream.flush()
