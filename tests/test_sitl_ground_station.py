"""Tests of hexsitl.sitl.ground_station: the scripted SITL flight of `hexsitl demo`, against a real `hexsitl sitl`.

Each flight runs the fixture policy (tests/fixtures/sitl_policy.onnx: realistic physics, circle
track) in a subprocess at `--speed max` (lockstep): a flight usually takes a second or two of
wall time, and nothing here depends on how long it took.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest

pytest.importorskip("pymavlink")
pytest.importorskip("onnxruntime")

from hexsitl.errors import ConfigError, FileFormatError, SitlError, TrackError  # noqa: E402
from hexsitl.sitl import ground_station  # noqa: E402
from hexsitl.sitl.ground_station import MissionFlight, VehicleIdentity, fly_mission  # noqa: E402

pytestmark = pytest.mark.integration
POLICY = Path(__file__).parent / "fixtures" / "sitl_policy.onnx"


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


@pytest.fixture
def started(monkeypatch):
    """Every process fly_mission starts (the real Popen, recorded)."""
    procs = []

    class Recording(subprocess.Popen):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            procs.append(self)

    monkeypatch.setattr(ground_station.subprocess, "Popen", Recording)
    return procs


def test_flies_the_policy_track_and_lands(started):
    r = fly_mission(POLICY)  # the track comes from the policy's metadata: circle
    assert isinstance(r, MissionFlight) and r.track == "circle"
    assert r.heartbeat == VehicleIdentity(type=13, autopilot=12, sysid=1, compid=1)  # HEXAROTOR, PX4
    assert r.takeoff_altitude == pytest.approx(2.0, abs=0.2)
    assert r.gates_reached >= 4 and r.gate_seqs[:4] == (0, 1, 2, 3) and r.gates_reached == len(r.gate_seqs)
    assert r.landed and r.disarmed and abs(r.final_altitude) < 0.05
    assert r.sim_seconds > 4.0 and isinstance(r.wall_seconds, float)  # wall time: reported, not judged
    assert r.exit_code == 0 and "handler errors 0" in r.sitl_summary
    assert "armed" in r.events and "disarmed" in r.events
    assert sum(e.startswith("gate reached") for e in r.events) == r.gates_reached
    d = r.to_dict()
    assert json.loads(json.dumps(d)) == d and d["gate_seqs"] == list(r.gate_seqs)  # JSON-friendly
    assert d["heartbeat"] == {"type": 13, "autopilot": 12, "sysid": 1, "compid": 1}
    assert [p.pid for p in started] == [r.pid] and _gone(r.pid)


def test_named_track_and_takeoff_altitude(started):
    r = fly_mission(POLICY, "circle", gates=2, takeoff_alt=3.0)
    assert r.takeoff_altitude == pytest.approx(3.0, abs=0.2)
    assert r.gates_reached >= 2 and r.landed and r.disarmed
    assert _gone(r.pid)


def test_mission_time_limit_lands_whatever_the_gate_count(started):
    r = fly_mission(POLICY, gates=1000, mission_s=6.0)
    assert 1 <= r.gates_reached < 1000 and r.landed and r.disarmed
    assert any("mission time of 6 s over" in e for e in r.events)
    assert _gone(r.pid)


def test_timeout_names_the_step_and_stops_the_vehicle(started):
    with pytest.raises(SitlError, match=r"timed out waiting for gate \d+ of 100000 \(MISSION_ITEM_REACHED\)"):
        fly_mission(POLICY, gates=100000, timeout_s=20.0)  # room for a slow start on a busy machine
    assert len(started) == 1
    assert started[0].returncode is not None and _gone(started[0].pid)


def test_vehicle_that_exits_is_reported(tmp_path, started):
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not onnx")
    expected = r"exited with status 2 while waiting for the vehicle's first HEARTBEAT.*bad\.onnx"
    with pytest.raises(SitlError, match=expected):
        fly_mission(bad, "circle", timeout_s=30.0)
    assert len(started) == 1 and _gone(started[0].pid)


@pytest.mark.parametrize("kwargs, error", [
    (dict(gates=0), ConfigError),
    (dict(takeoff_alt=0.1), ConfigError),
    (dict(timeout_s=0.0), ConfigError),
    (dict(speed="fast"), ConfigError),
    (dict(speed=0), ConfigError),
    (dict(track="no-such-track"), TrackError),
])
def test_bad_arguments_fail_before_starting(kwargs, error, started):
    with pytest.raises(error):
        fly_mission(POLICY, **kwargs)
    assert started == []


def test_missing_policy_file(tmp_path, started):
    with pytest.raises(FileFormatError, match="no such ONNX file"):
        fly_mission(tmp_path / "missing.onnx")
    assert started == []
