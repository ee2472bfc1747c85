"""Vehicle parameters: typed definitions, a store persisted as TOML, and the MAVLink parameter protocol.

Each parameter has a type, as PX4's do: MAV_PARAM_TYPE_INT32 for counts, enums and flags,
MAV_PARAM_TYPE_REAL32 otherwise. Names are PX4's where PX4 has the same parameter, and carry the
prefix `HX_` where the parameter is hexsitl's own. On the wire an INT32 value travels bytewise in
PARAM_VALUE / PARAM_SET's float field (its four bytes copied, MAV_PROTOCOL_CAPABILITY_PARAM_
ENCODE_BYTEWISE, as PX4 does). A PARAM_SET is refused, and answered with PARAM_VALUE holding the
unchanged value in the parameter's own type plus a STATUSTEXT saying why, when its declared type
is not the parameter's, when the value is not finite or not an integer for an INT32 parameter,
or when it is outside [minimum, maximum].
"""

from __future__ import annotations

import math
import os
import struct
from dataclasses import dataclass
from enum import IntEnum
from pathlib import Path

import tomli_w

from hexsitl.atomic import write_text
from hexsitl.errors import FileFormatError
from hexsitl.tomlio import read_toml


class ParamType(IntEnum):
    """MAV_PARAM_TYPE of a parameter (the two PX4 uses)."""

    INT32 = 6
    REAL32 = 9


#: MAV_PARAM_TYPE values of integer types; a set declaring any of them carries bytewise bytes
INTEGER_WIRE_TYPES = {1, 2, 3, 4, 5, 6}  # UINT8, INT8, UINT16, INT16, UINT32, INT32


@dataclass(frozen=True)
class ParamDef:
    """One parameter: name (<= 16 chars), type, default, inclusive range, unit and meaning."""

    name: str
    type: ParamType
    default: float
    minimum: float
    maximum: float
    unit: str
    doc: str

    def cast(self, value):
        """The value in this parameter's Python type (int for INT32, float for REAL32)."""
        return int(value) if self.type is ParamType.INT32 else float(value)


I, F = ParamType.INT32, ParamType.REAL32

#: the vehicle's parameters, in the order PARAM_REQUEST_LIST streams them
PARAMS = (
    ParamDef("MIS_TAKEOFF_ALT", F, 2.5, 0.5, 100.0, "m",
             "takeoff altitude above home when MAV_CMD_NAV_TAKEOFF gives NaN"),
    ParamDef("MPC_XY_CRUISE", F, 2.0, 0.1, 10.0, "m/s",
             "horizontal speed of RTL, reposition and model-based mission legs"),
    ParamDef("MPC_Z_VEL_MAX_UP", F, 1.5, 0.1, 5.0, "m/s", "climb speed of takeoff and RTL"),
    ParamDef("MPC_LAND_SPEED", F, 0.7, 0.1, 3.0, "m/s", "descent speed of land and RTL"),
    ParamDef("RTL_RETURN_ALT", F, 3.0, 0.5, 100.0, "m", "minimum altitude above home for the RTL return leg"),
    ParamDef("COM_DISARM_LAND", F, 2.0, -1.0, 60.0, "s", "disarm this long after landing; negative: never"),
    ParamDef("HX_SIM_SPEED", F, 1.0, 0.0, 1000.0, "x",
             "simulation speed as a real-time factor; 0 = as fast as possible"),
    ParamDef("HX_MIS_LOOP", I, 0, 0, 1, "bool", "1: a mission repeats like a race track (never completes)"),
    ParamDef("HX_MIS_END", I, 0, 0, 2, "enum",
             "after the last waypoint, unless the mission says: 0 hold, 1 land, 2 RTL"),
    ParamDef("HX_PILOT", I, 0, 0, 3, "enum",
             "who flies missions: 0 auto, 1 the ONNX policy, 2 the model-based controller, 3 the optimal pilot"),
    ParamDef("HX_PF_TIME", F, 3.0, 0.5, 30.0, "s", "simulated seconds of the policy's preflight check"),
    ParamDef("HX_WORLD_RAD", F, 500.0, 5.0, 10000.0, "m",
             "horizontal world radius around home; beyond it the flight is terminated"),
    ParamDef("HX_WORLD_ALT", F, 300.0, 5.0, 5000.0, "m",
             "world ceiling above home; above it the flight is terminated"),
)

#: names of earlier hexsitl versions, accepted in persisted files (and translated on load)
LEGACY_NAMES = {"TKO_ALT": "MIS_TAKEOFF_ALT", "SIM_SPEED": "HX_SIM_SPEED", "MIS_LOOP": "HX_MIS_LOOP",
                "SIM_WORLD_RAD": "HX_WORLD_RAD", "SIM_WORLD_ALT": "HX_WORLD_ALT"}


def param_table() -> dict[str, ParamDef]:
    return {p.name: p for p in PARAMS}


def encode_wire(d: ParamDef, value) -> float:
    """The float carried in PARAM_VALUE.param_value: the value itself, or an INT32's bytes."""
    if d.type is ParamType.INT32:
        return struct.unpack("<f", struct.pack("<i", int(value)))[0]
    return float(value)


