"""The env struct hxe_env in ctypes, from its one description, and its check against the library.

hexsitl/csrc/env_fields.h lists the fields of hxe_env, one `HXE_FIELD(kind, name)` or
`HXE_ARRAY(kind, name, count)` per line; env_core.c declares the struct by including it, and
this module parses the same file into `ENTRIES` and the ctypes mirror `Env`. A compiled env
library reports its layout (name, C type, offset, size and count of every field, its sizeof and
its constants); `check_layout` compares that with the mirror field by field when the library is
loaded (`hexsitl.env.ccore`). Nothing here needs a C compiler.
"""

from __future__ import annotations

import ctypes
import re
from importlib import resources
from typing import NamedTuple

from hexsitl.errors import SimulationError
from hexsitl.observation import OBS_SIZE

_P = ctypes.c_void_p
_I64 = ctypes.c_int64


class FieldKind(NamedTuple):
    """A kind of env_fields.h: its ctypes type and the C type the library reports for it."""

    ctype: object
    c_name: str


KINDS = {
    "I64": FieldKind(ctypes.c_int64, "i64"), "U64": FieldKind(ctypes.c_uint64, "u64"),
    "F64": FieldKind(ctypes.c_double, "f64"), "CF64P": FieldKind(_P, "const double*"),
    "F64P": FieldKind(_P, "double*"), "I64P": FieldKind(_P, "int64_t*"),
    "U8P": FieldKind(_P, "unsigned char*"), "VOIDP": FieldKind(_P, "void*"),
}
_ENTRY = re.compile(r"^\s*HXE_(FIELD|ARRAY)\(\s*(\w+)\s*,\s*(\w+)\s*(?:,\s*(\d+)\s*)?\)\s*$")


class Field(NamedTuple):
    """One field of a struct layout: name, C type of one element, offset, size (bytes), count."""

    name: str
    type: str
    offset: int
    size: int
    count: int  # type: ignore[assignment]  # the C table's name; shadows tuple.count on purpose


def read_csrc(name: str) -> str:
    """Text of a file of hexsitl/csrc."""
    return (resources.files("hexsitl") / "csrc" / name).read_text()


# ---- the mirror, from env_fields.h ------------------------------------------------------------
def parse_fields(text: str) -> list[tuple[str, str, int]]:
    """(kind, name, count) of each HXE_FIELD / HXE_ARRAY line of env_fields.h, in order."""
    entries = []
    for number, line in enumerate(text.splitlines(), 1):
        if "HXE_FIELD" not in line and "HXE_ARRAY" not in line or line.lstrip().startswith(("/*", "*")):
            continue
        match = _ENTRY.match(line)
        if match is None or match[2] not in KINDS or (match[1] == "ARRAY") != bool(match[4]):
            raise SimulationError(f"env_fields.h line {number}: cannot read {line.strip()!r}")
        entries.append((match[2], match[3], int(match[4] or 1)))
    return entries


def mirror(entries) -> type[ctypes.Structure]:
    """The ctypes Structure of (kind, name, count) entries."""
    fields = [(name, KINDS[kind].ctype if count == 1 else KINDS[kind].ctype * count)
              for kind, name, count in entries]
    return type("_Env", (ctypes.Structure,), {"_fields_": fields,
                                             "__doc__": "ctypes mirror of hxe_env (env_fields.h)"})


#: (kind, name, count) of every field of hxe_env, and its ctypes mirror
ENTRIES = parse_fields(read_csrc("env_fields.h"))
Env = mirror(ENTRIES)


# ---- the check against a compiled library -----------------------------------------------------
def mirror_layout(struct: type[ctypes.Structure], entries) -> list[Field]:
    """The layout of a ctypes mirror as Fields (C type names from the entries' kinds)."""
    return [Field(name, KINDS[kind].c_name, getattr(struct, name).offset,
                  getattr(struct, name).size, count) for kind, name, count in entries]


def layout_mismatches(compiled: list[Field], mirrored: list[Field],
                      compiled_size: int, mirrored_size: int) -> list[str]:
    """Differences between the compiled struct and its mirror, field by field (empty: equal)."""
    problems = [f"field {i}: C {c} != ctypes {m}" for i, (c, m) in enumerate(zip(compiled, mirrored))
                if c != m]
    if len(compiled) != len(mirrored):
        problems.append(f"C has {len(compiled)} fields, ctypes {len(mirrored)}")
    if compiled_size != mirrored_size:
        problems.append(f"sizeof: C {compiled_size}, ctypes {mirrored_size}")
    return problems


class _FieldInfo(ctypes.Structure):
    _fields_ = [("name", ctypes.c_char_p), ("type", ctypes.c_char_p), ("offset", _I64),
                ("size", _I64), ("count", _I64)]


def compiled_layout(lib, prefix: str) -> tuple[list[Field], dict[str, int]]:
    """(fields of hxe_env, constants {"size", "block", "obs"}) as the library compiled them."""
    table = ctypes.POINTER(_FieldInfo)()
    fields_fn = getattr(lib, prefix + "fields")
    fields_fn.argtypes, fields_fn.restype = [ctypes.POINTER(ctypes.POINTER(_FieldInfo))], ctypes.c_long
    count = fields_fn(ctypes.byref(table))
    fields = [Field(table[i].name.decode(), table[i].type.decode(), table[i].offset, table[i].size,
                    table[i].count) for i in range(count)]
    values = (_I64 * 3)()
    getattr(lib, prefix + "constants")(values)
    return fields, dict(zip(("size", "block", "obs"), values))


def check_layout(lib, prefix: str, struct: type[ctypes.Structure], entries) -> dict[str, int]:
    """The library's constants {"size", "block", "obs"}, once its struct equals the mirror
    `struct` of `entries` field by field and its observation size is OBS_SIZE; SimulationError
    naming the first differences otherwise."""
    fields, constants = compiled_layout(lib, prefix)
    problems = layout_mismatches(fields, mirror_layout(struct, entries), constants["size"],
                                 ctypes.sizeof(struct))
    if constants["obs"] != OBS_SIZE:
        problems.append(f"HXE_OBS {constants['obs']} != observation.OBS_SIZE {OBS_SIZE}")
    if problems:
        raise SimulationError("the env library's struct does not match its ctypes mirror: "
                              + "; ".join(problems[:4]))
    return constants
