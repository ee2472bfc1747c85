"""Integration tests of `hexsitl sitl` as a subprocess, driven by a real pymavlink ground station.

The vehicle flies the fixture policy (tests/fixtures/make_sitl_policy.py) in lockstep/fast mode
(`--speed max`), so every flow takes seconds of wall time.
"""

from __future__ import annotations

import math
import random
import re
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("pymavlink")
pytest.importorskip("onnxruntime")
sys.path.insert(0, str(Path(__file__).parent / "fixtures"))

from sitl_gcs import HOLD, LAND, MISSION, POLICY, Gcs, run_sitl, stop, track_items  # noqa: E402

from hexsitl.sitl.geo import Home  # noqa: E402
from hexsitl.tracks import load_track  # noqa: E402

pytestmark = pytest.mark.integration
CAPS = 4 | 8 | 8192  # MISSION_INT | COMMAND_INT | MAVLINK2


def takeoff(gcs, alt=2.0):
    assert gcs.command(400, 1) == 0  # arm
    assert gcs.command(22, 0, 0, 0, math.nan, 0, 0, alt) == 0  # NAV_TAKEOFF to 2 m (home at 0 m AMSL)
    assert gcs.wait_mode(HOLD, armed=True, timeout=20) is not None
    time.sleep(0.3)
    gcs.m.recv_match(type="GLOBAL_POSITION_INT", blocking=False)
    pos = gcs.recv("GLOBAL_POSITION_INT", 5.0)
    return pos.relative_alt / 1000.0


def test_pymavlink_flow(tmp_path):
    """Identity, AUTOPILOT_VERSION, params, mission upload/download, arm, takeoff, 4 gates, Hold, Land, disarm."""
    log = tmp_path / "flight.jsonl"
    with run_sitl("--log", str(log)) as (proc, port, _):
        gcs = Gcs(port)
        hb = gcs.heartbeat()
        assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
        assert (hb.type, hb.autopilot) == (13, 12)  # HEXAROTOR, PX4
        assert (hb.custom_mode >> 16) & 0xFF == 4 and (hb.custom_mode >> 24) == HOLD
        assert hb.get_msgbuf()[0] == 0xFD  # MAVLink 2 frame

        gcs.m.mav.command_long_send(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0)  # REQUEST_MESSAGE AUTOPILOT_VERSION
        av = gcs.recv("AUTOPILOT_VERSION", 5)
        assert av is not None and av.capabilities & CAPS == CAPS
        assert gcs.command(31000) == 3  # an unknown command: MAV_RESULT_UNSUPPORTED
        assert gcs.command(511, 30, 100000) == 0  # SET_MESSAGE_INTERVAL ATTITUDE 10 Hz

        params = gcs.params()
        assert params["MIS_TAKEOFF_ALT"] == pytest.approx(2.5) and "HX_SIM_SPEED" in params and len(params) >= 10
        assert struct.pack("<f", params["HX_MIS_LOOP"]) == struct.pack("<i", 0)  # INT32, bytewise
        assert gcs.param_set("RTL_RETURN_ALT", 4.0) == pytest.approx(4.0)
        assert gcs.param_set("RTL_RETURN_ALT", -50.0) == pytest.approx(4.0)  # refused, value unchanged

        track, home = load_track("circle"), Home()
        assert gcs.upload(track_items(track, home)) == 0  # MAV_MISSION_ACCEPTED
        items = gcs.download()
        assert [it.command for it in items] == [16] * 4
        assert [round(it.param4) for it in items] == [0, 90, 180, 270]

        alt = takeoff(gcs, 2.0)
        assert alt == pytest.approx(2.0, abs=0.2)

        gcs.reached.clear()
        assert gcs.set_mode(MISSION) == 0
        end = time.monotonic() + 30
        while len(gcs.reached) < 4 and time.monotonic() < end:
            gcs.recv("MISSION_ITEM_REACHED", 2.0)
        assert gcs.reached[:4] == [0, 1, 2, 3]
        cur = gcs.recv("MISSION_CURRENT", 3.0, lambda c: c.mission_state == 5)  # MISSION_STATE_COMPLETE
        assert cur is not None and cur.total == 4 and cur.seq == 3  # flown once: the last item reached
        assert gcs.wait_mode(HOLD, armed=True) is not None  # HX_MIS_END = 0: hold, as PX4

        assert gcs.set_mode(HOLD) == 0
        assert gcs.wait_mode(HOLD, armed=True) is not None
        assert gcs.set_mode(LAND) == 0
        assert gcs.wait_disarmed(timeout=30) is not None  # lands, then disarms after COM_DISARM_LAND
        assert gcs.command(400, 0) == 0  # disarm again: accepted (already disarmed)
        ext = gcs.recv("EXTENDED_SYS_STATE", 5.0)
        assert ext.landed_state == 1  # ON_GROUND
        gp = gcs.recv("GLOBAL_POSITION_INT", 3.0)
        assert abs(gp.relative_alt) < 50  # mm: resting on the ground
        gcs.close()
        err = stop(proc)
    assert "handler errors 0" in err
    assert "RTL_RETURN_ALT = 4.0" in (tmp_path / "flight.params.toml").read_text().replace("4.0\n", "4.0")
    assert '"event"' in log.read_text()


