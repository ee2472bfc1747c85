"""Typed SITL parameters: PX4 names and types, bytewise INT32 encoding, persistence with types,
type-mismatch refusal, and the protocol handlers answering real pymavlink messages."""

from __future__ import annotations

import math
import struct

import pytest

pytest.importorskip("pymavlink")

from hexsitl.errors import FileFormatError  # noqa: E402
from hexsitl.sitl.mavlink import dialect  # noqa: E402
from hexsitl.sitl.params import (  # noqa: E402
    PARAMS,
    ParamProtocol,
    ParamStore,
    ParamType,
    decode_wire,
    encode_wire,
    param_table,
)

#: PX4's own types of the PX4 parameters the vehicle has (PX4 parameter reference)
PX4_TYPES = {"MIS_TAKEOFF_ALT": ParamType.REAL32, "MPC_XY_CRUISE": ParamType.REAL32,
             "MPC_Z_VEL_MAX_UP": ParamType.REAL32, "MPC_LAND_SPEED": ParamType.REAL32,
             "RTL_RETURN_ALT": ParamType.REAL32, "COM_DISARM_LAND": ParamType.REAL32}


def _msg(kind, **fields):
    """A real pymavlink message, packed and parsed back, as the vehicle's link would hand it over."""
    m = dialect()
    mav = m.MAVLink(None, srcSystem=255, srcComponent=190)
    msg = getattr(m, f"MAVLink_{kind}_message")(**fields)
    return mav.parse_char(msg.pack(mav))


def _set(proto, name, value, ptype):
    wire = encode_wire(param_table()[name], value) if ptype == 6 else float(value)
    return proto.set(_msg("param_set", target_system=1, target_component=1, param_id=name.encode(),
                          param_value=wire, param_type=ptype))


def test_table_names_and_types():
    names = [p.name for p in PARAMS]
    assert len(names) == len(set(names)) and all(len(n) <= 16 for n in names)
    for p in PARAMS:
        assert p.name in PX4_TYPES or p.name.startswith("HX_"), p.name
        if p.name in PX4_TYPES:
            assert p.type is PX4_TYPES[p.name]
        assert p.minimum <= p.default <= p.maximum
    ints = {p.name for p in PARAMS if p.type is ParamType.INT32}
    assert ints == {"HX_MIS_LOOP", "HX_MIS_END", "HX_PILOT"}
    s = ParamStore()
    assert s["HX_MIS_LOOP"] == 0 and isinstance(s["HX_MIS_LOOP"], int)  # missions fly once by default
    assert isinstance(s["MIS_TAKEOFF_ALT"], float)


@pytest.mark.parametrize("value", [0, 1, 2, -1, 7, 2**31 - 1, -(2**31)])
def test_bytewise_round_trip(value):
    d = param_table()["HX_PILOT"]
    wire = encode_wire(d, value)
    assert struct.pack("<f", wire) == struct.pack("<i", value)  # the int's bytes in the float
    assert decode_wire(6, wire) == value
    assert decode_wire(9, 2.5) == 2.5


def test_autopilot_version_says_bytewise_not_c_cast():
    from hexsitl.sitl.telemetry import CAPABILITIES

    m = dialect()
    assert CAPABILITIES & m.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    assert not CAPABILITIES & m.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    assert CAPABILITIES & m.MAV_PROTOCOL_CAPABILITY_MISSION_INT


def test_int_param_value_message_is_bytewise_int32():
    s = ParamStore()
    s.set("HX_MIS_END", 2)
    proto = ParamProtocol(s)
    raw = proto.value_message("HX_MIS_END")
    mav = dialect().MAVLink(None, srcSystem=1, srcComponent=1)
    back = mav.parse_char(raw.pack(mav))  # through the wire format
    assert back.param_type == 6 and struct.unpack("<i", struct.pack("<f", back.param_value))[0] == 2
    assert back.param_count == len(PARAMS) and back.param_index == s.names.index("HX_MIS_END")
    f = proto.value_message("MIS_TAKEOFF_ALT")
    assert f.param_type == 9 and f.param_value == pytest.approx(2.5)


def test_set_int_and_float_and_mismatch():
    s = ParamStore()
    proto = ParamProtocol(s)
    replies, note = _set(proto, "HX_PILOT", 2, 6)
    assert note is None and s["HX_PILOT"] == 2
    assert replies[0].param_type == 6 and decode_wire(6, replies[0].param_value) == 2
    replies, note = _set(proto, "MPC_XY_CRUISE", 3.5, 9)
    assert note is None and s["MPC_XY_CRUISE"] == 3.5 and replies[0].param_type == 9
    # a REAL32 set of an INT32 parameter is refused: unchanged, echoed in its own type
    replies, note = _set(proto, "HX_PILOT", 1.0, 9)
    assert s["HX_PILOT"] == 2 and "INT32" in note
    assert replies[0].param_type == 6 and decode_wire(6, replies[0].param_value) == 2
    # and an INT32 set of a REAL32 parameter too
    replies, note = _set(proto, "MPC_XY_CRUISE", 0, 6)
    assert s["MPC_XY_CRUISE"] == 3.5 and "REAL32" in note and replies[0].param_value == pytest.approx(3.5)
    # out of range ints are refused
    replies, note = _set(proto, "HX_MIS_END", 3, 6)
    assert s["HX_MIS_END"] == 0 and "outside" in note
    assert _set(proto, "NO_SUCH", 1.0, 9) == ([], "PARAM_SET 'NO_SUCH': unknown parameter")


def test_persisted_with_types(tmp_path):
    path = tmp_path / "p.toml"
    s = ParamStore(path)
    assert s.set("HX_MIS_LOOP", 1) is None and s.set("COM_DISARM_LAND", 5) is None
    text = path.read_text()
    assert "HX_MIS_LOOP = 1\n" in text and "COM_DISARM_LAND = 5.0\n" in text
    again = ParamStore(path)
    assert again["HX_MIS_LOOP"] == 1 and isinstance(again["HX_MIS_LOOP"], int)
    assert again["COM_DISARM_LAND"] == 5.0 and isinstance(again["COM_DISARM_LAND"], float)
    path.write_text("HX_PILOT = 1.5\n")
    with pytest.raises(FileFormatError, match="HX_PILOT.*integer"):
        ParamStore(path)
    path.write_text("HX_PILOT = 1.0\n")  # an int parameter is written as an integer
    with pytest.raises(FileFormatError, match="HX_PILOT"):
        ParamStore(path)
    path.write_text("TKO_ALT = 3.0\nMIS_LOOP = 1\n")  # names of earlier versions still load
    old = ParamStore(path)
    assert old["MIS_TAKEOFF_ALT"] == 3.0 and old["HX_MIS_LOOP"] == 1
    assert math.isfinite(old["HX_WORLD_RAD"])
