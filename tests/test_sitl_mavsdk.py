"""`hexsitl sitl` driven by MAVSDK-Python 4.x, as a PX4 user's app would drive PX4 SITL.

Discovery, health, typed parameters (int and float get/set, every integer parameter the vehicle
lists, type errors, an unknown name), mission upload/download equality, and the flow of
examples/mavsdk_mission.py at --speed max: a 4-waypoint mission around home that is not the
policy's track flown to 4/4 and finished, RTL, landed, disarmed. Then an undertrained policy:
refused at arming in policy mode (HX_PILOT = 1) with a reason, and the same mission flown by
the model-based pilot in auto mode.
"""

from __future__ import annotations

import asyncio
import importlib.util
import json
import math
from pathlib import Path

import pytest

pytest.importorskip("onnxruntime")
pytest.importorskip("pymavlink")
pytest.importorskip("mavsdk.asyncio")

from hexsitl.sitl.params import PARAMS, ParamType  # noqa: E402

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[1]
POLICY = ROOT / "tests" / "fixtures" / "sitl_policy.onnx"
UNDERTRAINED = ROOT / "tests" / "fixtures" / "sitl_policy_undertrained.onnx"


def _example():
    spec = importlib.util.spec_from_file_location("mavsdk_mission", ROOT / "examples" / "mavsdk_mission.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


mm = _example()


async def _session(policy, body, extra=()):
    """Start the vehicle at --speed max, connect MAVSDK, run `body(system)`, stop; (result, stderr)."""
    port = mm.free_port()
    extra = list(extra) if "--log-dir" in extra else [*extra, "--no-ulog"]  # no log/ in the tests' cwd
    proc = mm.start_vehicle(policy, port, "max", extra)
    mavsdk = None
    try:
        mavsdk, system = await mm.connect(port)
        result = await asyncio.wait_for(body(system), 240)
    finally:
        if mavsdk is not None:
            mavsdk.destroy()
        err = mm.stop_vehicle(proc)
    return result, err


def test_mavsdk_typed_params():
    from mavsdk.asyncio.plugins.param import ParamAsync, ParamError, ParamResult

    async def body(system):
        param = ParamAsync(system)
        seen = {}
        all_params = await param.get_all_params()
        seen["ints"] = {p.name: p.value for p in all_params.int_params}
        seen["floats"] = {p.name: p.value for p in all_params.float_params}
        seen["get_int"] = {name: await param.get_param_int(name) for name in seen["ints"]}
        seen["takeoff"] = await param.get_param_float("MIS_TAKEOFF_ALT")
        await param.set_param_float("MPC_XY_CRUISE", 3.0)
        seen["cruise"] = await param.get_param_float("MPC_XY_CRUISE")
        await param.set_param_int("HX_MIS_END", 2)
        seen["end"] = await param.get_param_int("HX_MIS_END")
        errors = {}
        for what, call in (("int of a float", lambda: param.get_param_int("MPC_XY_CRUISE")),
                           ("float of an int", lambda: param.get_param_float("HX_PILOT")),
                           ("set int of a float", lambda: param.set_param_int("MPC_XY_CRUISE", 1)),
                           ("unknown", lambda: param.get_param_float("HX_NO_SUCH"))):
            try:
                await call()
                errors[what] = None
            except ParamError as exc:
                errors[what] = exc.result
        seen["errors"] = errors
        seen["cruise_after"] = await param.get_param_float("MPC_XY_CRUISE")
        return seen

    seen, err = asyncio.run(_session(POLICY, body, ["--pilot", "model"]))
    ints = {p.name: p.default for p in PARAMS if p.type is ParamType.INT32} | {"HX_PILOT": 2}  # --pilot model
    floats = {p.name: p.default for p in PARAMS if p.type is ParamType.REAL32} | {"HX_SIM_SPEED": 0.0}  # --speed max
    assert seen["ints"] == ints and set(seen["floats"]) == set(floats)
    assert seen["get_int"] == ints  # get_param_int works for every integer parameter listed
    assert all(seen["floats"][k] == pytest.approx(v) for k, v in floats.items())
    assert seen["takeoff"] == pytest.approx(2.5) and seen["cruise"] == pytest.approx(3.0) and seen["end"] == 2
    assert seen["errors"]["int of a float"] == ParamResult.WRONG_TYPE
    assert seen["errors"]["float of an int"] == ParamResult.WRONG_TYPE
    assert seen["errors"]["set int of a float"] is not None and seen["cruise_after"] == pytest.approx(3.0)
    assert seen["errors"]["unknown"] in (ParamResult.DOES_NOT_EXIST, ParamResult.TIMEOUT)
    assert "handler errors 0" in err


def _check_flow(result, items, radius=1.0):
    sent = [(i.latitude_deg, i.longitude_deg, i.relative_altitude_m) for i in items]
    got = [(i.latitude_deg, i.longitude_deg, i.relative_altitude_m) for i in result["downloaded"]]
    assert len(got) == len(sent)
    for (a, b, c), (x, y, z) in zip(sent, got):  # as sent, to the 1e-7 degree of MISSION_ITEM_INT
        assert abs(a - x) <= 1.5e-7 and abs(b - y) <= 1.5e-7 and z == pytest.approx(c, abs=1e-4)
    assert [i.acceptance_radius_m for i in result["downloaded"]] == pytest.approx([radius] * len(items))
    assert result["progress"][-1] == (4, 4) and result["finished"] is True
    currents = [c for c, _ in result["progress"]]
    assert currents == sorted(currents) and set(currents) >= {1, 2, 3, 4}
    assert result["armed_after"] is False


def _pilots(log: Path) -> set:
    return {rec["pilot"] for rec in map(json.loads, log.read_text().splitlines()) if rec.get("pilot")}


def test_mavsdk_mission_not_the_track_rtl_land_disarm(tmp_path):
    items = mm.square_items()
    log = tmp_path / "flight.jsonl"
    result, err = asyncio.run(_session(POLICY, lambda system: mm.fly(system, items), ["--log", str(log)]))
    _check_flow(result, items)
    assert "handler errors 0" in err
    assert _pilots(log) == {"model-based"}  # the square's legs are longer than the policy's gate spacing
    events = [rec["event"] for rec in map(json.loads, log.read_text().splitlines()) if "event" in rec]
    assert any(e.startswith("leg 0: model-based") for e in events)
    assert any(e == "mission complete: hold" for e in events)
    assert any(e.startswith("mode RTL") for e in events) and events[-1].startswith("mode Hold armed False")


def test_mavsdk_policy_flies_its_own_track(tmp_path):
    """The policy's own gates sent as MAVSDK waypoints (yaw = gate heading): the policy flies them."""
    items = mm.track_items(POLICY)
    log = tmp_path / "flight.jsonl"
    result, err = asyncio.run(_session(POLICY, lambda system: mm.fly(system, items), ["--log", str(log)]))
    _check_flow(result, items, radius=1.0)
    assert "handler errors 0" in err
    assert _pilots(log) == {"policy", "model-based"}  # the PositionController brings it to the first gate
    events = [rec["event"] for rec in map(json.loads, log.read_text().splitlines()) if "event" in rec]
    assert "pilot auto: all legs policy" in events and "leg 0: policy" in events


def test_mavsdk_undertrained_policy_refused_then_flown_model_based(tmp_path):
    from mavsdk.asyncio.plugins.action import ActionAsync, ActionError
    from mavsdk.asyncio.plugins.param import ParamAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    items = mm.square_items()
    log = tmp_path / "flight.jsonl"

    async def body(system):
        param, action, telemetry = ParamAsync(system), ActionAsync(system), TelemetryAsync(system)
        texts = []

        async def listen():
            async for st in telemetry.subscribe_status_text():
                texts.append(st.text)
        listener = asyncio.ensure_future(listen())
        await param.set_param_int("HX_PILOT", 1)  # the policy flies, whatever the mission
        refused = None
        try:
            await action.arm()
        except ActionError as exc:
            refused = exc.result
        armed = await telemetry.armed()
        await param.set_param_int("HX_PILOT", 0)  # auto
        flow = await mm.fly(system, items)
        listener.cancel()
        return refused, armed, texts, flow

    (refused, armed, texts, flow), err = asyncio.run(_session(UNDERTRAINED, body, ["--log", str(log)]))
    assert refused is not None and refused.name in ("COMMAND_DENIED", "FAILED") and armed is False
    assert any(t.startswith("arm refused, preflight: ") for t in texts), texts
    assert any(t.startswith("preflight: ") and t.endswith("; model flies") for t in texts), texts
    _check_flow(flow, items)
    assert _pilots(log) == {"model-based"}
    assert "handler errors 0" in err
    assert math.isfinite(flow["times"]["disarmed"])


def test_mavsdk_flight_modes_and_log_download(tmp_path):
    """MAVSDK's PX4 flight-mode names for every mode flown, then its LogFiles plugin lists the flight's
    ULog and downloads it byte for byte (the messages of QGroundControl's Log Download)."""
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.log_files import LogFilesAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    logs = tmp_path / "log"
    out = tmp_path / "downloaded.ulg"

    async def body(system):
        action, telemetry = ActionAsync(system), TelemetryAsync(system)
        modes: list = []

        async def listen():
            async for mode in telemetry.subscribe_flight_mode():
                if not modes or modes[-1] != mode.name:
                    modes.append(mode.name)
        listener = asyncio.ensure_future(listen())
        await mm._first(telemetry.subscribe_health(), lambda h: h.is_global_position_ok, 30)
        await action.set_takeoff_altitude(2.0)
        await action.arm()
        await action.takeoff()
        await mm._first(telemetry.subscribe_flight_mode(), lambda m: m.name == "HOLD" and "TAKEOFF" in modes, 60)
        flow = await mm.fly(system, mm.square_items())  # MISSION, HOLD, RETURN_TO_LAUNCH
        await action.arm()
        await action.takeoff()
        await mm._first(telemetry.subscribe_flight_mode(), lambda m: m.name == "HOLD" and modes.count("TAKEOFF") > 1,
                        60)
        await action.land()
        await mm._first(telemetry.subscribe_armed(), lambda a: not a, 120)
        listener.cancel()
        files = LogFilesAsync(system)
        entries = await files.get_entries()
        async for _result, _progress in files.download_log_file(entries[-1], str(out)):
            pass
        return modes, flow, entries

    (modes, flow, entries), err = asyncio.run(_session(POLICY, body, ["--log-dir", str(logs)]))
    assert "handler errors 0" in err
    assert flow["finished"] is True
    for name in ("HOLD", "TAKEOFF", "MISSION", "RETURN_TO_LAUNCH", "LAND"):
        assert name in modes, modes
    written = sorted(logs.rglob("*.ulg"))
    assert len(entries) == len(written) == 2  # one log per arming: the mission flight, the hop
    assert [e.size_bytes for e in entries] == [p.stat().st_size for p in written]
    assert out.read_bytes() == written[-1].read_bytes()