def _absurd_frames(rng: random.Random, n: int) -> list:
    """Frames with valid CRC (pymavlink packs them) of random message types with absurd field values."""
    from pymavlink.dialects.v20 import common as m

    class Sink:
        def write(self, buf):
            pass

    mav = m.MAVLink(Sink(), srcSystem=7, srcComponent=3)
    classes = list(m.mavlink_map.values())
    frames = []
    for _ in range(n):
        cls = rng.choice(classes)
        mav.srcSystem = rng.randint(0, 255)
        args = []
        lengths = [cls.array_lengths[cls.ordered_fieldnames.index(f)] for f in cls.fieldnames]
        for name, ftype, length in zip(cls.fieldnames, cls.fieldtypes, lengths):
            if name in ("target_system",):
                args.append(rng.choice([0, 1, 1, 2, 255]))
                continue
            if name == "target_component":
                args.append(rng.choice([0, 1, 1, 190]))
                continue
            if ftype == "char":
                args.append(bytes(rng.getrandbits(8) for _ in range(length or 1)))
                continue
            def value(ftype=ftype):
                if ftype in ("float", "double"):
                    return rng.choice([math.nan, math.inf, -math.inf, 1e38, -1e38, 0.0, rng.uniform(-1e6, 1e6)])
                bits = int(re.sub(r"\D", "", ftype) or 8) if ftype != "char" else 8
                lo, hi = (0, 2**bits - 1) if ftype.startswith("u") else (-2 ** (bits - 1), 2 ** (bits - 1) - 1)
                return rng.choice([lo, hi, 0, 1, rng.randint(lo, hi)])
            args.append([value() for _ in range(length)] if length else value())
        try:
            msg = cls(*args)
            frames.append(bytes(msg.pack(mav)))
        except Exception:  # some field combinations cannot be packed (struct range); skip them
            continue
    return frames


