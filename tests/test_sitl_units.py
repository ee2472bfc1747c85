"""Unit tests of the SITL building blocks against hand-computed answers (geo, battery, params,
missions, gates, modes, telemetry rates, frame parsing and signing on real loopback sockets)."""

from __future__ import annotations

import hashlib
import math
import socket
import time

import numpy as np
import pytest

pytest.importorskip("pymavlink")

from hexsitl.errors import ConfigError, FileFormatError  # noqa: E402
from hexsitl.sitl.battery import Battery, BatteryConfig  # noqa: E402
from hexsitl.sitl.gates import GateTracker  # noqa: E402
from hexsitl.sitl.geo import WGS84_A, WGS84_E2, Home  # noqa: E402
from hexsitl.sitl.link import Endpoint, Link, load_signing_key  # noqa: E402
from hexsitl.sitl.mavlink import dialect  # noqa: E402
from hexsitl.sitl.mission import Mission, MissionItem, MissionRejected  # noqa: E402
from hexsitl.sitl.modes import FlightMode  # noqa: E402
from hexsitl.sitl.params import ParamStore  # noqa: E402
from hexsitl.sitl.telemetry import Streams, message_id  # noqa: E402
from hexsitl.tracks import load_track  # noqa: E402


# ---- geo ---------------------------------------------------------------------------------------
def test_geo_equator_radii_and_round_trip():
    h = Home(0.0, 10.0, 5.0)
    m, n = h.radii
    assert m == pytest.approx(WGS84_A * (1 - WGS84_E2)) and n == pytest.approx(WGS84_A)
    lat, lon, alt = h.to_global([m * math.radians(1e-3), n * math.radians(2e-3), -3.0])
    assert (lat, lon, alt) == pytest.approx((1e-3, 10.002, 8.0))
    home = Home()
    ned = np.array([[12.5, -40.25, -1.5], [-300.0, 250.0, 2.0]])
    back = home.to_ned(*home.to_global(ned).T)
    assert np.allclose(back, ned, atol=1e-9)
    assert home.to_int([0, 0, 0]) == (523340000, 48650000, 0)


def test_home_parse():
    assert Home.parse("47.4,8.5,400") == Home(47.4, 8.5, 400.0)
    assert Home.parse("1,2").alt == 0.0
    for bad in ("1", "a,b", "95,0", "0,0,1e6"):
        with pytest.raises(ConfigError):
            Home.parse(bad)


# ---- battery -----------------------------------------------------------------------------------
def test_battery_constant_current():
    cfg = BatteryConfig(cells=4, capacity_mah=1000.0, idle_current=0.5, motor_max_current=10.0, resistance=0.0)
    b = Battery(cfg)
    u = np.full(4, 0.25)  # each motor 10 A * 0.25^1.5 = 1.25 A; 5 A + 0.5 A idle
    for _ in range(3600):
        b.update(u, 0.1, armed=True)  # 6 minutes
    assert b.current == pytest.approx(5.5)
    assert b.state.consumed_mah == pytest.approx(5.5 * 360 / 3.6)
    soc = 1 - 550.0 / 1000.0
    assert b.state.voltage == pytest.approx(4 * (3.5 + 0.7 * soc))


# ---- params ------------------------------------------------------------------------------------
def test_params_set_refuse_persist(tmp_path):
    path = tmp_path / "p.toml"
    s = ParamStore(path)
    assert s["MIS_TAKEOFF_ALT"] == 2.5
    assert s.set("MIS_TAKEOFF_ALT", 4.0) is None and s["MIS_TAKEOFF_ALT"] == 4.0
    assert "outside" in s.set("MIS_TAKEOFF_ALT", 1000.0) and s["MIS_TAKEOFF_ALT"] == 4.0
    assert "finite" in s.set("MIS_TAKEOFF_ALT", math.nan)
    assert ParamStore(path)["MIS_TAKEOFF_ALT"] == 4.0  # persisted
    assert ParamStore(path, overrides={"HX_SIM_SPEED": 0.0})["HX_SIM_SPEED"] == 0.0
    path.write_text("NO_SUCH_PARAM = 1.0\n")
    with pytest.raises(FileFormatError, match="NO_SUCH_PARAM"):
        ParamStore(path)


