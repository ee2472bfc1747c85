"""The optimal pilot (HX_PILOT = 3): the body's time-optimal flight tracked by the SITL vehicle.

In-process with the real solver, simulator and PositionController: the tracker's periodic
reference, its preflight check (passes on its body, fails on a body it was not solved for),
the leg plan, a mission race timed from the hand-over against the optimal fitness, the race
from the takeoff point (the trajectory starts where Takeoff leaves the vehicle: the race starts
with the Mission command), the off-trajectory failsafe and the refusal at arming. Integration
tier: `hexsitl sitl --pilot optimal` raced over MAVLink by the pymavlink ground station, the
gates counted by MISSION_ITEM_REACHED in 12 s from the Mission command against the optimal
fitness.

The vehicle's body, physics and track come from its policy file: tests/fixtures/sitl_policy_paper.onnx
(tests/fixtures/make_paper_policy.py) is the hexacopter on circle in paper physics, where the
solve takes about 2 s; its undertrained network never flies here.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("onnxruntime")

from hexsitl.errors import ConfigError  # noqa: E402
from hexsitl.models.airframe import Airframe  # noqa: E402
from hexsitl.models.control import PositionController  # noqa: E402
from hexsitl.optimal import OptimalConfig, cache, solve_optimal  # noqa: E402
from hexsitl.optimal.gates import tile_steady  # noqa: E402
from hexsitl.optimal.step import to_command  # noqa: E402
from hexsitl.simulator import Simulator  # noqa: E402
from hexsitl.sitl.events import GateReached, StatusText  # noqa: E402
from hexsitl.sitl.geo import Home  # noqa: E402
from hexsitl.sitl.leg_plan import Pilot, PilotMode, plan_legs  # noqa: E402
from hexsitl.sitl.mission import Mission  # noqa: E402
from hexsitl.sitl.modes import CommandResult, FlightMode, Phase, Severity  # noqa: E402
from hexsitl.sitl.optimal_pilot import (  # noqa: E402
    ARRAY_FIELDS,
    BOX_ROOM,
    START_REACH,
    TRACK_LOST,
    OptimalPilot,
    forget,
    trajectory_start,
)
from hexsitl.sitl.params import ParamStore  # noqa: E402
from hexsitl.sitl.policy_pilot import OnnxPilot  # noqa: E402
from hexsitl.sitl.preflight import check_optimal  # noqa: E402
from hexsitl.sitl.vehicle import Vehicle  # noqa: E402
from hexsitl.tracks import load_track  # noqa: E402

PAPER_POLICY = Path(__file__).parent / "fixtures" / "sitl_policy_paper.onnx"
RACE_START = "optimal: race start"
MISSION_START = "pilot optimal: "  # the vehicle's first STATUSTEXT in Mission: the step it took the command
TAKEOFF_ALT = 2.0  # m: inside circle's box by START_MARGIN, so the trajectory starts at the takeoff point


@pytest.fixture(scope="module")
def contract():
    return OnnxPilot(PAPER_POLICY).contract


@pytest.fixture(scope="module", autouse=True)
def cache_dir(tmp_path_factory):
    """A fresh disk cache for this module (the vehicles it starts inherit it)."""
    with pytest.MonkeyPatch.context() as mp:
        path = tmp_path_factory.mktemp("cache")
        mp.setenv("HEXSITL_CACHE_DIR", str(path))
        yield path


@pytest.fixture(scope="module")
def solved(contract):
    return solve_optimal(contract.airframe, contract.track, contract.physics, OptimalConfig())


@pytest.fixture(scope="module")
def pilot(contract, cache_dir):
    forget()
    p = OptimalPilot(contract.airframe, contract.track, contract.physics)
    assert p.prepare() is None and p.result is not None  # solved here: the cache was empty
    return p


def make_vehicle(policy_contract=None, mission="own", **params):
    onnx = OnnxPilot(PAPER_POLICY)
    if policy_contract is not None:
        onnx.contract = policy_contract
    body, cfg = onnx.contract.airframe, onnx.contract.physics
    store = ParamStore()
    for k, v in {"HX_PILOT": 3, "HX_MIS_LOOP": 1, **params}.items():
        assert store.set(k, v) is None
    track = onnx.contract.track if mission == "own" else mission
    m = Mission.from_track(track, Home())
    return Vehicle(Simulator(body, cfg), PositionController(body, cfg), store, pilot=onnx, mission=m)


def fly(v, seconds, until=lambda v: False):
    """Step up to `seconds`: ([(time, gate seq)], [(time, severity, text)]) and whether `until` held."""
    gates, texts = [], []
    for _ in range(int(round(seconds / v.dt))):
        v.step()
        for e in v.events:
            if isinstance(e, GateReached):
                gates.append((v.time, e.seq))
            elif isinstance(e, StatusText):
                assert len(e.text) <= 50, e.text
                texts.append((v.time, e.severity, e.text))
        v.events.clear()
        if until(v):
            return gates, texts, True
    return gates, texts, False


def take_off(v, settle: float = 0.0):
    assert v.arm() is CommandResult.ACCEPTED
    assert v.takeoff(TAKEOFF_ALT) is CommandResult.ACCEPTED
    _, _, ok = fly(v, 20.0, lambda v: v.phase is Phase.HOLD)
    assert ok
    fly(v, settle)  # Hold, as the ground station waits (SETTLE_MS) before reading the altitude


def test_plan_legs_optimal():
    own = load_track("circle")
    other = dataclasses.replace(own, name="shifted")
    plan = plan_legs(PilotMode.OPTIMAL, own, own, True, True)
    assert plan.pilots == (Pilot.OPTIMAL,) * 4 and plan.summary() == "all legs optimal"
    plan = plan_legs(PilotMode.OPTIMAL, other, own, False, True)
    assert plan.pilots == (Pilot.MODEL,) * 4 and plan.reasons[0] == "optimal: not its track"
    plan = plan_legs(PilotMode.OPTIMAL, own, own, True, True, optimal_unfit="left box at 0.52 s")
    assert plan.pilots == (Pilot.MODEL,) * 4 and plan.reasons[0] == "optimal: left box at 0.52 s"
    # auto keeps its rule: the policy on its own track, never the optimal pilot
    assert plan_legs(PilotMode.AUTO, own, own, True, True).pilots == (Pilot.POLICY,) * 4


def test_reference_is_the_solved_flight_repeated(pilot, solved):
    f = solved.flight()  # the solve is deterministic: the pilot's is the same flight
    assert pilot.fitness == solved.fitness and pilot.steady_start == f.steady_start
    assert f.steady_start is not None and pilot.period == f.states.shape[0] - 1 - f.steady_start
    tiled = tile_steady(f.states, f.steady_start, 4001)  # 40 s: far past the 12 s of the gains
    for k in (0, 1, f.steady_start, 599, 600, 1199, 1200, 2500, 4000):
        np.testing.assert_array_equal(pilot.reference(k), tiled[k])
    assert not pilot.ended(10**6)
    # on the reference, the command is the solved one (feed-forward only)
    np.testing.assert_allclose(pilot.act(0, pilot.start), to_command(pilot.physics, pilot.v_ref[0]), atol=1e-12)
    np.testing.assert_allclose(pilot.start[3:], 0.0)  # at rest at the track start
    np.testing.assert_allclose(pilot.start[0:3], load_track("circle").start_position)


def test_disk_cache_round_trip(pilot, contract, cache_dir):
    assert (cache_dir / "optimal" / f"{pilot.key}.npz").is_file()
    forget()  # as a new process: only the disk cache knows the reference
    again = OptimalPilot(contract.airframe, contract.track, contract.physics)
    assert again.prepare() is None and again.result is None and again.key == pilot.key
    for name in ("x_ref", "v_ref", "K"):
        np.testing.assert_array_equal(getattr(again, name), getattr(pilot, name))
    assert (again.fitness, again.steady_start, again.period) == (pilot.fitness, pilot.steady_start, pilot.period)
    assert check_optimal(again) == check_optimal(pilot)
    # another body is another key: not taken from this cache
    other = OptimalPilot(Airframe.load("tilted"), contract.track, contract.physics)
    assert other.key != pilot.key and cache.load_arrays(other.key, ARRAY_FIELDS) is None
    # the optimal fitness is also a record of the one cache, under the key the reports use
    from hexsitl.reports.optimum import optimum_key

    assert pilot.optimum_key == optimum_key(contract.airframe.genome, contract.airframe.propeller.name,
                                            contract.track.to_toml(), contract.physics.physics.value)
    record = cache.load_record(pilot.optimum_key)
    assert (record["fitness"], record["total_time"], record["converged"]) == (pilot.fitness, pilot.result.total_time,
                                                                             True)


def test_preflight_flies_the_optimum_and_fails_on_another_body(pilot, solved):
    check = check_optimal(pilot)
    assert check.ok and check.flown == pytest.approx(12.0)
    assert check.optimum == pilot.fitness == solved.fitness
    assert check.gates >= 0.95 * check.optimum
    # the hexacopter's trajectory and gains flown on another six-rotor body: it leaves the box
    other = check_optimal(pilot, body=Airframe.load("tilted"))
    assert not other.ok and other.reason.startswith("left box at ") and other.gates < check.gates


def test_optimal_race_from_the_hand_over(pilot):
    v = make_vehicle(MIS_TAKEOFF_ALT=5.0)  # far above the box: the trajectory starts at the track start
    assert v.preflight_check().ok and v.navigator.optimal_check.optimum == pilot.fitness
    take_off(v)
    assert v.start_mission() is CommandResult.ACCEPTED
    start = v.time
    gates, texts, _ = fly(v, 20.0)
    words = [t for _, _, t in texts]
    assert words[:3] == ["pilot optimal: all legs optimal", "leg 0: optimal",
                         f"optimal: race start, {pilot.fitness} in 12 s (optimum {pilot.fitness})"]
    race = next(t for t, _, text in texts if text.startswith(RACE_START))  # the leg's clock starts here
    assert race > start  # the PositionController's approach to the trajectory's start came first
    in_race = [s for t, s in gates if race < t <= race + 12.0 + 1e-9]
    assert len(in_race) >= 0.9 * pilot.fitness
    assert in_race[:5] == [0, 1, 2, 3, 0]
    assert v.phase is Phase.OPTIMAL and v.flying_now is Pilot.OPTIMAL and v.mode is FlightMode.MISSION


def test_trajectory_start_is_the_takeoff_point_inside_the_box():
    circle = load_track("circle")  # box z from -2.5 to -0.5: START_MARGIN inside, -2.0 to -1.0
    np.testing.assert_array_equal(trajectory_start(circle, 2.0), [0.0, 0.0, -2.0])
    np.testing.assert_array_equal(trajectory_start(circle, 1.0), [0.0, 0.0, -1.0])
    # moved at most START_REACH into the box: MIS_TAKEOFF_ALT's default 2.5 m is on the ceiling
    np.testing.assert_array_equal(trajectory_start(circle, 2.5), [0.0, 0.0, -2.0])
    np.testing.assert_array_equal(trajectory_start(circle, 0.7), [0.0, 0.0, -1.0])
    np.testing.assert_array_equal(trajectory_start(circle, 3.0), [0.0, 0.0, -2.0])  # exactly START_REACH
    assert START_REACH == 1.0 and trajectory_start(circle, 3.01) is None and trajectory_start(circle, 5.0) is None
    high = circle.lift(3.0)  # box z from -5.5 to -3.5
    assert trajectory_start(high, 2.0) is None
    np.testing.assert_array_equal(trajectory_start(high, 4.5), [0.0, 0.0, -4.5])
    np.testing.assert_array_equal(trajectory_start(high, 3.2), [0.0, 0.0, -4.0])


def test_solve_from_another_start(contract, solved):
    track = contract.track
    same = solve_optimal(contract.airframe, track, contract.physics, OptimalConfig(), start=track.start_position)
    assert same.fitness == solved.fitness and same.total_time == solved.total_time
    np.testing.assert_array_equal(same.states, solved.states)  # the explicit track start is the default
    with pytest.raises(ConfigError, match="outside track 'circle'"):
        solve_optimal(contract.airframe, track, contract.physics, OptimalConfig(), start=(0.0, 0.0, -2.6))


@pytest.fixture(scope="module")
def from_takeoff(contract, pilot):
    p = OptimalPilot(contract.airframe, contract.track, contract.physics, start=(0.0, 0.0, -TAKEOFF_ALT))
    assert p.prepare() is None and p.key != pilot.key  # the start is part of the key
    return p


def test_pilot_from_the_takeoff_point(from_takeoff, pilot, contract):
    p = from_takeoff
    np.testing.assert_allclose(p.start[0:3], [0.0, 0.0, -TAKEOFF_ALT])
    np.testing.assert_allclose(p.start[3:], 0.0)  # at rest, level, facing the track's start yaw (0)
    assert p.optimum == pilot.fitness  # the body's optimal fitness comes from the track start
    assert 0.9 * p.optimum <= p.fitness <= p.optimum  # the trajectory's own gates in 12 s from its start
    lo, hi = np.asarray(contract.track.bounds_min), np.asarray(contract.track.bounds_max)
    assert np.all(p.x_ref[:, 0:3] >= lo + BOX_ROOM - 1e-5) and np.all(p.x_ref[:, 0:3] <= hi - BOX_ROOM + 1e-5)
    check = check_optimal(p)
    assert check.ok and (check.trajectory, check.optimum) == (p.fitness, p.optimum) and check.gates == p.fitness
    with pytest.raises(ConfigError, match="track start"):
        p.adopt(pilot.result)


def test_optimal_race_from_the_mission_command(from_takeoff, pilot):
    """MIS_TAKEOFF_ALT inside the box: the trajectory starts where Takeoff leaves the vehicle, so the race
    starts with the Mission command (no approach) and 12 s from it pass >= 90 % of the optimal fitness."""
    v = make_vehicle(MIS_TAKEOFF_ALT=TAKEOFF_ALT)
    check = v.preflight_check()
    assert check.ok and (check.trajectory, check.optimum) == (from_takeoff.fitness, pilot.fitness)
    assert v.navigator.optimal.start_position == (0.0, 0.0, -TAKEOFF_ALT)
    take_off(v, settle=2.0)
    assert v.start_mission() is CommandResult.ACCEPTED
    start = v.time
    gates, texts, _ = fly(v, 12.0)
    assert texts[0][2].startswith(MISSION_START) and texts[0][0] <= start + v.dt + 1e-9
    assert texts[2] == (texts[0][0], Severity.INFO,  # in the Mission command's own step: no approach
                        f"optimal: race start, {from_takeoff.fitness} in 12 s (optimum {pilot.fitness})")
    passed = sum(start < t <= start + 12.0 + 1e-9 for t, _ in gates)
    assert passed >= 0.9 * pilot.fitness, passed
    assert v.phase is Phase.OPTIMAL


def test_the_default_takeoff_altitude_races_from_the_mission_command(from_takeoff, pilot):
    """PX4's default MIS_TAKEOFF_ALT (2.5 m) ends on circle's ceiling: the trajectory starts 0.5 m below
    it, and a Takeoff without its own altitude climbs there (said), so the race starts with the Mission
    command as from TAKEOFF_ALT."""
    v = make_vehicle()
    assert v.params["MIS_TAKEOFF_ALT"] == 2.5 and v.commander.takeoff_altitude() == TAKEOFF_ALT
    assert v.preflight_check().trajectory == from_takeoff.fitness
    assert v.navigator.optimal.start_position == (0.0, 0.0, -TAKEOFF_ALT)
    assert v.arm() is CommandResult.ACCEPTED and v.takeoff(None) is CommandResult.ACCEPTED
    said = [e.text for e in v.events if isinstance(e, StatusText)]
    assert f"takeoff to {TAKEOFF_ALT:.2f} m: the optimal start" in said
    _, _, ok = fly(v, 20.0, lambda v: v.phase is Phase.HOLD)
    fly(v, 2.0)  # Hold, as the ground station waits before the Mission command
    assert ok and abs(v.kin[0][2] + TAKEOFF_ALT) < 0.01
    assert v.start_mission() is CommandResult.ACCEPTED
    start = v.time
    gates, texts, _ = fly(v, 12.0)
    assert texts[2][0] == texts[0][0] and texts[2][2].startswith(RACE_START)  # no approach
    assert sum(start < t <= start + 12.0 + 1e-9 for t, _ in gates) >= 0.9 * pilot.fitness
    # every other pilot mode (auto, policy, model-based) keeps MIS_TAKEOFF_ALT as it is
    for mode in (0, 1, 2):
        assert v.params.set("HX_PILOT", mode) is None and v.commander.takeoff_altitude() == 2.5


def test_a_new_takeoff_altitude_moves_the_start_on_the_ground(from_takeoff, pilot):
    v = make_vehicle()  # MIS_TAKEOFF_ALT 2.5: moved to 2.0 m, inside circle's box
    assert v.preflight_check().trajectory == from_takeoff.fitness
    assert v.navigator.optimal.start_position == (0.0, 0.0, -TAKEOFF_ALT)
    assert v.params.set("MIS_TAKEOFF_ALT", 5.0) is None  # 3 m above the box: from the track start
    assert v.arm() is CommandResult.ACCEPTED  # the check at arming solves (here: takes from the cache) the new start
    assert v.navigator.optimal.start_position is None and v.navigator.optimal_check.trajectory == pilot.fitness
    assert v.commander.takeoff_altitude() == 5.0
    assert v.params.set("MIS_TAKEOFF_ALT", TAKEOFF_ALT) is None
    take_off(v)
    assert v.params.set("MIS_TAKEOFF_ALT", 1.0) is None
    first = v.navigator.optimal
    assert v.preflight_check().ok and v.navigator.optimal is first  # in the air the trajectory stays


def test_off_the_trajectory_holds(pilot):
    v = make_vehicle()
    take_off(v)
    v.start_mission()
    _, _, ok = fly(v, 20.0, lambda v: v.phase is Phase.OPTIMAL)
    assert ok
    fly(v, 0.5)
    state = v.state.copy()
    state[2] -= 2 * TRACK_LOST  # 2 m up, off the reference
    v.set_state(state)
    _, texts, _ = fly(v, 0.05)
    assert (Severity.WARNING, "optimal: 2.0 m off the trajectory: holding") in [(s, t) for _, s, t in texts]
    assert v.mode is FlightMode.HOLD and v.phase is Phase.HOLD


def test_refused_at_arming_without_a_trajectory(contract):
    v = make_vehicle(dataclasses.replace(contract, track=None), mission=load_track("circle"))
    check = v.preflight_check()
    assert not check.ok and check.reason.startswith("no track to fly")
    assert v.arm() is CommandResult.DENIED and not v.armed
    texts = [e for e in v.events if isinstance(e, StatusText)]
    assert texts[-1].severity is Severity.CRITICAL and texts[-1].text.startswith("arm refused, optimal preflight: ")
    # policy mode and auto mode keep their own checks (the optimal pilot is not consulted)
    assert v.params.set("HX_PILOT", 2) is None and v.arm() is CommandResult.ACCEPTED


def test_switching_to_optimal_checks_it_and_auto_never_solves(pilot):
    v = make_vehicle(HX_PILOT=0)
    assert v.preflight_check() is not None and v.navigator.optimal_check is None  # auto: the policy's check only
    assert v.params.set("HX_PILOT", 3) is None
    v.param_changed("HX_PILOT")  # as a PARAM_SET does
    check = v.navigator.optimal_check
    assert check is not None and check.ok and check.optimum == pilot.fitness and v.plan is None
    take_off(v)
    v.start_mission()
    assert v.plan.pilots == (Pilot.OPTIMAL,) * 4


def test_hx_pilot_range():
    store = ParamStore()
    assert store.set("HX_PILOT", 3) is None and store["HX_PILOT"] == 3
    assert store.set("HX_PILOT", 4) is not None and store["HX_PILOT"] == 3


@pytest.mark.integration
def test_sitl_optimal_pilot_over_mavlink(pilot, from_takeoff, tmp_path):
    """`hexsitl sitl --pilot optimal` raced by the pymavlink ground station, started with MIS_TAKEOFF_ALT at the
    takeoff altitude it flies (its persisted parameter file), so the trajectory starts at the takeoff point:
    MISSION_ITEM_REACHED in 12 s from the Mission command (the vehicle's first STATUSTEXT in Mission) against
    the optimal fitness."""
    pytest.importorskip("pymavlink")
    from hexsitl.sitl.ground_station import fly_mission

    log = tmp_path / "flight.jsonl"
    log.with_suffix(".params.toml").write_text(f"MIS_TAKEOFF_ALT = {TAKEOFF_ALT!r}\n")
    flight = fly_mission(PAPER_POLICY, gates=10_000, takeoff_alt=TAKEOFF_ALT, mission_s=13.0, timeout_s=120.0,
                         pilot="optimal", log=log)
    mission, race = flight.text_time(MISSION_START), flight.text_time(RACE_START)
    assert mission is not None and race is not None, flight.texts
    assert race - mission <= 0.02 + 1e-9  # no approach: heard within the same telemetry period
    assert (race, f"optimal: race start, {from_takeoff.fitness} in 12 s (optimum {pilot.fitness})") in flight.texts
    passed = flight.gates_within(mission, 12.0)
    assert passed >= 0.9 * pilot.fitness, (passed, pilot.fitness, flight.events)
    assert flight.gate_seqs[:4] == (0, 1, 2, 3)
    assert flight.landed and flight.disarmed and flight.exit_code == 0
    assert "handler errors 0" in (flight.sitl_summary or "")


@pytest.mark.slow
def test_optimal_race_in_realistic_physics():
    """The realistic optimum (motor lag, rotor drag; a 20 s solve) raced in-process from the hand-over:
    tests/fixtures/sitl_policy.onnx is the hexacopter on circle in realistic physics (103 of 103 measured)."""
    forget()
    onnx = OnnxPilot(Path(__file__).parent / "fixtures" / "sitl_policy.onnx")
    body, cfg = onnx.contract.airframe, onnx.contract.physics
    assert cfg.physics.value == "realistic"
    store = ParamStore()
    assert store.set("HX_PILOT", 3) is None and store.set("HX_MIS_LOOP", 1) is None
    v = Vehicle(Simulator(body, cfg), PositionController(body, cfg), store, pilot=onnx,
                mission=Mission.from_track(onnx.contract.track, Home()))
    check = v.preflight_check()
    assert check.ok and check.gates >= 0.95 * check.optimum
    take_off(v)
    assert v.start_mission() is CommandResult.ACCEPTED
    gates, texts, _ = fly(v, 20.0)
    race = next(t for t, _, text in texts if text.startswith(RACE_START))
    assert sum(race < t <= race + 12.0 + 1e-9 for t, _ in gates) >= 0.9 * check.optimum