def test_fuzz_flood_then_flies():
    """>= 10,000 random datagrams, valid-CRC frames with absurd values, truncated/oversized ones, wrong
    targets: the vehicle keeps its telemetry streams (in simulated time), then arms and flies."""
    rng = random.Random(6)
    with run_sitl(speed="1") as (proc, port, _):
        gcs = Gcs(port)
        gcs.heartbeat()
        gcs.m.recv_match(type="HEARTBEAT", blocking=True, timeout=2)
        vehicle_addr = next(iter(gcs.m.clients))
        flood = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        frames = _absurd_frames(rng, 3000)
        datagrams = []
        for _ in range(10000):
            kind = rng.random()
            if kind < 0.5:
                datagrams.append(bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 300))))
            elif kind < 0.7:
                f = rng.choice(frames)
                datagrams.append(f[: rng.randint(0, len(f))])  # truncated
            elif kind < 0.8:
                f = bytearray(rng.choice(frames))
                f[rng.randrange(len(f))] ^= 1 << rng.randrange(8)  # bit flip
                datagrams.append(bytes(f))
            elif kind < 0.82:
                datagrams.append(bytes(rng.getrandbits(8) for _ in range(rng.randint(5000, 60000))))  # oversized
            else:
                datagrams.append(b"".join(rng.choice(frames) for _ in range(rng.randint(1, 4))))  # valid CRC
        datagrams += frames
        # wrong target ids: an arm addressed to system 2 and to component 99 must be ignored
        from pymavlink.dialects.v20 import common as m
        packer = m.MAVLink(None, srcSystem=255, srcComponent=190)
        for ts, tc in ((2, 1), (1, 99)):
            datagrams.append(bytes(m.MAVLink_command_long_message(ts, tc, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(packer)))
        rng.shuffle(datagrams)
        heartbeats, attitude_ms = 0, []  # ATTITUDE carries the vehicle's own (simulated) clock
        for i in range(0, len(datagrams), 100):
            for d in datagrams[i:i + 100]:
                try:
                    flood.sendto(d, vehicle_addr)
                except OSError:
                    pass
            time.sleep(0.02)
            while (msg := gcs.m.recv_match(blocking=False)) is not None:
                kind = msg.get_type()
                if kind == "HEARTBEAT" and msg.get_srcSystem() == 1:
                    heartbeats += 1
                elif kind == "ATTITUDE" and msg.get_srcSystem() == 1:
                    attitude_ms.append(msg.time_boot_ms)
        assert len(datagrams) >= 10000
        # Telemetry kept flowing through the flood, judged in simulated time (how fast the vehicle
        # ran depends on the machine's load, and is not what this test is about): the vehicle's
        # clock advanced, and ATTITUDE (nominal 50 Hz) and HEARTBEAT (1 Hz) kept up with it. The
        # bounds leave room for lost datagrams and for a catch-up after a stall, during which the
        # 5 x wall-rate cap thins the streams per simulated second; a stream that fell more than one
        # period behind skips the missed messages instead of bursting them (telemetry.py), so both
        # streams get the same 1/4 of their nominal count as a bound.
        assert len(attitude_ms) >= 2 and attitude_ms == sorted(attitude_ms)
        span = (attitude_ms[-1] - attitude_ms[0]) / 1000.0
        assert span > 0 and len(attitude_ms) >= 0.25 * 50 * span
        assert heartbeats >= max(1, int(0.25 * span))
        hb = gcs.recv("HEARTBEAT", 3, lambda h: h.get_srcSystem() == 1)
        assert hb is not None and not hb.base_mode & 128  # nothing armed it

        assert gcs.param_set("HX_SIM_SPEED", 0.0) == 0.0  # fast mode for the flight
        assert gcs.upload(track_items(load_track("circle"), Home())) == 0
        assert takeoff(gcs, 2.0) == pytest.approx(2.0, abs=0.2)
        assert gcs.set_mode(MISSION) == 0
        assert gcs.recv("MISSION_ITEM_REACHED", 15.0) is not None
        gcs.close()
        err = stop(proc)
    assert "handler errors 0" in err, err[-2000:]
    assert "bad" in err and "oversized" in err


def test_signing_rejects_unsigned_accepts_signed(tmp_path):
    key_file = tmp_path / "key.txt"
    key_file.write_text("correct horse battery staple\n")
    import hashlib

    key = hashlib.sha256(b"correct horse battery staple").digest()  # MAVProxy's passphrase rule
    with run_sitl("--signing-key", str(key_file)) as (proc, port, _):
        plain = Gcs(port)
        hb = plain.heartbeat()  # telemetry stays readable
        assert hb.get_msgbuf()[2] & 1  # ... and is signed
        plain.m.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        assert plain.recv("COMMAND_ACK", 1.5) is None  # unsigned arm: ignored
        plain.m.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 7.0, 9)
        plain.m.mav.param_request_read_send(1, 1, b"MIS_TAKEOFF_ALT", -1)  # reads stay allowed
        reply = plain.recv("PARAM_VALUE", 3, lambda p: p.param_id == "MIS_TAKEOFF_ALT")
        assert reply.param_value == pytest.approx(2.5)
        hb = plain.recv("HEARTBEAT", 3, lambda h: h.get_srcSystem() == 1)
        assert not hb.base_mode & 128
        plain.close()

        signed = Gcs(port, key=key)
        signed.heartbeat()
        assert signed.command(400, 1) == 0  # signed arm: accepted
        assert signed.recv("HEARTBEAT", 3, lambda h: h.get_srcSystem() == 1 and h.base_mode & 128) is not None
        wrong = hashlib.sha256(b"wrong").digest()
        signed.close()
        bad = Gcs(port, key=wrong, trust_all=True)
        bad.heartbeat()
        assert bad.command(400, 0, retries=1) is None  # wrongly signed disarm: ignored
        bad.close()
        err = stop(proc)
    assert "unsigned rejected" in err and "0 unsigned rejected" not in err.split(";")[2]