# ---- missions ----------------------------------------------------------------------------------
def _items(points, yaws=None, frame=6, home=Home()):
    out = []
    for i, p in enumerate(points):
        lat, lon, _ = home.to_int(p)
        yaw = math.nan if yaws is None else yaws[i]
        out.append(MissionItem(seq=i, frame=frame, command=16, param4=yaw, x=lat, y=lon, z=-p[2]))
    return out


def test_mission_round_trip_of_a_track():
    home, track = Home(), load_track("circle")
    mission = Mission.from_track(track, home)
    again = Mission.from_items(mission.items, home, loop=True, world_radius=500)
    assert np.allclose(again.track.gate_positions, track.gate_positions, atol=0.01)  # 1e-7 deg ~ 1 cm
    assert np.allclose(again.track.gate_yaws, track.gate_yaws)
    assert again.gate_seq == (0, 1, 2, 3)


def test_mission_yaw_from_direction_and_end_action():
    pts = [(0.0, 0.0, -1.5), (0.0, 4.0, -1.5), (-3.0, 4.0, -2.0)]
    items = _items(pts) + [MissionItem(seq=3, frame=2, command=21)]  # then NAV_LAND
    m = Mission.from_items(items, Home(), loop=False, world_radius=500)
    assert m.track.gate_yaws == pytest.approx([math.pi / 2, math.pi, math.pi], abs=1e-6)
    assert m.end_action == "land" and not m.track.loop
    looped = Mission.from_items(_items(pts), Home(), loop=True, world_radius=500)
    # towards gate 0 (1 cm quantisation)
    assert looped.track.gate_yaws[2] == pytest.approx(math.atan2(-4.0, 3.0), abs=3e-3)


@pytest.mark.parametrize("case, code", [("one", 14), ("low", 12), ("far", 14), ("cmd", 3), ("frame", 2)])
def test_mission_rejections(case, code):
    pts = [(0.0, 0.0, -1.5), (2.0, 0.0, -1.5)]
    items = _items(pts)
    if case == "one":
        items = items[:1]
    elif case == "low":
        items = _items([(0.0, 0.0, -0.1), (2.0, 0.0, -1.5)])
    elif case == "far":
        items = _items([(0.0, 0.0, -1.5), (2000.0, 0.0, -1.5)])
    elif case == "cmd":
        items.append(MissionItem(seq=2, frame=2, command=177))  # DO_JUMP
    elif case == "frame":
        items[0] = MissionItem(seq=0, frame=10, command=16, z=1.5)
    with pytest.raises(MissionRejected) as info:
        Mission.from_items(items, Home(), loop=True, world_radius=500)
    assert info.value.code == code


# ---- gates -------------------------------------------------------------------------------------
def test_gate_passing_rule():
    track = load_track("circle")  # gate 0 at (0, -1.5, -1.5) facing north, gate 1 at (1.5, 0) facing east
    t = GateTracker(track)
    assert t.update([-0.5, -1.5, -1.5]) is None
    assert t.update([0.5, -1.5, -1.5]) == 0 and t.target == 1
    t = GateTracker(track)
    t.update([-0.5, 0.2, -1.5])  # beside the gate (|dy| = 1.7 > 1): no pass
    assert t.update([0.5, 0.2, -1.5]) is None and t.target == 0
    t = GateTracker(track, target=3)
    t.update([-1.5, 0.5, -1.5])  # gate 3 at (-1.5, 0) faces -y: crossing towards -y passes it
    assert t.update([-1.5, -0.5, -1.5]) == 3 and t.target == 0  # looping track wraps


