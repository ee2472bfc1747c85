"""Race tracks: gates, bounds and start pose in the NED world frame, read from and written to TOML.

Frames and units: world frame NED (x north, y east, z down), metres; yaw in radians about +z,
0 = facing north, pi/2 = facing east. A gate's normal n = (cos yaw, sin yaw, 0) points in the
direction it is flown through. Gates are numbered from 0, in the order they are to be passed.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import numbers
import os
import sys
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from hexsitl.atomic import write_text
from hexsitl.errors import TrackError, TrackFileError

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10
    import tomli as tomllib

SCHEMA_VERSION = 1
DEFAULT_GATE_SIZE = 2.0

Vec3 = tuple[float, float, float]
_HEADER = ("# hexsitl track. NED world frame (x north, y east, z down), metres.",
           "# yaw in radians: 0 = facing north, pi/2 = facing east; gates are passed in order.")


class _Invalid(Exception):
    """Internal: one problem with one field, turned into TrackError or TrackFileError by the caller."""

    def __init__(self, field: str | None, problem: str):
        super().__init__(field, problem)
        self.field, self.problem = field, problem


def _kind(value: Any) -> str:
    """The TOML name of a value's type, for error messages."""
    for types, name in ((bool, "a boolean"), (numbers.Integral, "an integer"),
                        (numbers.Real, "a float"), (str, "a string"), (dict, "a table"),
                        ((list, tuple, np.ndarray), "an array")):
        if isinstance(value, types):
            return name
    return type(value).__name__


def _number(value: Any, field: str) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise _Invalid(field, f"expected a number, got {_kind(value)}")
    x = float(value)
    if not math.isfinite(x):
        raise _Invalid(field, f"must be a finite number, got {x}")
    return x


def _vec3(value: Any, field: str) -> Vec3:
    if not isinstance(value, (list, tuple, np.ndarray)) or len(value) != 3:
        got = f"{len(value)} values" if isinstance(value, (list, tuple, np.ndarray)) else _kind(value)
        raise _Invalid(field, f"expected an array of 3 numbers [x, y, z] in metres, got {got}")
    x, y, z = (_number(v, f"{field}[{k}]") for k, v in enumerate(value))
    return x, y, z


#: the largest gate (m) and yaw magnitude (rad) a track may give: beyond them values are typos
MAX_GATE_SIZE, MAX_YAW = 100.0, 100.0


def _table(value: Any, field: str, required: tuple[str, ...], optional: tuple[str, ...] = ()) -> dict:
    """Check that `value` is a table holding all `required` keys and no keys outside `optional`."""
    if not isinstance(value, dict):
        raise _Invalid(field, f"expected a table, got {_kind(value)}")
    prefix = f"{field}." if field else ""
    allowed = required + optional
    for key in value:
        if key not in allowed:
            raise _Invalid(f"{prefix}{key}", f"unknown key; allowed keys here: {', '.join(allowed)}")
    for key in required:
        if key not in value:
            raise _Invalid(f"{prefix}{key}", "missing required key")
    return value


def _gate_values(position: Any, yaw: Any, size: Any, field: str) -> tuple[Vec3, float, float]:
    pos = _vec3(position, f"{field}.position")
    yaw_f = _number(yaw, f"{field}.yaw")
    size_f = _number(size, f"{field}.size")
    if not 0.0 < size_f <= MAX_GATE_SIZE:
        raise _Invalid(f"{field}.size", f"must be a side length in (0, {MAX_GATE_SIZE:g}] metres, got {size_f}")
    return pos, _yaw(yaw_f, f"{field}.yaw"), size_f


def _yaw(yaw: float, field: str) -> float:
    if not abs(yaw) <= MAX_YAW:
        raise _Invalid(field, f"must be an angle within +-{MAX_YAW:g} rad, got {yaw}")
    return yaw


def _track_values(name, gates, bounds_min, bounds_max, start_position, start_yaw, loop) -> dict[str, Any]:
    """The checked and coerced fields of a Track; raises _Invalid naming fields as in the TOML schema."""
    if not isinstance(name, str) or not name.strip():
        got = "a blank one" if isinstance(name, str) else _kind(name)
        raise _Invalid("name", f"expected a non-empty string, got {got}")
    if any(ord(c) < 32 or ord(c) == 127 for c in name):
        raise _Invalid("name", "must not contain control characters (line breaks, tabs, ...)")
    if not isinstance(loop, (bool, np.bool_)):
        raise _Invalid("loop", f"expected true or false, got {_kind(loop)}")
    gates = tuple(gates)
    for i, gate in enumerate(gates):
        if not isinstance(gate, Gate):
            raise _Invalid(f"gates[{i}]", f"expected a Gate, got {type(gate).__name__}")
    lo, hi = _vec3(bounds_min, "bounds.min"), _vec3(bounds_max, "bounds.max")
    start = _vec3(start_position, "start.position")
    for axis, a, b in zip("xyz", lo, hi):
        if not a < b:
            raise _Invalid("bounds", f"min must be below max on every axis; on {axis} min = {a} >= max = {b}")
    if len(gates) < 2:
        raise _Invalid("gates", f"a track needs at least 2 gates, got {len(gates)}")
    points = [(f"gates[{i}].position", g.position) for i, g in enumerate(gates)] + [("start.position", start)]
    for field, p in points:  # edges count as inside
        for axis, x, a, b in zip("xyz", p, lo, hi):
            if not a <= x <= b:
                raise _Invalid(field, f"{axis} = {x} is outside the bounds [{a}, {b}]")
    return dict(name=name, gates=gates, bounds_min=lo, bounds_max=hi, start_position=start,
                start_yaw=_yaw(_number(start_yaw, "start.yaw"), "start.yaw"), loop=bool(loop))


