"""Drawings of an airframe body: a top view and an isometric view side by side, written as PNG.

Both views are orthographic projections of the body frame (FRD: x forward, y right, z down),
computed here and drawn on ordinary 2-D matplotlib axes, so the depth order of arms, rotors and
arrows is under our control. Top view: seen from above, body y to the right and x up (as on a
NED map with the nose north). Isometric view: seen from behind, left and above.

Drawn: arms as rods from the core centre to each motor, the 105 x 36 x 35 mm core box, each rotor
as a disc of the propeller diameter in the plane normal to its thrust axis, the thrust axis as an
arrow, the spin (colour, a curved arrow in the disc plane showing the propeller's rotation and a
"cw"/"ccw" label: clockwise as seen from the thrust side), the CG and a labelled body-axis triad.

matplotlib is imported only when a drawing is made; figures are built with
matplotlib.figure.Figure and written with the Agg renderer, no pyplot state is touched.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from hexsitl.models.airframe import Airframe
from hexsitl.models.massmodel import CORE_SIZE
from hexsitl.plane import segments_distance

SPIN_COLOURS = {1.0: "tab:red", -1.0: "tab:blue"}  # +1 clockwise, -1 counter-clockwise
_ARM_COLOUR = "0.25"
_THRUST_COLOUR = "tab:green"
_CORE_COLOUR = "0.8"

#: top view: screen right = body +y, screen up = body +x, towards the viewer = body -z
TOP_VIEW = (np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, -1.0]))


def _view_basis(towards_camera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(screen right, screen up, towards camera) unit vectors (3,) in the body frame, 'up' = body -z."""
    c = np.asarray(towards_camera, dtype=float)
    c = c / np.linalg.norm(c)
    right = np.cross([0.0, 0.0, -1.0], c)
    right /= np.linalg.norm(right)
    return right, np.cross(c, right), c


#: isometric view from behind (-x), left (-y) and above (-z): the three body axes foreshorten equally,
#: x forward points up-left and y right up-right (the top view turned by 45 deg and tipped back)
ISO_VIEW = _view_basis([-1.0, -1.0, -1.0])


class _Projector:
    """Orthographic projection of body-frame points (..., 3) to screen (..., 2) plus depth for z-order."""

    def __init__(self, view):
        self.right, self.up, self.towards = view

    def __call__(self, points) -> np.ndarray:
        p = np.asarray(points, dtype=float)
        return np.stack([p @ self.right, p @ self.up], axis=-1)

    def zorder(self, point, base: float) -> float:
        """A zorder that grows with closeness to the viewer (depth in m is far below 1)."""
        return base + 5.0 * float(np.asarray(point, dtype=float) @ self.towards)


def _disc_basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal e1, e2 (3,) spanning the plane normal to unit `axis`, with e1 x e2 = axis."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(axis, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(axis, e1)


def _core_faces() -> list[np.ndarray]:
    """The six faces of the core box, each (4, 3) corners in the body frame (m), with outward normals."""
    h = np.asarray(CORE_SIZE) / 2
    faces = []
    for k in range(3):
        for sign in (-1.0, 1.0):
            a, b = [j for j in range(3) if j != k]
            corners = []
            for sa, sb in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                c = np.zeros(3)
                c[k], c[a], c[b] = sign * h[k], sa * h[a], sb * h[b]
                corners.append(c)
            normal = np.zeros(3)
            normal[k] = sign
            faces.append((np.array(corners), normal))
    return faces


def _arrow(ax, start2, end2, colour, zorder, width=1.5, head=8):
    ax.annotate("", xy=tuple(end2), xytext=tuple(start2), zorder=zorder,
                arrowprops=dict(arrowstyle=f"-|>,head_length={head / 20:.2f},head_width={head / 40:.2f}",
                                color=colour, lw=width, shrinkA=0, shrinkB=0))


