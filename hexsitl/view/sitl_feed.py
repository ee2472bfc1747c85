"""The SITL vehicle's steps fed to a live 3-D view (`hexsitl sitl --view`).

`LiveFeed` is a `FlightObserver` of the vehicle (hexsitl.sitl.observer): after each control step
it hands the view the body's position, attitude and motor commands, the flight mode and the pilot
in charge, and the mission's gates whenever the mission changes. It only copies: the view's own
thread draws (hexsitl.view.live), so the vehicle's step pays a few array copies per step.
"""

from __future__ import annotations

from hexsitl.models.dynamics import Physics
from hexsitl.sitl.ground import euler_to_quat
from hexsitl.sitl.observer import StepRecord
from hexsitl.view.live import LiveView


def mission_gates(mission) -> list[tuple]:
    """(position (3,) NED m, yaw rad, size m) of every gate of a Mission (empty without one)."""
    if mission is None:
        return []
    return [(g.position, g.yaw, g.size) for g in mission.track.gates]


class LiveFeed:
    """Feeds `view` from the vehicle's per-step records.

    Args:
        vehicle: the SITL Vehicle (its physics says how the attitude is stored; its mission gives
            the gates drawn).
        view: a started or not yet started LiveView of the vehicle's body.
    """

    def __init__(self, vehicle, view: LiveView):
        self.vehicle = vehicle
        self.view = view
        self._quaternion = (lambda x: x[6:10]) if vehicle.physics is Physics.REALISTIC else (
            lambda x: euler_to_quat(x[6:9]))
        self._mission = object()  # no mission seen yet: the first step draws the gates

    def __call__(self, record: StepRecord) -> None:
        mission = self.vehicle.mission
        if mission is not self._mission:
            self._mission = mission
            self.view.set_gates(mission_gates(mission))
        x = record.state
        mode = record.mode.name if record.armed else "disarmed"
        pilot = record.pilot.name.lower() if record.pilot is not None else ""
        self.view.update(record.time, x[0:3], self._quaternion(x), record.commands, mode, pilot)
