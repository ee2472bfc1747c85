"""The vehicle's per-step hook: what a flight recorder (or any observer) sees after each control step.

`Vehicle.observer`, when set, is called once per control step with a `StepRecord`: simulated
time, the state, the setpoint the PositionController followed (position, ramp goal, yaw), the
motor commands applied, the mode and phase, armed, who flew (`Pilot` or None), the target gate,
and everything reported since the previous step (STATUSTEXT and gate events, parameter changes),
so one hook gives a recorder a complete, ordered account of a flight at the control rate.
Arrays are the vehicle's own copies for this step (it never mutates them afterwards).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from hexsitl.sitl.leg_plan import Pilot
from hexsitl.sitl.modes import FlightMode, Phase


@dataclass(frozen=True)
class StepRecord:
    """One control step of the vehicle.

    time: s of simulated time at the end of the step. state (nx,): the state after it.
    setpoint, goal (3,) NED m and yaw_sp (rad, relative to the hover attitude's yaw): the
    PositionController's setpoint (meaningless while a policy flies). commands (n,): the motor
    commands applied in [0, 1]. mode, phase, armed, landed, terminated (reason or None): the
    commander's state. pilot: who flew the step in Mission (None outside a mission flight).
    target_gate: the gate tracker's target (-1 without a mission). events: StatusText and
    GateReached reported since the previous step. params: (name, value) of the parameters set
    since the previous step.
    """

    time: float
    state: np.ndarray
    setpoint: np.ndarray
    goal: np.ndarray
    yaw_sp: float
    commands: np.ndarray
    mode: FlightMode
    phase: Phase
    armed: bool
    landed: bool
    terminated: str | None
    pilot: Pilot | None
    target_gate: int
    events: tuple
    params: tuple


class FlightObserver(Protocol):
    """Anything the vehicle can report its steps to (a flight recorder)."""

    def __call__(self, record: StepRecord) -> None: ...


def fan_out(*observers: FlightObserver | None) -> FlightObserver | None:
    """One observer that hands each StepRecord to every one of `observers` in order (None are
    skipped; None if none is left, the single one itself if one is): the ULog recorder and a live
    view, say, on the vehicle's one hook."""
    kept = tuple(o for o in observers if o is not None)
    if len(kept) <= 1:
        return kept[0] if kept else None

    def every(record: StepRecord) -> None:
        for observer in kept:
            observer(record)
    return every
