"""Flight modes of the SITL vehicle and their PX4-layout custom_mode encoding.

custom_mode = main << 16 | sub << 24 (PX4's px4_custom_mode), with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
in base_mode; the vehicle identifies as MAV_AUTOPILOT_PX4, so QGroundControl, pymavlink
(`mavutil.mode_string_v10`), MAVProxy and MAVSDK decode these as PX4's modes. Every mode the
vehicle flies is an AUTO (main 4) sub mode.
"""

from __future__ import annotations

from enum import Enum, IntEnum

PX4_MAIN_AUTO = 4
#: PX4 main modes that exist but need a pilot's sticks; the vehicle refuses them
PX4_MANUAL_MAIN = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 5: "ACRO", 6: "OFFBOARD", 7: "STABILIZED", 8: "RATTITUDE"}


class FlightMode(Enum):
    """(main, sub) of the PX4 custom mode."""

    TAKEOFF = (PX4_MAIN_AUTO, 2)
    HOLD = (PX4_MAIN_AUTO, 3)  # AUTO.LOITER
    MISSION = (PX4_MAIN_AUTO, 4)
    RTL = (PX4_MAIN_AUTO, 5)
    LAND = (PX4_MAIN_AUTO, 6)

    @property
    def custom_mode(self) -> int:
        main, sub = self.value
        return (main << 16) | (sub << 24)

    @classmethod
    def from_custom_mode(cls, custom_mode: int) -> FlightMode | None:
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        return cls.from_main_sub(main, sub)

    @classmethod
    def from_main_sub(cls, main: int, sub: int) -> FlightMode | None:
        for mode in cls:
            if mode.value == (main, sub):
                return mode
        return None

    @property
    def label(self) -> str:
        return {"TAKEOFF": "Takeoff", "HOLD": "Hold", "MISSION": "Mission", "RTL": "RTL", "LAND": "Land"}[self.name]


class Phase(Enum):
    """What the vehicle is doing within its mode (the state of its flight state machine)."""

    IDLE = "idle"  # on the ground (or disarmed)
    TAKEOFF = "takeoff"
    HOLD = "hold"
    LAND = "land"
    RTL_CLIMB = "rtl climb"
    RTL_RETURN = "rtl return"
    APPROACH = "approach"  # Mission: the PositionController brings the body to a policy leg's entry
    POLICY = "policy"  # Mission: the ONNX policy flies
    MODEL_LEG = "model leg"  # Mission: the PositionController flies a leg
    OPTIMAL = "optimal"  # Mission: the optimal pilot tracks the body's time-optimal flight


class LandedState(IntEnum):
    """MAV_LANDED_STATE values."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class CommandResult(IntEnum):
    """MAV_RESULT values."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4


class Severity(IntEnum):
    """MAV_SEVERITY values of STATUSTEXT."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7
