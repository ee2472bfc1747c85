"""The SITL vehicle's ULog flight logs and their download over MAVLink, read back with pyulog.

A `hexsitl sitl` subprocess flies a mission for a pymavlink ground station (takeoff, hold, the
circle's four gates, hold, RTL, land, disarm) with its JSON-lines log and a ULog folder; the
.ulg is then opened with pyulog: no corruption, every PX4 topic and field the vehicle logs with
PX4's types, pyulog's command-line tools, the attitude through pyulog's roll/pitch/yaw helper
against the JSON log, nav_state as flown, the parameters and their change in flight, the
STATUSTEXTs and gate passes. The log is listed while it is written and downloaded byte for byte
after the flight; bad requests are answered as PX4 answers them. A kill -9 mid-flight leaves a
file pyulog reads. The log protocol is also checked in-process on real pymavlink messages.
"""

from __future__ import annotations

import calendar
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pymavlink")
pytest.importorskip("onnxruntime")
pyulog = pytest.importorskip("pyulog")
sys.path.insert(0, str(Path(__file__).parent / "fixtures"))

from pyulog.px4 import PX4ULog  # noqa: E402
from sitl_gcs import HOLD, MISSION, POLICY, RTL, Gcs, run_sitl, stop, track_items  # noqa: E402

from hexsitl.sitl.geo import Home  # noqa: E402
from hexsitl.sitl.log_protocol import CHUNK, LogProtocol, list_logs  # noqa: E402
from hexsitl.sitl.mavlink import dialect  # noqa: E402
from hexsitl.sitl.params import PARAMS, ParamType  # noqa: E402
from hexsitl.sitl.recorder import log_name  # noqa: E402
from hexsitl.tracks import load_track  # noqa: E402

#: topic -> {field: ULog type} the vehicle must log (PX4's names and types)
EXPECTED = {
    "vehicle_attitude": {"timestamp": "uint64_t", "q": "float"},
    "vehicle_attitude_setpoint": {"timestamp": "uint64_t", "q_d": "float"},
    "vehicle_angular_velocity": {"timestamp": "uint64_t", "xyz": "float"},
    "vehicle_rates_setpoint": {"roll": "float", "pitch": "float", "yaw": "float"},
    "vehicle_local_position": {k: "float" for k in ("x", "y", "z", "vx", "vy", "vz")},
    "vehicle_local_position_setpoint": {k: "float" for k in ("x", "y", "z")},
    "actuator_motors": {"control": "float"},
    "vehicle_status": {"nav_state": "uint8_t", "arming_state": "uint8_t"},
    "vehicle_gps_position": {"lat": "int32_t", "lon": "int32_t", "alt": "int32_t", "latitude_deg": "double"},
    "vehicle_global_position": {"lat": "double", "lon": "double", "alt": "float"},
    "battery_status": {"voltage_v": "float", "remaining": "float", "discharged_mah": "float"},
    "hexsitl_pilot": {"pilot": "uint8_t", "target_gate": "int16_t", "gates_passed": "uint16_t"},
}


def _types(ulog, topic):
    """{field name without [i]: type} of a topic's format."""
    fmt = ulog.message_formats[topic]
    return {name: ftype for ftype, _length, name in fmt.fields}


def _fly(gcs, stamps):
    """Takeoff, Hold, the circle once, Hold, RTL (lands and disarms); LOG_ENTRY lists taken mid-flight."""
    assert gcs.upload(track_items(load_track("circle"), Home())) == 0
    assert gcs.command(400, 1) == 0
    assert gcs.command(22, 0, 0, 0, float("nan"), 0, 0, 2.0) == 0
    assert gcs.wait_mode(HOLD, armed=True, timeout=20) is not None
    assert gcs.param_set("RTL_RETURN_ALT", 4.0) == pytest.approx(4.0)  # a parameter change in flight
    gcs.reached.clear()
    assert gcs.set_mode(MISSION) == 0
    end = time.monotonic() + 40
    while len(gcs.reached) < 4 and time.monotonic() < end:
        gcs.recv("MISSION_ITEM_REACHED", 2.0)
    assert gcs.reached[:4] == [0, 1, 2, 3]
    stamps["during"] = gcs.log_entries()  # the log being written, listed with its size so far
    assert gcs.wait_mode(HOLD, armed=True) is not None  # mission complete: hold
    assert gcs.set_mode(RTL) == 0
    assert gcs.wait_disarmed(timeout=60) is not None


