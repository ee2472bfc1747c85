"""What a 3-D view draws: the track's gates and bounds, the body from its genome, trails coloured by speed.

The geometry is pure numpy (body frame FRD or world NED, metres); `add_*` functions put it into a
viser scene (`server.scene`), whose world is NED with up = -z. Colours are chosen to stay apart
(the browser tests find each by its colour): gates orange, clockwise rotors red, counter-clockwise
rotors blue, thrust arrows white, the trail a cyan-to-yellow speed scale, the time-optimal
trajectory magenta.
"""

from __future__ import annotations

import numpy as np

GATE_COLOUR = (255, 140, 0)
BACKGROUND = (26, 27, 30)  # viser's dark theme, which the replay uses
BOUNDS_COLOUR = (110, 110, 125)
ARM_COLOUR = (200, 200, 205)
CW_COLOUR = (225, 40, 40)
CCW_COLOUR = (70, 70, 255)
THRUST_COLOUR = (245, 245, 245)
OPTIMAL_COLOUR = (220, 0, 220)
#: the trail's speed scale, slow to fast (cyan, teal, yellow-green, yellow); none of the other colours
SPEED_STOPS = np.array([(0, 150, 215), (0, 195, 185), (120, 220, 110), (250, 240, 60)], float)
#: length of a thrust arrow at full command U = 1, metres; an arrow is THRUST_ARROW sqrt(U) long
#: (the rotor speed's fraction omega / omega_max), so that hover commands (U ~ 0.07 for the 5-inch
#: hexacopter, thrust-to-weight ~ 14) still show
THRUST_ARROW = 0.5


def speed_colours(speeds: np.ndarray, vmax: float | None = None) -> np.ndarray:
    """(N, 3) uint8 colours of speeds (N,) m/s on SPEED_STOPS, 0 .. vmax (default the largest speed)."""
    s = np.asarray(speeds, float)
    top = float(vmax if vmax is not None else (s.max() if s.size else 1.0)) or 1.0
    x = np.clip(s / top, 0.0, 1.0) * (len(SPEED_STOPS) - 1)
    lo = np.minimum(x.astype(int), len(SPEED_STOPS) - 2)
    f = (x - lo)[:, None]
    return np.round(SPEED_STOPS[lo] * (1 - f) + SPEED_STOPS[lo + 1] * f).astype(np.uint8)


def gate_segments(position, yaw: float, size: float) -> np.ndarray:
    """(4, 2, 3) the square frame of a gate: side `size`, in the vertical plane whose normal is
    (cos yaw, sin yaw, 0), centred at `position` (NED)."""
    c = np.asarray(position, float)
    side = np.array([-np.sin(yaw), np.cos(yaw), 0.0]) * size / 2
    up = np.array([0.0, 0.0, -size / 2])
    corners = [c - side - up, c + side - up, c + side + up, c - side + up]
    return np.array([[corners[i], corners[(i + 1) % 4]] for i in range(4)])


def box_segments(lo, hi) -> np.ndarray:
    """(12, 2, 3) the edges of the axis-aligned box [lo, hi]."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    pts = np.array([[(hi if (k >> a) & 1 else lo)[a] for a in range(3)] for k in range(8)])
    edges = [(i, i | (1 << a)) for i in range(8) for a in range(3) if not (i >> a) & 1]
    return pts[np.array(edges)]


def trail_segments(positions: np.ndarray, speeds: np.ndarray, vmax: float | None = None):
    """(T-1, 2, 3) segments between consecutive positions and (T-1, 2, 3) uint8 colours by speed."""
    p = np.asarray(positions, float)
    seg = np.stack([p[:-1], p[1:]], 1)
    col = speed_colours(np.asarray(speeds, float), vmax)
    return seg, np.stack([col[:-1], col[1:]], 1)


def disc_mesh(centre, normal, radius: float, n: int = 24):
    """Vertices (n + 1, 3) and faces (2 n, 3) of a flat disc (both sides), body frame."""
    d = np.asarray(normal, float) / np.linalg.norm(normal)
    a = np.cross(d, [1.0, 0.0, 0.0] if abs(d[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(d, a)
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    rim = np.asarray(centre, float) + radius * (np.cos(ang)[:, None] * a + np.sin(ang)[:, None] * b)
    verts = np.vstack([centre, rim])
    front = [(0, 1 + i, 1 + (i + 1) % n) for i in range(n)]
    faces = np.array(front + [(f[0], f[2], f[1]) for f in front])
    return verts.astype(np.float32), faces.astype(np.uint32)


def spin_arc(centre, normal, radius: float, spin: float, n: int = 16) -> np.ndarray:
    """(n + 2, 2, 3) segments of an arc over 3/4 of a rotor's disc, with an arrow head, turning the way
    the rotor turns. A clockwise rotor (spin +1) has its reaction torque along +d (docs/conventions.md,
    "Allocation"), so it turns about -d: the arc turns right-handed about -spin d (clockwise seen from
    where the thrust points for spin +1)."""
    d = np.asarray(normal, float) / np.linalg.norm(normal)
    a = np.cross(d, [1.0, 0.0, 0.0] if abs(d[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(-spin * d, a)  # a -> b turns right-handed about -spin d
    c = np.asarray(centre, float)
    ang = np.linspace(0, 1.5 * np.pi, n + 1)
    pts = c + radius * (np.cos(ang)[:, None] * a + np.sin(ang)[:, None] * b)
    seg = [np.array([pts[i], pts[i + 1]]) for i in range(n)]
    tip = pts[-1]
    back = tip - 0.35 * radius * (-np.sin(ang[-1]) * a + np.cos(ang[-1]) * b)  # behind the tip, along the arc
    out = (tip - c) / np.linalg.norm(tip - c) * 0.18 * radius
    seg += [np.array([tip, back + out]), np.array([tip, back - out])]
    return np.array(seg)


def thrust_arrows(motor_positions: np.ndarray, motor_axes: np.ndarray, commands) -> np.ndarray:
    """(n, 2, 3) arrows from each motor along its thrust axis, THRUST_ARROW sqrt(U) metres long (body frame)."""
    u = np.clip(np.nan_to_num(np.asarray(commands, float)), 0.0, 1.0)
    start = np.asarray(motor_positions, float)
    end = start + np.asarray(motor_axes, float) * (THRUST_ARROW * np.sqrt(np.maximum(u, 1e-4)))[:, None]
    return np.stack([start, end], 1).astype(np.float32)


def camera_pose(lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """(camera position, look-at point) NED that frame the box [lo, hi]: from the south-west,
    above, looking at its centre."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    centre = (lo + hi) / 2
    span = float(np.max(hi[:2] - lo[:2]))
    return centre + np.array([-0.72 * span, -0.45 * span, -0.62 * span]), centre


