"""The 3-D replay: one self-contained HTML file (viser's player, offline) of a flight over its track.

`write_replay` builds the scene in a private viser server bound to 127.0.0.1 (no client ever
connects), records it with viser's scene serializer — the static scene first, then one frame per
1 / fps seconds of flight time (the body's pose, its thrust arrows, the time/speed label, the
optimal trajectory's ghost), with the recording's clock advanced by the flight time between frames
— and writes viser's standalone HTML player with the recording embedded. The page opens from
file:// with no network; its bottom bar plays, pauses and scrubs in flight time. A small script of
hexsitl's in the page seeks to `?t=SECONDS` (paused) when the URL asks for it.

`read_replay` decodes such a file back (for the tests and for checks): the recording's duration and
its messages.
"""

from __future__ import annotations

import base64
import contextlib
import io
import re
from pathlib import Path

import numpy as np

from hexsitl.errors import ConfigError, FileFormatError
from hexsitl.view.deps import require_viser
from hexsitl.view.flight import ViewFlight, resample
from hexsitl.view.scene import (
    OPTIMAL_COLOUR,
    add_body,
    add_bounds,
    add_track,
    add_trail,
    camera_pose,
    gate_segments,
    thrust_arrows,
)

#: the body's scene node; its pose is what moves during the replay
BODY = "/body"
GHOST = "/optimal/ghost"

# Seek on load: with ?t=SECONDS, type the time into the player's time field once it exists (the
# player pauses there), and close notifications for a clean still (a headless browser gets a
# software-rendering notice over the view). hexsitl's own script, added to viser's page.
_SEEK_SCRIPT = """<script>(function(){var p=new URLSearchParams(location.search).get("t");if(p===null)return;
var t=parseFloat(p);if(!isFinite(t))return;var tries=0,seeked=false;var timer=setInterval(function(){tries++;
var box=document.querySelector('input[inputmode="decimal"],input[inputmode="numeric"]');
if(box&&!seeked){var set=Object.getOwnPropertyDescriptor(HTMLInputElement.prototype,"value").set;
set.call(box,String(t));box.dispatchEvent(new Event("input",{bubbles:true}));
box.blur();seeked=true;document.title="seeked "+t;}
document.querySelectorAll(".mantine-Notification-closeButton").forEach(function(b){b.click();});
if(tries>600)clearInterval(timer);},50);})();</script>"""


def _frame_label(t: float, speed: float, extra: str | None) -> str:
    text = f"t {t:5.2f} s   {speed:4.1f} m/s"
    return f"{text}   {extra}" if extra else text


