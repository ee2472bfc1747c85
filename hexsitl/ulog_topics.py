"""The PX4 topics hexsitl logs to ULog: PX4's message names, field names, types and units, and their enums.

Each `Topic` is the subset of PX4's uORB message (msg/*.msg in PX4-Autopilot) that hexsitl can
fill, with PX4's own field names, so that Flight Review, PlotJuggler and pyulog-based scripts
find what they look for. Frames are PX4's: world NED (x north, y east, z down, origin at home on
the ground) and body FRD, which are hexsitl's own frames (docs/conventions.md, "Frames and
units"), so positions, velocities and body rates are logged as the simulator holds them; only
the attitude changes form (paper physics' ZYX Euler angles become PX4's quaternion, see
`hexsitl.ulog_flight`). Quaternions are Hamilton, w first, rotating body FRD vectors into NED.
`hexsitl_pilot` is hexsitl's own topic (who flies the vehicle, the target gate).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

from hexsitl.ulog import Field, parse_fields

#: actuator_motors.control has PX4's 12 slots; slots past the rotor count hold NaN
MAX_MOTORS = 12


class NavState(IntEnum):
    """vehicle_status.nav_state, PX4's values (NAVIGATION_STATE_*) for the modes hexsitl flies."""

    MANUAL = 0
    POSCTL = 2
    AUTO_MISSION = 3
    AUTO_LOITER = 4
    AUTO_RTL = 5
    OFFBOARD = 14
    AUTO_TAKEOFF = 17
    AUTO_LAND = 18


class ArmingState(IntEnum):
    """vehicle_status.arming_state, PX4's values."""

    DISARMED = 1
    ARMED = 2


class Pilot(IntEnum):
    """hexsitl_pilot.pilot: who commands the motors."""

    NONE = 0
    POLICY = 1
    MODEL_BASED = 2
    OPTIMAL = 3


@dataclass(frozen=True)
class Topic:
    """A logged message: its PX4 name, its fields (first `uint64_t timestamp`) and each field's unit."""

    name: str
    fields: tuple[Field, ...]
    units: dict
    about: str


def _topic(name: str, about: str, spec: str) -> Topic:
    """spec: 'type name unit; ...' (unit '-' for none)."""
    decls, units = [], {}
    for part in (p.strip() for p in spec.split(";") if p.strip()):
        ftype, fname, unit = part.split()
        decls.append(f"{ftype} {fname}")
        units[fname] = unit
    return Topic(name, parse_fields(";".join(decls)), units, about)


_TS = "uint64_t timestamp us; "
_TSS = _TS + "uint64_t timestamp_sample us; "

TOPICS: dict[str, Topic] = {t.name: t for t in (
    _topic("vehicle_attitude", "estimated attitude (the simulated one)",
           _TSS + "float[4] q - ; float[4] delta_q_reset - ; uint8_t quat_reset_counter -"),
    _topic("vehicle_attitude_setpoint", "attitude setpoint, where the pilot has one (model-based legs)",
           _TS + "float yaw_sp_move_rate rad/s; float[4] q_d - ; float[3] thrust_body -"),
    _topic("vehicle_angular_velocity", "body rates, FRD",
           _TSS + "float[3] xyz rad/s; float[3] xyz_derivative rad/s^2"),
    _topic("vehicle_rates_setpoint", "body-rate setpoint, where the pilot has one",
           _TS + "float roll rad/s; float pitch rad/s; float yaw rad/s; float[3] thrust_body -; "
                 "bool reset_integral -"),
    _topic("vehicle_local_position", "NED position and velocity about home",
           _TSS + "bool xy_valid -; bool z_valid -; bool v_xy_valid -; bool v_z_valid -; "
                  "float x m; float y m; float z m; float vx m/s; float vy m/s; float vz m/s; "
                  "float ax m/s^2; float ay m/s^2; float az m/s^2; float heading rad; "
                  "bool xy_global -; bool z_global -; uint64_t ref_timestamp us; double ref_lat deg; "
                  "double ref_lon deg; float ref_alt m; float eph m; float epv m"),
    _topic("vehicle_local_position_setpoint", "position setpoint (the target gate or waypoint), NaN where none",
           _TS + "float x m; float y m; float z m; float vx m/s; float vy m/s; float vz m/s; "
                 "float[3] acceleration m/s^2; float[3] thrust -; float yaw rad; float yawspeed rad/s"),
    _topic("actuator_motors", "normalised thrust command U per rotor in [0, 1], arm order; NaN past the rotors",
           _TSS + f"uint16_t reversible_flags -; float[{MAX_MOTORS}] control -"),
    _topic("vehicle_status", "arming and navigation state (PX4's values)",
           _TS + "uint64_t armed_time us; uint64_t takeoff_time us; uint8_t arming_state -; "
                 "uint8_t nav_state -; uint64_t nav_state_timestamp us; uint8_t vehicle_type -; "
                 "uint8_t system_type -; uint8_t system_id -; uint8_t component_id -; bool failsafe -"),
    _topic("vehicle_gps_position", "simulated GPS fix at the true position (3-D fix); both PX4 "
           "generations' fields: latitude_deg/longitude_deg/altitude_msl_m and lat/lon (1e-7 deg)/alt (mm)",
           _TSS + "uint64_t time_utc_usec us; double latitude_deg deg; double longitude_deg deg; "
                  "double altitude_msl_m m; "
                  "int32_t lat 1e-7deg; int32_t lon 1e-7deg; int32_t alt mm; float eph m; float epv m; "
                  "float vel_m_s m/s; float vel_n_m_s m/s; float vel_e_m_s m/s; float vel_d_m_s m/s; "
                  "float cog_rad rad; bool vel_ned_valid -; uint8_t fix_type -; uint8_t satellites_used -"),
    _topic("vehicle_global_position", "WGS-84 position from home and the NED position",
           _TSS + "double lat deg; double lon deg; float alt m; float eph m; float epv m; "
                  "bool lat_lon_valid -; bool alt_valid -"),
    _topic("battery_status", "the simulated battery (hexsitl.sitl.battery)",
           _TS + "bool connected -; float voltage_v V; float current_a A; float current_average_a A; "
                 "float discharged_mah mAh; float remaining -; float time_remaining_s s; uint8_t cell_count -; "
                 "uint8_t warning -; uint8_t id -"),
    _topic("hexsitl_pilot", "hexsitl: who flies (Pilot), the target gate (-1 none) and gates passed",
           _TS + "uint8_t pilot -; int16_t target_gate -; uint16_t gates_passed -"),
)}

#: MAV_TYPE of a multirotor by rotor count (MAVLink), for vehicle_status.system_type
MAV_TYPES = {3: 15, 4: 2, 6: 13, 8: 14}  # tricopter, quadrotor, hexarotor, octorotor
VEHICLE_TYPE_ROTARY_WING = 1
