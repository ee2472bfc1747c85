"""MAVLink SITL vehicle: the simulated body and its ONNX policy, flown from real ground stations.

`hexsitl sitl` (cli/sitl_cmd.py) builds a `Server` (server.py) around a `Vehicle` (vehicle.py).
Modules: geo (NED <-> WGS-84 around home), battery, params (typed parameter store and
protocol), mission (mission items <-> gates), mission_protocol (upload/download/clear), gates
(gate passing), modes (PX4 custom modes, phases), pilot (ONNX policy), pilots (who flies each
mission leg), model_leg (a leg flown by the PositionController), preflight (the policy's
check before arming), telemetry (messages and rates),
link (UDP links, frame parsing, signing), commands (COMMAND_LONG/INT), status (status line).
Everything MAVLink is imported lazily through `hexsitl.sitl.mavlink.dialect()`.
"""

from __future__ import annotations

from hexsitl.lazy import lazy_getattr

_LAZY = {
    "Home": "hexsitl.sitl.geo:Home",
    "Vehicle": "hexsitl.sitl.vehicle:Vehicle",
    "Server": "hexsitl.sitl.server:Server",
    "ServerConfig": "hexsitl.sitl.server:ServerConfig",
    "OnnxPilot": "hexsitl.sitl.pilot:OnnxPilot",
    "PolicyInfo": "hexsitl.sitl.pilot:PolicyInfo",
    "FlightMode": "hexsitl.sitl.modes:FlightMode",
    "PilotMode": "hexsitl.sitl.pilots:PilotMode",
    "build_server": "hexsitl.sitl.builder:build_server",
}

__all__ = sorted(_LAZY)


__getattr__ = lazy_getattr("hexsitl.sitl", _LAZY, globals())