def build_recording(flight: ViewFlight, airframe, track, *, optimal=None, fps: float = 25.0,
                    title: str | None = None) -> str:
    """The replay page (HTML text). See `write_replay` for the arguments."""
    viser = require_viser()
    if flight.commands is not None and flight.commands.shape[1] != airframe.n_rotors:
        raise ConfigError(f"the flight commands {flight.commands.shape[1]} motors, the body has {airframe.n_rotors}")
    opt_t = opt_p = None
    if optimal is not None:
        opt_t, opt_p = (np.asarray(a, float) for a in optimal)
        if opt_t.ndim != 1 or opt_p.shape != (len(opt_t), 3) or len(opt_t) < 2:
            raise ConfigError("the optimal trajectory needs times (K,) and positions (K, 3), K >= 2")
    with contextlib.redirect_stdout(io.StringIO()):  # viser prints its URL banner even when not verbose
        server = viser.ViserServer(host="127.0.0.1", port=_free_port(), verbose=False)
    try:
        scene = server.scene
        scene.set_up_direction("-z")  # NED: up is -z
        box = _framed_box(track, flight.positions)
        eye, target = camera_pose(*box)
        server.initial_camera.up = (0.0, 0.0, -1.0)
        server.initial_camera.position = tuple(eye)
        server.initial_camera.look_at = tuple(target)
        server.initial_camera.fov = float(np.radians(50.0))
        serializer = server.get_scene_serializer()
        if track is not None:
            add_track(scene, track)
        else:
            add_bounds(scene, *box)
        speeds = flight.speeds
        vmax = max(float(speeds.max()), 1e-6)
        add_trail(scene, "/trail", flight.positions, speeds, vmax)
        ghost = None
        if opt_p is not None:
            seg = np.stack([opt_p[:-1], opt_p[1:]], 1)
            scene.add_line_segments("/optimal/path", seg, OPTIMAL_COLOUR, thickness=0.02)
            ghost = scene.add_icosphere(GHOST, radius=0.07, color=OPTIMAL_COLOUR, position=tuple(opt_p[0]))
        handle, arrows = add_body(scene, BODY, airframe)
        label = scene.add_label("/hud", title or "", position=tuple(flight.positions[0] + [0, 0, -0.5]),
                                font_screen_scale=0.9)
        frames = resample(flight, fps)
        r, d = np.asarray(airframe.motor_positions, float), np.asarray(airframe.motor_axes, float)
        last_t = flight.times[frames[0]]
        for k in frames:
            t = flight.times[k]
            if t > last_t:
                serializer.insert_sleep(float(t - last_t))
                last_t = t
            handle.position = tuple(flight.positions[k])
            handle.wxyz = tuple(flight.quaternions[k])
            if flight.commands is not None:
                arrows.points = thrust_arrows(r, d, flight.commands[k])
            extra = flight.labels[k] if flight.labels is not None else title
            label.text = _frame_label(float(t - flight.times[0]), float(speeds[k]), extra)
            label.position = tuple(flight.positions[k] + [0, 0, -0.5])
            if ghost is not None and opt_t is not None and opt_p is not None:
                rel = t - flight.times[0]
                ghost.position = tuple(np.array([np.interp(rel, opt_t, opt_p[:, i]) for i in range(3)]))
        page = serializer.as_html(dark_mode=True)
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()
    head = page.index("</head>")
    return page[:head] + _SEEK_SCRIPT + page[head:]


def _framed_box(track, positions) -> tuple[np.ndarray, np.ndarray]:
    """The box the camera frames: the gates' frames and the flown path, 0.5 m of margin."""
    gates = track.gates if track is not None else ()
    corners = [gate_segments(g.position, g.yaw, g.size).reshape(-1, 3) for g in gates]
    pts = np.vstack(corners + [np.asarray(positions, float)])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    return pts.min(0) - 0.5, pts.max(0) + 0.5


def write_replay(flight: ViewFlight, airframe, track, out, *, optimal=None, fps: float = 25.0,
                 title: str | None = None) -> Path:
    """Write the 3-D replay of `flight` to `out` (.html) and return its path.

    Args:
        flight: the flight (ViewFlight); airframe: the body (hexsitl Airframe) drawn from its genome;
        track: the Track (gates, bounds), or None (a flight log without one: a box around the flight).
        optimal: optionally (times (K,), positions (K, 3) NED) of a second trajectory, e.g. the body's
            time-optimal one, drawn in magenta with a ghost moving along it in flight time.
        fps: frames per second of flight time in the recording.
        title: shown beside the body (default: time and speed only).
    """
    out = Path(out)
    text = build_recording(flight, airframe, track, optimal=optimal, fps=fps, title=title)
    out.write_text(text, encoding="utf-8")
    return out


def read_replay(path) -> dict:
    """Decode a replay page: {"durationSeconds", "messages": [(t, message dict)], "viserVersion"}."""
    import msgspec  # viser's dependencies, present wherever a replay was written
    import zstandard

    text = Path(path).read_text(encoding="utf-8")
    m = re.search(r'window\.__VISER_EMBED_DATA__="([A-Za-z0-9+/=]+)"', text)
    if m is None:
        raise FileFormatError(path, None, "no embedded viser recording in this page")
    raw = base64.b64decode(m.group(1))
    size = int.from_bytes(raw[:8], "little")
    inner = zstandard.ZstdDecompressor().decompress(raw[8:], max_output_size=size)
    n = int.from_bytes(inner[:8], "little")
    return msgspec.msgpack.decode(inner[8:8 + n])


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])
