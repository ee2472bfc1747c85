"""ULog flight logs: the writer, PX4's topics and a simulated flight, read back with pyulog (Flight Review's reader)."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

pyulog = pytest.importorskip("pyulog")
from pyulog.px4 import PX4ULog  # noqa: E402

from hexsitl.errors import ConfigError  # noqa: E402
from hexsitl.models.airframe import Airframe  # noqa: E402
from hexsitl.models.control import PositionController  # noqa: E402
from hexsitl.models.dynamics import PhysicsConfig  # noqa: E402
from hexsitl.observation import kinematics  # noqa: E402
from hexsitl.simulator import Simulator  # noqa: E402
from hexsitl.sitl.geo import Home  # noqa: E402
from hexsitl.ulog import ULogWriter  # noqa: E402
from hexsitl.ulog_flight import FlightLogger, Sample, trajectory_to_ulog  # noqa: E402
from hexsitl.ulog_topics import MAX_MOTORS, TOPICS, NavState, Pilot  # noqa: E402

NUMPY_OF = {"int8_t": np.int8, "uint8_t": np.uint8, "int16_t": np.int16, "uint16_t": np.uint16,
            "int32_t": np.int32, "uint32_t": np.uint32, "int64_t": np.int64, "uint64_t": np.uint64,
            "float": np.float32, "double": np.float64, "bool": np.int8, "char": np.int8}  # pyulog's dtypes


def fly(physics: str, seconds: float = 3.0):
    """A real closed-loop flight: hover, then a setpoint 1.5 m away with a yaw turn of 1.2 rad.

    Returns times (T,), states (T, nx), commands (T, n), the setpoints (T, 3)."""
    config = PhysicsConfig(physics)
    body = Airframe.standard()
    ctrl = PositionController(body, config)
    sim = Simulator(body, config)
    x = ctrl.hover_state((0.0, 0.0, -1.5))[None]
    sp = np.array([1.0, -1.0, -2.0])
    times, states, cmds = [], [], []
    for k in range(int(round(seconds / config.dt))):
        u = ctrl.command(x[0], sp, yaw_setpoint=1.2)
        times.append(k * config.dt)
        states.append(x[0].copy())
        cmds.append(u)
        x = sim.step(x, u[None])
    return np.array(times), np.array(states), np.array(cmds), np.tile(sp, (len(times), 1))


@pytest.fixture(scope="module")
def realistic_flight():
    return fly("realistic")


@pytest.fixture(scope="module")
def realistic_log(tmp_path_factory, realistic_flight):
    t, x, u, sp = realistic_flight
    path = tmp_path_factory.mktemp("ulog") / "flight.ulg"
    gates = (t > 1.0).astype(int)
    trajectory_to_ulog(path, t, x, u, "realistic", position_setpoints=sp, target_gates=gates, gates_passed=gates,
                       events=[(1.0, "gate 0 passed")], parameters={"HX_PILOT": 1, "MIS_TAKEOFF_ALT": 1.5},
                       home=Home(47.0, 8.0, 400.0))
    return path


# ---- the writer ----------------------------------------------------------------------------------

def test_writer_messages_read_back_exactly(tmp_path):
    path = tmp_path / "a.ulg"
    with ULogWriter(path, start_us=123) as w:
        w.info("sys_name", "hexsitl")
        w.info("ver_sw_release", 7, "uint32_t")
        w.parameter("N", 3)
        w.parameter("F", 0.25)
        w.add_format("m", "uint64_t timestamp; float[3] v; int16_t k; bool b; char[6] s; double d")
        w.subscribe("m")
        for i in range(5):
            w.write("m", {"timestamp": 1000 * (i + 1), "v": (i, -i, 0.5), "k": -i, "b": i % 2, "s": "ab",
                          "d": i * 1e-300})
        w.change_parameter(5000, "F", 0.75)
        w.log(5000, "hello", level=4)
    u = pyulog.ULog(str(path))
    assert not u.file_corruption
    assert u.start_timestamp == 123
    assert u.msg_info_dict["sys_name"] == "hexsitl" and u.msg_info_dict["ver_sw_release"] == 7
    assert u.initial_parameters == {"N": 3, "F": 0.25}
    assert isinstance(u.initial_parameters["N"], int) and isinstance(u.initial_parameters["F"], float)
    assert u.changed_parameters == [(5000, "F", 0.75)]
    assert [(m.log_level_str(), m.timestamp, m.message) for m in u.logged_messages] == [("WARNING", 5000, "hello")]
    d = u.get_dataset("m").data
    np.testing.assert_array_equal(d["timestamp"], [1000, 2000, 3000, 4000, 5000])
    np.testing.assert_array_equal(d["v[1]"], [0, -1, -2, -3, -4])
    np.testing.assert_array_equal(d["k"], [0, -1, -2, -3, -4])
    np.testing.assert_array_equal(d["b"], [0, 1, 0, 1, 0])
    assert d["d"][3] == 3e-300 and d["d"].dtype == np.float64
    assert bytes(d[f"s[{i}]"][0] for i in range(2)) == b"ab"


def test_writer_header_and_definition_rules(tmp_path):
    path = tmp_path / "b.ulg"
    w = ULogWriter(path, start_us=5)
    with pytest.raises(ConfigError, match="uint64_t timestamp"):
        w.add_format("bad", "float x; uint64_t timestamp")
    w.add_format("m", "uint64_t timestamp; float x")
    assert w.subscribe("m") == 0
    with pytest.raises(ConfigError, match="no value for field 'x'"):
        w.write("m", {"timestamp": 1})
    with pytest.raises(ConfigError, match="after the first subscription"):
        w.add_format("late", "uint64_t timestamp")
    with pytest.raises(ConfigError, match="after the first subscription"):
        w.parameter("P", 1)
    with pytest.raises(ConfigError, match="outside"):
        w.write("m", {"timestamp": -1, "x": 0.0})
    w.close()
    raw = path.read_bytes()
    assert raw[:7] == b"ULog\x01\x12\x35" and raw[7] == 1 and int.from_bytes(raw[8:16], "little") == 5
    size, kind = int.from_bytes(raw[16:18], "little"), raw[18]
    assert (size, chr(kind)) == (40, "B") and raw[19:59] == bytes(40)
    # message walk: every F/I/P precedes the first A
    kinds, at = [], 16
    while at < len(raw):
        n = int.from_bytes(raw[at:at + 2], "little")
        kinds.append(chr(raw[at + 2]))
        at += 3 + n
    assert at == len(raw)
    first_a = kinds.index("A")
    assert all(k not in "FIP" for k in kinds[first_a:]) and "F" in kinds[:first_a]


# ---- PX4 topics of a simulated flight ----------------------------------------------------------------

def test_every_topic_and_field_with_its_type(realistic_log):
    u = pyulog.ULog(str(realistic_log))
    assert not u.file_corruption
    written = {d.name for d in u.data_list}
    # the setpoints with no data in a policy flight (attitude, rates) are the only topics left out
    assert written == set(TOPICS) - {"vehicle_attitude_setpoint", "vehicle_rates_setpoint"}
    for name in written:
        fmt = u.message_formats[name]
        assert fmt.fields[0] == ("uint64_t", 0, "timestamp")
        declared = [(f.type, f.length, f.name) for f in TOPICS[name].fields]
        assert fmt.fields == declared
        data = u.get_dataset(name).data
        for f in TOPICS[name].fields:
            keys = [f.name] if not f.length else [f"{f.name}[{i}]" for i in range(f.length)]
            for key in keys:
                assert data[key].dtype == NUMPY_OF[f.type], (name, key)
    m = u.get_dataset("actuator_motors").data
    assert np.all(np.isfinite(m["control[5]"])) and np.all(np.isnan(m["control[6]"]))
    assert np.all(np.isnan(m[f"control[{MAX_MOTORS - 1}]"]))
    status = u.get_dataset("vehicle_status").data
    assert set(status["nav_state"]) == {NavState.AUTO_MISSION} and set(status["arming_state"]) == {2}
    pilot = u.get_dataset("hexsitl_pilot").data
    assert set(pilot["pilot"]) == {Pilot.POLICY} and pilot["target_gate"].max() == 1
    assert u.initial_parameters == {"HX_PILOT": 1, "MIS_TAKEOFF_ALT": 1.5}
    assert [m.message for m in u.logged_messages] == ["gate 0 passed"]


def test_setpoint_topics_when_the_pilot_has_them(tmp_path):
    path = tmp_path / "sp.ulg"
    q = np.array([math.cos(0.3), 0.0, 0.0, math.sin(0.3)])
    with FlightLogger(path, 4, rate_hz=0) as log:
        for k in range(3):
            log.sample(Sample(0.02 * k, np.zeros(3), np.zeros(3), q, np.zeros(3), np.full(4, 0.5),
                              attitude_setpoint=q, rates_setpoint=np.array([0.1, 0.2, 0.3]),
                              nav_state=NavState.AUTO_LOITER, pilot=Pilot.MODEL_BASED))
        log.param_changed(0.04, "HX_PILOT", 2)
    u = pyulog.ULog(str(path))
    PX4ULog(u).add_roll_pitch_yaw()
    sp = u.get_dataset("vehicle_attitude_setpoint").data
    np.testing.assert_allclose(sp["yaw_d"], 0.6, atol=1e-6)
    np.testing.assert_allclose(u.get_dataset("vehicle_rates_setpoint").data["pitch"], 0.2, rtol=1e-6)
    assert set(u.get_dataset("vehicle_status").data["nav_state"]) == {4}
    assert u.changed_parameters == [(40000, "HX_PILOT", 2)]


@pytest.mark.parametrize("physics", ["paper", "realistic"])
def test_attitude_read_back_matches_the_simulation(tmp_path, physics, realistic_flight):
    t, x, u, _ = realistic_flight if physics == "realistic" else fly("paper")
    path = trajectory_to_ulog(tmp_path / f"{physics}.ulg", t, x, u, physics)
    log = pyulog.ULog(str(path))
    PX4ULog(log).add_roll_pitch_yaw()
    att = log.get_dataset("vehicle_attitude").data
    _, vel, euler, rates = kinematics(x, physics)
    assert np.ptp(euler[:, 2]) > 1.0 and np.abs(euler[:, :2]).max() > 0.05  # it really turned and tilted
    np.testing.assert_array_equal(att["timestamp"], np.round(t * 1e6).astype(np.uint64))
    for i, key in enumerate(("roll", "pitch", "yaw")):
        np.testing.assert_allclose(att[key], euler[:, i], atol=2e-6)
    ang = log.get_dataset("vehicle_angular_velocity").data
    np.testing.assert_allclose(np.stack([ang[f"xyz[{i}]"] for i in range(3)], 1), rates, rtol=1e-6, atol=1e-6)
    pos = log.get_dataset("vehicle_local_position").data
    np.testing.assert_allclose(np.stack([pos[k] for k in ("x", "y", "z")], 1), x[:, 0:3], atol=1e-6)
    np.testing.assert_allclose(np.stack([pos[k] for k in ("vx", "vy", "vz")], 1), vel, atol=1e-6)


def test_global_position_from_home(realistic_log, realistic_flight):
    u = pyulog.ULog(str(realistic_log))
    home = Home(47.0, 8.0, 400.0)
    expect = home.to_global(realistic_flight[1][:, 0:3])
    g = u.get_dataset("vehicle_global_position").data
    np.testing.assert_allclose(g["lat"], expect[:, 0], atol=1e-9)
    np.testing.assert_allclose(g["lon"], expect[:, 1], atol=1e-9)
    np.testing.assert_allclose(g["alt"], expect[:, 2], atol=1e-3)
    gps = u.get_dataset("vehicle_gps_position").data
    np.testing.assert_array_equal(gps["lat"], np.round(expect[:, 0] * 1e7).astype(np.int32))
    assert gps["alt"][-1] == round(expect[-1, 2] * 1000)
    bat = u.get_dataset("battery_status").data
    assert np.all(np.diff(bat["discharged_mah"]) > 0) and bat["remaining"][-1] < 1.0


def test_pyulog_command_line_tools(realistic_log, tmp_path):
    bindir = os.path.dirname(sys.executable)
    info = subprocess.run([os.path.join(bindir, "ulog_info"), str(realistic_log)], capture_output=True,
                          text=True, timeout=120)
    assert info.returncode == 0, info.stderr
    assert "vehicle_attitude" in info.stdout and "sys_name: hexsitl" in info.stdout
    out = tmp_path / "csv"
    out.mkdir()
    csv = subprocess.run([os.path.join(bindir, "ulog2csv"), "-o", str(out), str(realistic_log)],
                         capture_output=True, text=True, timeout=120)
    assert csv.returncode == 0, csv.stderr
    params = subprocess.run([os.path.join(bindir, "ulog_params"), str(realistic_log)], capture_output=True,
                            text=True, timeout=120)
    assert params.returncode == 0 and "HX_PILOT" in params.stdout and "MIS_TAKEOFF_ALT" in params.stdout
    messages = subprocess.run([os.path.join(bindir, "ulog_messages"), str(realistic_log)], capture_output=True,
                              text=True, timeout=120)
    assert messages.returncode == 0 and "gate 0 passed" in messages.stdout
    att = out / f"{realistic_log.stem}_vehicle_attitude_0.csv"
    header = att.read_text().splitlines()[0].split(",")
    assert header[:2] == ["timestamp", "timestamp_sample"] and "q[3]" in header


# ---- a file cut short ------------------------------------------------------------------------------------

def test_truncated_file_reads_up_to_the_cut(realistic_log, tmp_path):
    full = realistic_log.read_bytes()
    whole = pyulog.ULog(str(realistic_log)).get_dataset("vehicle_attitude").data["timestamp"]
    for frac in (0.3, 0.61, 0.9):
        cut = tmp_path / f"cut{frac}.ulg"
        cut.write_bytes(full[: int(len(full) * frac) + 1])  # mid-message
        u = pyulog.ULog(str(cut))
        ts = u.get_dataset("vehicle_attitude").data["timestamp"]
        assert 0 < len(ts) < len(whole)
        np.testing.assert_array_equal(ts, whole[: len(ts)])


WRITER = """
import sys, time
import numpy as np
from hexsitl.ulog_flight import FlightLogger, Sample
log = FlightLogger(sys.argv[1], 6, rate_hz=0, flush_period=0.1)
k = 0
while True:
    log.sample(Sample(k * 0.01, np.array([k * 0.01, 0, -1.5]), np.zeros(3), np.array([1.0, 0, 0, 0]),
                      np.zeros(3), np.full(6, 0.3)))
    if k % 10 == 0:
        print(k, flush=True)
        time.sleep(0.001)
    k += 1
