"""The SITL vehicle in-process: real simulator, real PositionController, the fixture ONNX policy."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("onnxruntime")
pytest.importorskip("pymavlink")

from hexsitl.models.airframe import Airframe  # noqa: E402
from hexsitl.models.control import PositionController  # noqa: E402
from hexsitl.models.dynamics import PhysicsConfig  # noqa: E402
from hexsitl.policy.onnx import read_metadata  # noqa: E402
from hexsitl.simulator import Simulator  # noqa: E402
from hexsitl.sitl.geo import Home  # noqa: E402
from hexsitl.sitl.leg_plan import Pilot  # noqa: E402
from hexsitl.sitl.mission import Mission  # noqa: E402
from hexsitl.sitl.modes import CommandResult, FlightMode, LandedState, Phase, Severity  # noqa: E402
from hexsitl.sitl.params import ParamStore  # noqa: E402
from hexsitl.sitl.policy_pilot import OnnxPilot  # noqa: E402
from hexsitl.sitl.vehicle import GateReached, StatusText, Vehicle  # noqa: E402
from hexsitl.tracks import load_track  # noqa: E402

POLICY = Path(__file__).parent / "fixtures" / "sitl_policy.onnx"


def make_vehicle(airframe="hexacopter", physics="realistic", pilot=True, mission=True):
    body = Airframe.load(airframe, allow_collisions=True)
    config = PhysicsConfig(physics=physics)
    p = OnnxPilot(POLICY) if pilot else None
    m = Mission.from_track(load_track("circle"), Home()) if mission else None
    return Vehicle(Simulator(body, config), PositionController(body, config), ParamStore(), pilot=p, mission=m)


def run(v, seconds, until=None):
    for _ in range(int(round(seconds / v.dt))):
        v.step()
        if until is not None and until(v):
            return True
    return until is None


def take_off(v, alt=2.0):
    assert v.arm() is CommandResult.ACCEPTED
    assert v.takeoff(alt) is CommandResult.ACCEPTED
    assert run(v, 15, lambda v: v.mode is FlightMode.HOLD)


def test_policy_metadata():
    info = read_metadata(POLICY, "sitl")
    assert info.physics.physics.value == "realistic" and info.physics.dt == pytest.approx(0.01)
    assert info.control_rate_hz == 100 and info.n_rotors == 6
    assert info.airframe.same_body(Airframe.load("hexacopter"))
    assert info.track.name == "circle"


def test_rests_on_ground_when_disarmed():
    v = make_vehicle(pilot=False)
    run(v, 2.0)
    assert v.state[2] == 0.0 and np.all(v.state[3:6] == 0.0)
    assert v.landed_state is LandedState.ON_GROUND
    assert v.takeoff(2.0) is CommandResult.ACCEPTED and not v.armed  # remembered, flies when armed
    assert v.arm() is CommandResult.ACCEPTED
    assert run(v, 15, lambda v: v.mode is FlightMode.HOLD)


@pytest.mark.parametrize("physics", ["realistic", "paper"])
def test_takeoff_hold_land_disarm(physics):
    v = make_vehicle(physics=physics, pilot=False, mission=False)
    take_off(v, 2.0)
    run(v, 2.0)
    assert -v.state[2] == pytest.approx(2.0, abs=0.05)
    assert np.hypot(*v.state[0:2]) < 0.05
    assert v.landed_state is LandedState.IN_AIR
    assert v.disarm() is CommandResult.DENIED  # not in the air without force
    assert v.land() is CommandResult.ACCEPTED
    assert run(v, 20, lambda v: not v.armed)
    assert v.state[2] == 0.0 and v.mode is FlightMode.HOLD and v.landed
    texts = [e.text for e in v.events if isinstance(e, StatusText)]
    assert "landed" in texts and texts[-1] == "disarmed"


def test_tilted_body_takes_off_and_holds():
    """The model-based modes work for an unconventional body (hover attitude not level)."""
    v = make_vehicle("tilted", pilot=False, mission=False)
    take_off(v, 2.0)
    run(v, 2.0)
    assert -v.state[2] == pytest.approx(2.0, abs=0.1)
    assert np.linalg.norm(v.state[3:6]) < 0.1


def test_mission_gates_then_hold_stabilises():
    v = make_vehicle()
    take_off(v, 2.0)
    v.events.clear()
    assert v.start_mission() is CommandResult.ACCEPTED
    assert run(v, 20, lambda v: sum(isinstance(e, GateReached) for e in v.events) >= 4)
    seqs = [e.seq for e in v.events if isinstance(e, GateReached)]
    assert seqs[:4] == [0, 1, 2, 3]
    where = v.state[0:3].copy()
    assert v.hold() is CommandResult.ACCEPTED
    run(v, 5.0)
    assert np.linalg.norm(v.state[3:6]) < 0.1
    assert np.linalg.norm(v.state[0:3] - where) < 2.0


def test_rtl_returns_home_and_lands():
    v = make_vehicle(pilot=False, mission=False)
    take_off(v, 2.0)
    v.hold(goal=np.array([4.0, -3.0, -2.0]))
    run(v, 8.0)
    assert np.linalg.norm(v.state[0:2] - [4.0, -3.0]) < 0.2
    assert v.rtl() is CommandResult.ACCEPTED
    assert run(v, 40, lambda v: v.landed)
    assert np.hypot(*v.state[0:2]) < 0.3 and v.state[2] == 0.0


def test_mission_refused_without_mission_and_after_clear():
    v = make_vehicle(mission=False)
    assert v.start_mission() is CommandResult.DENIED
    v.set_mission(Mission.from_track(load_track("circle"), Home()))
    assert v.start_mission() is CommandResult.ACCEPTED  # accepted on the ground: flies once armed
    v.set_mission(None)
    assert v.mode is FlightMode.HOLD


@pytest.mark.parametrize("bad", ["nan", "world"])
def test_divergence_terminates_and_reboot_recovers(bad):
    v = make_vehicle(pilot=False, mission=False)
    take_off(v, 2.0)
    state = v.state.copy()
    if bad == "nan":
        state[10] = math.nan
    else:
        state[0] = v.params["HX_WORLD_RAD"] + 1.0
    v.set_state(state)
    v.step()
    assert v.terminated and not v.armed and v.state[2] == 0.0
    assert any(isinstance(e, StatusText) and e.severity is Severity.EMERGENCY for e in v.events)
    assert v.arm() is CommandResult.DENIED
    assert v.reboot() is CommandResult.ACCEPTED and v.terminated is None
    assert v.arm() is CommandResult.ACCEPTED


@pytest.mark.integration  # a real pymavlink ground station on a loopback socket
def test_failsafe_reported_over_mavlink(tmp_path):
    """A diverged simulation inside a running server: FLIGHT_TERMINATION heartbeat and STATUSTEXT."""
    sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
    from sitl_gcs import Gcs, free_port

    from hexsitl.sitl.builder import build_server

    port = free_port()
    gcs = Gcs(port)
    server = build_server(POLICY, gcs=f"udpout:127.0.0.1:{port}", api=None, speed=0.0, log=tmp_path / "f.jsonl")
    try:
        server.run(0.5)
        state = server.vehicle.state.copy()
        state[3] = math.inf
        server.vehicle.set_state(state)
        server.run(1.5)
        seen = {}
        end = time.monotonic() + 3.0
        while len(seen) < 2 and time.monotonic() < end:
            msg = gcs.recv(["HEARTBEAT", "STATUSTEXT"], 0.5)
            if msg is not None and msg.get_type() == "HEARTBEAT" and msg.system_status == 8:
                seen["heartbeat"] = msg  # MAV_STATE_FLIGHT_TERMINATION
            elif msg is not None and msg.get_type() == "STATUSTEXT" and "terminated" in msg.text:
                seen["text"] = msg
        assert set(seen) == {"heartbeat", "text"} and seen["text"].severity == 0  # MAV_SEVERITY_EMERGENCY
    finally:
        server.close()
        gcs.close()
    assert "flight terminated" in (tmp_path / "f.jsonl").read_text()


def _uploaded(track):
    """The mission a ground station's upload of `track` becomes (1e-7 degree integer waypoints)."""
    items = Mission.from_track(track, Home()).items
    return Mission.from_items(items, Home(), track.loop, 1000.0)


