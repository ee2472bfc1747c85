"""The commander: arming, flight modes, failsafes and the non-mission phase transitions (PX4's commander).

It owns whether the vehicle is armed, its FlightMode, whether it is landed, flight termination
and the policy's preflight verdict. Takeoff, Hold, Land and RTL are its phases: each starts a
setpoint ramp on the vehicle and steps to the next phase when the ramp arrives (takeoff -> hold,
RTL climb -> return -> land, land -> landed after TOUCHDOWN_TIME on the ground, then the
COM_DISARM_LAND auto-disarm). Mission mode hands the flight to the navigator
(`Navigator.enter`), which owns the mission phases. Commands return a CommandResult and report
through `Vehicle.say`; the commander knows nothing of MAVLink.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from hexsitl.sitl.leg_plan import PilotMode
from hexsitl.sitl.modes import CommandResult, FlightMode, LandedState, Phase, Severity
from hexsitl.sitl.preflight import PreflightResult, check_policy

if TYPE_CHECKING:
    from hexsitl.sitl.vehicle import Vehicle

MIN_HOLD_ALTITUDE = 0.5  # m: a hold entered in the air stays at least this high
TOUCHDOWN_TIME = 0.5  # s on the ground in Land before the vehicle counts as landed
MAX_SPEED = 100.0  # m/s: faster means the simulation diverged


class Commander:
    """Arming, modes, failsafes and transitions of one vehicle (see the module doc).

    State: armed, mode (FlightMode), terminated (reason or None), landed, landed_time (s landed
    while armed), preflight (the policy's PreflightResult, None until run).
    """

    def __init__(self, vehicle: Vehicle):
        self.v = vehicle
        self.preflight: PreflightResult | None = None
        self._preflight_time: float | None = None
        self.reset()

    def reset(self) -> None:
        """Boot state: disarmed, Hold, landed, not terminated (the preflight verdict is kept)."""
        self.armed, self.mode = False, FlightMode.HOLD
        self.terminated: str | None = None
        self.landed = True
        self.landed_time = 0.0

    @property
    def pilot_mode(self) -> PilotMode:
        return PilotMode(int(self.v.params["HX_PILOT"]))

    @property
    def landed_state(self) -> LandedState:
        if self.landed:
            return LandedState.ON_GROUND
        if self.mode is FlightMode.TAKEOFF or self.v.phase is Phase.TAKEOFF:
            return LandedState.TAKEOFF
        if self.v.phase is Phase.LAND:
            return LandedState.LANDING
        return LandedState.IN_AIR

    # ---- the policy's preflight check -----------------------------------------------------------
    def preflight_check(self) -> PreflightResult | None:
        """The policy's PreflightResult, run once per HX_PF_TIME value (None without a policy).
        A new verdict clears the leg plan, so the legs are planned again with it."""
        v = self.v
        if v.pilot is None:
            return None
        if self.pilot_mode is PilotMode.OPTIMAL:  # the optimal pilot's own check (navigator.py)
            return v.navigator.optimal_preflight()
        seconds = float(v.params["HX_PF_TIME"])
        if self.preflight is None or self._preflight_time != seconds:
            self.preflight = check_policy(v.pilot, v.sim.airframes[0], v.config, v.ctrl,
                                          v.navigator.pilot_track(), seconds)
            self._preflight_time = seconds
            v.navigator.plan = None
        return self.preflight

    def policy_fit(self) -> bool:
        """A policy that passed (or has not yet been given) its preflight check."""
        return self.v.pilot is not None and (self.preflight is None or self.preflight.ok)

    # ---- commands (each returns a CommandResult) ------------------------------------------------
    def arm(self) -> CommandResult:
        v = self.v
        if self.terminated:
            v.say(Severity.CRITICAL, "arming refused: flight terminated, reboot the vehicle")
            return CommandResult.DENIED
        if self.armed:
            return CommandResult.ACCEPTED
        if not self.landed:
            return CommandResult.DENIED
        if v.pilot is not None and self.pilot_mode is not PilotMode.MODEL:
            check = self.preflight_check()
            assert check is not None  # there is a policy
            if not check.ok and self.pilot_mode in (PilotMode.POLICY, PilotMode.OPTIMAL):
                which = "optimal preflight" if self.pilot_mode is PilotMode.OPTIMAL else "preflight"
                v.say(Severity.CRITICAL, f"arm refused, {which}: {check.reason}")
                return CommandResult.DENIED
            if not check.ok:
                v.say(Severity.WARNING, f"preflight: {check.reason}; model flies")
        self.armed = True
        v.say(Severity.INFO, "armed")
        if self.mode is FlightMode.TAKEOFF:
            self.takeoff(None)
        elif self.mode is FlightMode.MISSION:
            self.start_mission()
        return CommandResult.ACCEPTED

    def disarm(self, force: bool = False) -> CommandResult:
        if not self.armed:
            return CommandResult.ACCEPTED
        if not (self.landed or force):
            self.v.say(Severity.WARNING, "disarming refused: in the air (force with 21196)")
            return CommandResult.DENIED
        self.armed = False
        self.mode, self.v.phase = FlightMode.HOLD, Phase.IDLE
        self.v.say(Severity.INFO, "disarmed")
        return CommandResult.ACCEPTED

    def takeoff_altitude(self) -> float:
        """m above home that a takeoff without its own altitude climbs to: MIS_TAKEOFF_ALT; for the
        optimal pilot, the height its trajectory starts at (`Navigator.optimal_start`: the takeoff
        point moved into the track's box, e.g. 2.0 m from PX4's default 2.5 m on the built-in
        tracks' ceiling), so that above home the race starts with the Mission command (a start
        moved sideways still needs its approach). On the ground the optimal pilot is checked first,
        as at arming: a MIS_TAKEOFF_ALT changed since moves its start."""
        v = self.v
        if self.pilot_mode is PilotMode.OPTIMAL:
            nav = v.navigator
            if self.landed:
                nav.optimal_preflight()
            start = None if nav.optimal is None else nav.optimal.start_position
            if start is not None:
                return -float(start[2])
        return float(v.params["MIS_TAKEOFF_ALT"])

    def takeoff(self, altitude: float | None) -> CommandResult:
        """Climb to `altitude` m above home (None or NaN: `takeoff_altitude()`) above the present position."""
        v = self.v
        chosen = altitude is None or not math.isfinite(altitude)
        if chosen:
            altitude = self.takeoff_altitude()
        assert altitude is not None
        if not 0.3 <= altitude <= v.params["HX_WORLD_ALT"]:
            return CommandResult.DENIED
        if not self.armed or self.terminated:
            self.mode = FlightMode.TAKEOFF
            return CommandResult.DENIED if self.terminated else CommandResult.ACCEPTED
        if chosen and abs(altitude - v.params["MIS_TAKEOFF_ALT"]) > 1e-6:
            v.say(Severity.INFO, f"takeoff to {altitude:.2f} m: the optimal start")
        pos = v.kin[0]
        self.mode, v.phase = FlightMode.TAKEOFF, Phase.TAKEOFF
        v.start_ramp(np.array([pos[0], pos[1], -altitude]))
        self.landed = False
        return CommandResult.ACCEPTED

    def hold(self, goal=None) -> CommandResult:
        """Hold where the vehicle is (or fly to `goal` (3,) NED and hold there)."""
        v = self.v
        self.mode = FlightMode.HOLD
        if self.landed:
            v.phase = Phase.IDLE
            return CommandResult.ACCEPTED if goal is None else CommandResult.DENIED
        v.phase = Phase.HOLD
        pos = v.kin[0] if goal is None else np.asarray(goal, dtype=float)
        target = np.array([pos[0], pos[1], min(pos[2], -MIN_HOLD_ALTITUDE)])
        if goal is None:
            v.setpoint, v.goal, v.yaw_sp = target.copy(), target, v.relative_yaw()
        else:
            v.start_ramp(target)
        return CommandResult.ACCEPTED

    def land(self) -> CommandResult:
        """Descend at MPC_LAND_SPEED where the vehicle is (the setpoint goes 1 m below the ground)."""
        return self._auto(FlightMode.LAND, Phase.LAND, lambda p: np.array([p[0], p[1], 1.0]))

    def rtl(self) -> CommandResult:
        """Climb to at least RTL_RETURN_ALT, fly home at MPC_XY_CRUISE, land."""
        return self._auto(FlightMode.RTL, Phase.RTL_CLIMB,
                          lambda p: np.array([p[0], p[1], min(p[2], -self.v.params["RTL_RETURN_ALT"])]))

    def _auto(self, mode: FlightMode, phase: Phase, goal: Callable[[np.ndarray], np.ndarray]) -> CommandResult:
        """Enter `mode` at `phase`, ramping to goal(position) (on the ground: idle in that mode)."""
        self.mode = mode
        if self.landed:
            self.v.phase = Phase.IDLE
        else:
            self.v.phase = phase
            self.v.start_ramp(goal(self.v.kin[0]))
        return CommandResult.ACCEPTED

    def start_mission(self, first_seq: int | None = None) -> CommandResult:
        v, nav = self.v, self.v.navigator
        if nav.mission is None:
            v.say(Severity.WARNING, "mission refused: no mission uploaded")
            return CommandResult.DENIED
        if self.terminated:
            return CommandResult.DENIED
        if self.pilot_mode in (PilotMode.POLICY, PilotMode.OPTIMAL):
            check = self.preflight_check()
            if check is None or not check.ok:
                who = "optimal pilot" if self.pilot_mode is PilotMode.OPTIMAL else "policy"
                v.say(Severity.CRITICAL, f"mission refused: {who} failed preflight")
                return CommandResult.DENIED
        if first_seq is not None and not nav.set_current(first_seq):
            return CommandResult.DENIED
        nav.activate()
        self.mode = FlightMode.MISSION
        if not self.armed:
            v.phase = Phase.IDLE
        elif self.landed:
            v.phase = Phase.TAKEOFF
            pos = v.kin[0]
            v.start_ramp(np.array([pos[0], pos[1], -self.takeoff_altitude()]))
            self.landed = False
        else:
            nav.enter()
        return CommandResult.ACCEPTED

    def end_mission(self, end: str) -> None:
        """The mission's end action: "land", "rtl", else hold."""
        {"land": self.land, "rtl": self.rtl}.get(end, self.hold)()

    # ---- failsafes ------------------------------------------------------------------------------
    def check_world(self, nxt) -> bool:
        """Terminate (and return True) when the next state `nxt` (nx,) is not finite, too fast or
        outside the world (HX_WORLD_RAD, HX_WORLD_ALT)."""
        v = self.v
        bad = (not np.all(np.isfinite(nxt))) or bool(np.any(getattr(v.sim, "invalid", False)))
        if bad:
            return self.terminate("simulation diverged (non-finite state)")
        p, vel = nxt[0:3], nxt[3:6]
        if float(np.linalg.norm(vel)) > MAX_SPEED:
            return self.terminate(f"simulation diverged (speed {np.linalg.norm(vel):.0f} m/s)")
        if math.hypot(p[0], p[1]) > v.params["HX_WORLD_RAD"] or -p[2] > v.params["HX_WORLD_ALT"]:
            return self.terminate("left the world bounds")
        return False

    def terminate(self, reason: str) -> bool:
        """Flight termination: back on the ground at home, disarmed, arming refused until reboot."""
        self.v.reset()
        self.terminated = reason
        self.v.say(Severity.EMERGENCY, f"flight terminated: {reason}")
        return True

    # ---- transitions ----------------------------------------------------------------------------
    def step(self) -> None:
        """The phase transitions after one control step (the mission phases are the navigator's)."""
        v = self.v
        phase, pos = v.phase, v.state[0:3]
        if phase is Phase.TAKEOFF and v.arrived():
            if self.mode is FlightMode.MISSION:
                v.navigator.enter()
            else:
                self.mode, v.phase = FlightMode.HOLD, Phase.HOLD
        elif phase in v.navigator.PHASES:
            v.navigator.step(pos)
        elif phase is Phase.RTL_CLIMB and v.arrived():
            v.phase = Phase.RTL_RETURN
            v.start_ramp(np.array([0.0, 0.0, v.goal[2]]))
        elif phase is Phase.RTL_RETURN and v.arrived():
            v.phase = Phase.LAND
            v.start_ramp(np.array([pos[0], pos[1], 1.0]))
        elif phase is Phase.LAND and v.ground_time >= TOUCHDOWN_TIME:
            v.phase, self.landed, self.landed_time = Phase.IDLE, True, 0.0
            v.say(Severity.INFO, "landed")
        if not self.armed and not self.landed and v.ground_time >= TOUCHDOWN_TIME:
            self.landed, v.phase = True, Phase.IDLE
        if self.landed and self.armed:
            self.landed_time += v.dt
            delay = v.params["COM_DISARM_LAND"]
            if self.mode in (FlightMode.LAND, FlightMode.RTL) and delay >= 0 and self.landed_time >= delay:
                self.disarm()
