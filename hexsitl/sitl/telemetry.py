"""Telemetry of the SITL vehicle: MAVLink message builders and a per-link stream scheduler.

Default rates follow PX4 SITL (position and attitude at 50 Hz, heartbeat and status at 1 Hz).
Rates are counted in simulated time, so a lockstep run at N x real time sees the same messages
per simulated second, with two wall-clock guards: a stream is sent at least at its nominal rate
in wall time (a slow simulation never lets a ground station's link time out) and at most at
`WALL_RATE_CAP` x its nominal rate (a `--speed max` run does not flood a ground station).
"""

from __future__ import annotations

import math

import numpy as np

from hexsitl.sitl.mavlink import dialect
from hexsitl.sitl.modes import FlightMode

WALL_RATE_CAP = 5.0
MAV_TYPE_HEXAROTOR = 13
#: the vehicle identifies as PX4: ground stations pick their PX4 plugin (mode names, parameter
#: groups, log download) by this field, and the vehicle speaks PX4's conventions (custom modes,
#: bytewise INT32 parameters, its log protocol)
MAV_AUTOPILOT_PX4 = 12
#: the PX4 release whose MAVLink conventions the vehicle follows: AUTOPILOT_VERSION's
#: flight_sw_version (hexsitl's own version goes in middleware_sw_version)
PX4_VERSION = (1, 15, 0)
FIRMWARE_VERSION_TYPE_OFFICIAL = 255
# MAV_SYS_STATUS_SENSOR bits: 3D gyro, accel, mag, abs pressure, GPS, angular rate / attitude /
# yaw / z / xy control, motor outputs, AHRS, battery, pre-arm check
SENSORS = 0x1 | 0x2 | 0x4 | 0x8 | 0x20 | 0x400 | 0x800 | 0x1000 | 0x2000 | 0x4000 | 0x8000 | 0x200000 | 0x2000000
PREARM = 0x10000000
#: MAV_PROTOCOL_CAPABILITY bits of what the vehicle really does: MISSION_FLOAT (1, MISSION_ITEM),
#: MISSION_INT (4), COMMAND_INT (8), PARAM_ENCODE_BYTEWISE (16: INT32 parameters travel as their
#: four bytes in the float field, as PX4 sends them) and MAVLINK2 (8192). Not PARAM_FLOAT (2:
#: every parameter a plain float; PX4 does not set it either), FTP, fence, rally or offboard
#: setpoints: the vehicle has none of them.
CAPABILITIES = 1 | 4 | 8 | 16 | 8192

DEFAULT_RATES = {  # message name -> Hz
    "HEARTBEAT": 1.0, "SYS_STATUS": 1.0, "EXTENDED_SYS_STATE": 1.0, "BATTERY_STATUS": 1.0,
    "SYSTEM_TIME": 1.0, "MISSION_CURRENT": 1.0, "HOME_POSITION": 0.5, "GPS_RAW_INT": 5.0,
    "VFR_HUD": 4.0, "SERVO_OUTPUT_RAW": 10.0, "ATTITUDE": 50.0, "ATTITUDE_QUATERNION": 50.0,
    "LOCAL_POSITION_NED": 50.0, "GLOBAL_POSITION_INT": 50.0,
}


def pack_version(major: int, minor: int, patch: int, kind: int = FIRMWARE_VERSION_TYPE_OFFICIAL) -> int:
    """A version as PX4 packs it into AUTOPILOT_VERSION: major << 24 | minor << 16 | patch << 8 | type
    (FIRMWARE_VERSION_TYPE: 0 dev, 64 alpha, 128 beta, 192 rc, 255 official)."""
    return (int(major) & 0xFF) << 24 | (int(minor) & 0xFF) << 16 | (int(patch) & 0xFF) << 8 | int(kind) & 0xFF


def message_id(name: str) -> int:
    return getattr(dialect(), f"MAVLINK_MSG_ID_{name}")