# ---- modes and telemetry rates -----------------------------------------------------------------
def test_px4_custom_modes():
    assert FlightMode.MISSION.custom_mode == 67371008 and FlightMode.HOLD.custom_mode == 50593792
    assert FlightMode.from_custom_mode(FlightMode.LAND.custom_mode) is FlightMode.LAND
    assert FlightMode.from_main_sub(3, 0) is None  # POSCTL is not flown


def test_stream_rates_in_sim_time_with_wall_guards():
    s = Streams()
    att, hb = message_id("ATTITUDE"), message_id("HEARTBEAT")
    counts = {att: 0, hb: 0}
    for k in range(1, 1001):  # 10 s real time at 100 Hz
        for m in s.due(k * 0.01, k * 0.01):
            if m in counts:
                counts[m] += 1
    assert counts == {att: 500, hb: 10}
    fast = Streams()
    n = sum(att in fast.due(k * 0.01, k * 0.0001) for k in range(1, 10001))  # 100 s sim in 1 s wall
    assert n == pytest.approx(250, abs=2)  # capped at 5 x 50 Hz of wall time
    slow = Streams()
    n = sum(hb in slow.due(k * 0.0001, k * 0.01) for k in range(1, 1001))  # 0.1 s sim in 10 s wall
    assert n == 10  # heartbeat keeps 1 Hz of wall time
    assert s.set_interval(att, 100000, {}) and s.interval_us(att) == 100000
    assert s.set_interval(att, -1, {}) and s.interval_us(att) == -1
    assert not s.set_interval(999999, 1000, {})


# ---- links: frames and signing on real sockets -------------------------------------------------
def _frame(msg, src=255, key=None):
    m = dialect()
    mav = m.MAVLink(None, srcSystem=src, srcComponent=190)
    if key is not None:
        mav.signing.secret_key, mav.signing.sign_outgoing = key, True
        mav.signing.timestamp = int((time.time() - 1420070400) * 1e5)
    return bytes(msg.pack(mav))


def _exchange(link, datagrams):
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for d in datagrams:
        tx.sendto(d, ("127.0.0.1", link.endpoint.port))
    tx.close()
    time.sleep(0.05)
    return link.receive(1000)


def _udpin():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return Endpoint.parse(f"udpin:127.0.0.1:{port}")


def test_link_splits_frames_and_drops_garbage():
    m = dialect()
    hb = _frame(m.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    cmd = _frame(m.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    link = Link(_udpin())
    try:
        got = _exchange(link, [b"\xfd\x09garbage" + hb + b"\x00\xfe" + cmd, hb[:-3], b"\xfd" * 5000, b""])
        assert [g.get_type() for g in got] == ["HEARTBEAT", "COMMAND_LONG"]
        assert link.stats.oversized == 1 and link.stats.bad_frames >= 2
        assert link.active_peers() == [(255, 190)]
    finally:
        link.close()


def test_link_signing_accepts_only_signed_writes(tmp_path):
    m = dialect()
    key_file = tmp_path / "key"
    key_file.write_text("a" * 64)
    key = load_signing_key(key_file)
    assert key == bytes.fromhex("a" * 64)
    (tmp_path / "pass").write_text("passphrase\n")
    assert load_signing_key(tmp_path / "pass") == hashlib.sha256(b"passphrase").digest()
    link = Link(_udpin(), signing_key=key)
    try:
        arm = m.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        read = m.MAVLink_param_request_list_message(1, 1)
        got = _exchange(link, [_frame(arm), _frame(read), _frame(arm, key=hashlib.sha256(b"x").digest())])
        assert [g.get_type() for g in got] == ["PARAM_REQUEST_LIST"]
        assert link.stats.rejected_unsigned == 2
        got = _exchange(link, [_frame(arm, key=key)])
        assert [g.get_type() for g in got] == ["COMMAND_LONG"]
    finally:
        link.close()