@pytest.mark.integration
def test_mission_flight_ulog_and_download(tmp_path):
    logs, jsonl = tmp_path / "log", tmp_path / "flight.jsonl"
    stamps: dict = {}
    # every control step logged (--ulog-rate 100), so each 10 Hz JSON sample has its ULog sample
    with run_sitl("--log-dir", str(logs), "--log", str(jsonl), "--ulog-rate", "100") as (proc, port, _):
        gcs = Gcs(port)
        gcs.heartbeat()
        empty = gcs.log_entries()
        assert [(e.id, e.num_logs, e.last_log_num, e.size) for e in empty] == [(0, 0, 0, 0)]  # PX4: no logs
        _fly(gcs, stamps)
        time.sleep(0.5)  # the file is closed at the disarm
        files = sorted(logs.rglob("*.ulg"))
        assert len(files) == 1
        entries = gcs.log_entries()
        assert [(e.id, e.num_logs, e.last_log_num) for e in entries] == [(0, 1, 0)]
        assert entries[0].size == files[0].stat().st_size and abs(entries[0].time_utc - time.time()) < 600
        raw = gcs.download_log(0, entries[0].size)
        assert raw == files[0].read_bytes()  # byte for byte
        gcs.mav.log_request_data_send(1, 1, 7, 0, 900)  # an id that is not listed: PX4 ignores it
        assert gcs.recv("LOG_DATA", 1.5) is None
        assert len(gcs.log_entries()) == 1
        for _ in range(5):  # UDP: asked again if the answer was lost
            gcs.mav.log_request_data_send(1, 1, 0, entries[0].size + 10, 900)  # past the end: one empty LOG_DATA
            past = gcs.recv("LOG_DATA", 2.0)
            if past is not None:
                break
        assert past is not None and (past.id, past.ofs, past.count) == (0, entries[0].size + 10, 0)
        gcs.close()
        err = stop(proc)
    assert "handler errors 0" in err
    path = files[0]
    # PX4's name: log/YYYY-MM-DD/HH_MM_SS.ulg (UTC)
    assert path.parent.parent == logs and len(path.parent.name) == 10 and len(path.stem) == 8
    started = calendar.timegm(time.strptime(f"{path.parent.name} {path.stem}", "%Y-%m-%d %H_%M_%S"))
    assert abs(started - time.time()) < 600 and log_name(started).as_posix() == f"{path.parent.name}/{path.name}"
    during = stamps["during"]
    assert len(during) == 1 and 0 < during[0].size < path.stat().st_size  # listed while written, growing

    ulog = pyulog.ULog(str(path))
    assert not ulog.file_corruption
    names = {d.name for d in ulog.data_list}
    assert set(EXPECTED) <= names
    for topic, fields in EXPECTED.items():
        types = _types(ulog, topic)
        assert types["timestamp"] == "uint64_t" and ulog.message_formats[topic].fields[0][2] == "timestamp"
        assert {k: types[k] for k in fields} == fields, topic
    motors = ulog.get_dataset("actuator_motors").data
    assert np.all(np.isfinite(motors["control[5]"])) and np.all(np.isnan(motors["control[6]"]))
    assert np.all(np.isnan(motors["control[11]"]))

    ts = ulog.get_dataset("vehicle_attitude").data["timestamp"] / 1e6
    assert np.all(np.diff(ts) > 0) and np.median(np.diff(ts)) == pytest.approx(0.01, abs=1e-6)

    # the attitude through pyulog's helper, against the vehicle's own JSON-lines log (10 Hz, 4 decimals)
    PX4ULog(ulog).add_roll_pitch_yaw()
    att = ulog.get_dataset("vehicle_attitude").data
    samples = [r for r in map(json.loads, jsonl.read_text().splitlines()) if "euler" in r and r["armed"]]
    matched = 0
    for r in samples:
        i = int(np.argmin(np.abs(ts - r["t"])))
        if abs(ts[i] - r["t"]) < 1e-3:
            got = np.array([att["roll"][i], att["pitch"][i], att["yaw"][i]])
            err = (got - np.array(r["euler"]) + math.pi) % (2 * math.pi) - math.pi  # yaw wraps at +-180 deg
            np.testing.assert_allclose(err, 0.0, atol=2e-4)
            matched += 1
    assert matched >= 0.9 * len(samples) and matched > 100

    # nav_state as flown: armed in Hold 4, Takeoff 17, Hold 4, Mission 3, Hold 4 (mission complete),
    # RTL 5 (its climb, return and landing); disarmed in Hold
    status = ulog.get_dataset("vehicle_status").data
    armed = status["arming_state"] == 2
    ns = status["nav_state"][armed]
    assert [int(ns[i]) for i in range(len(ns)) if i == 0 or ns[i] != ns[i - 1]] == [4, 17, 4, 3, 4, 5]
    assert status["arming_state"][-1] == 1

    # setpoints where the pilot has one; the pilot in charge; gates
    pilot = ulog.get_dataset("hexsitl_pilot").data
    assert {1, 2} <= set(pilot["pilot"].tolist())  # the policy flies its own track, the controller the rest
    assert pilot["gates_passed"][-1] == 4
    sp_t = ulog.get_dataset("vehicle_attitude_setpoint").data["timestamp"]
    policy_t = pilot["timestamp"][pilot["pilot"] == 1]
    assert len(sp_t) > 100 and not set(sp_t.tolist()) & set(policy_t.tolist())  # none while the policy flies
    gpos = ulog.get_dataset("vehicle_global_position").data
    assert gpos["lat"][0] == pytest.approx(Home().lat, abs=1e-6)
    bat = ulog.get_dataset("battery_status").data
    assert bat["discharged_mah"][-1] > bat["discharged_mah"][0] > 0

    # parameters (typed) and their change in flight; STATUSTEXTs and gates as logged strings
    for p in PARAMS:
        key = p.name
        assert key in ulog.initial_parameters
        assert isinstance(ulog.initial_parameters[key], int if p.type is ParamType.INT32 else float), key
    assert ulog.initial_parameters["RTL_RETURN_ALT"] == pytest.approx(3.0)
    assert [(n, v) for _, n, v in ulog.changed_parameters] == [("RTL_RETURN_ALT", pytest.approx(4.0))]
    texts = [m.message for m in ulog.logged_messages]
    assert "armed" in texts and "mission complete: hold" in texts and "landed" in texts
    assert [t for t in texts if t.startswith("gate ")] == [f"gate {k} (item {k}) passed" for k in range(4)]

    bindir = os.path.dirname(sys.executable)
    info = subprocess.run([os.path.join(bindir, "ulog_info"), str(path)], capture_output=True, text=True, timeout=120)
    assert info.returncode == 0 and "vehicle_status" in info.stdout, info.stderr
    out = tmp_path / "csv"
    out.mkdir()
    csv = subprocess.run([os.path.join(bindir, "ulog2csv"), "-o", str(out), str(path)], capture_output=True,
                         text=True, timeout=120)
    assert csv.returncode == 0, csv.stderr
    assert (out / f"{path.stem}_vehicle_local_position_0.csv").read_text().count("\n") == len(ts) + 1