# ---- into a viser scene --------------------------------------------------------------------------

def add_track(scene, track) -> None:
    """Gates (square frames, numbered), the bounds box and a ground grid at z = 0 (home's ground)."""
    lo, hi = np.asarray(track.bounds_min, float), np.asarray(track.bounds_max, float)
    for i, gate in enumerate(track.gates):
        scene.add_line_segments(f"/track/gate{i}", gate_segments(gate.position, gate.yaw, gate.size),
                                GATE_COLOUR, thickness=0.06)
        top = np.asarray(gate.position, float) + np.array([0.0, 0.0, -gate.size / 2 - 0.15])
        scene.add_label(f"/track/gate{i}/label", str(i), position=tuple(top), font_screen_scale=0.8)
    add_bounds(scene, lo, hi)


def add_bounds(scene, lo, hi) -> None:
    """The box [lo, hi] (NED) as thin grey edges, over a ground grid at z = 0 (home's ground)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    scene.add_line_segments("/track/bounds", box_segments(lo, hi), BOUNDS_COLOUR, thickness=0.015)
    centre = (lo + hi) / 2
    span = hi - lo
    scene.add_grid("/track/ground", width=float(span[0]) + 2, height=float(span[1]) + 2, plane="xy",
                   position=(float(centre[0]), float(centre[1]), 0.0), cell_size=1.0, section_size=5.0)


def add_body(scene, name: str, airframe):
    """The body under the node `name` (its pose set by the caller): arms from the core to each
    motor, a disc per rotor (red clockwise, blue counter-clockwise) with its axis and a spin arc,
    and a white thrust arrow per rotor. Returns the body frame's handle (set `.position`, `.wxyz`)
    and the arrows' handle (set `.points`, from `thrust_arrows`)."""
    r = np.asarray(airframe.motor_positions, float)
    d = np.asarray(airframe.motor_axes, float)
    spin = np.asarray(airframe.spin, float)
    radius = airframe.propeller.diameter / 2
    frame = scene.add_frame(name, show_axes=False)
    scene.add_box(f"{name}/core", ARM_COLOUR, dimensions=(0.105, 0.036, 0.035))
    arms = np.stack([np.zeros_like(r), r], 1)
    scene.add_line_segments(f"{name}/arms", arms, ARM_COLOUR, thickness=0.014)
    for i in range(len(r)):
        colour = CW_COLOUR if spin[i] > 0 else CCW_COLOUR
        v, f = disc_mesh(r[i], d[i], radius)
        scene.add_mesh_simple(f"{name}/rotor{i}", v, f, color=colour, opacity=0.75, side="double")
        scene.add_line_segments(f"{name}/rotor{i}/spin", spin_arc(r[i] - 0.004 * d[i], d[i], radius * 0.8, spin[i]),
                                (170, 170, 175), thickness=0.006)
        scene.add_line_segments(f"{name}/rotor{i}/axis", np.array([[r[i] - 0.05 * d[i], r[i] + 0.05 * d[i]]]),
                                ARM_COLOUR, thickness=0.006)
    return frame, scene.add_arrows(f"{name}/thrust", thrust_arrows(r, d, np.zeros(len(r))), THRUST_COLOUR,
                            shaft_radius=0.008, head_radius=0.02, head_length=0.04)


def add_trail(scene, name: str, positions, speeds, vmax: float | None = None) -> None:
    seg, col = trail_segments(positions, speeds, vmax)
    if len(seg):
        scene.add_line_segments(name, seg, col, thickness=0.03)