def _line_of_sight(ax, xy, towards: bool, colour, size: float, zorder: float) -> None:
    """An axis along the line of sight: a ring with a dot (towards the viewer) or a cross (away)."""
    ax.plot(*xy, marker="o", markersize=size, markerfacecolor="white", markeredgecolor=colour,
            markeredgewidth=1.8, zorder=zorder)
    ax.plot(*xy, marker="." if towards else "x", markersize=size * (0.6 if towards else 0.55),
            color=colour, markeredgewidth=1.8, zorder=zorder + 0.001)


def _draw_view(ax, airframe: Airframe, view, title: str) -> None:
    """Draw one projection of `airframe` on the 2-D axes `ax`."""
    from matplotlib.patches import Polygon

    proj = _Projector(view)
    radius = airframe.propeller.diameter / 2
    arrow_len = 1.2 * radius
    top = view is TOP_VIEW

    # core box: faces that look towards the viewer, back to front
    for corners, normal in _core_faces():
        if normal @ proj.towards > 1e-9:
            ax.add_patch(Polygon(proj(corners), closed=True, facecolor=_CORE_COLOUR, edgecolor="0.3",
                                 linewidth=0.8, zorder=proj.zorder(corners.mean(0), 2.0)))

    ts = np.linspace(0.0, 2.0 * np.pi, 73)
    arrows = []
    for r, d, s in zip(airframe.motor_positions, airframe.motor_axes, airframe.spin):
        colour = SPIN_COLOURS[float(s)]
        # arm: rod from the core centre to the motor
        ax.plot(*proj(np.stack([np.zeros(3), r])).T, color=_ARM_COLOUR, linewidth=2.5,
                solid_capstyle="round", zorder=proj.zorder(r / 2, 2.0))
        # rotor disc in the plane normal to the thrust axis; the propeller spins about -s d
        spin_axis = -s * d
        e1, e2 = _disc_basis(spin_axis)
        z_disc = proj.zorder(r, 3.0)
        rim = r + radius * (np.cos(ts)[:, None] * e1 + np.sin(ts)[:, None] * e2)
        ax.add_patch(Polygon(proj(rim), closed=True, facecolor=colour, alpha=0.18, edgecolor="none",
                             zorder=z_disc))
        ax.plot(*proj(rim).T, color=colour, linewidth=1.0, zorder=z_disc)
        # spin: an arc of 3/4 turn at 0.7 R in the sense of rotation (right hand about spin_axis)
        arc_t = np.linspace(0.25 * np.pi, 1.75 * np.pi, 40)
        arc = proj(r + 0.7 * radius * (np.cos(arc_t)[:, None] * e1 + np.sin(arc_t)[:, None] * e2))
        ax.plot(*arc[:-2].T, color=colour, linewidth=1.2, zorder=z_disc + 0.01)
        if np.linalg.norm(arc[-1] - arc[-3]) > 1e-3 * radius:
            _arrow(ax, arc[-3], arc[-1], colour, z_disc + 0.01, width=1.2, head=6)
        ax.plot(*proj(r), marker="o", markersize=3.5, color="black", zorder=z_disc + 0.02)
        # thrust axis: an arrow, or a dot/cross when it points straight at/away from the viewer
        tip = r + arrow_len * d
        start2, tip2 = proj(r), proj(tip)
        z_arrow = proj.zorder(tip, 3.0) + 0.03
        if np.linalg.norm(tip2 - start2) > 0.25 * arrow_len:
            _arrow(ax, start2, tip2, _THRUST_COLOUR, z_arrow, width=1.8)
        else:
            _line_of_sight(ax, start2, d @ proj.towards > 0, _THRUST_COLOUR, 11, z_arrow)
        arrows.append((start2, tip2))

    # labels: index and spin, just outside each disc, where nothing else is drawn
    for i, (at, s) in enumerate(zip(_rotor_label_positions(proj, airframe, radius, arrows), airframe.spin)):
        ax.text(*at, f"{i} {'cw' if s > 0 else 'ccw'}", color=SPIN_COLOURS[float(s)], fontsize=8,
                ha="center", va="center", fontweight="bold", zorder=50)

    for i, j in airframe.collisions:
        pts = proj(airframe.motor_positions[[i, j]])
        ax.plot(*pts.T, color="black", linestyle="--", linewidth=1.0, zorder=40)

    # centre of gravity: a white/black disc on top of everything
    cg2 = proj(airframe.cg)
    ax.plot(*cg2, marker="o", markersize=9, markerfacecolor="white", markeredgecolor="black",
            markeredgewidth=1.5, zorder=60)
    ax.plot(*cg2, marker="+", markersize=9, color="black", markeredgewidth=1.5, zorder=61)

    cell = _fit_limits(ax, airframe, proj, radius, arrow_len)
    _body_triad(ax, proj, cell)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=10)
    if top:
        ax.set_xlabel("body y, right [m]")
        ax.set_ylabel("body x, forward [m]")
        ax.grid(True, linewidth=0.3, alpha=0.5)
    else:
        ax.set_axis_off()


