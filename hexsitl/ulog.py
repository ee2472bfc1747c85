"""A ULog writer: PX4's binary flight-log format, written incrementally so a killed writer leaves a readable file.

Layout written (PX4 "ULog File Format", version 1):

- header: the 7 magic bytes ``ULog`` 0x01 0x12 0x35, the version byte 1 and the start time
  (uint64, microseconds);
- the definitions section: the flag-bits message 'B' (first, 40 bytes, no flags set), then info
  'I', initial parameters 'P' (int32_t or float) and formats 'F', in the order they were added;
- the data section: subscriptions 'A', data 'D', logged strings 'L', parameter changes 'P' and
  sync markers 'S'.

Every message is a 3-byte header (uint16 payload size, uint8 type) and a little-endian, packed
payload. Two rules of PX4's readers are enforced: every format begins with `uint64_t timestamp`
(PlotJuggler needs it) and no info, parameter or format follows the first subscription (all
definitions come first). The definitions are kept in memory and written when the first
subscription is added (or at `begin()`); afterwards messages go to a memory buffer that is
written to the file in whole messages, with one write call, whenever `flush_period` seconds of
log time have passed, the buffer exceeds `flush_bytes`, or on `flush()`/`close()`. A process
killed at any point therefore leaves a file that ends with complete messages up to the last
write, plus at most one partial message that readers drop (pyulog stops at a short message).

Timestamps are microseconds (uint64) on the log's own clock; hexsitl uses simulated time.
"""

from __future__ import annotations

import math
import numbers
import os
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from hexsitl.errors import ConfigError

MAGIC = b"ULog\x01\x12\x35"
VERSION = 1
#: the sync marker's eight bytes (message 'S'), which lets readers resynchronise after damage
SYNC_MAGIC = bytes((0x2F, 0x73, 0x13, 0x20, 0x25, 0x0C, 0xBB, 0x12))

#: ULog scalar types -> struct codes (little-endian, packed)
TYPES = {
    "int8_t": "b", "uint8_t": "B", "int16_t": "h", "uint16_t": "H", "int32_t": "i", "uint32_t": "I",
    "int64_t": "q", "uint64_t": "Q", "float": "f", "double": "d", "bool": "?", "char": "c",
}
_INT_RANGES = {"b": (-2**7, 2**7 - 1), "B": (0, 2**8 - 1), "h": (-2**15, 2**15 - 1), "H": (0, 2**16 - 1),
               "i": (-2**31, 2**31 - 1), "I": (0, 2**32 - 1), "q": (-2**63, 2**63 - 1), "Q": (0, 2**64 - 1)}
#: largest payload of one message: readers (pyulog) treat larger sizes as corruption
MAX_PAYLOAD = 10000


class LogLevel:
    """Logged-string levels (syslog numbering, written as the ASCII digit, as PX4 does)."""

    EMERG, ALERT, CRIT, ERR, WARNING, NOTICE, INFO, DEBUG = range(8)


@dataclass(frozen=True)
class Field:
    """One field of a format: ULog type name (`TYPES`), field name, array length (0 = scalar)."""

    type: str
    name: str
    length: int = 0

    def __post_init__(self):
        if self.type not in TYPES:
            raise ConfigError(f"ULog field {self.name!r}: unknown type {self.type!r}")
        if not self.name.isidentifier():
            raise ConfigError(f"ULog field name must be an identifier, got {self.name!r}")
        if self.length < 0:
            raise ConfigError(f"ULog field {self.name!r}: negative array length")

    @property
    def declaration(self) -> str:
        """As written in the 'F' message: ``float[4] q``."""
        return f"{self.type}[{self.length}] {self.name}" if self.length else f"{self.type} {self.name}"


def parse_fields(spec: str | Sequence[Field]) -> tuple[Field, ...]:
    """Fields from "uint64_t timestamp; float[4] q" (or a sequence of Field, returned as a tuple)."""
    if not isinstance(spec, str):
        return tuple(spec)
    out = []
    for part in (p.strip() for p in spec.split(";")):
        if not part:
            continue
        try:
            ftype, name = part.split()
        except ValueError:
            raise ConfigError(f"ULog field declaration must be 'TYPE NAME', got {part!r}") from None
        length = 0
        if ftype.endswith("]"):
            ftype, _, size = ftype[:-1].partition("[")
            length = int(size)
        out.append(Field(ftype, name, length))
    return tuple(out)


