"""Who flies a mission, and how it ends: the leg plan, the policy's preflight check, missions
flown once with each end action, looping as opt-in, and mixed policy / model-based missions,
all in-process with the real simulator, PositionController and ONNX policies."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("onnxruntime")
pytest.importorskip("pymavlink")

from hexsitl.env.fitness import fitness_start  # noqa: E402
from hexsitl.models.control import PositionController  # noqa: E402
from hexsitl.models.lqr import quat_mul, yaw_quat  # noqa: E402
from hexsitl.simulator import Simulator  # noqa: E402
from hexsitl.sitl.events import GateReached, StatusText  # noqa: E402
from hexsitl.sitl.geo import Home  # noqa: E402
from hexsitl.sitl.leg_plan import Envelope, Pilot, PilotMode, plan_legs  # noqa: E402
from hexsitl.sitl.mission import Mission, MissionItem  # noqa: E402
from hexsitl.sitl.modes import CommandResult, FlightMode, Phase, Severity  # noqa: E402
from hexsitl.sitl.navigator import ENTRY_SETTLED, ENTRY_YAW  # noqa: E402
from hexsitl.sitl.params import ParamStore  # noqa: E402
from hexsitl.sitl.policy_pilot import OnnxPilot  # noqa: E402
from hexsitl.sitl.preflight import check_policy, policy_start  # noqa: E402
from hexsitl.sitl.vehicle import Vehicle  # noqa: E402
from hexsitl.tracks import load_track  # noqa: E402

FIXTURES = Path(__file__).parent / "fixtures"
POLICY, UNDERTRAINED = FIXTURES / "sitl_policy.onnx", FIXTURES / "sitl_policy_undertrained.onnx"
HOME = Home()
SQUARE = [(3.0, 0.0), (0.0, 3.0), (-3.0, 0.0), (0.0, -3.0)]


def items_at(points, alt=2.5, radius=1.0, yaws=None):
    out = []
    for i, (n, e) in enumerate(points):
        lat, lon, _ = HOME.to_int(np.array([n, e, -alt]))
        out.append(MissionItem(seq=i, frame=6, command=16, param2=radius,
                               param4=math.nan if yaws is None else yaws[i], x=lat, y=lon, z=alt))
    return out


def vehicle(policy=POLICY, mission=None, **params):
    pilot = OnnxPilot(policy)
    body, cfg = pilot.contract.airframe, pilot.contract.physics
    store = ParamStore()
    for k, v in params.items():
        assert store.set(k, v) is None
    return Vehicle(Simulator(body, cfg), PositionController(body, cfg), store, pilot=pilot, mission=mission)


def fly(v, seconds, until):
    """Step up to `seconds`; returns (reached gate seqs, status texts) and whether `until` held."""
    reached, texts = [], []
    for _ in range(int(round(seconds / v.dt))):
        v.step()
        for e in v.events:
            if isinstance(e, GateReached):
                reached.append(e.seq)
            elif isinstance(e, StatusText):
                assert len(e.text) <= 50, e.text  # one STATUSTEXT, not cut
                texts.append(e.text)
        v.events.clear()
        if until(v):
            return reached, texts, True
    return reached, texts, False


def test_plan_legs_rules():
    own = load_track("circle")
    square = Mission.from_items(items_at(SQUARE), HOME, loop=False, world_radius=500).track
    plan = plan_legs(PilotMode.AUTO, own, own, True, True)
    assert plan.pilots == (Pilot.POLICY,) * 4
    plan = plan_legs(PilotMode.AUTO, square, own, False, True)
    assert plan.pilots == (Pilot.MODEL,) * 4
    assert plan.reasons[0] == "gate 1 4.2 m on > 2.3" and plan.reasons[1] == "gate 1 4.2 m from last > 2.3"
    # the policy's kind of track elsewhere: a shifted, turned copy that loops is all policy
    def turn(g):  # 90 degrees clockwise about home, then 1 m north
        return dataclasses.replace(g, position=(g.position[1] + 1.0, -g.position[0], g.position[2]),
                                   yaw=g.yaw - math.pi / 2)

    turned = dataclasses.replace(own, gates=tuple(turn(g) for g in own.gates))
    assert plan_legs(PilotMode.AUTO, turned, own, False, True).pilots == (Pilot.POLICY,) * 4
    # flown once, its last leg has no next gate, which the looping policy never saw
    once = dataclasses.replace(turned, loop=False)
    plan = plan_legs(PilotMode.AUTO, once, own, False, True)
    assert plan.pilots == (Pilot.POLICY,) * 3 + (Pilot.MODEL,) and plan.reasons[3] == "no gate after it"
    assert plan_legs(PilotMode.AUTO, own, own, True, False).pilots == (Pilot.MODEL,) * 4  # unfit policy
    assert plan_legs(PilotMode.MODEL, own, own, True, True).pilots == (Pilot.MODEL,) * 4
    assert plan_legs(PilotMode.POLICY, square, own, False, False).pilots == (Pilot.POLICY,) * 4
    env = Envelope.of(own)
    assert env.max_spacing == pytest.approx(2.1213 * 1.1, abs=1e-3)
    assert env.max_turn == pytest.approx(math.radians(105))


def test_preflight_passes_fixture_and_fails_undertrained():
    for path, ok in ((POLICY, True), (UNDERTRAINED, False)):
        p = OnnxPilot(path)
        ctrl = PositionController(p.contract.airframe, p.contract.physics)
        r = check_policy(p, p.contract.airframe, p.contract.physics, ctrl, p.contract.track, 3.0)
        assert r.ok is ok
        if ok:
            assert r.flown == pytest.approx(3.0) and r.reason == ""
        else:
            assert r.flown < 3.0 and r.reason.endswith(f"at {r.flown:.2f} s")


def test_undertrained_policy_refused_at_arming_in_policy_mode():
    v = vehicle(UNDERTRAINED, mission=Mission.from_track(load_track("circle"), HOME), HX_PILOT=1)
    assert v.arm() is CommandResult.DENIED and not v.armed
    text = [e for e in v.events if isinstance(e, StatusText)]
    assert text[-1].severity is Severity.CRITICAL and text[-1].text.startswith("arm refused, preflight: ")
    assert len(text[-1].text) <= 50  # one STATUSTEXT
    # model-based mode arms without running it
    v.params.set("HX_PILOT", 2)
    v.preflight = None
    assert v.arm() is CommandResult.ACCEPTED and v.preflight is None


def test_auto_flies_its_own_track_with_the_policy_once_then_holds():
    v = vehicle(mission=Mission.from_track(load_track("circle"), HOME))
    assert v.arm() is CommandResult.ACCEPTED and v.preflight.ok
    assert v.start_mission() is CommandResult.ACCEPTED
    reached, texts, done = fly(v, 40, lambda v: v.mission_state == "complete")
    assert done and reached == [0, 1, 2, 3]
    assert "pilot auto: all legs policy" in texts and "leg 0: policy" in texts
    assert v.mode is FlightMode.HOLD and texts[-1] == "mission complete: hold"
    fly(v, 1.0, lambda v: False)
    assert v.mission_state == "complete" and v.tracker.done  # no second lap


def test_preflight_starts_where_the_mission_hands_over():
    """The preflight flies the policy from the state the navigator hands an own-track mission over
    in: the fitness flight's start position and yaw, at the hover attitude (not 1 m before gate 0)."""
    v = vehicle(mission=Mission.from_track(load_track("circle"), HOME))
    body, cfg, track = v.sim.airframes[0], v.config, v.navigator.pilot_track()
    x0 = policy_start(v.ctrl, body, cfg, track)
    assert np.allclose(x0[0:3], track.start_position)
    assert np.allclose(x0[3:6], 0.0)
    assert np.allclose(v.ctrl.hover_state(x0[0:3], float(v.ctrl.body_yaw(x0[None])[0])), x0)  # a hover
    rest = fitness_start(body, track, cfg)
    assert float(v.ctrl.body_yaw(x0[None])[0]) == pytest.approx(float(v.ctrl.body_yaw(rest[None])[0]))
    # hovering still at the hand-over point itself, but turned 1.5 rad away from the start's yaw: the
    # approach must turn the body before the policy takes over (its position is already right)
    ground = v.state.copy()
    ground[0:2] = x0[0:2]
    ground[6:10] = quat_mul(yaw_quat(1.5), ground[6:10])
    v.set_state(ground)
    assert abs(v.relative_yaw() - 1.5) < 1e-9
    assert v.arm() is CommandResult.ACCEPTED and v.preflight.ok
    assert v.takeoff(-float(x0[2])) is CommandResult.ACCEPTED
    _, _, settled = fly(v, 20, lambda v: v.mode is FlightMode.HOLD and np.linalg.norm(v.state[3:6]) < 0.01)
    assert settled and np.linalg.norm(v.state[0:3] - x0[0:3]) < ENTRY_SETTLED and abs(v.relative_yaw() - 1.5) < 0.01
    assert v.start_mission() is CommandResult.ACCEPTED
    _, texts, handed = fly(v, 20, lambda v: v.phase is Phase.POLICY)
    assert handed and "policy: takes over at gate 0" in texts
    assert not any(t.startswith("not settled") for t in texts)
    assert np.linalg.norm(v.state[0:3] - x0[0:3]) <= ENTRY_SETTLED + 1e-9
    assert np.linalg.norm(v.state[3:6]) < ENTRY_SETTLED
    assert abs(v.relative_yaw() - float(v.ctrl.body_yaw(x0[None])[0])) < ENTRY_YAW


