"""The SITL vehicle: the simulated body, stepped one control step at a time, flown by its commander and navigator.

Two rooms, as in PX4: the `Commander` (commander.py) arms, switches modes, runs the failsafes
and the Takeoff/Hold/Land/RTL phases; the `Navigator` (navigator.py) flies the mission gate by
gate, each leg with the pilot `leg_plan.plan_legs` gives it (the ONNX policy or the
PositionController). The flight phase (`modes.Phase`) is the one value both read: the commander
sets the non-mission phases, the navigator the mission ones.

The vehicle itself holds the body (state, time, commands, battery, ground contact), the
PositionController's setpoint ramp (setpoint, goal, yaw_sp, ramped at the speed parameters),
and what it reports: `events` (StatusText, GateReached; the server turns them into MAVLink)
and, per control step, a `StepRecord` to `observer` (a flight recorder). It rests on the
ground (z = 0) while disarmed or landed. A non-finite state or one outside the world
terminates the flight (MAV_STATE_FLIGHT_TERMINATION): the body is put back on the ground at
home, disarmed, and arming is refused until a reboot. It knows nothing of MAVLink.
"""

from __future__ import annotations

import numpy as np

from hexsitl.models.dynamics import Physics
from hexsitl.observation import kinematics
from hexsitl.sitl.battery import Battery
from hexsitl.sitl.commander import Commander
from hexsitl.sitl.events import GateReached, StatusText
from hexsitl.sitl.ground import euler_to_quat, ramp, rest_on_ground
from hexsitl.sitl.leg_plan import LegPlan, Pilot, PilotMode
from hexsitl.sitl.modes import CommandResult, LandedState, Phase, Severity
from hexsitl.sitl.navigator import ENTRY_OFFSET, ENTRY_PATIENCE, ENTRY_SETTLED, MISSION_PHASES, Navigator
from hexsitl.sitl.observer import FlightObserver, StepRecord

ARRIVED = 0.15  # m: a ramp goal counts as reached within this

__all__ = ["ARRIVED", "ENTRY_OFFSET", "ENTRY_PATIENCE", "ENTRY_SETTLED", "MISSION_PHASES", "GateReached",
           "StatusText", "Vehicle"]


