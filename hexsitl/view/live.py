"""The live 3-D view: a viser server on 127.0.0.1 that follows a flying vehicle, fed one state per step.

`LiveView.update` only stores the newest state (and appends to the trail) under a lock, so a
simulation stepping at hundreds of Hz pays a copy per step. A thread of the view's own pushes to
the browser at most `rate_hz` times per second (wall time): the body's pose, its thrust arrows
and the label (time, mode, pilot), the trail twice a second, and the gates whenever the mission
changes (`set_gates`).
"""

from __future__ import annotations

import contextlib
import io
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from hexsitl.errors import ConfigError
from hexsitl.view.deps import require_viser
from hexsitl.view.scene import (
    GATE_COLOUR,
    add_body,
    add_bounds,
    add_trail,
    camera_pose,
    gate_segments,
    thrust_arrows,
)

BODY = "/body"


@dataclass(frozen=True)
class LiveState:
    """t: s; position (3,) NED m; quaternion (4,) w, x, y, z body -> NED; commands (n,) U or None;
    mode, pilot: texts for the label."""

    t: float
    position: np.ndarray
    quaternion: np.ndarray
    commands: np.ndarray | None
    mode: str
    pilot: str


class LiveView:
    """A live 3-D view of one body.

    Args:
        airframe: the body drawn (from its genome).
        port: TCP port on 127.0.0.1 (0: a free one).
        rate_hz: most redraws per second of wall time.
        box: (lo, hi) NED corners the camera frames and the bounds drawn (default +-5 m about
            home, 0-3 m up); gates given later widen nothing.
        trail_points: most trail points kept (older ones drop), one per 0.05 s of flight time.
    """

    def __init__(self, airframe, *, port: int = 0, rate_hz: float = 30.0, box=None, trail_points: int = 4000):
        if not (rate_hz > 0 and np.isfinite(rate_hz)):
            raise ConfigError(f"the live view's rate must be a positive number of Hz, got {rate_hz!r}")
        self.airframe = airframe
        self.period = 1.0 / float(rate_hz)
        self._port = int(port)
        lo, hi = box if box is not None else ((-5.0, -5.0, -3.0), (5.0, 5.0, 0.0))
        self._box = (np.asarray(lo, float), np.asarray(hi, float))
        self._lock = threading.Lock()
        self._state: LiveState | None = None
        self._fresh = False
        self._trail: deque = deque(maxlen=int(trail_points))
        self._trail_t = -np.inf
        self._trail_dirty = False
        self._gates: list | None = None
        self._gates_dirty = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._server: Any = None  # a viser.ViserServer once started
        self._gate_handles: list = []
        self.redraws = 0

    # ---- feeding ------------------------------------------------------------------------------------
    def update(self, t: float, position, quaternion, commands=None, mode: str = "", pilot: str = "") -> None:
        """The vehicle's newest state (cheap: stored for the view's thread)."""
        s = LiveState(float(t), np.array(position, float), np.array(quaternion, float),
                      None if commands is None else np.array(commands, float), str(mode), str(pilot))
        with self._lock:
            self._state, self._fresh = s, True
            if s.t >= self._trail_t + 0.05 or s.t < self._trail_t:
                self._trail.append((s.t, s.position))
                self._trail_t, self._trail_dirty = s.t, True

    def set_gates(self, gates) -> None:
        """The mission's gates: a sequence of (position (3,) NED, yaw rad, size m)."""
        with self._lock:
            self._gates = [(np.asarray(p, float), float(y), float(a)) for p, y, a in gates]
            self._gates_dirty = True

    # ---- serving ------------------------------------------------------------------------------------
    @property
    def url(self) -> str:
        if self._server is None:
            raise ConfigError("the live view is not started")
        return f"http://127.0.0.1:{self._server.get_port()}"

    def start(self) -> str:
        """Start the server and the redraw thread; returns the URL to open."""
        viser = require_viser()
        with contextlib.redirect_stdout(io.StringIO()):  # viser's banner
            self._server = viser.ViserServer(host="127.0.0.1", port=self._port or _free_port(), verbose=False)
        server = self._server
        server.gui.configure_theme(dark_mode=True, show_logo=False)
        server.gui.main_panel.minimize()  # the scene, not viser's controls
        server.scene.set_up_direction("-z")
        eye, target = camera_pose(*self._box)
        server.initial_camera.up = (0.0, 0.0, -1.0)
        server.initial_camera.position = tuple(eye)
        server.initial_camera.look_at = tuple(target)
        server.initial_camera.fov = float(np.radians(50.0))
        add_bounds(server.scene, *self._box)
        self._body, self._arrows = add_body(server.scene, BODY, self.airframe)
        self._label = server.scene.add_label("/hud", "waiting for the vehicle", position=(0.0, 0.0, -0.5))
        self._thread = threading.Thread(target=self._run, name="hexsitl-live-view", daemon=True)
        self._thread.start()
        return self.url

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        if self._server is not None:
            with contextlib.redirect_stdout(io.StringIO()):
                self._server.stop()
            self._server = None

    def __enter__(self) -> LiveView:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def _run(self) -> None:
        r = np.asarray(self.airframe.motor_positions, float)
        d = np.asarray(self.airframe.motor_axes, float)
        last_trail = 0.0
        while not self._stop.wait(self.period):
            with self._lock:
                state, fresh = self._state, self._fresh
                self._fresh = False
                gates = self._gates if self._gates_dirty else None
                self._gates_dirty = False
                now = time.monotonic()
                trail = None
                if self._trail_dirty and now - last_trail >= 0.5:
                    trail = np.array([p for _, p in self._trail])
                    self._trail_dirty, last_trail = False, now
            scene = self._server.scene
            if gates is not None:
                self._draw_gates(scene, gates)
            if trail is not None and len(trail) > 1:
                speeds = np.zeros(len(trail))
                speeds[1:] = np.linalg.norm(np.diff(trail, axis=0), axis=1) / 0.05
                add_trail(scene, "/trail", trail, speeds, vmax=max(float(speeds.max()), 1.0))
            if fresh and state is not None:
                self._body.position = tuple(state.position)
                self._body.wxyz = tuple(state.quaternion / np.linalg.norm(state.quaternion))
                if state.commands is not None and len(state.commands) == len(r):
                    self._arrows.points = thrust_arrows(r, d, state.commands)
                text = f"t {state.t:6.1f} s   {state.mode}" + (f"   {state.pilot}" if state.pilot else "")
                self._label.text = text
                self._label.position = tuple(state.position + [0.0, 0.0, -0.5])
                self.redraws += 1

    def _draw_gates(self, scene, gates) -> None:
        """Draw the mission's gates (a node added under an existing name replaces it); drop the extra ones."""
        handles = [scene.add_line_segments(f"/mission/gate{i}", gate_segments(pos, yaw, size), GATE_COLOUR,
                                           thickness=0.06) for i, (pos, yaw, size) in enumerate(gates)]
        for old in self._gate_handles[len(handles):]:
            old.remove()
        self._gate_handles = handles


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])