def test_cli_errors_are_one_line(tmp_path):
    """A MODEL that disagrees with the policy's metadata, or a broken policy file: exit 2, one line."""
    cmd = [sys.executable, "-m", "hexsitl", "sitl", "--policy", str(POLICY), "--model", "quadcopter", "--gcs", "none",
           "--api", "none"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.startswith("error:") and r.stderr.count("\n") == 1
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not onnx")
    r = subprocess.run(cmd[:5] + [str(bad)] + cmd[8:], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "bad.onnx" in r.stderr and r.stderr.count("\n") == 1


def test_px4_identity_modes_decoded_as_px4_ground_stations_do():
    """MAV_AUTOPILOT_PX4, AUTOPILOT_VERSION as PX4 packs it with the vehicle's real capabilities, and every
    mode decoded by pymavlink's PX4 rules (mode_string_v10) and set through its PX4 mode map (px4_map)."""
    from pymavlink import mavutil

    from hexsitl import __version__

    with run_sitl() as (proc, port, _):
        gcs = Gcs(port)
        hb = gcs.heartbeat()
        assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4 and hb.base_mode & 1  # CUSTOM_MODE_ENABLED
        assert mavutil.mode_string_v10(hb) == "LOITER"  # PX4's name of Hold
        gcs.m.mav.command_long_send(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0)  # REQUEST_MESSAGE AUTOPILOT_VERSION
        av = gcs.recv("AUTOPILOT_VERSION", 5)
        m = mavutil.mavlink
        assert av.capabilities == (m.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | m.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                                   | m.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | m.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                                   | m.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)  # no FTP, fence, PARAM_FLOAT
        sw = av.flight_sw_version
        assert (sw >> 24, (sw >> 16) & 0xFF, (sw >> 8) & 0xFF, sw & 0xFF) == (1, 15, 0, 255)  # PX4 v1.15.0 official
        mw = av.middleware_sw_version
        assert ".".join(str((mw >> s) & 0xFF) for s in (24, 16, 8)) == ".".join(__version__.split(".")[:3])

        assert gcs.upload(track_items(load_track("circle"), Home())) == 0
        assert gcs.command(400, 1) == 0

        def enter(name, settle=None):
            base, main, sub = mavutil.px4_map[name]  # what MAVProxy / pymavlink tools send for PX4
            assert gcs.command(176, base, main, sub) == 0
            hb = gcs.recv("HEARTBEAT", 20, lambda h: mavutil.mode_string_v10(h) == (settle or name))
            assert hb is not None, name
            return hb

        enter("TAKEOFF", settle="TAKEOFF")
        assert mavutil.mode_string_v10(gcs.wait_mode(HOLD, armed=True, timeout=30)) == "LOITER"  # takeoff done
        enter("MISSION")
        assert gcs.recv("MISSION_ITEM_REACHED", 20) is not None
        enter("LOITER")
        enter("RTL")
        enter("LAND")
        assert gcs.wait_disarmed(timeout=60) is not None
        gcs.close()
        err = stop(proc)
    assert "handler errors 0" in err