@pytest.mark.parametrize("end, mode", [(1, FlightMode.LAND), (2, FlightMode.RTL)])
def test_square_is_model_based_and_ends_with_hx_mis_end(end, mode):
    v = vehicle(mission=Mission.from_items(items_at(SQUARE), HOME, loop=False, world_radius=500), HX_MIS_END=end)
    assert v.arm() is CommandResult.ACCEPTED
    assert v.start_mission() is CommandResult.ACCEPTED
    reached, texts, done = fly(v, 60, lambda v: v.mission_state == "complete")
    assert done and reached == [0, 1, 2, 3] and v.mode is mode
    assert any(t.startswith("leg 0: model-based, gate 1 4.2 m") for t in texts)
    assert v.flying is None  # no pilot flies a mission any more
    _, _, disarmed = fly(v, 40, lambda v: not v.armed)
    assert disarmed and v.landed
    pos = v.kin[0]
    if mode is FlightMode.RTL:
        assert np.hypot(pos[0], pos[1]) < 0.3  # back home
    else:
        assert np.hypot(pos[0], pos[1] + 3.0) < 0.5  # landed at the last waypoint


def test_undertrained_policy_auto_mode_flies_the_circle_model_based():
    v = vehicle(UNDERTRAINED, mission=Mission.from_track(load_track("circle"), HOME))
    assert v.arm() is CommandResult.ACCEPTED and not v.preflight.ok
    assert v.start_mission() is CommandResult.ACCEPTED
    reached, texts, done = fly(v, 60, lambda v: v.mission_state == "complete")
    assert done and reached == [0, 1, 2, 3]
    assert "pilot auto: all legs model-based" in texts and "leg 0: model-based, no fit policy" in texts