"""


def test_kill_9_mid_flight_leaves_a_readable_file(tmp_path):
    path = tmp_path / "killed.ulg"
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(path)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        for line in proc.stdout:
            if int(line) >= 300:  # 3 s of flight time logged, some of it flushed
                break
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:  # pragma: no cover - only if the loop above failed
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    u = pyulog.ULog(str(path))
    x = u.get_dataset("vehicle_local_position").data["x"]
    ts = u.get_dataset("vehicle_local_position").data["timestamp"]
    assert len(ts) >= 200  # written every 0.1 s of flight time: at most ~0.1 s lost before the kill
    np.testing.assert_array_equal(ts, np.arange(len(ts)) * 10000)
    np.testing.assert_allclose(x, np.arange(len(ts)) * 0.01, atol=1e-6)


def test_log_keeps_its_body_and_track(tmp_path):
    from hexsitl.tracks.track import Track
    from hexsitl.ulog_flight import read_body_and_track

    body, track = Airframe.load("tilted"), Track.load("slalom")  # the largest bundled track
    with FlightLogger(tmp_path / "b.ulg", body.n_rotors, airframe=body, track=track) as log:
        log.sample(Sample(0.0, np.zeros(3), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3),
                          np.zeros(body.n_rotors)))
    got_body, got_track = read_body_and_track(tmp_path / "b.ulg")
    assert got_body.same_body(body) and got_body.name == body.name
    assert got_track == track
    with FlightLogger(tmp_path / "none.ulg", 4) as log:
        pass
    assert read_body_and_track(tmp_path / "none.ulg") == (None, None)