@dataclasses.dataclass(frozen=True)
class Gate:
    """A square gate, flown through along its normal.

    position: (3,) centre, NED world frame, metres.
    yaw: heading of the normal n = (cos yaw, sin yaw, 0), radians.
    size: side length in metres; the gate counts as passed when the drone crosses its plane
        (the signed distance along n goes from < 0 to > 0) with every axis of
        |p - position| < size / 2.
    """

    position: Vec3
    yaw: float
    size: float = DEFAULT_GATE_SIZE

    def __post_init__(self):
        try:
            values = _gate_values(self.position, self.yaw, self.size, "gate")
        except _Invalid as exc:
            raise TrackError(f"{exc.field}: {exc.problem}") from None
        for attr, value in zip(("position", "yaw", "size"), values):
            object.__setattr__(self, attr, value)

    @property
    def normal(self) -> np.ndarray:
        """(3,) unit normal (cos yaw, sin yaw, 0), the direction of flight through the gate."""
        return np.array([math.cos(self.yaw), math.sin(self.yaw), 0.0])


@dataclasses.dataclass(frozen=True)
class Track:
    """A race track: gates passed in order, a box the drone must stay in, and a start pose.

    name: label of the track.
    gates: the gates in the order they are to be passed (at least 2).
    bounds_min, bounds_max: (3,) corners of the allowed box, NED metres; leaving it ends an
        episode. Every gate centre and the start lie inside (edges included).
    start_position: (3,) NED metres; start_yaw: radians. The drone starts at rest.
    loop: after the last gate the target goes back to the first.
    Array views (read-only, float64): gate_positions (G, 3), gate_yaws (G,), gate_normals (G, 3),
    gate_sizes (G,), bounds (2, 3).
    """

    name: str
    gates: tuple[Gate, ...]
    bounds_min: Vec3
    bounds_max: Vec3
    start_position: Vec3
    start_yaw: float = 0.0
    loop: bool = True

    def __post_init__(self):
        try:
            values = _track_values(**{f.name: getattr(self, f.name) for f in dataclasses.fields(self)})
        except _Invalid as exc:
            raise TrackError(f"track {self.name!r}: {exc.field}: {exc.problem}") from None
        for attr, value in values.items():
            object.__setattr__(self, attr, value)

    # -- array views ------------------------------------------------------------------------
    @functools.cached_property
    def gate_positions(self) -> np.ndarray:
        """(G, 3) gate centres, NED metres."""
        return _frozen([g.position for g in self.gates])

    @functools.cached_property
    def gate_yaws(self) -> np.ndarray:
        """(G,) gate yaws, radians."""
        return _frozen([g.yaw for g in self.gates])

    @functools.cached_property
    def gate_normals(self) -> np.ndarray:
        """(G, 3) unit normals (cos yaw, sin yaw, 0)."""
        yaw = self.gate_yaws
        return _frozen(np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=1))

    @functools.cached_property
    def gate_sizes(self) -> np.ndarray:
        """(G,) gate side lengths, metres."""
        return _frozen([g.size for g in self.gates])

    @functools.cached_property
    def bounds(self) -> np.ndarray:
        """(2, 3) rows bounds_min and bounds_max, NED metres."""
        return _frozen([self.bounds_min, self.bounds_max])

    @property
    def n_gates(self) -> int:
        return len(self.gates)

    @property
    def length(self) -> float:
        """Length in metres of the straight path from gate to gate, back to gate 0 if the track loops."""
        p = self.gate_positions
        if self.loop:
            p = np.concatenate([p, p[:1]])
        return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())

    def lift(self, altitude: float) -> Track:
        """A copy moved `altitude` metres up (NED z decreases by `altitude`), bounds and start included."""
        def up(p: Vec3) -> Vec3:
            return (p[0], p[1], p[2] - float(altitude))

        return dataclasses.replace(
            self, gates=tuple(dataclasses.replace(g, position=up(g.position)) for g in self.gates),
            bounds_min=up(self.bounds_min), bounds_max=up(self.bounds_max),
            start_position=up(self.start_position))

    # -- serialisation ----------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The track as plain data in the TOML schema (lists and floats; exact round trip via from_dict)."""
        return {"schema_version": SCHEMA_VERSION, "name": self.name, "loop": self.loop,
                "start": {"position": list(self.start_position), "yaw": self.start_yaw},
                "bounds": {"min": list(self.bounds_min), "max": list(self.bounds_max)},
                "gates": [{"position": list(g.position), "yaw": g.yaw, "size": g.size} for g in self.gates]}

    @classmethod
    def from_dict(cls, data: Any, source: str | os.PathLike | None = None) -> Track:
        """Build a track from data in the TOML schema; raises TrackFileError naming `source` and the field."""
        try:
            return cls(**_parse(data))
        except _Invalid as exc:
            raise TrackFileError(source, exc.field, exc.problem) from None

    def to_toml(self) -> str:
        """The track as a commented, human-editable TOML document (floats written exactly)."""
        out = [*_HEADER, f"schema_version = {SCHEMA_VERSION}",
               f"name = {json.dumps(self.name, ensure_ascii=False)}", f"loop = {'true' if self.loop else 'false'}", "",
               "[start]", f"position = {_toml_vec(self.start_position)}", f"yaw = {_toml_yaw(self.start_yaw)}", "",
               "[bounds]", f"min = {_toml_vec(self.bounds_min)}", f"max = {_toml_vec(self.bounds_max)}"]
        for i, gate in enumerate(self.gates):
            out += ["", f"[[gates]]  # gates[{i}]", f"position = {_toml_vec(gate.position)}",
                    f"yaw = {_toml_yaw(gate.yaw)}", f"size = {gate.size!r}"]
        return "\n".join(out) + "\n"

    def save(self, path: str | os.PathLike) -> Path:
        """Write the track as TOML to `path` atomically (parent folders created); returns the path."""
        return write_text(path, self.to_toml())

    @classmethod
    def load(cls, name_or_path: str | os.PathLike) -> Track:
        """Load a bundled track by name (see list_tracks()) or a track file by path."""
        return load_track(name_or_path)