def _rotor_label_positions(proj, airframe: Airframe, radius: float, arrows) -> list[np.ndarray]:
    """Screen position (2,) of each rotor's label: 1.45 R from its motor, in the one of 24 directions
    farthest from the other discs, the arms, the thrust arrows and the labels placed before it,
    preferring the direction away from the core when several are clear."""
    centres = proj(airframe.motor_positions)  # (N, 2)
    arms = [(np.zeros(2), c) for c in centres]
    angles = np.linspace(0.0, 2.0 * np.pi, 24, endpoint=False)
    directions = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    segments = np.array([(a, b) for a, b in arms + list(arrows)], dtype=float)  # (S, 2, 2)
    placed: list[np.ndarray] = []
    for i, c in enumerate(centres):
        candidates = c + 1.45 * radius * directions
        clear = np.full(len(candidates), np.inf)
        for dx in (-0.7 * radius, 0.0, 0.7 * radius):  # the label's left end, middle and right end
            points = candidates + np.array([dx, 0.0])
            for j, other in enumerate(centres):
                if j != i:  # outside the other disc (its radius) is clear
                    clear = np.minimum(clear, np.linalg.norm(points - other, axis=1) - radius)
            clear = np.minimum(clear, segments_distance(points, segments))
        for q in placed:  # a label is about 2 R wide
            clear = np.minimum(clear, np.linalg.norm(candidates - q, axis=1) - 1.2 * radius)
        outward = c / np.linalg.norm(c) if np.linalg.norm(c) > 1e-9 else np.array([0.0, 1.0])
        score = np.minimum(clear, 0.6 * radius) + 0.05 * radius * (directions @ outward)
        placed.append(candidates[int(np.argmax(score))])
    return placed


def _fit_limits(ax, airframe, proj, radius, arrow_len) -> float:
    """Square limits around the drawing plus an empty strip along the bottom; returns its height."""
    r = airframe.motor_positions
    pts = np.concatenate([proj(r), proj(r + arrow_len * airframe.motor_axes), np.zeros((1, 2))])
    pad = 2.2 * radius
    lo, hi = pts.min(0) - pad, pts.max(0) + pad
    cell = 0.3 * (hi - lo).max()
    lo[1] -= cell  # nothing is drawn below the old bottom edge: room for the body-axis triad
    half = 0.5 * (hi - lo).max()
    mid = 0.5 * (hi + lo)
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    return cell


def _body_triad(ax, proj, cell: float) -> None:
    """Body axes x forward, y right, z down, drawn small at the left of the empty bottom strip."""
    x0, y0 = ax.get_xlim()[0], ax.get_ylim()[0]
    size = 0.3 * cell
    origin = np.array([x0 + 0.5 * cell, y0 + 0.42 * cell])
    for k, label in enumerate(("x forward", "y right", "z down")):
        e = np.zeros(3)
        e[k] = 1.0
        tip = proj(e) * size
        if np.linalg.norm(tip) < 0.2 * size:  # along the line of sight
            towards = e @ proj.towards > 0
            _line_of_sight(ax, origin, towards, "black", 10, 70)
            ax.text(origin[0] + 0.15 * size, origin[1] - 0.45 * size,
                    label + (" (out of page)" if towards else " (into page)"), fontsize=7, zorder=70)
            continue
        _arrow(ax, origin, origin + tip, "black", 70, width=1.2, head=6)
        ha = "left" if tip[0] > 0.3 * size else "right" if tip[0] < -0.3 * size else "center"
        va = "bottom" if tip[1] > 0.3 * size else "top" if tip[1] < -0.3 * size else "center"
        ax.text(*(origin + 1.12 * tip), label, fontsize=7, ha=ha, va=va, zorder=70)


