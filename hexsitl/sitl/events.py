"""What the vehicle reports to the outside world (the server turns these into MAVLink messages)."""

from __future__ import annotations

from dataclasses import dataclass

from hexsitl.sitl.modes import Severity


@dataclass(frozen=True)
class StatusText:
    """A STATUSTEXT: MAV_SEVERITY and at most 50 characters."""

    severity: Severity
    text: str


@dataclass(frozen=True)
class GateReached:
    """A gate passed: MISSION_ITEM_REACHED with the gate's mission item seq."""

    seq: int
    gate: int