def decode_wire(param_type: int, wire: float):
    """The value a PARAM_SET carries for its declared MAV_PARAM_TYPE (ints bytewise)."""
    if int(param_type) in INTEGER_WIRE_TYPES:
        return struct.unpack("<i", struct.pack("<f", wire))[0]
    return float(wire)


class ParamStore:
    """Current parameter values, optionally persisted to a TOML file after every accepted set.

    INT32 parameters are stored (and written to the file) as integers, REAL32 ones as floats.

    Args:
        path: TOML file of persisted values (read at start if it exists), or None (memory only).
        overrides: values that win over the file (e.g. from the command line), not persisted
            unless set again later.
    Raises:
        FileFormatError: the file is not valid TOML, names an unknown parameter or holds a value
            of the wrong type or out of range.
    """

    def __init__(self, path: str | os.PathLike | None = None, overrides: dict | None = None):
        self.defs = param_table()
        self.names = [p.name for p in PARAMS]
        self.path = Path(path) if path is not None else None
        self._values = {p.name: p.cast(p.default) for p in PARAMS}
        if self.path is not None and self.path.is_file():
            self._load(self.path)
        for name, value in (overrides or {}).items():
            problem = self._problem(name, value)
            if problem:
                raise FileFormatError("<command line>", name, problem)
            self._values[name] = self.defs[name].cast(value)

    def type_of(self, name: str) -> ParamType:
        return self.defs[name].type

    def _problem(self, name: str, value) -> str | None:
        d = self.defs.get(name)
        if d is None:
            return "unknown parameter"
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            return f"expected a finite number, got {value!r}"
        if d.type is ParamType.INT32 and value != int(value):
            return f"expected an integer, got {value!r}"
        if not d.minimum <= value <= d.maximum:
            return f"{value:g} is outside [{d.minimum:g}, {d.maximum:g}] {d.unit}"
        return None

    def _load(self, path: Path) -> None:
        data = read_toml(path)
        for name, value in data.items():
            name = LEGACY_NAMES.get(name, name)
            problem = self._problem(name, value)
            if problem is None and self.defs[name].type is ParamType.INT32 and not isinstance(value, int):
                problem = f"an INT32 parameter, written as {value!r} (expected an integer)"
            if problem:
                raise FileFormatError(path, name, problem)
            self._values[name] = self.defs[name].cast(value)

    def get(self, name: str):
        return self._values[name]

    def __getitem__(self, name: str):
        return self.get(name)

    def set(self, name: str, value) -> str | None:
        """Set a value; returns None when accepted, else the reason it was refused."""
        problem = self._problem(name, value)
        if problem:
            return problem
        self._values[name] = self.defs[name].cast(value)
        if self.path is not None:
            self.save()
        return None

    def save(self) -> None:
        """Write all values to the TOML file atomically (hexsitl.atomic: temporary sibling + rename)."""
        if self.path is None:
            return
        write_text(self.path, tomli_w.dumps(dict(self._values)))


class ParamProtocol:
    """Answers PARAM_REQUEST_LIST, PARAM_REQUEST_READ and PARAM_SET from a ParamStore.

    Each handler returns (replies, note): the PARAM_VALUE messages to send back to the asking
    link, and a STATUSTEXT-worthy note (or None). Accepted sets are also broadcast by the caller.
    """

    def __init__(self, store: ParamStore, on_change=None):
        from hexsitl.sitl.mavlink import dialect

        self.store = store
        self.mav = dialect()
        self.on_change = on_change

    def value_message(self, name: str):
        d = self.store.defs[name]
        index = self.store.names.index(name)
        return self.mav.MAVLink_param_value_message(name.encode("ascii"), encode_wire(d, self.store.get(name)),
                                                    int(d.type), len(self.store.names), index)

    def request_list(self, msg):
        return [self.value_message(name) for name in self.store.names], None

    def request_read(self, msg):
        name = _param_name(msg.param_id)
        if msg.param_index >= 0:
            if msg.param_index >= len(self.store.names):
                return [], None
            name = self.store.names[msg.param_index]
        if name not in self.store.defs:
            return [], None
        return [self.value_message(name)], None

    def set(self, msg):
        name = _param_name(msg.param_id)
        if name not in self.store.defs:
            return [], f"PARAM_SET {name[:20]!r}: unknown parameter"
        d = self.store.defs[name]
        declared = int(msg.param_type)
        if (declared in INTEGER_WIRE_TYPES) != (d.type is ParamType.INT32):
            return [self.value_message(name)], f"{name} is {d.type.name}, not type {declared}"
        problem = self.store.set(name, decode_wire(declared, msg.param_value))
        if problem is None and self.on_change is not None:
            self.on_change(name, self.store.get(name))
        note = None if problem is None else f"{name}: {problem}"
        return [self.value_message(name)], note


def _param_name(raw) -> str:
    if isinstance(raw, (bytes, bytearray)):
        raw = bytes(raw).split(b"\x00", 1)[0].decode("ascii", errors="replace")
    return str(raw).strip("\x00")
