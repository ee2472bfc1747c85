"""PX4-style flight logs of hexsitl flights: one sample of the vehicle per call, or a whole simulated trajectory.

`FlightLogger` writes the topics of `hexsitl.ulog_topics` through a `ULogWriter`: the info PX4's
tools read (sys_name, ver_sw, ver_hw, time_ref_utc), the parameters (typed: int32 for ints,
float otherwise), one message per topic per logged sample (at most `rate_hz` per simulated
second), events as logged strings and parameter changes in flight. `trajectory_to_ulog` turns
a simulated state array (the evaluation flight, for example) into such a file without a SITL
vehicle.

Frames: hexsitl's world frame is NED about home and its body frame FRD, as PX4's; positions,
velocities and body rates are logged unchanged. Realistic physics' quaternion (w, x, y, z, body
to world) is PX4's q as it is; paper physics' ZYX Euler angles are converted to it. Latitude,
longitude and altitude come from the NED position through the home position (`Home`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hexsitl.env.starts import euler_to_quat
from hexsitl.errors import ConfigError, FileFormatError
from hexsitl.models.airframe import Airframe
from hexsitl.sitl.battery import Battery, BatteryConfig, BatteryState
from hexsitl.sitl.geo import Home
from hexsitl.tomlio import tomllib
from hexsitl.tracks.track import Track
from hexsitl.ulog import LogLevel, ULogWriter
from hexsitl.ulog_topics import (
    MAV_TYPES,
    MAX_MOTORS,
    TOPICS,
    VEHICLE_TYPE_ROTARY_WING,
    ArmingState,
    NavState,
    Pilot,
)

_NAN3 = (math.nan,) * 3
#: info keys (char[]) holding the body (JSON: name, propeller, genome) and the track (its TOML file)
INFO_AIRFRAME = "hexsitl_airframe"
INFO_TRACK = "hexsitl_track"


@dataclass(frozen=True)
class Sample:
    """One logged instant of the vehicle.

    t: s of flight time; position, velocity: (3,) NED m, m/s; quaternion: (4,) w, x, y, z, body FRD
    to NED; rates: (3,) FRD rad/s; commands: (n,) normalised thrust U; acceleration: (3,) NED m/s^2
    (zeros where unknown); setpoints (None = none): position (3,) NED m, attitude (4,), rates (3,)
    rad/s; battery: a BatteryState (hexsitl.sitl.battery) or None.
    """

    t: float
    position: np.ndarray
    velocity: np.ndarray
    quaternion: np.ndarray
    rates: np.ndarray
    commands: np.ndarray
    armed: bool = True
    nav_state: NavState = NavState.AUTO_MISSION
    pilot: Pilot = Pilot.NONE
    target_gate: int = -1
    gates_passed: int = 0
    acceleration: np.ndarray = field(default_factory=lambda: np.zeros(3))
    position_setpoint: np.ndarray | None = None
    attitude_setpoint: np.ndarray | None = None
    rates_setpoint: np.ndarray | None = None
    battery: BatteryState | None = None


def _us(t: float) -> int:
    return int(round(t * 1e6))


class FlightLogger:
    """Writes PX4 topics of one flight to a ULog file.

    Args:
        path: the .ulg file to create.
        n_rotors: rotors of the body (actuator_motors fills that many slots, NaN after).
        home: the home position (origin of NED); default `Home()`.
        parameters: name -> int | float, written as the initial parameters.
        rate_hz: most samples per second of flight time (<= 0: every sample).
        sys_name, ver_sw, ver_hw: info fields; utc_start: UTC seconds (Unix) at flight time 0, for
            vehicle_gps_position.time_utc_usec (which Flight Review dates the log by); None: 0.
        flush_period: seconds of flight time between writes to disk (see ULogWriter).
        airframe, track: written as info (INFO_AIRFRAME, INFO_TRACK), so that a replay of the log
            draws the right body and gates (`read_body_and_track`).
    """

    def __init__(self, path, n_rotors: int, *, home: Home | None = None, parameters: dict | None = None,
                 rate_hz: float = 50.0, sys_name: str = "hexsitl", ver_sw: str = "", ver_hw: str = "SITL",
                 utc_start: int | None = None, flush_period: float = 0.2, start_us: int = 0,
                 airframe=None, track=None):
        if not 1 <= int(n_rotors) <= MAX_MOTORS:
            raise ConfigError(f"a ULog flight log holds 1 to {MAX_MOTORS} motors, got {n_rotors}")
        self.n_rotors = int(n_rotors)
        self.home = home if home is not None else Home()
        self.period_us = _us(1.0 / rate_hz) if rate_hz > 0 else 0
        self._next_us: int | None = None
        self._armed_us = 0
        self._nav: tuple[int, int] | None = None  # (nav_state, since us)
        self.writer = ULogWriter(path, start_us, flush_period=flush_period)
        w = self.writer
        w.info("sys_name", sys_name)
        w.info("ver_hw", ver_hw)
        if ver_sw:
            w.info("ver_sw", ver_sw)
        w.info("time_ref_utc", 0, "int32_t")  # the log's local time is UTC
        if airframe is not None:
            w.info(INFO_AIRFRAME, json.dumps({"name": airframe.name, "propeller": airframe.propeller.name,
                                              "genome": np.asarray(airframe.genome).tolist()}))
        if track is not None:
            w.info(INFO_TRACK, track.to_toml())
        for name, value in (parameters or {}).items():
            w.parameter(name, value)
        for topic in TOPICS.values():
            w.add_format(topic.name, topic.fields)
        self.ids = {name: w.subscribe(name) for name in TOPICS}
        self._mav_type = MAV_TYPES.get(self.n_rotors, 13)  # others: hexarotor, as the SITL says
        self._utc_us = None if utc_start is None else _us(utc_start)

    @property
    def path(self) -> Path:
        return self.writer.path

    def sample(self, s: Sample) -> bool:
        """Log `s` unless it comes sooner than 1 / rate_hz after the last one; True if logged."""
        ts = _us(s.t)
        if self._next_us is not None and ts < self._next_us:
            return False
        self._next_us = ts + self.period_us
        self._write(ts, s)
        return True

    def event(self, t: float, text: str, level: int = LogLevel.INFO) -> None:
        """A logged string (STATUSTEXT, gate passed, mode change) at flight time t."""
        self.writer.log(_us(t), text, level)

    def param_changed(self, t: float, name: str, value) -> None:
        self.writer.change_parameter(_us(t), name, value)

    def close(self) -> None:
        self.writer.close()

    def __enter__(self) -> FlightLogger:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- one sample, every topic ------------------------------------------------------------------
    def _write(self, ts: int, s: Sample) -> None:
        w, ids = self.writer, self.ids
        pos, vel = np.asarray(s.position, float), np.asarray(s.velocity, float)
        q = np.asarray(s.quaternion, float)
        q = q / np.linalg.norm(q)
        rates, acc = np.asarray(s.rates, float), np.asarray(s.acceleration, float)
        w.write(ids["vehicle_attitude"], {"timestamp": ts, "timestamp_sample": ts, "q": q,
                                          "delta_q_reset": (0.0,) * 4, "quat_reset_counter": 0})
        w.write(ids["vehicle_angular_velocity"], {"timestamp": ts, "timestamp_sample": ts, "xyz": rates,
                                                  "xyz_derivative": (0.0,) * 3})
        heading = math.atan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] ** 2 + q[3] ** 2))
        w.write(ids["vehicle_local_position"], {
            "timestamp": ts, "timestamp_sample": ts, "xy_valid": True, "z_valid": True, "v_xy_valid": True,
            "v_z_valid": True, "x": pos[0], "y": pos[1], "z": pos[2], "vx": vel[0], "vy": vel[1], "vz": vel[2],
            "ax": acc[0], "ay": acc[1], "az": acc[2], "heading": heading, "xy_global": True, "z_global": True,
            "ref_timestamp": 0, "ref_lat": self.home.lat, "ref_lon": self.home.lon, "ref_alt": self.home.alt,
            "eph": 0.0, "epv": 0.0})
        if s.position_setpoint is not None:
            sp = np.asarray(s.position_setpoint, float)
            w.write(ids["vehicle_local_position_setpoint"], {
                "timestamp": ts, "x": sp[0], "y": sp[1], "z": sp[2], "vx": math.nan, "vy": math.nan,
                "vz": math.nan, "acceleration": _NAN3, "thrust": _NAN3, "yaw": math.nan, "yawspeed": math.nan})
        if s.attitude_setpoint is not None:
            w.write(ids["vehicle_attitude_setpoint"], {"timestamp": ts, "yaw_sp_move_rate": 0.0,
                                                       "q_d": np.asarray(s.attitude_setpoint, float),
                                                       "thrust_body": _NAN3})
        if s.rates_setpoint is not None:
            r = np.asarray(s.rates_setpoint, float)
            w.write(ids["vehicle_rates_setpoint"], {"timestamp": ts, "roll": r[0], "pitch": r[1], "yaw": r[2],
                                                    "thrust_body": _NAN3, "reset_integral": False})
        u = np.full(MAX_MOTORS, math.nan)
        cmd = np.asarray(s.commands, float)
        if cmd.shape != (self.n_rotors,):
            raise ConfigError(f"a sample of this log needs {self.n_rotors} motor commands, got {cmd.shape}")
        u[: self.n_rotors] = cmd
        w.write(ids["actuator_motors"], {"timestamp": ts, "timestamp_sample": ts, "reversible_flags": 0,
                                         "control": u})
        nav = int(s.nav_state)
        if self._nav is None or self._nav[0] != nav:
            self._nav = (nav, ts)
        if not s.armed:
            self._armed_us = 0
        elif not self._armed_us:
            self._armed_us = max(ts, 1)
        w.write(ids["vehicle_status"], {
            "timestamp": ts, "armed_time": self._armed_us, "takeoff_time": self._armed_us,
            "arming_state": int(ArmingState.ARMED if s.armed else ArmingState.DISARMED), "nav_state": nav,
            "nav_state_timestamp": self._nav[1], "vehicle_type": VEHICLE_TYPE_ROTARY_WING,
            "system_type": self._mav_type, "system_id": 1, "component_id": 1, "failsafe": False})
        lat, lon, alt = self.home.to_global(pos)
        speed_h = float(math.hypot(vel[0], vel[1]))
        w.write(ids["vehicle_gps_position"], {
            "timestamp": ts, "timestamp_sample": ts, "latitude_deg": lat, "longitude_deg": lon,
            "altitude_msl_m": alt, "time_utc_usec": 0 if self._utc_us is None else self._utc_us + ts,
            "lat": int(round(lat * 1e7)), "lon": int(round(lon * 1e7)),
            "alt": int(round(alt * 1000)), "eph": 0.0, "epv": 0.0, "vel_m_s": speed_h, "vel_n_m_s": vel[0],
            "vel_e_m_s": vel[1], "vel_d_m_s": vel[2], "cog_rad": math.atan2(vel[1], vel[0]),
            "vel_ned_valid": True, "fix_type": 3, "satellites_used": 12})
        w.write(ids["vehicle_global_position"], {"timestamp": ts, "timestamp_sample": ts, "lat": lat, "lon": lon,
                                                 "alt": alt, "eph": 0.0, "epv": 0.0, "lat_lon_valid": True,
                                                 "alt_valid": True})
        b = s.battery
        if b is not None:
            w.write(ids["battery_status"], {
                "timestamp": ts, "connected": True, "voltage_v": b.voltage, "current_a": b.current,
                "current_average_a": b.current, "discharged_mah": b.consumed_mah, "remaining": b.remaining,
                "time_remaining_s": b.time_remaining if math.isfinite(b.time_remaining) else math.nan,
                "cell_count": int(round(b.voltage / b.cell_voltage)) if b.cell_voltage > 0 else 0,
                "warning": 0, "id": 1})
        w.write(ids["hexsitl_pilot"], {"timestamp": ts, "pilot": int(s.pilot), "target_gate": int(s.target_gate),
                                       "gates_passed": int(s.gates_passed)})


def attitude_quaternions(states: np.ndarray, physics: str) -> np.ndarray:
    """PX4's q (T, 4) (w, x, y, z, body FRD -> NED) of simulator states (T, nx)."""
    s = np.atleast_2d(np.asarray(states, float))
    if str(getattr(physics, "value", physics)) == "paper":
        return euler_to_quat(s[:, 6], s[:, 7], s[:, 8])
    return s[:, 6:10] / np.linalg.norm(s[:, 6:10], axis=1, keepdims=True)


