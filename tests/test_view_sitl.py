"""`hexsitl sitl --view`: the vehicle's steps feed a live 3-D view (in-process, and the real command in a browser)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hexsitl.models.airframe import Airframe
from hexsitl.models.control import PositionController
from hexsitl.models.dynamics import PhysicsConfig
from hexsitl.simulator import Simulator
from hexsitl.sitl.geo import Home
from hexsitl.sitl.ground import euler_to_quat
from hexsitl.sitl.mission import Mission
from hexsitl.sitl.modes import CommandResult, FlightMode
from hexsitl.sitl.params import ParamStore
from hexsitl.sitl.policy_pilot import OnnxPilot
from hexsitl.sitl.vehicle import Vehicle
from hexsitl.tracks import load_track
from hexsitl.view.live import LiveView
from hexsitl.view.sitl_feed import LiveFeed, mission_gates

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
sys.path.insert(0, str(Path(__file__).parent))
from sitl_gcs import HOLD, MISSION, POLICY, Gcs, run_sitl  # noqa: E402
from test_view import CHROMIUM, browser, live_masks  # noqa: E402


def _vehicle(physics: str):
    body = Airframe.load("hexacopter", allow_collisions=True)
    config = PhysicsConfig(physics=physics)
    mission = Mission.from_track(load_track("circle"), Home())
    return Vehicle(Simulator(body, config), PositionController(body, config), ParamStore(),
                   pilot=OnnxPilot(POLICY) if physics == "realistic" else None, mission=mission)


@pytest.mark.parametrize("physics", ["realistic", "paper"])
def test_the_feed_hands_the_view_every_step_and_the_mission_gates(physics):
    v = _vehicle(physics)
    view = LiveView(v.sim.airframes[0])  # not started: update and set_gates only store, as the vehicle's step needs
    v.observer = LiveFeed(v, view)
    assert v.arm() is CommandResult.ACCEPTED and v.takeoff(2.0) is CommandResult.ACCEPTED
    steps = 0
    while v.mode is not FlightMode.HOLD and steps < 1500:
        v.step()
        steps += 1
        s = view._state
        assert s is not None and s.t == pytest.approx(v.time)
        np.testing.assert_array_equal(s.position, v.state[0:3])
        q = v.state[6:10] if physics == "realistic" else euler_to_quat(v.state[6:9])
        np.testing.assert_allclose(s.quaternion, q)
        np.testing.assert_array_equal(s.commands, v.commands)
    assert 0 < steps < 1500 and view._state.mode == "HOLD"
    assert -view._state.position[2] == pytest.approx(2.0, abs=0.3)  # it climbed, and the view saw it
    gates = view._gates
    assert len(gates) == v.mission.n_gates
    for (p, yaw, size), g in zip(gates, v.mission.track.gates):
        np.testing.assert_array_equal(p, g.position)
        assert (yaw, size) == (g.yaw, g.size)
    assert len(view._trail) > 10  # a trail point per 0.05 s of flight
    v.set_mission(None)
    v.step()
    assert view._gates == [] and mission_gates(None) == []


def _url(proc) -> str:
    """The live view's URL from the vehicle's start-up lines (stderr)."""
    for _ in range(60):
        line = proc.stderr.readline()
        found = re.search(r"live 3-D view: (http://127\.0\.0\.1:\d+)", line)
        if found:
            return found.group(1)
        if not line and proc.poll() is not None:
            break
    raise AssertionError("hexsitl sitl --view printed no view URL")


@browser
@pytest.mark.integration
def test_sitl_view_follows_a_mission_flown_by_a_ground_station(tmp_path):
    assert CHROMIUM is not None
    with run_sitl("--view", "0") as (proc, gcs_port, _):
        url = _url(proc)
        gcs = Gcs(gcs_port)
        try:
            gcs.heartbeat()
            assert gcs.command(400, 1) == 0  # arm
            assert gcs.command(22, 0, 0, 0, float("nan"), 0, 0, 2.0) == 0  # NAV_TAKEOFF to 2 m
            assert gcs.wait_mode(HOLD, armed=True, timeout=30) is not None
            first = live_masks(url, tmp_path / "first.png")
            assert gcs.set_mode(MISSION) == 0  # the uploaded-at-start mission: the policy's own track
            assert gcs.wait_mode(MISSION, armed=True, timeout=10) is not None
            assert gcs.wait_mode(HOLD, armed=True, timeout=120) is not None  # flown once, then held at its end
            second = live_masks(url, tmp_path / "second.png")
        finally:
            gcs.close()
    centres = []
    for m in (first, second):
        assert m["gate"].sum() > 1000, "no mission gates drawn"
        assert m["cw"].sum() > 10 and m["ccw"].sum() > 10, "no rotors drawn"
        ys, xs = np.nonzero(m["cw"] | m["ccw"])
        centres.append(np.array([np.median(xs), np.median(ys)]))
    assert second["trail"].sum() > 100, "no trail drawn"
    assert np.linalg.norm(centres[1] - centres[0]) > 20, "the live body did not follow the vehicle"


def test_sitl_view_refuses_a_bad_port():
    out = subprocess.run([sys.executable, "-m", "hexsitl", "sitl", "--policy", str(POLICY), "--view", "70000",
                          "--gcs", "none", "--api", "none", "--no-ulog", "--duration", "0"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "--view" in out.stderr