def test_an_upload_of_the_policys_own_track_flies_its_exact_gates():
    from hexsitl.tracks import Gate, Track

    circle = load_track("circle")
    uploaded = _uploaded(circle)
    quantised = np.abs(uploaded.track.gate_positions - circle.gate_positions).max()
    assert 1e-4 < quantised < 0.02  # the upload moved the gates by millimetres
    v = make_vehicle(mission=False)
    v.set_mission(uploaded)
    assert np.array_equal(v.mission.track.gate_positions, circle.gate_positions)
    assert v.mission.items == uploaded.items and v.mission.gate_seq == uploaded.gate_seq
    # other gates (shifted 0.5 m) are flown as uploaded
    shifted = Track(name="shifted", gates=tuple(Gate((g.position[0] + 0.5, *g.position[1:]), g.yaw, g.size)
                                               for g in circle.gates),
                    bounds_min=circle.bounds_min, bounds_max=circle.bounds_max,
                    start_position=circle.start_position, start_yaw=circle.start_yaw, loop=True)
    other = _uploaded(shifted)
    v.set_mission(other)
    assert np.array_equal(v.mission.track.gate_positions, other.track.gate_positions)


def test_the_policy_takes_over_at_rest_at_its_start_or_before_the_target_gate():
    from hexsitl.sitl.vehicle import ENTRY_OFFSET, ENTRY_SETTLED

    circle = load_track("circle")
    v = make_vehicle(mission=False)
    v.set_mission(_uploaded(circle))
    take_off(v)
    assert v.start_mission() is CommandResult.ACCEPTED and v.phase is Phase.APPROACH
    np.testing.assert_allclose(v.entry_point(), circle.start_position)  # the fitness flight's start
    assert run(v, 20, lambda v: v.phase is Phase.POLICY)
    assert np.linalg.norm(v.state[0:3] - circle.start_position) < ENTRY_SETTLED
    assert np.linalg.norm(v.state[3:6]) < ENTRY_SETTLED
    # a mission that is not the policy's track: 1 m before its first gate, against the normal
    v = make_vehicle(mission=False)
    square = [(2.0, 0.0, -2.0), (2.0, 2.0, -2.0), (0.0, 2.0, -2.0)]
    from hexsitl.tracks import Gate, Track

    track = Track(name="square", gates=tuple(Gate(p, 0.0, 2.0) for p in square), bounds_min=(-4, -4, -4),
                  bounds_max=(6, 6, -0.3), start_position=(0.0, 0.0, -2.0), start_yaw=0.0, loop=True)
    v.set_mission(_uploaded(track))
    take_off(v)
    v.start_mission()
    gate = v.mission.track.gate_positions[0]
    np.testing.assert_allclose(v.entry_point(), gate - ENTRY_OFFSET * v.mission.track.gate_normals[0])


