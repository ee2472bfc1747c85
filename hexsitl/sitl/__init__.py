"""MAVLink SITL vehicle: the simulated body and its ONNX policy, flown from real ground stations.

`hexsitl sitl` (cli/sitl_cmd.py) calls `build_server` (builder.py), which builds a `Server`
(server.py) around a `Vehicle` (vehicle.py). The files, by what they are:

- the vehicle: vehicle (the body, its setpoint ramp, events and the per-step `observer` hook),
  commander (arming, modes, failsafes, the Takeoff/Hold/Land/RTL phases), navigator (mission
  navigation: own-track geometry, entry point, leg plans, leg steps), modes (flight modes,
  the typed flight `Phase`, MAV_* enums), observer (`StepRecord`, what a flight recorder sees
  each step), events (what the vehicle reports), battery, ground (ground contact, setpoint
  ramp, attitude helpers), gates (gate passing);
- the pilots: leg_plan (who flies each mission leg, HX_PILOT), policy_pilot (the ONNX policy
  pilot), model_leg (a leg flown by the PositionController), preflight (the policy's check
  before arming);
- the mission: mission (mission items <-> gates), geo (NED <-> WGS-84 around home);
- MAVLink: mavlink (the dialect, loaded lazily; system and component ids), link (UDP links,
  frame parsing, signing), telemetry (messages and rates, the PX4 identity), commands
  (COMMAND_LONG/INT), mission_protocol (upload/download/clear), params (typed parameter store
  and protocol), log_protocol (log download, as PX4 serves it);
- the process: server (the loop), builder (assembles a server from the CLI's choices),
  recorder (the ULog flight recorder: a PX4-style .ulg per armed flight, on the observer hook),
  flightlog (JSON-lines flight log), status (the terminal status line), ground_station (the
  ground-station client the demo, the tests and the examples fly with).

Everything MAVLink is imported lazily through `hexsitl.sitl.mavlink.dialect()`.
"""

from __future__ import annotations

from hexsitl.lazy import lazy_getattr

_LAZY = {
    "Home": "hexsitl.sitl.geo:Home",
    "Vehicle": "hexsitl.sitl.vehicle:Vehicle",
    "Commander": "hexsitl.sitl.commander:Commander",
    "Navigator": "hexsitl.sitl.navigator:Navigator",
    "StepRecord": "hexsitl.sitl.observer:StepRecord",
    "UlogRecorder": "hexsitl.sitl.recorder:UlogRecorder",
    "LogProtocol": "hexsitl.sitl.log_protocol:LogProtocol",
    "Server": "hexsitl.sitl.server:Server",
    "ServerConfig": "hexsitl.sitl.server:ServerConfig",
    "OnnxPilot": "hexsitl.sitl.policy_pilot:OnnxPilot",
    "FlightMode": "hexsitl.sitl.modes:FlightMode",
    "Phase": "hexsitl.sitl.modes:Phase",
    "PilotMode": "hexsitl.sitl.leg_plan:PilotMode",
    "build_server": "hexsitl.sitl.builder:build_server",
}

__all__ = sorted(_LAZY)


__getattr__ = lazy_getattr("hexsitl.sitl", _LAZY, globals())