@pytest.mark.integration
def test_kill_9_mid_flight_leaves_a_readable_log(tmp_path):
    logs = tmp_path / "log"
    with run_sitl("--log-dir", str(logs)) as (proc, port, _):
        gcs = Gcs(port)
        gcs.heartbeat()
        assert gcs.command(400, 1) == 0
        assert gcs.command(22, 0, 0, 0, float("nan"), 0, 0, 2.0) == 0
        assert gcs.wait_mode(HOLD, armed=True, timeout=20) is not None
        sim = gcs.sim_ms
        gcs.recv("ATTITUDE", 10.0, lambda a: a.time_boot_ms > sim + 3000)  # 3 s more of flight
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        gcs.close()
    assert proc.returncode == -signal.SIGKILL
    (path,) = logs.rglob("*.ulg")
    ulog = pyulog.ULog(str(path))
    ts = ulog.get_dataset("vehicle_local_position").data["timestamp"]
    z = ulog.get_dataset("vehicle_local_position").data["z"]
    assert len(ts) > 100 and np.all(np.diff(ts) > 0)
    assert np.median(np.diff(ts)) == 20000  # the default rate: 50 Hz of simulated time
    assert z.min() < -1.8  # it logged the climb to 2 m, up to the last block written before the kill
    status = ulog.get_dataset("vehicle_status").data
    assert set(status["arming_state"].tolist()) == {2}  # cut mid-flight: no disarm was logged


def _msg(name, *args):
    """A pymavlink message as the vehicle receives it (from system 255, component 190)."""
    m = dialect()
    msg = getattr(m, f"MAVLink_{name}_message")(*args)
    msg._header = m.MAVLink_header(msg.id, srcSystem=255, srcComponent=190)
    return msg