class Vehicle:
    """One simulated vehicle.

    Args:
        simulator: a `hexsitl.simulator.Simulator` of this one airframe (batch 1).
        controller: a `PositionController` for the same airframe and physics config.
        params: the ParamStore (speeds, takeoff altitude, world size, ...).
        pilot: an OnnxPilot (None: Mission is refused).
        mission: the initial Mission (e.g. from --track), or None; it repeats as HX_MIS_LOOP says.
        observer: called with a StepRecord after every control step (None: nobody is told).
    """

    def __init__(self, simulator, controller, params, pilot=None, mission=None, battery: Battery | None = None,
                 observer: FlightObserver | None = None):
        self.sim, self.ctrl, self.params, self.pilot = simulator, controller, params, pilot
        self.config = simulator.config
        self.physics: Physics = self.config.physics
        self.dt = float(self.config.dt)
        self.n = int(simulator.nu)
        self.idle = 0.25 * np.asarray(controller.hover_result.u, dtype=float)
        self.battery = battery if battery is not None else Battery()
        self.events: list = []
        self.observer = observer
        self._unobserved: list = []  # events since the last StepRecord
        self._param_changes: list = []  # (name, value) since the last StepRecord
        self.time = 0.0  # s of simulated time since start (never reset: telemetry timestamps)
        self.phase = Phase.IDLE
        self.commander = Commander(self)
        self.navigator = Navigator(self, mission)
        self.reset()

    # ---- state ----------------------------------------------------------------------------------
    def reset(self) -> None:
        """Boot state: at rest on the ground at home, disarmed, Hold."""
        self.state = np.array(self.sim.initial_state()[0], dtype=float)
        self.phase = Phase.IDLE
        self.commander.reset()
        self.on_ground = True
        self.ground_time = self.yaw_sp = 0.0
        self.commands = np.zeros(self.n)
        self.setpoint, self.goal = np.zeros(3), np.zeros(3)
        self.battery.reset()
        self.navigator.reset()

    @property
    def kin(self):
        """(position, velocity, euler, rates), each (3,): NED m, NED m/s, ZYX rad, body rad/s."""
        p, v, e, r = kinematics(self.state[None], self.physics)
        return p[0], v[0], e[0], r[0]

    @property
    def quaternion(self) -> np.ndarray:
        """(4,) body-to-world attitude (w, x, y, z)."""
        if self.physics is Physics.REALISTIC:
            return self.state[6:10].copy()
        return euler_to_quat(self.state[6:9])

    def relative_yaw(self) -> float:
        """The body's yaw (rad) relative to its hover attitude's (the PositionController's yaw)."""
        return float(self.ctrl.body_yaw(self.state[None])[0])

    # ---- what it reports ------------------------------------------------------------------------
    def emit(self, event) -> None:
        """Report an event (StatusText, GateReached) to the server and the observer."""
        self.events.append(event)
        if self.observer is not None:
            self._unobserved.append(event)

    def say(self, severity: Severity, text: str) -> None:
        self.emit(StatusText(severity, text))

    # ---- the commander's state and commands (each command returns a CommandResult) ---------------
    armed = property(lambda self: self.commander.armed)
    mode = property(lambda self: self.commander.mode)
    terminated = property(lambda self: self.commander.terminated)
    landed = property(lambda self: self.commander.landed)
    landed_time = property(lambda self: self.commander.landed_time)

    @property
    def landed_state(self) -> LandedState:
        return self.commander.landed_state

    @property
    def pilot_mode(self) -> PilotMode:
        return self.commander.pilot_mode

    @property
    def preflight(self):
        """The policy's PreflightResult (None: not run yet)."""
        return self.commander.preflight

    @preflight.setter
    def preflight(self, value) -> None:
        self.commander.preflight = value

    def preflight_check(self):
        return self.commander.preflight_check()

    def arm(self) -> CommandResult:
        return self.commander.arm()

    def disarm(self, force: bool = False) -> CommandResult:
        return self.commander.disarm(force)

    def takeoff(self, altitude: float | None) -> CommandResult:
        return self.commander.takeoff(altitude)

    def hold(self, goal=None) -> CommandResult:
        return self.commander.hold(goal)

    def land(self) -> CommandResult:
        return self.commander.land()

    def rtl(self) -> CommandResult:
        return self.commander.rtl()

    def start_mission(self, first_seq: int | None = None) -> CommandResult:
        return self.commander.start_mission(first_seq)

    def terminate(self, reason: str) -> bool:
        return self.commander.terminate(reason)

    def reboot(self) -> CommandResult:
        if self.armed:
            return CommandResult.DENIED
        self.reset()
        self.say(Severity.INFO, "rebooted")
        return CommandResult.ACCEPTED

    # ---- the navigator's state and commands -----------------------------------------------------
    mission = property(lambda self: self.navigator.mission)
    tracker = property(lambda self: self.navigator.tracker)
    mission_state = property(lambda self: self.navigator.mission_state)
    leg = property(lambda self: self.navigator.leg)
    flying = property(lambda self: self.navigator.flying)

    @property
    def plan(self) -> LegPlan | None:
        return self.navigator.plan

    @property
    def target_seq(self) -> int:
        return self.navigator.target_seq

    @property
    def flying_now(self) -> Pilot | None:
        return self.navigator.flying_now

    def entry_point(self) -> np.ndarray:
        return self.navigator.entry_point()

    def is_own_track(self) -> bool:
        return self.navigator.is_own_track()

    def set_current(self, seq: int) -> bool:
        return self.navigator.set_current(seq)

    def set_mission(self, mission) -> None:
        self.navigator.set_mission(mission)

    # ---- parameters and tools -------------------------------------------------------------------
    def param_changed(self, name: str) -> None:
        """React to a parameter set: HX_PILOT re-plans the legs, HX_MIS_LOOP repeats the mission or not.

        HX_PILOT and HX_PF_TIME also run the preflight check unless the model-based controller
        flies everything (HX_PILOT = 2): a policy armed model-based has not been checked yet.
        """
        if self.observer is not None:
            self._param_changes.append((name, self.params[name]))
        if name in ("HX_PILOT", "HX_PF_TIME"):
            if name == "HX_PILOT":
                self.navigator.plan = None
            if self.pilot_mode is not PilotMode.MODEL:
                self.commander.preflight_check()
        elif name == "HX_MIS_LOOP":
            self.navigator.loop_changed()

    def set_state(self, state) -> None:
        """Teleport the body to `state` (nx,) (tools and tests; the next step checks it)."""
        self.state = np.array(state, dtype=float).reshape(self.state.shape)
        self.commander.landed = self.landed and self.state[2] >= 0.0

    # ---- the setpoint ramp ----------------------------------------------------------------------
    def start_ramp(self, goal) -> None:
        """Ramp the setpoint from the body's position to `goal` (3,) NED, holding the present yaw."""
        self.setpoint = self.kin[0].copy()
        self.goal = np.asarray(goal, dtype=float)
        self.yaw_sp = self.relative_yaw()

    def arrived(self) -> bool:
        """The ramp reached its goal and the body is within ARRIVED of it, slower than 0.3 m/s."""
        return bool(np.linalg.norm(self.setpoint - self.goal) < 1e-9
                    and np.linalg.norm(self.state[0:3] - self.goal) < ARRIVED
                    and np.linalg.norm(self.state[3:6]) < 0.3)

    def _follow(self) -> np.ndarray:
        p = self.params
        if self.phase is Phase.LAND:  # descend where the body is: brake, do not fly back over the ground
            self.goal[:2] = self.setpoint[:2] = self.state[0:2]
        self.setpoint = ramp(self.setpoint, self.goal, self.dt, p["MPC_XY_CRUISE"], p["MPC_Z_VEL_MAX_UP"],
                             p["MPC_LAND_SPEED"])
        return self.ctrl.command(self.state, self.setpoint, self.yaw_sp)

    # ---- stepping -------------------------------------------------------------------------------
    def _command(self) -> np.ndarray:
        if not self.armed:
            return np.zeros(self.n)
        if self.landed or self.phase is Phase.IDLE:
            return self.idle.copy()
        u = self.navigator.command()
        return u if u is not None else self._follow()

    def step(self) -> None:
        """Advance one control step dt."""
        u = self._command()
        self.commands = u
        nxt = self.sim.step(self.state[None], u[None])[0]
        self.time += self.dt
        if not self.commander.check_world(nxt):
            self.state = np.array(nxt, dtype=float)
            self.on_ground = rest_on_ground(self.state, self.physics)
            self.ground_time = self.ground_time + self.dt if self.on_ground else 0.0
            self.battery.update(u, self.dt, self.armed)
            self.commander.step()
        if self.observer is not None:
            self._observe(u)

    def _observe(self, u: np.ndarray) -> None:
        """Hand this step's StepRecord to the observer."""
        tracker = self.tracker
        record = StepRecord(time=self.time, state=self.state.copy(), setpoint=np.array(self.setpoint, dtype=float),
                            goal=np.array(self.goal, dtype=float), yaw_sp=float(self.yaw_sp),
                            commands=np.array(u, dtype=float), mode=self.mode, phase=self.phase, armed=self.armed,
                            landed=self.landed, terminated=self.terminated, pilot=self.flying_now,
                            target_gate=-1 if tracker is None else int(tracker.target),
                            events=tuple(self._unobserved), params=tuple(self._param_changes))
        self._unobserved, self._param_changes = [], []
        assert self.observer is not None
        self.observer(record)