@dataclass
class _Format:
    name: str
    fields: tuple[Field, ...]
    packer: struct.Struct
    plan: tuple[tuple[str, int], ...] = ()  # (name, array length; 0 scalar, -1 char array) for `write`


class ULogWriter:
    """Writes one ULog file.

    Args:
        path: the file to create (replaced if it exists).
        start_us: the header's start timestamp (microseconds).
        flush_period: seconds of log time between writes to the file (0 = after every message).
        flush_bytes: write the buffer once it holds this many bytes, whatever the log time.

    Use: `info`, `parameter`, `add_format` (definitions), then `subscribe` and `write`,
    `log`, `change_parameter`; `close()` (or a `with` block) writes what is left.
    Raises ConfigError for misuse (a definition after the first subscription, an unknown
    field, a format without a leading timestamp, a value out of its type's range).
    """

    def __init__(self, path, start_us: int = 0, *, flush_period: float = 0.2, flush_bytes: int = 1 << 16):
        if not (math.isfinite(flush_period) and flush_period >= 0):
            raise ConfigError(f"flush_period must be >= 0 s, got {flush_period!r}")
        self.path = Path(path)
        self._fd: int | None = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._buffer = bytearray(MAGIC + bytes((VERSION,)) + struct.pack("<Q", int(start_us)))
        self._message(b"B", bytes(8) + bytes(8) + struct.pack("<3Q", 0, 0, 0))
        self._formats: dict[str, _Format] = {}
        self._subscriptions: dict[tuple[str, int], int] = {}
        self._sub_formats: list[_Format] = []
        self._param_types: dict[str, str] = {}
        self._defining = True
        self._flush_period_us = int(round(flush_period * 1e6))
        self._flush_bytes = int(flush_bytes)
        self._last_flush_us: int | None = None
        self._last_timestamp = int(start_us)
        self.bytes_written = 0

    # ---- low level ---------------------------------------------------------------------------
    def _message(self, kind: bytes, payload: bytes) -> None:
        if len(payload) > MAX_PAYLOAD:
            raise ConfigError(f"ULog message '{kind.decode()}' of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
        self._buffer += struct.pack("<HB", len(payload), kind[0]) + payload

    def _require_definitions(self, what: str) -> None:
        if self._fd is None:
            raise ConfigError(f"ULog {self.path}: {what} after close")
        if not self._defining:
            raise ConfigError(f"ULog {self.path}: {what} after the first subscription (all definitions come first)")

    def _require_data(self, what: str) -> None:
        if self._fd is None:
            raise ConfigError(f"ULog {self.path}: {what} after close")
        if self._defining:
            self.begin()

    @staticmethod
    def _key_value(ftype: str, name: str, value) -> bytes:
        """The key/value payload shared by 'I' and 'P': uint8 key length, "type name", value."""
        if ftype.startswith("char["):
            raw = value.encode("utf-8") if isinstance(value, str) else bytes(value)
            ftype = f"char[{len(raw)}]"
        else:
            raw = _pack_scalar(ftype, value, name)
        key = f"{ftype} {name}".encode()
        if len(key) > 255:
            raise ConfigError(f"ULog key too long: {name!r}")
        return bytes((len(key),)) + key + raw

    # ---- definitions ---------------------------------------------------------------------------
    def info(self, name: str, value, ftype: str | None = None) -> None:
        """An info message 'I': text (char[n]) or a number of type `ftype` (default int32_t / float)."""
        self._require_definitions("info")
        ftype = ftype or ("char[]" if isinstance(value, str) else _number_type(value))
        self._message(b"I", self._key_value(ftype, name, value))

    def parameter(self, name: str, value: int | float) -> None:
        """An initial parameter 'P': int32_t for an int (bools included), float otherwise."""
        self._require_definitions("parameter")
        ftype = _number_type(value)
        self._param_types[name] = ftype
        self._message(b"P", self._key_value(ftype, name, value))

    def add_format(self, name: str, fields: str | Sequence[Field]) -> None:
        """A format 'F' (message definition); the first field must be `uint64_t timestamp`."""
        self._require_definitions("format")
        if not name.isidentifier():
            raise ConfigError(f"ULog format name must be an identifier, got {name!r}")
        if name in self._formats:
            raise ConfigError(f"ULog format {name!r} defined twice")
        flds = parse_fields(fields)
        if not flds or (flds[0].type, flds[0].name, flds[0].length) != ("uint64_t", "timestamp", 0):
            raise ConfigError(f"ULog format {name!r} must start with 'uint64_t timestamp'")
        names = [f.name for f in flds]
        if len(set(names)) != len(names):
            raise ConfigError(f"ULog format {name!r} repeats a field name")
        code = "<" + "".join(f"{f.length}{TYPES[f.type]}" if f.length and f.type != "char" else
                             (f"{f.length}s" if f.length else TYPES[f.type]) for f in flds)
        plan = tuple((f.name, -1 if f.type == "char" and f.length else f.length) for f in flds)
        self._formats[name] = _Format(name, flds, struct.Struct(code), plan)
        text = name + ":" + "".join(f.declaration + ";" for f in flds)
        self._message(b"F", text.encode())

    def begin(self) -> None:
        """End the definitions section (the first `subscribe` or data message does it too)."""
        if self._fd is None:
            raise ConfigError(f"ULog {self.path}: begin after close")
        if self._defining:
            self._defining = False
            self._write_buffer()

    # ---- data ------------------------------------------------------------------------------------
    def subscribe(self, name: str, multi_id: int = 0) -> int:
        """An 'A' subscription of format `name` (instance `multi_id`); returns its message id."""
        if name not in self._formats:
            raise ConfigError(f"ULog subscription to undefined format {name!r}")
        if (name, multi_id) in self._subscriptions:
            raise ConfigError(f"ULog format {name!r} instance {multi_id} subscribed twice")
        self._require_data("subscription")
        msg_id = len(self._sub_formats)
        if msg_id > 0xFFFF:
            raise ConfigError("ULog: more than 65536 subscriptions")
        self._subscriptions[(name, multi_id)] = msg_id
        self._sub_formats.append(self._formats[name])
        self._message(b"A", struct.pack("<BH", int(multi_id), msg_id) + name.encode())
        return msg_id

    def msg_id(self, name: str, multi_id: int = 0) -> int:
        """The message id of a subscription (ConfigError if there is none)."""
        try:
            return self._subscriptions[(name, multi_id)]
        except KeyError:
            raise ConfigError(f"ULog: no subscription to {name!r} instance {multi_id}") from None

    def write(self, msg: int | str, values: Mapping[str, object]) -> None:
        """A data message 'D': `values` maps every field name (timestamp included, in us) to its
        value; arrays take a sequence of their length, char arrays a str of at most that length."""
        self._require_data("data")
        msg_id = msg if isinstance(msg, int) else self.msg_id(msg)
        fmt = self._sub_formats[msg_id]
        try:  # fast path: plain numbers and arrays of them, checked by struct itself (a SITL logs every step)
            if len(values) != len(fmt.plan):
                raise ValueError("extra or missing fields")
            fast: list = []
            for name, length in fmt.plan:
                value = values[name]
                if not length:
                    fast.append(value)
                elif length < 0 or len(value) != length:  # type: ignore[arg-type]
                    raise ValueError("checked below")
                else:  # numpy arrays as Python numbers: struct packs those fastest
                    fast.extend(value.tolist() if hasattr(value, "tolist") else value)  # type: ignore[arg-type]
            payload = fmt.packer.pack(*fast)
        except (KeyError, TypeError, ValueError, struct.error):
            payload = self._payload(fmt, values)
        self._message(b"D", struct.pack("<H", msg_id) + payload)
        self._tick(int(values["timestamp"]))  # type: ignore[call-overload]

    def _payload(self, fmt: _Format, values: Mapping[str, object]) -> bytes:
        """A data message's payload, every value checked against its field (the precise errors)."""
        flat: list = []
        for f in fmt.fields:
            try:
                value = values[f.name]
            except KeyError:
                raise ConfigError(f"ULog {fmt.name}: no value for field {f.name!r}") from None
            flat.extend(_field_values(f, value, fmt.name))
        extra = set(values) - {f.name for f in fmt.fields}
        if extra:
            raise ConfigError(f"ULog {fmt.name}: unknown fields {sorted(extra)}")
        try:
            return fmt.packer.pack(*flat)
        except struct.error as exc:
            raise ConfigError(f"ULog {fmt.name}: {exc}") from None

    def log(self, timestamp: int, text: str, level: int = LogLevel.INFO) -> None:
        """A logged string 'L' (PX4's console messages, MAVLink STATUSTEXT)."""
        self._require_data("logged string")
        if not 0 <= level <= 7:
            raise ConfigError(f"ULog log level must be 0..7, got {level!r}")
        self._message(b"L", struct.pack("<BQ", ord("0") + level, int(timestamp)) + text.encode("utf-8"))
        self._tick(int(timestamp))

    def change_parameter(self, timestamp: int, name: str, value: int | float) -> None:
        """A parameter change in flight: a 'P' message in the data section, of the parameter's own
        type (readers date it by the last data message before it; `timestamp` drives flushing)."""
        self._require_data("parameter change")
        ftype = self._param_types.get(name) or _number_type(value)
        self._param_types[name] = ftype
        self._message(b"P", self._key_value(ftype, name, value))
        self._tick(int(timestamp))

    # ---- file --------------------------------------------------------------------------------------
    def _tick(self, timestamp_us: int) -> None:
        self._last_timestamp = max(self._last_timestamp, timestamp_us)
        if self._last_flush_us is None:
            self._last_flush_us = timestamp_us
        if (len(self._buffer) >= self._flush_bytes
                or timestamp_us - self._last_flush_us >= self._flush_period_us):
            self.flush()

    def _write_buffer(self) -> None:
        if self._fd is None or not self._buffer:
            return
        view = memoryview(self._buffer)
        while view:
            done = os.write(self._fd, view)
            view = view[done:]
        self.bytes_written += len(self._buffer)
        self._buffer = bytearray()

    def flush(self) -> None:
        """Write every complete message so far to the file (one sync marker first, in the data section)."""
        if self._fd is None:
            return
        if not self._defining:
            self._message(b"S", SYNC_MAGIC)
            self._last_flush_us = self._last_timestamp
        self._write_buffer()

    def close(self) -> None:
        """Write what is left and close the file (idempotent)."""
        if self._fd is None:
            return
        try:
            self.flush()
        finally:
            os.close(self._fd)
            self._fd = None

    @property
    def closed(self) -> bool:
        return self._fd is None

    def __enter__(self) -> ULogWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _number_type(value) -> str:
    if isinstance(value, numbers.Integral):  # bool, int, numpy integers
        return "int32_t"
    if isinstance(value, numbers.Real):
        return "float"
    raise ConfigError(f"ULog value must be an int or a float, got {type(value).__name__}")


def _pack_scalar(ftype: str, value, name: str) -> bytes:
    code = TYPES.get(ftype)
    if code is None:
        raise ConfigError(f"ULog {name!r}: unknown type {ftype!r}")
    (v,) = _field_values(Field(ftype, name), value, "info/parameter")
    return struct.pack("<" + code, v)


def _scalar(code: str, value, where: str):
    if code in "fd":
        return float(value)
    if code == "?":
        return bool(value)
    if code == "c":
        raw = value.encode() if isinstance(value, str) else bytes(value)
        if len(raw) != 1:
            raise ConfigError(f"{where}: a char field takes one byte")
        return raw
    if isinstance(value, float) and not value.is_integer():
        raise ConfigError(f"{where}: {value!r} is not an integer")
    v = int(value)
    lo, hi = _INT_RANGES[code]
    if not lo <= v <= hi:
        raise ConfigError(f"{where}: {v} is outside [{lo}, {hi}]")
    return v


def _field_values(f: Field, value, fmt: str) -> list:
    where = f"ULog {fmt}.{f.name}"
    code = TYPES[f.type]
    if not f.length:
        return [_scalar(code, value, where)]
    if f.type == "char":
        raw = value.encode("utf-8") if isinstance(value, str) else bytes(value)
        if len(raw) > f.length:
            raise ConfigError(f"{where}: text longer than {f.length} bytes")
        return [raw]
    items = list(value)
    if len(items) != f.length:
        raise ConfigError(f"{where}: expected {f.length} values, got {len(items)}")
    return [_scalar(code, v, where) for v in items]