def test_unchecked_policy_is_checked_when_hx_pilot_switches_to_auto():
    """Armed model-based (no preflight), then HX_PILOT = auto in flight: the check runs, the
    undertrained policy fails it and flies no leg."""
    v = vehicle(UNDERTRAINED, mission=Mission.from_track(load_track("circle"), HOME), HX_PILOT=2)
    assert v.arm() is CommandResult.ACCEPTED and v.preflight is None
    assert v.start_mission() is CommandResult.ACCEPTED
    _, _, started = fly(v, 20, lambda v: v.flying_now is Pilot.MODEL)
    assert started
    assert v.params.set("HX_PILOT", 0) is None
    v.param_changed("HX_PILOT")
    assert v.preflight is not None and not v.preflight.ok and v.plan is None
    reached, texts, done = fly(v, 40, lambda v: v.flying_now is Pilot.POLICY or v.tracker.passed >= 2)
    assert done and v.flying_now is Pilot.MODEL and reached == [0, 1]
    assert "pilot auto: all legs model-based" in texts

def test_mixed_mission_policy_then_model_based():
    """A shifted copy of the circle flown once: policy legs, then the last gate model-based."""
    own = load_track("circle")
    pts = [(g.position[0] + 0.5, g.position[1] + 0.5) for g in own.gates]
    yaws = [math.degrees(g.yaw) for g in own.gates]
    m = Mission.from_items(items_at(pts, alt=1.5, yaws=yaws), HOME, loop=False, world_radius=500)
    v = vehicle(mission=m)
    assert v.arm() is CommandResult.ACCEPTED and v.start_mission() is CommandResult.ACCEPTED
    reached, texts, done = fly(v, 60, lambda v: v.mission_state == "complete")
    assert done and reached == [0, 1, 2, 3]
    assert "pilot auto: 3 of 4 legs policy" in texts
    legs = [t for t in texts if t.startswith("leg ")]
    assert legs == ["leg 0: policy", "leg 3: model-based, no gate after it"]
    assert v.preflight.ok and v.mode is FlightMode.HOLD


