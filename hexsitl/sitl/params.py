"""Vehicle parameters: definitions, a store persisted as TOML, and the MAVLink parameter protocol.

All parameters are MAV_PARAM_TYPE_REAL32, so the PARAM_ENCODE_BYTEWISE and C-cast conventions
agree and every ground station shows the same numbers. A set outside [minimum, maximum] or a
non-finite value is refused: the vehicle answers with PARAM_VALUE holding the unchanged value
(the MAVLink parameter protocol's rule) and a STATUSTEXT saying why.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

from hexsitl.errors import FileFormatError

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib


@dataclass(frozen=True)
class ParamDef:
    """One parameter: name (<= 16 chars), default, inclusive range, unit and meaning."""

    name: str
    default: float
    minimum: float
    maximum: float
    unit: str
    doc: str
    alias_of: str | None = None


#: the vehicle's parameters, in the order PARAM_REQUEST_LIST streams them
PARAMS = (
    ParamDef("TKO_ALT", 2.5, 0.5, 100.0, "m", "takeoff altitude above home when MAV_CMD_NAV_TAKEOFF gives NaN"),
    ParamDef("MIS_TAKEOFF_ALT", 2.5, 0.5, 100.0, "m", "same as TKO_ALT (the name MAVSDK reads)", "TKO_ALT"),
    ParamDef("SIM_SPEED", 1.0, 0.0, 1000.0, "x", "simulation speed as a real-time factor; 0 = as fast as possible"),
    ParamDef("MPC_XY_CRUISE", 2.0, 0.1, 10.0, "m/s", "horizontal speed of RTL and reposition"),
    ParamDef("MPC_Z_VEL_MAX_UP", 1.5, 0.1, 5.0, "m/s", "climb speed of takeoff and RTL"),
    ParamDef("MPC_LAND_SPEED", 0.7, 0.1, 3.0, "m/s", "descent speed of land and RTL"),
    ParamDef("RTL_RETURN_ALT", 3.0, 0.5, 100.0, "m", "minimum altitude above home for the RTL return leg"),
    ParamDef("COM_DISARM_LAND", 2.0, -1.0, 60.0, "s", "disarm this long after landing; negative: never"),
    ParamDef("MIS_LOOP", 1.0, 0.0, 1.0, "bool", "1: an uploaded mission loops like a race track"),
    ParamDef("SIM_WORLD_RAD", 500.0, 5.0, 10000.0, "m", "horizontal world radius around home; beyond it the flight is terminated"),
    ParamDef("SIM_WORLD_ALT", 300.0, 5.0, 5000.0, "m", "world ceiling above home; above it the flight is terminated"),
)


def param_table() -> dict[str, ParamDef]:
    return {p.name: p for p in PARAMS}


class ParamStore:
    """Current parameter values, optionally persisted to a TOML file after every accepted set.

    Args:
        path: TOML file of persisted values (read at start if it exists), or None (memory only).
        overrides: values that win over the file (e.g. from the command line), not persisted
            unless set again later.
    Raises:
        FileFormatError: the file is not valid TOML, names an unknown parameter or holds a value
            out of range.
    """

    def __init__(self, path: str | os.PathLike | None = None, overrides: dict | None = None):
        self.defs = param_table()
        self.names = [p.name for p in PARAMS]
        self.path = Path(path) if path is not None else None
        self._values = {p.name: float(p.default) for p in PARAMS if p.alias_of is None}
        if self.path is not None and self.path.is_file():
            self._load(self.path)
        for name, value in (overrides or {}).items():
            problem = self._problem(name, value)
            if problem:
                raise FileFormatError("<command line>", name, problem)
            self._values[self._canonical(name)] = float(value)

    def _canonical(self, name: str) -> str:
        return self.defs[name].alias_of or name

    def _problem(self, name: str, value) -> str | None:
        d = self.defs.get(name)
        if d is None:
            return "unknown parameter"
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            return f"expected a finite number, got {value!r}"
        if not d.minimum <= value <= d.maximum:
            return f"{value:g} is outside [{d.minimum:g}, {d.maximum:g}] {d.unit}"
        return None

    def _load(self, path: Path) -> None:
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise FileFormatError(path, None, f"not a valid parameter file: {exc}") from None
        for name, value in data.items():
            problem = self._problem(name, value)
            if problem:
                raise FileFormatError(path, name, problem)
            self._values[self._canonical(name)] = float(value)

    def get(self, name: str) -> float:
        return self._values[self._canonical(name)]

    def __getitem__(self, name: str) -> float:
        return self.get(name)

    def set(self, name: str, value: float) -> str | None:
        """Set a value; returns None when accepted, else the reason it was refused."""
        problem = self._problem(name, value)
        if problem:
            return problem
        self._values[self._canonical(name)] = float(value)
        if self.path is not None:
            self.save()
        return None

    def save(self) -> None:
        """Write all values to the TOML file atomically (temporary file + rename)."""
        import tomli_w

        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.write_text(tomli_w.dumps(dict(self._values)), encoding="utf-8")
        os.replace(tmp, self.path)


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
        m = self.mav
        index = self.store.names.index(name)
        return m.MAVLink_param_value_message(name.encode("ascii"), self.store.get(name),
                                             m.MAV_PARAM_TYPE_REAL32, len(self.store.names), index)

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
        problem = self.store.set(name, float(msg.param_value))
        if problem is None and self.on_change is not None:
            self.on_change(name, self.store.get(name))
        note = None if problem is None else f"{name}: {problem}"
        return [self.value_message(name)], note


def _param_name(raw) -> str:
    if isinstance(raw, (bytes, bytearray)):
        raw = bytes(raw).split(b"\x00", 1)[0].decode("ascii", errors="replace")
    return str(raw).strip("\x00")