def test_the_observer_sees_every_step_with_its_events_and_parameter_changes():
    records = []
    v = make_vehicle()
    v.observer = records.append
    v.params.set("MIS_TAKEOFF_ALT", 2.0)
    v.param_changed("MIS_TAKEOFF_ALT")
    take_off(v, 2.0)
    n_takeoff = len(records)
    v.events.clear()
    assert v.start_mission() is CommandResult.ACCEPTED
    assert run(v, 20, lambda v: sum(isinstance(e, GateReached) for e in v.events) >= 2)
    times = np.array([r.time for r in records])
    np.testing.assert_allclose(np.diff(times), v.dt, rtol=1e-9)  # one record per control step, none skipped
    assert times[-1] == v.time and len(records) == round(v.time / v.dt)
    first = records[0]
    assert first.params == (("MIS_TAKEOFF_ALT", 2.0),) and all(not r.params for r in records[1:])
    assert [e.text for e in first.events if isinstance(e, StatusText)] == ["armed"]
    assert first.armed and first.mode is FlightMode.TAKEOFF and first.phase is Phase.TAKEOFF
    gates = [(r.time, e.gate) for r in records for e in r.events if isinstance(e, GateReached)]
    assert [g for _, g in gates[:2]] == [0, 1]
    mission = records[n_takeoff:]
    assert {r.pilot for r in mission} <= {Pilot.POLICY, Pilot.MODEL} and all(r.mode is FlightMode.MISSION
                                                                          for r in mission)
    np.testing.assert_array_equal(records[-1].state, v.state)
    np.testing.assert_array_equal(records[-1].commands, v.commands)
    assert records[-1].target_gate == v.tracker.target