def test_hx_mis_loop_repeats():
    own = load_track("circle")
    items = items_at([g.position[:2] for g in own.gates], alt=1.5, yaws=[math.degrees(g.yaw) for g in own.gates])
    v = vehicle(mission=Mission.from_items(items, HOME, loop=True, world_radius=500), HX_MIS_LOOP=1)
    assert v.is_own_track() and v.mission.repeat  # snapped to the policy's own gates, still repeating
    assert v.arm() is CommandResult.ACCEPTED and v.start_mission() is CommandResult.ACCEPTED
    reached, _, _ = fly(v, 80, lambda v: v.tracker.passed >= 6)
    assert reached[:6] == [0, 1, 2, 3, 0, 1] and v.mission_state == "active" and v.mode is FlightMode.MISSION


def test_tilted_body_without_a_policy_flies_the_square_model_based():
    """The model-based pilot needs no policy: any hover-feasible body flies any mission."""
    from hexsitl.models.airframe import Airframe
    from hexsitl.models.dynamics import PhysicsConfig

    body, cfg = Airframe.load("tilted", allow_collisions=True), PhysicsConfig(physics="realistic")
    m = Mission.from_items(items_at(SQUARE), HOME, loop=False, world_radius=500)
    v = Vehicle(Simulator(body, cfg), PositionController(body, cfg), ParamStore(), pilot=None, mission=m)
    assert v.arm() is CommandResult.ACCEPTED and v.preflight is None
    assert v.start_mission() is CommandResult.ACCEPTED
    reached, texts, done = fly(v, 60, lambda v: v.mission_state == "complete")
    assert done and reached == [0, 1, 2, 3] and "leg 0: model-based, no fit policy" in texts


def test_set_current_mid_mission_flies_the_new_target():
    v = vehicle(mission=Mission.from_items(items_at(SQUARE), HOME, loop=False, world_radius=500))
    assert v.arm() is CommandResult.ACCEPTED and v.start_mission() is CommandResult.ACCEPTED
    reached, _, _ = fly(v, 30, lambda v: v.tracker.passed >= 1)
    assert reached == [0]
    assert v.set_current(3)  # skip to the last waypoint (DO_SET_MISSION_CURRENT / MISSION_SET_CURRENT)
    assert v.leg.gate == 3
    reached, _, done = fly(v, 30, lambda v: v.mission_state == "complete")
    assert done and reached == [3]