def _frozen(values: Any) -> np.ndarray:
    array = np.array(values, dtype=np.float64)
    array.setflags(write=False)
    return array


def _toml_vec(v: Vec3) -> str:
    return "[" + ", ".join(repr(float(x)) for x in v) + "]"


def _toml_yaw(yaw: float) -> str:
    """repr of the yaw (exact), with a comment when it is a multiple of pi/2."""
    k = yaw / (math.pi / 2)
    note = f"  # {round(k)} * pi/2" if yaw != 0.0 and abs(k - round(k)) < 1e-12 else ""
    return f"{yaw!r}{note}"


def _parse(data: Any) -> dict[str, Any]:
    """Validate data in the TOML schema and return Track keyword arguments; raises _Invalid."""
    if not isinstance(data, dict):
        raise _Invalid(None, f"expected a table at the top level, got {_kind(data)}")
    version = data.get("schema_version")
    if type(version) is not int or version != SCHEMA_VERSION:
        problem = "missing required key" if version is None else f"unsupported value {version!r}"
        raise _Invalid("schema_version", f"{problem}; this hexsitl reads schema_version = {SCHEMA_VERSION}")
    _table(data, "", ("schema_version", "name", "loop", "start", "bounds", "gates"))
    start = _table(data["start"], "start", ("position", "yaw"))
    bounds = _table(data["bounds"], "bounds", ("min", "max"))
    if not isinstance(data["gates"], (list, tuple)):
        raise _Invalid("gates", f"expected an array of tables ([[gates]] sections), got {_kind(data['gates'])}")
    gates = []
    for i, raw in enumerate(data["gates"]):
        raw = _table(raw, f"gates[{i}]", ("position", "yaw"), ("size",))
        values = _gate_values(raw["position"], raw["yaw"], raw.get("size", DEFAULT_GATE_SIZE), f"gates[{i}]")
        gates.append(Gate(*values))
    return _track_values(name=data["name"], gates=gates, bounds_min=bounds["min"], bounds_max=bounds["max"],
                         start_position=start["position"], start_yaw=start["yaw"], loop=data["loop"])


def _parse_text(text: str, source: str) -> Track:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise TrackFileError(source, None, f"not valid TOML: {exc}") from None
    return Track.from_dict(data, source)


def _bundled() -> Any:
    return resources.files(__package__) / "data"


def list_tracks() -> list[str]:
    """Names of the tracks bundled with hexsitl, sorted."""
    return sorted(p.name[: -len(".toml")] for p in _bundled().iterdir() if p.name.endswith(".toml"))


def load_track(name_or_path: str | os.PathLike) -> Track:
    """Load a bundled track by name ("circle", ...) or a track file by path.

    A plain string naming a bundled track loads the bundled one; anything else is a path.
    Raises TrackFileError (naming the file and field) for missing or malformed files.
    """
    if isinstance(name_or_path, str) and name_or_path in list_tracks():
        resource = _bundled() / f"{name_or_path}.toml"
        return _parse_text(resource.read_text(encoding="utf-8"), str(resource))
    path = Path(name_or_path)
    if not path.is_file():
        why = "not a file" if path.exists() else "no such file"
        raise TrackFileError(path, None, f"{why} (bundled tracks: {', '.join(list_tracks())})")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise TrackFileError(path, None, f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise TrackFileError(path, None, f"cannot read: {exc.strerror}") from None
    return _parse_text(text, str(path))