class Streams:
    """Which telemetry messages are due on one link, with SET_MESSAGE_INTERVAL overrides."""

    def __init__(self, rates: dict | None = None):
        self.default = {message_id(k): v for k, v in (rates or DEFAULT_RATES).items()}
        self.period = {k: 1.0 / v for k, v in self.default.items()}
        self.next_sim: dict = {}
        self.last_wall: dict = {}

    def set_interval(self, msg_id: int, interval_us: float, buildable) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL: -1 stops, 0 restores the default, > 0 sets microseconds."""
        if msg_id not in self.default and msg_id not in buildable:
            return False
        if interval_us == 0:
            if msg_id in self.default:
                self.period[msg_id] = 1.0 / self.default[msg_id]
            else:
                self.period.pop(msg_id, None)
        elif interval_us < 0:
            self.period.pop(msg_id, None)
        elif math.isfinite(interval_us):
            self.period[msg_id] = max(interval_us * 1e-6, 1e-3)
        else:
            return False
        self.next_sim.pop(msg_id, None)
        return True

    def interval_us(self, msg_id: int) -> int:
        p = self.period.get(msg_id)
        return -1 if p is None else int(round(p * 1e6))

    def due(self, sim_t: float, wall_t: float) -> list:
        out = []
        for msg_id, period in self.period.items():
            nxt = self.next_sim.get(msg_id, sim_t)
            last = self.last_wall.get(msg_id, -math.inf)
            since = wall_t - last
            if (sim_t >= nxt and since >= period / WALL_RATE_CAP) or since >= period:
                out.append(msg_id)
                self.next_sim[msg_id] = sim_t + period if sim_t - nxt > period else nxt + period
                self.last_wall[msg_id] = wall_t
        return out


class Telemetry:
    """Builds telemetry messages from a Vehicle and its Home.

    `build(msg_id)` returns the message or None for messages it cannot build. AUTOPILOT_VERSION
    carries PX4_VERSION as flight_sw_version, `version` (hexsitl's) as middleware_sw_version, both
    packed as PX4 packs them (`pack_version`), and `uid`.
    """

    def __init__(self, vehicle, home, uid: int = 0, version: tuple = (0, 1, 0)):
        self.v, self.home, self.uid = vehicle, home, int(uid) & 0xFFFFFFFFFFFFFFFF
        self.m = dialect()
        self.sw_version = pack_version(*PX4_VERSION)
        self.middleware_version = pack_version(*version[:3])
        self.boot_unix = None
        names = ["HEARTBEAT", "SYS_STATUS", "EXTENDED_SYS_STATE", "BATTERY_STATUS", "SYSTEM_TIME",
                 "MISSION_CURRENT", "HOME_POSITION", "GPS_RAW_INT", "VFR_HUD", "SERVO_OUTPUT_RAW",
                 "ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT",
                 "AUTOPILOT_VERSION"]
        self.builders = {message_id(n): getattr(self, "_" + n.lower()) for n in names}

    def build(self, msg_id: int):
        fn = self.builders.get(msg_id)
        return fn() if fn is not None else None

    # ---- helpers ------------------------------------------------------------------------------
    @property
    def boot_ms(self) -> int:
        return int(self.v.time * 1000) & 0xFFFFFFFF

    @property
    def usec(self) -> int:
        return int(self.v.time * 1e6)

    def base_mode(self) -> int:
        flags = 1 | 4 | 8 | 16  # custom mode, auto, guided, stabilize
        return flags | (128 if self.v.armed else 0)

    def system_status(self) -> int:
        if self.v.terminated:
            return 8  # MAV_STATE_FLIGHT_TERMINATION
        return 4 if self.v.armed else 3  # ACTIVE / STANDBY

    def mission_state(self) -> int:
        v = self.v
        if v.mission is None:
            return 1
        return {"not started": 2, "complete": 5}.get(v.mission_state, 3 if v.mode is FlightMode.MISSION else 4)

    # ---- builders -----------------------------------------------------------------------------
    def _heartbeat(self):
        return self.m.MAVLink_heartbeat_message(MAV_TYPE_HEXAROTOR, MAV_AUTOPILOT_PX4, self.base_mode(),
                                                self.v.mode.custom_mode, self.system_status(), 3)

    def _sys_status(self):
        b = self.v.battery.state
        health = SENSORS | (0 if self.v.terminated else PREARM)
        return self.m.MAVLink_sys_status_message(SENSORS | PREARM, SENSORS | PREARM, health, 100,
                                                 int(b.voltage * 1000), int(b.current * 100),
                                                 int(round(b.remaining * 100)), 0, 0, 0, 0, 0, 0)

    def _extended_sys_state(self):
        return self.m.MAVLink_extended_sys_state_message(0, int(self.v.landed_state))

    def _battery_status(self):
        b = self.v.battery.state
        cells = [min(int(b.cell_voltage * 1000), 65534)] * self.v.battery.config.cells
        cells = (cells + [65535] * 10)[:10]
        left = int(min(b.time_remaining, 2**31 - 1))
        return self.m.MAVLink_battery_status_message(0, 0, 1, 32767, cells, int(b.current * 100),
                                                     int(b.consumed_mah), -1, int(round(b.remaining * 100)),
                                                     left, 1)

    def _system_time(self):
        import time

        return self.m.MAVLink_system_time_message(int(time.time() * 1e6), self.boot_ms)

    def _mission_current(self):
        v = self.v
        total = len(v.mission.items) if v.mission is not None else 0
        mode = 1 if v.mode is FlightMode.MISSION else 2
        return self.m.MAVLink_mission_current_message(v.target_seq, total, self.mission_state(), mode)

    def _home_position(self):
        lat, lon, alt = self.home.to_int(np.zeros(3))
        return self.m.MAVLink_home_position_message(lat, lon, alt, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0, self.usec)

    def _gps_raw_int(self):
        pos, vel = self.v.kin[0], self.v.kin[1]
        lat, lon, alt = self.home.to_int(pos)
        ground = float(np.hypot(vel[0], vel[1]))
        cog = int(math.degrees(math.atan2(vel[1], vel[0])) % 360 * 100) if ground > 0.2 else 65535
        return self.m.MAVLink_gps_raw_int_message(self.usec, 3, lat, lon, alt, 80, 120, int(ground * 100),
                                                  cog, 12, alt, 300, 400, 200, 500, 0)

    def _vfr_hud(self):
        pos, vel, euler, _ = self.v.kin
        ground = float(np.hypot(vel[0], vel[1]))
        heading = int(round(math.degrees(euler[2]))) % 360
        throttle = int(round(100 * float(np.mean(self.v.commands)))) if self.v.armed else 0
        return self.m.MAVLink_vfr_hud_message(ground, ground, heading, throttle, self.home.alt - pos[2], -vel[2])

    def _servo_output_raw(self):
        pwm = [int(1000 + 1000 * float(np.clip(u, 0, 1))) if self.v.armed else 900 for u in self.v.commands[:16]]
        pwm = (pwm + [0] * 16)[:16]
        return self.m.MAVLink_servo_output_raw_message(self.usec & 0xFFFFFFFF, 0, *pwm)

    def _attitude(self):
        _, _, e, r = self.v.kin
        return self.m.MAVLink_attitude_message(self.boot_ms, e[0], e[1], e[2], r[0], r[1], r[2])

    def _attitude_quaternion(self):
        q, r = self.v.quaternion, self.v.kin[3]
        return self.m.MAVLink_attitude_quaternion_message(self.boot_ms, q[0], q[1], q[2], q[3], r[0], r[1], r[2],
                                                          [0.0, 0.0, 0.0, 0.0])

    def _local_position_ned(self):
        p, v, _, _ = self.v.kin
        return self.m.MAVLink_local_position_ned_message(self.boot_ms, p[0], p[1], p[2], v[0], v[1], v[2])

    def _global_position_int(self):
        p, v, e, _ = self.v.kin
        lat, lon, alt = self.home.to_int(p)
        hdg = int(round(math.degrees(e[2]) * 100)) % 36000
        cm = [int(np.clip(round(x * 100), -32767, 32767)) for x in v]
        return self.m.MAVLink_global_position_int_message(self.boot_ms, lat, lon, alt, int(round(-p[2] * 1000)),
                                                          cm[0], cm[1], cm[2], hdg)

    def _autopilot_version(self):
        return self.m.MAVLink_autopilot_version_message(CAPABILITIES, self.sw_version, self.middleware_version, 0, 0,
                                                        [0] * 8, [0] * 8,
                                                        [0] * 8, 0, 0, self.uid, [0] * 18)

    def status_text(self, severity: int, text: str):
        data = text.encode("ascii", errors="replace")[:50]
        return self.m.MAVLink_statustext_message(int(severity), data)

    def item_reached(self, seq: int):
        return self.m.MAVLink_mission_item_reached_message(int(seq))


__all__ = ["DEFAULT_RATES", "Streams", "Telemetry", "message_id"]