def test_log_protocol_in_process(tmp_path):
    """Listing in name order, 90-byte chunks with ofs/count, count limits, END, ERASE keeping the active log."""
    day = tmp_path / "2026-01-02"
    day.mkdir()
    a, b = day / "10_00_00.ulg", day / "11_30_00.ulg"
    a.write_bytes(bytes(range(256)) * 2)  # 512 bytes
    b.write_bytes(b"x" * 95)
    (tmp_path / "notes.txt").write_text("not a log")
    assert [e.path for e in list_logs(tmp_path)] == [a, b]
    lp = LogProtocol(tmp_path, active=lambda: b, burst=1000, max_rate=1e9)
    lp.on_request_data(_msg("log_request_data", 1, 1, 0, 0, 100), "link")  # before any list: ignored
    assert lp.transfer is None
    entries = lp.on_request_list(_msg("log_request_list", 1, 1, 0, 0xFFFF))
    assert [(e.id, e.num_logs, e.last_log_num, e.size) for e in entries] == [(0, 2, 1, 512), (1, 2, 1, 95)]
    assert [e.id for e in lp.on_request_list(_msg("log_request_list", 1, 1, 1, 1))] == [1]
    lp.on_request_data(_msg("log_request_data", 1, 1, 0, 10, 200), "link")
    sent = lp.poll(now=time.monotonic() + 1)
    assert [(m.ofs, m.count) for _, m in sent] == [(10, 90), (100, 90), (190, 20)]
    assert bytes(sent[2][1].data[:20]) == a.read_bytes()[190:210] and not any(sent[2][1].data[20:])
    assert all(link == "link" for link, _ in sent) and lp.transfer is None
    lp.on_request_data(_msg("log_request_data", 1, 1, 1, 0, 0xFFFFFFFF), "link")
    sent = lp.poll(now=time.monotonic() + 2)
    assert b"".join(bytes(m.data[:m.count]) for _, m in sent) == b.read_bytes() and sent[-1][1].count == 95 - CHUNK
    lp.on_request_data(_msg("log_request_data", 1, 1, 0, 600, 90), "link")
    assert [(m.ofs, m.count) for _, m in lp.poll()] == [(600, 0)]  # past the end: one empty LOG_DATA
    lp.on_request_end(_msg("log_request_end", 1, 1))
    lp.on_request_data(_msg("log_request_data", 1, 1, 0, 0, 90), "link")
    assert lp.transfer is None  # the list is forgotten after LOG_REQUEST_END
    lp.on_erase(_msg("log_erase", 1, 1))
    assert not a.exists() and b.exists()  # the log being written stays


def test_log_folder_problems(tmp_path):
    """A --log-dir that is a file is refused before the vehicle starts (one line, exit 2); a log that cannot
    be opened at arming (its day folder's name taken by a file) leaves the vehicle flying, unlogged, saying so."""
    from hexsitl.sitl.builder import build_server

    afile = tmp_path / "afile"
    afile.write_text("not a folder")
    r = subprocess.run([sys.executable, "-m", "hexsitl", "sitl", "--policy", str(POLICY), "--gcs", "none",
                        "--api", "udpout:127.0.0.1:9", "--log-dir", str(afile / "log"), "--duration", "0.1"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "is not a folder" in r.stderr and r.stderr.count("\n") == 1, r.stderr

    logs = tmp_path / "log"
    server = build_server(POLICY, gcs="udpout:127.0.0.1:9", api=None, speed=0.0, log_dir=logs)
    try:
        v, rec = server.vehicle, server.recorder
        logs.mkdir()
        (logs / log_name(rec.utc_boot + v.time + v.dt).parent).write_text("a file where the day folder goes")
        assert v.arm() == 0 and v.takeoff(2.0) == 0
        server.run(4.0)
        assert v.armed and v.kin[0][2] < -1.5  # it flies
        assert rec.path is None and rec.failed is not None and "File exists" in rec.failed
        assert list(logs.rglob("*.ulg")) == []
    finally:
        server.close()


def test_recorder_shares_the_hook(tmp_path):
    """`observers` beside the recorder (a live view, say) see every step; the recorder still logs the flight."""
    from hexsitl.sitl.builder import build_server
    from hexsitl.sitl.observer import fan_out

    assert fan_out(None, None) is None and fan_out(None, len) is len
    seen: list = []
    server = build_server(POLICY, gcs="udpout:127.0.0.1:9", api=None, speed=0.0, log_dir=tmp_path,
                          observers=[seen.append])
    try:
        v = server.vehicle
        assert v.arm() == 0
        server.run(1.0)
        assert v.disarm() == 0
        server.run(0.05)
    finally:
        server.close()
    assert len(seen) == 105 and [r.armed for r in seen[:2]] == [True, True] and not seen[-1].armed
    (path,) = tmp_path.rglob("*.ulg")
    status = pyulog.ULog(str(path)).get_dataset("vehicle_status").data
    assert list(status["arming_state"][[0, -1]]) == [2, 1] and len(status["timestamp"]) == 51  # 1 s at 50 Hz + disarm