def trajectory_to_ulog(path, times, states, commands, physics: str, *, n_rotors: int | None = None,
                       position_setpoints=None, target_gates=None, gates_passed=None,
                       pilot: Pilot = Pilot.POLICY, nav_state: NavState = NavState.AUTO_MISSION,
                       events=(), home: Home | None = None, parameters: dict | None = None,
                       rate_hz: float = 0.0, battery: BatteryConfig | None = None, airframe=None,
                       track=None) -> Path:
    """Write a simulated flight to a ULog file, with no SITL vehicle.

    Args:
        times: (T,) s; states: (T, nx) simulator states of `physics` ("paper" | "realistic");
        commands: (T, n) the normalised thrust U applied from each state (the last row may repeat).
        position_setpoints: (T, 3) NED m, e.g. the target gate's centre; target_gates, gates_passed: (T,) ints.
        events: (t, text) pairs, logged as strings; parameters: the initial parameters.
        rate_hz: most samples per second (0: every state). battery: the battery model the
            commands drain (default BatteryConfig()); its state goes to battery_status.
        airframe, track: the body and the track, kept in the log's info (see FlightLogger).
    Returns the path written.
    """
    times = np.asarray(times, float)
    states = np.atleast_2d(np.asarray(states, float))
    commands = np.atleast_2d(np.asarray(commands, float))
    if not (times.ndim == 1 and len(times) == len(states) == len(commands)):
        raise ConfigError(f"times {times.shape}, states {states.shape} and commands {commands.shape} "
                          "must have one row per instant")
    if times.size and np.any(np.diff(times) < 0):
        raise ConfigError("times must not decrease")
    quats = attitude_quaternions(states, physics)
    rates = states[:, 9:12] if str(getattr(physics, "value", physics)) == "paper" else states[:, 10:13]
    accel = np.zeros_like(states[:, 3:6])
    if len(times) > 1:
        accel = np.gradient(states[:, 3:6], times, axis=0)
    cell = Battery(battery)
    events = sorted(events, key=lambda e: e[0])
    k = 0
    with FlightLogger(path, n_rotors or commands.shape[1], home=home, parameters=parameters,
                      rate_hz=rate_hz, airframe=airframe, track=track) as log:
        for i, t in enumerate(times):
            if i:
                cell.update(commands[i - 1], float(t - times[i - 1]), armed=True)
            while k < len(events) and events[k][0] <= t:
                log.event(float(events[k][0]), str(events[k][1]))
                k += 1
            log.sample(Sample(
                float(t), states[i, 0:3], states[i, 3:6], quats[i], rates[i], commands[i], pilot=pilot,
                nav_state=nav_state, acceleration=accel[i],
                target_gate=-1 if target_gates is None else int(target_gates[i]),
                gates_passed=0 if gates_passed is None else int(gates_passed[i]),
                position_setpoint=None if position_setpoints is None else position_setpoints[i],
                battery=cell.state))
        for t, text in events[k:]:
            log.event(float(t), str(text))
        return log.path


def read_body_and_track(path):
    """(Airframe | None, Track | None) kept in a ULog's info by FlightLogger (None where absent)."""
    from pyulog import ULog  # type: ignore[import-untyped]  # the reader, loaded only to read a log

    info = ULog(str(path), parse_header_only=True).msg_info_dict
    airframe = track = None
    if INFO_AIRFRAME in info:
        try:
            body = json.loads(info[INFO_AIRFRAME])
            airframe = Airframe.from_genome(np.array(body["genome"], float), body["propeller"], body["name"])
        except (ValueError, KeyError, TypeError) as exc:
            raise FileFormatError(path, INFO_AIRFRAME, f"not a hexsitl body ({exc})") from None
    if INFO_TRACK in info:
        try:
            track = Track.from_dict(tomllib.loads(info[INFO_TRACK]), source=f"{path} ({INFO_TRACK})")
        except tomllib.TOMLDecodeError as exc:
            raise FileFormatError(path, INFO_TRACK, f"not a track file ({exc})") from None
    return airframe, track
