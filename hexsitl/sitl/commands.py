"""MAVLink commands (COMMAND_LONG / COMMAND_INT) of the SITL vehicle: each one gets a COMMAND_ACK.

`handle(ctx, msg)` -> (MAV_RESULT, extra messages to send after the ACK). Unknown commands are
MAV_RESULT_UNSUPPORTED. Positions of COMMAND_LONG are AMSL altitudes as PX4 reads them
(MAV_CMD_NAV_TAKEOFF param7 = home altitude + climb); COMMAND_INT uses its frame field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hexsitl.sitl.modes import PX4_MANUAL_MAIN, CommandResult, FlightMode, Severity

FORCE_MAGIC = 21196  # param2 of MAV_CMD_COMPONENT_ARM_DISARM that forces it
RELATIVE_FRAMES = (3, 6)  # MAV_FRAME_GLOBAL_RELATIVE_ALT(_INT)


@dataclass(frozen=True)
class Args:
    """The seven parameters of a command; for COMMAND_INT x, y are 1e-7 degrees and `frame` is set."""

    p: tuple
    frame: int | None = None
    is_int: bool = False

    def __getitem__(self, i: int) -> float:  # 1-based like the MAVLink spec
        return self.p[i - 1]


def _args(msg) -> Args:
    if msg.get_type() == "COMMAND_INT":
        return Args((msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z), int(msg.frame), True)
    return Args((msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7))


def _altitude(ctx, a: Args, value: float) -> float:
    """Metres above home of an altitude parameter."""
    if not math.isfinite(value):
        return math.nan
    if a.is_int and a.frame in RELATIVE_FRAMES:
        return value
    return value - ctx.home.alt


def _position(ctx, a: Args):
    """NED (3,) of a (lat, lon, alt) in params 5-7, or None when it is not given."""
    if a.is_int:
        lat, lon = a[5] / 1e7, a[6] / 1e7
    else:
        lat, lon = a[5], a[6]
    if not (math.isfinite(lat) and math.isfinite(lon)) or (lat == 0 and lon == 0):
        return None
    if abs(lat) > 90 or abs(lon) > 180:
        return None
    alt = _altitude(ctx, a, a[7])
    ned = ctx.home.to_ned(lat, lon, ctx.home.alt + (alt if math.isfinite(alt) else -ctx.vehicle.kin[0][2]))
    return ned


def arm_disarm(ctx, a):
    if a[1] == 1:
        return ctx.vehicle.arm(), []
    if a[1] == 0:
        return ctx.vehicle.disarm(force=a[2] == FORCE_MAGIC), []
    return CommandResult.DENIED, []


def takeoff(ctx, a):
    alt = _altitude(ctx, a, a[7])
    return ctx.vehicle.takeoff(None if math.isnan(alt) else alt), []


def set_mode(ctx, a):
    if not (math.isfinite(a[1]) and math.isfinite(a[2]) and math.isfinite(a[3])) or not int(a[1]) & 1:
        return CommandResult.DENIED, []
    main, sub = int(a[2]), int(a[3])
    if main > 0xFF and sub == 0:  # ArduPilot style (MAVProxy, mavutil.set_mode_apm): param2 = custom_mode
        main, sub = (main >> 16) & 0xFF, (main >> 24) & 0xFF
    return apply_mode(ctx, main, sub), []


def apply_mode(ctx, main: int, sub: int) -> CommandResult:
    """Switch to PX4 mode (main, sub); sub 0 of AUTO means Hold (AUTO.LOITER)."""
    v = ctx.vehicle
    mode = FlightMode.from_main_sub(main, sub if sub else 3)
    if mode is None:
        name = PX4_MANUAL_MAIN.get(main, f"{main}/{sub}")
        v.say(Severity.WARNING, f"mode {name} not available: it needs a pilot")
        return CommandResult.DENIED
    return {FlightMode.TAKEOFF: lambda: v.takeoff(None), FlightMode.HOLD: v.hold,
            FlightMode.MISSION: v.start_mission, FlightMode.RTL: v.rtl, FlightMode.LAND: v.land}[mode]()


def mission_start(ctx, a):
    first = int(a[1]) if math.isfinite(a[1]) and a[1] > 0 else None
    return ctx.vehicle.start_mission(first), []


def set_mission_current(ctx, a):
    if not math.isfinite(a[1]) or a[1] < 0:
        return CommandResult.DENIED, []
    ok = ctx.vehicle.set_current(int(a[1]))
    return (CommandResult.ACCEPTED if ok else CommandResult.DENIED), []


def reposition(ctx, a):
    ned = _position(ctx, a)
    if ned is None or math.hypot(ned[0], ned[1]) > ctx.vehicle.params["HX_WORLD_RAD"]:
        return CommandResult.DENIED, []
    return ctx.vehicle.hold(goal=ned), []


def pause_continue(ctx, a):
    v = ctx.vehicle
    if a[1] == 0:
        return v.hold(), []
    if a[1] == 1:
        return v.start_mission(), []
    return CommandResult.DENIED, []


def reboot(ctx, a):
    if a[1] != 1:
        return CommandResult.UNSUPPORTED, []
    return ctx.vehicle.reboot(), []


def request_message(ctx, a):
    if not math.isfinite(a[1]) or not 0 <= a[1] < 2**24:
        return CommandResult.DENIED, []
    msg = ctx.telemetry.build(int(a[1]))
    return (CommandResult.ACCEPTED, [msg]) if msg is not None else (CommandResult.UNSUPPORTED, [])


def set_message_interval(ctx, a):
    if not (math.isfinite(a[1]) and 0 <= a[1] < 2**24 and math.isfinite(a[2])):
        return CommandResult.DENIED, []
    ok = ctx.streams.set_interval(int(a[1]), a[2], ctx.telemetry.builders)
    return (CommandResult.ACCEPTED if ok else CommandResult.UNSUPPORTED), []


def get_message_interval(ctx, a):
    if not (math.isfinite(a[1]) and 0 <= a[1] < 2**24):
        return CommandResult.DENIED, []
    msg_id = int(a[1])
    reply = ctx.telemetry.m.MAVLink_message_interval_message(msg_id, ctx.streams.interval_us(msg_id))
    return CommandResult.ACCEPTED, [reply]


def _send(name):
    def handler(ctx, a):
        return CommandResult.ACCEPTED, [ctx.telemetry.build(ctx.telemetry.m.__dict__[f"MAVLINK_MSG_ID_{name}"])]
    return handler


HANDLERS = {
    400: arm_disarm,  # MAV_CMD_COMPONENT_ARM_DISARM
    22: takeoff,  # MAV_CMD_NAV_TAKEOFF
    21: lambda ctx, a: (ctx.vehicle.land(), []),  # MAV_CMD_NAV_LAND
    20: lambda ctx, a: (ctx.vehicle.rtl(), []),  # MAV_CMD_NAV_RETURN_TO_LAUNCH
    17: lambda ctx, a: (ctx.vehicle.hold(), []),  # MAV_CMD_NAV_LOITER_UNLIM
    176: set_mode,  # MAV_CMD_DO_SET_MODE
    300: mission_start,  # MAV_CMD_MISSION_START
    224: set_mission_current,  # MAV_CMD_DO_SET_MISSION_CURRENT
    192: reposition,  # MAV_CMD_DO_REPOSITION
    193: pause_continue,  # MAV_CMD_DO_PAUSE_CONTINUE
    246: reboot,  # MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN
    512: request_message,  # MAV_CMD_REQUEST_MESSAGE
    511: set_message_interval,  # MAV_CMD_SET_MESSAGE_INTERVAL
    510: get_message_interval,  # MAV_CMD_GET_MESSAGE_INTERVAL
    520: _send("AUTOPILOT_VERSION"),  # MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
    410: _send("HOME_POSITION"),  # MAV_CMD_GET_HOME_POSITION
}


def handle(ctx, msg):
    """(result, replies) of a COMMAND_LONG or COMMAND_INT message."""
    fn = HANDLERS.get(int(msg.command))
    if fn is None:
        return CommandResult.UNSUPPORTED, []
    a = _args(msg)
    if any(isinstance(x, float) and math.isinf(x) for x in a.p):
        return CommandResult.DENIED, []
    result, replies = fn(ctx, a)
    return CommandResult(int(result)), [r for r in replies if r is not None]