def _legend(fig, airframe: Airframe) -> None:
    """The figure's legend; the line-of-sight symbol is explained only when a view uses it."""
    from matplotlib.lines import Line2D

    along = [min(np.linalg.norm(_Projector(v)(d)) for d in airframe.motor_axes) < 0.25 for v in (TOP_VIEW, ISO_VIEW)]
    handles = [
        Line2D([], [], color=SPIN_COLOURS[1.0], linewidth=6, alpha=0.5, label="rotor, clockwise (cw)"),
        Line2D([], [], color=SPIN_COLOURS[-1.0], linewidth=6, alpha=0.5, label="rotor, counter-clockwise (ccw)"),
        Line2D([], [], color=_THRUST_COLOUR, marker=">", label="thrust axis"),
        Line2D([], [], color="black", marker="o", markerfacecolor="white", linestyle="none", label="CG"),
        Line2D([], [], color=_ARM_COLOUR, linewidth=2.5, label="arm"),
    ]
    if any(along):
        handles.insert(3, Line2D([], [], color=_THRUST_COLOUR, marker="o", markerfacecolor="white",
                                 markeredgewidth=1.8, linestyle="none",
                                 label="thrust axis along the line of sight (dot: towards you, cross: away)"))
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8, frameon=False)


def draw_airframe(airframe: Airframe, axes=None):
    """Draw `airframe`: top view and isometric view, returned as the pair of axes (top, iso).

    Args:
        axes: None for a new figure with both views side by side; a pair (top_ax, iso_ax) of
            2-D matplotlib axes to draw both views into; or one 2-D axes for the top view only
            (then that single axes is returned).
    Spin is read as seen from the thrust side ("cw" = clockwise looking against the thrust).
    """
    if axes is None:
        from matplotlib.figure import Figure

        fig = Figure(figsize=(12.0, 6.8))
        axes = tuple(fig.subplots(1, 2))
        # fixed margins (not a layout engine): equal-aspect views, room for a two-line title and the legend
        fig.subplots_adjust(left=0.06, right=0.99, bottom=0.13, top=0.87, wspace=0.12)
        _legend(fig, airframe)
    if not isinstance(axes, (tuple, list, np.ndarray)):
        _draw_view(axes, airframe, TOP_VIEW, "top view (from above)")
        return axes
    top_ax, iso_ax = axes
    _draw_view(top_ax, airframe, TOP_VIEW, "top view (from above)")
    _draw_view(iso_ax, airframe, ISO_VIEW, "isometric view (from behind, left, above)")
    return top_ax, iso_ax


def describe(airframe: Airframe) -> str:
    """One-line caption: name, rotors, propeller, mass and CG (body frame, mm)."""
    cg = ", ".join(f"{round(1000 * c, 1) + 0.0:+.1f}" for c in airframe.cg)  # + 0.0: no "-0.0"
    text = (f"{airframe.name}: {airframe.n_rotors} rotors, {airframe.propeller.name} propellers, "
            f"mass {airframe.mass:.4f} kg, CG ({cg}) mm")
    if airframe.collisions:
        text += ", colliding motors " + ", ".join(f"{i}-{j}" for i, j in airframe.collisions)
    return text


def save_airframe_png(airframe: Airframe, path: str | os.PathLike, title: str | None = None,
                      *, dpi: int = 110) -> Path:
    """Draw `airframe` (both views) and write it as a PNG to `path`; returns the path.

    title: the figure title; default: `describe(airframe)`.
    """
    top_ax, _ = draw_airframe(airframe)
    fig = top_ax.figure
    fig.suptitle(title if title is not None else describe(airframe), fontsize=11, y=0.985, va="top")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", dpi=dpi)
    return path
