"""The SITL vehicle: a flight-mode state machine over the simulator, one control step at a time.

Takeoff, Hold, Land and RTL fly with the model-based `PositionController` (hover allocation plus
LQR on the CasADi model) following a setpoint ramped at the speed parameters. Mission flies the
gates leg by leg, each leg with the pilot `pilots.plan_legs` gives it: the ONNX policy (handed
over at a settled hover before its gate) or the PositionController (`model_leg.ModelLeg`). A
mission is flown once, then its end action (hold, land or RTL) follows, unless HX_MIS_LOOP
repeats it. Arming with the policy as a possible pilot runs its preflight check
(`preflight.py`). The vehicle rests on the ground (z = 0) while disarmed or landed. A
non-finite state or one outside the world terminates the flight (MAV_STATE_FLIGHT_TERMINATION):
the body is put back on the ground at home, disarmed, and arming is refused until a reboot.
It knows nothing of MAVLink: it reports `events` (StatusText, GateReached) to the server.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from hexsitl.env.config import StartConfig
from hexsitl.models.dynamics import Physics
from hexsitl.observation import kinematics
from hexsitl.sitl.battery import Battery
from hexsitl.sitl.events import GateReached, StatusText
from hexsitl.sitl.gates import GateTracker
from hexsitl.sitl.ground import euler_to_quat, inside, ramp, rest_on_ground
from hexsitl.sitl.model_leg import ModelLeg
from hexsitl.sitl.modes import CommandResult, FlightMode, LandedState, Phase, Severity
from hexsitl.sitl.pilots import Pilot, PilotMode, plan_legs

MIN_HOLD_ALTITUDE = 0.5  # m: a hold entered in the air stays at least this high
TOUCHDOWN_TIME = 0.5  # s on the ground in Land before the vehicle counts as landed
ARRIVED = 0.15  # m: a ramp goal counts as reached within this
MAX_SPEED = 100.0  # m/s: faster means the simulation diverged
#: m before the target gate, against its normal, where the policy takes over: where hexsitl's
#: training episodes start (StartConfig.gate_offset), so the hand-over is a state it trained from
ENTRY_OFFSET = StartConfig().gate_offset
#: m and m/s: the approach hands over only once the body hovers this still at the entry point
#: (the fitness flight starts from rest; a policy is not asked to catch a drifting body)
ENTRY_SETTLED = 0.05
#: s within ARRIVED of the entry point after which the policy takes over even if not that still
ENTRY_PATIENCE = 3.0
_FLYING = {Phase.POLICY: Pilot.POLICY, Phase.APPROACH: Pilot.MODEL, Phase.MODEL_LEG: Pilot.MODEL}
#: phases of Mission mode in which the gate tracker follows the body
MISSION_PHASES = frozenset(_FLYING)
#: HX_MIS_END values
END_ACTIONS = ("hold", "land", "rtl")


def _same_gates(a, b, tol: float = 0.05) -> bool:
    """Whether tracks `a` and `b` have the same gate positions (within tol m), in order."""
    pa, pb = np.asarray(a.gate_positions), np.asarray(b.gate_positions)
    return pa.shape == pb.shape and bool(np.all(np.abs(pa - pb) <= tol))


class Vehicle:
    """One simulated vehicle.

    Args:
        simulator: a `hexsitl.simulator.Simulator` of this one airframe (batch 1).
        controller: a `PositionController` for the same airframe and physics config.
        params: the ParamStore (speeds, takeoff altitude, world size, ...).
        pilot: an OnnxPilot (None: Mission is refused).
        mission: the initial Mission (e.g. from --track), or None; it repeats as HX_MIS_LOOP says.
    """

    def __init__(self, simulator, controller, params, pilot=None, mission=None, battery: Battery | None = None):
        self.sim, self.ctrl, self.params, self.pilot = simulator, controller, params, pilot
        self.config = simulator.config
        self.physics: Physics = self.config.physics
        self.dt = float(self.config.dt)
        self.n = int(simulator.nu)
        self.idle = 0.25 * np.asarray(controller.hover_result.u, dtype=float)
        self.preflight = None  # PreflightResult of the policy (None: not run yet)
        self._preflight_time = None
        self.mission = self._own_geometry(self._looped(mission))
        self.battery = battery if battery is not None else Battery()
        self.events: list = []
        self.terminated: str | None = None
        self.time = 0.0  # s of simulated time since start (never reset: telemetry timestamps)
        self.reset()

    # ---- state ----------------------------------------------------------------------------------
    def reset(self) -> None:
        """Boot state: at rest on the ground at home, disarmed, Hold."""
        self.state = np.array(self.sim.initial_state()[0], dtype=float)
        self.armed, self.mode, self.phase, self.terminated = False, FlightMode.HOLD, Phase.IDLE, None
        self.landed = self.on_ground = True
        self.ground_time = self.landed_time = self.yaw_sp = self.arrived_time = 0.0
        self.commands = np.zeros(self.n)
        self.setpoint, self.goal = np.zeros(3), np.zeros(3)
        self.battery.reset()
        self.tracker = self._tracker(self.mission)
        self.mission_state = "not started"
        self.plan, self.leg, self.flying = None, None, None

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

    @property
    def landed_state(self) -> LandedState:
        if self.landed:
            return LandedState.ON_GROUND
        if self.mode is FlightMode.TAKEOFF or self.phase is Phase.TAKEOFF:
            return LandedState.TAKEOFF
        if self.phase is Phase.LAND:
            return LandedState.LANDING
        return LandedState.IN_AIR

    @property
    def target_seq(self) -> int:
        """Mission item seq of the target gate (0 without a mission)."""
        if self.mission is None or self.tracker is None:
            return 0
        g = min(self.tracker.target, self.mission.n_gates - 1)
        return self.mission.gate_seq[g]

    @property
    def pilot_mode(self) -> PilotMode:
        return PilotMode(int(self.params["HX_PILOT"]))

    @staticmethod
    def _tracker(mission):
        return GateTracker(mission.track, once=not mission.repeat) if mission is not None else None

    def preflight_check(self):
        """The policy's PreflightResult, run once per HX_PF_TIME value (None without a policy).
        A new verdict clears the leg plan, so the legs are planned again with it."""
        if self.pilot is None:
            return None
        seconds = float(self.params["HX_PF_TIME"])
        if self.preflight is None or self._preflight_time != seconds:
            from hexsitl.sitl.preflight import check_policy

            self.preflight = check_policy(self.pilot, self.sim.airframes[0], self.config, self.ctrl,
                                          self._pilot_track(), seconds)
            self._preflight_time = seconds
            self.plan = None
        return self.preflight

    def _policy_fit(self) -> bool:
        """A policy that passed (or has not yet been given) its preflight check."""
        return self.pilot is not None and (self.preflight is None or self.preflight.ok)

    def _say(self, severity: Severity, text: str) -> None:
        self.events.append(StatusText(severity, text))

    def _relative_yaw(self) -> float:
        return float(self.ctrl.body_yaw(self.state[None])[0])

    # ---- commands (each returns a CommandResult) ------------------------------------------------
    def arm(self) -> CommandResult:
        if self.terminated:
            self._say(Severity.CRITICAL, "arming refused: flight terminated, reboot the vehicle")
            return CommandResult.DENIED
        if self.armed:
            return CommandResult.ACCEPTED
        if not self.landed:
            return CommandResult.DENIED
        if self.pilot is not None and self.pilot_mode is not PilotMode.MODEL:
            check = self.preflight_check()
            if not check.ok and self.pilot_mode is PilotMode.POLICY:
                self._say(Severity.CRITICAL, f"arm refused, preflight: {check.reason}")
                return CommandResult.DENIED
            if not check.ok:
                self._say(Severity.WARNING, f"preflight: {check.reason}; model flies")
        self.armed = True
        self._say(Severity.INFO, "armed")
        if self.mode is FlightMode.TAKEOFF:
            self.takeoff(None)
        elif self.mode is FlightMode.MISSION:
            self.start_mission()
        return CommandResult.ACCEPTED

    def disarm(self, force: bool = False) -> CommandResult:
        if not self.armed:
            return CommandResult.ACCEPTED
        if not (self.landed or force):
            self._say(Severity.WARNING, "disarming refused: in the air (force with 21196)")
            return CommandResult.DENIED
        self.armed = False
        self.mode, self.phase = FlightMode.HOLD, Phase.IDLE
        self._say(Severity.INFO, "disarmed")
        return CommandResult.ACCEPTED

    def takeoff(self, altitude: float | None) -> CommandResult:
        """Climb to `altitude` m above home (None or NaN: MIS_TAKEOFF_ALT) above the present position."""
        if altitude is None or not math.isfinite(altitude):
            altitude = self.params["MIS_TAKEOFF_ALT"]
        if not 0.3 <= altitude <= self.params["HX_WORLD_ALT"]:
            return CommandResult.DENIED
        if not self.armed or self.terminated:
            self.mode = FlightMode.TAKEOFF
            return CommandResult.DENIED if self.terminated else CommandResult.ACCEPTED
        pos = self.kin[0]
        self.mode, self.phase = FlightMode.TAKEOFF, Phase.TAKEOFF
        self._start_ramp(np.array([pos[0], pos[1], -altitude]))
        self.landed = False
        return CommandResult.ACCEPTED

    def hold(self, goal=None) -> CommandResult:
        """Hold where the vehicle is (or fly to `goal` (3,) NED and hold there)."""
        self.mode = FlightMode.HOLD
        if self.landed:
            self.phase = Phase.IDLE
            return CommandResult.ACCEPTED if goal is None else CommandResult.DENIED
        self.phase = Phase.HOLD
        pos = self.kin[0] if goal is None else np.asarray(goal, dtype=float)
        target = np.array([pos[0], pos[1], min(pos[2], -MIN_HOLD_ALTITUDE)])
        if goal is None:
            self.setpoint, self.goal, self.yaw_sp = target.copy(), target, self._relative_yaw()
        else:
            self._start_ramp(target)
        return CommandResult.ACCEPTED

    def land(self) -> CommandResult:
        """Descend at MPC_LAND_SPEED where the vehicle is (the setpoint goes 1 m below the ground)."""
        return self._auto(FlightMode.LAND, Phase.LAND, lambda p: np.array([p[0], p[1], 1.0]))

    def rtl(self) -> CommandResult:
        """Climb to at least RTL_RETURN_ALT, fly home at MPC_XY_CRUISE, land."""
        return self._auto(FlightMode.RTL, Phase.RTL_CLIMB,
                          lambda p: np.array([p[0], p[1], min(p[2], -self.params["RTL_RETURN_ALT"])]))

    def _auto(self, mode: FlightMode, phase: str, goal) -> CommandResult:
        self.mode = mode
        if self.landed:
            self.phase = Phase.IDLE
        else:
            self.phase = phase
            self._start_ramp(goal(self.kin[0]))
        return CommandResult.ACCEPTED

    def start_mission(self, first_seq: int | None = None) -> CommandResult:
        if self.mission is None:
            self._say(Severity.WARNING, "mission refused: no mission uploaded")
            return CommandResult.DENIED
        if self.terminated:
            return CommandResult.DENIED
        if self.pilot_mode is PilotMode.POLICY:
            check = self.preflight_check()
            if check is None or not check.ok:
                self._say(Severity.CRITICAL, "mission refused: policy failed preflight")
                return CommandResult.DENIED
        if first_seq is not None and not self.set_current(first_seq):
            return CommandResult.DENIED
        if self.tracker.done:
            self.tracker.reset(0)
        self.mode = FlightMode.MISSION
        self.mission_state = "active"
        self.plan, self.flying = None, None
        if not self.armed:
            self.phase = Phase.IDLE
        elif self.landed:
            self.phase = Phase.TAKEOFF
            pos = self.kin[0]
            self._start_ramp(np.array([pos[0], pos[1], -self.params["MIS_TAKEOFF_ALT"]]))
            self.landed = False
        else:
            self._enter_mission_flight()
        return CommandResult.ACCEPTED

    def set_current(self, seq: int) -> bool:
        """Make the gate of mission item `seq` (or the next gate after it) the target."""
        if self.mission is None:
            return False
        gate = self.mission.gate_for_seq(int(seq))
        if gate is None:
            return False
        self.tracker.reset(gate)
        if self.mode is FlightMode.MISSION and self.phase in MISSION_PHASES:
            self._enter_mission_flight()  # the leg towards the new target, with its pilot
        return True

    def set_mission(self, mission) -> None:
        """Replace the mission (None: clear it); a mission in flight restarts at its first gate."""
        self.mission = mission = self._own_geometry(mission)
        self.tracker = self._tracker(mission)
        self.mission_state = "not started"
        self.plan = None
        if self.mode is FlightMode.MISSION:
            if mission is None:
                self.hold()
            elif self.phase in MISSION_PHASES:
                self._enter_mission_flight()

    def reboot(self) -> CommandResult:
        if self.armed:
            return CommandResult.DENIED
        self.reset()
        self._say(Severity.INFO, "rebooted")
        return CommandResult.ACCEPTED

    def param_changed(self, name: str) -> None:
        """React to a parameter set: HX_PILOT re-plans the legs, HX_MIS_LOOP repeats the mission or not.

        HX_PILOT and HX_PF_TIME also run the preflight check unless the model-based controller
        flies everything (HX_PILOT = 2): a policy armed model-based has not been checked yet.
        """
        if name in ("HX_PILOT", "HX_PF_TIME"):
            if name == "HX_PILOT":
                self.plan = None
            if self.pilot_mode is not PilotMode.MODEL:
                self.preflight_check()
        elif name == "HX_MIS_LOOP" and self.mission is not None:
            self.mission = self._looped(self.mission)
            self.tracker.once = not self.mission.repeat

    def _looped(self, mission):
        """`mission` repeating or flown once as HX_MIS_LOOP says (None stays None)."""
        if mission is None:
            return None
        return dataclasses.replace(mission, repeat=self.params["HX_MIS_LOOP"] == 1)

    def set_state(self, state) -> None:
        """Teleport the body to `state` (nx,) (tools and tests; the next step checks it)."""
        self.state = np.array(state, dtype=float).reshape(self.state.shape)
        self.landed = self.landed and self.state[2] >= 0.0

    # ---- stepping -------------------------------------------------------------------------------
    def step(self) -> None:
        """Advance one control step dt."""
        u = self._command()
        self.commands = u
        nxt = self.sim.step(self.state[None], u[None])[0]
        self.time += self.dt
        if self._check_world(nxt):
            return
        self.state = np.array(nxt, dtype=float)
        self.on_ground = rest_on_ground(self.state, self.physics)
        self.ground_time = self.ground_time + self.dt if self.on_ground else 0.0
        self.battery.update(u, self.dt, self.armed)
        self._transitions()

    def _check_world(self, nxt) -> bool:
        bad = (not np.all(np.isfinite(nxt))) or bool(np.any(getattr(self.sim, "invalid", False)))
        if bad:
            return self.terminate("simulation diverged (non-finite state)")
        p, v = nxt[0:3], nxt[3:6]
        if float(np.linalg.norm(v)) > MAX_SPEED:
            return self.terminate(f"simulation diverged (speed {np.linalg.norm(v):.0f} m/s)")
        if math.hypot(p[0], p[1]) > self.params["HX_WORLD_RAD"] or -p[2] > self.params["HX_WORLD_ALT"]:
            return self.terminate("left the world bounds")
        return False

    def terminate(self, reason: str) -> bool:
        """Flight termination: back on the ground at home, disarmed, arming refused until reboot."""
        self.reset()
        self.terminated = reason
        self._say(Severity.EMERGENCY, f"flight terminated: {reason}")
        return True

    def _start_ramp(self, goal) -> None:
        self.setpoint = self.kin[0].copy()
        self.goal = np.asarray(goal, dtype=float)
        self.yaw_sp = self._relative_yaw()

    def _follow(self) -> np.ndarray:
        p = self.params
        if self.phase is Phase.LAND:  # descend where the body is: brake, do not fly back over the ground
            self.goal[:2] = self.setpoint[:2] = self.state[0:2]
        self.setpoint = ramp(self.setpoint, self.goal, self.dt, p["MPC_XY_CRUISE"], p["MPC_Z_VEL_MAX_UP"],
                             p["MPC_LAND_SPEED"])
        return self.ctrl.command(self.state, self.setpoint, self.yaw_sp)

    def _pilot_track(self):
        """The track the policy was trained on (its ONNX metadata), or None."""
        return getattr(getattr(self.pilot, "info", None), "track", None)

    def _own_geometry(self, mission):
        """The mission, its gates snapped to the policy's own track when they are those gates.

        A ground station sends waypoints as 1e-7 degree integers (about 1 cm), so the policy's
        own track comes back a few millimetres off; learned racing policies can be that
        sensitive (docs/sitl.md). Gates within 5 cm of the policy's, in order, are replaced by the
        policy's exact track (its looping geometry too, so the policy sees what it trained on;
        whether the mission repeats stays the mission's); everything else stays as uploaded.
        """
        own = self._pilot_track()
        if mission is None or own is None or not _same_gates(own, mission.track):
            return mission
        return dataclasses.replace(mission, track=own)

    def entry_point(self) -> np.ndarray:
        """(3,) NED point where the policy takes over: ENTRY_OFFSET before the target gate,
        kept inside the mission area."""
        track, k = self.mission.track, self.tracker.target
        if k == 0 and self.is_own_track():
            point = np.asarray(self._pilot_track().start_position, dtype=float)  # the fitness flight's start
        else:
            point = track.gate_positions[k] - ENTRY_OFFSET * track.gate_normals[k]
        lo, hi = np.asarray(track.bounds_min) + 0.5, np.asarray(track.bounds_max) - 0.5
        return np.clip(point, lo, hi)

    def is_own_track(self) -> bool:
        """Whether the mission's gates are the policy's own track (snapped by _own_geometry)."""
        own = self._pilot_track()
        return self.mission is not None and own is not None and self.mission.track.gates == own.gates

    def _ensure_plan(self) -> None:
        if self.plan is None:
            self.plan = plan_legs(self.pilot_mode, self.mission.track, self._pilot_track(), self.is_own_track(),
                                  self._policy_fit())
            self._say(Severity.INFO, f"pilot {self.pilot_mode.name.lower()}: {self.plan.summary()}")

    def _enter_mission_flight(self) -> None:
        """Start the leg towards the target gate with its pilot."""
        self.tracker.resync(self.kin[0])  # the tracker did not see the body outside Mission
        self._start_leg(from_policy=False)

    def _start_leg(self, from_policy: bool) -> None:
        """Fly towards the target gate: the policy (from a settled hover at its entry point, unless
        it is already flying) or a model-based leg."""
        self._ensure_plan()
        k = self.tracker.target
        pilot = self.plan.pilots[k]
        if pilot is not self.flying:
            why = self.plan.reasons[k]
            self._say(Severity.INFO, f"leg {k}: {pilot.value}" + (f", {why}" if why and pilot is Pilot.MODEL else ""))
            self.flying = pilot
        if pilot is Pilot.MODEL:
            self.leg = ModelLeg(self.mission.track, k)
            if self.phase not in (Phase.APPROACH, Phase.MODEL_LEG):  # no setpoint to follow on from
                self._start_ramp(self.leg.goal(self.kin[0]))
            self.phase = Phase.MODEL_LEG
            return
        self.leg = None
        if from_policy:
            return
        pos, entry = self.kin[0], self.entry_point()
        if np.linalg.norm(pos - entry) <= ENTRY_SETTLED and np.linalg.norm(self.state[3:6]) < ENTRY_SETTLED:
            self.phase = Phase.POLICY
        else:
            self.phase = Phase.APPROACH
            self.arrived_time = 0.0
            self._start_ramp(entry)

    def _command(self) -> np.ndarray:
        if not self.armed:
            return np.zeros(self.n)
        if self.landed or self.phase is Phase.IDLE:
            return self.idle.copy()
        if self.phase is Phase.POLICY:
            u = self.pilot.act(self.state, self.mission.track, self.tracker.target)
            if np.all(np.isfinite(u)):
                return u
            self._say(Severity.ERROR, "policy output not finite: holding")
            self.hold()
        elif self.phase is Phase.MODEL_LEG:
            self.goal = self.leg.goal(self.state[0:3])
        return self._follow()

    def _arrived(self) -> bool:
        return bool(np.linalg.norm(self.setpoint - self.goal) < 1e-9
                    and np.linalg.norm(self.state[0:3] - self.goal) < ARRIVED
                    and np.linalg.norm(self.state[3:6]) < 0.3)

    def _impatient(self) -> bool:
        """Within ARRIVED of the entry point for ENTRY_PATIENCE s (counted in `arrived_time`)."""
        self.arrived_time += self.dt
        return self.arrived_time >= ENTRY_PATIENCE

    def _settled(self) -> bool:
        return bool(np.linalg.norm(self.state[0:3] - self.goal) < ENTRY_SETTLED
                    and np.linalg.norm(self.state[3:6]) < ENTRY_SETTLED)

    def _transitions(self) -> None:
        phase, pos = self.phase, self.state[0:3]
        if phase is Phase.TAKEOFF and self._arrived():
            if self.mode is FlightMode.MISSION:
                self._enter_mission_flight()
            else:
                self.mode, self.phase = FlightMode.HOLD, Phase.HOLD
        elif phase in MISSION_PHASES:
            self._mission_step(pos)
            if (self.phase is Phase.APPROACH and self._arrived() and (self._settled() or self._impatient())):
                if not self._settled():
                    self._say(Severity.WARNING, f"not settled after {ENTRY_PATIENCE:g} s: handing over anyway")
                self.phase = Phase.POLICY
        elif phase is Phase.RTL_CLIMB and self._arrived():
            self.phase = Phase.RTL_RETURN
            self._start_ramp(np.array([0.0, 0.0, self.goal[2]]))
        elif phase is Phase.RTL_RETURN and self._arrived():
            self.phase = Phase.LAND
            self._start_ramp(np.array([pos[0], pos[1], 1.0]))
        elif phase is Phase.LAND and self.ground_time >= TOUCHDOWN_TIME:
            self.phase, self.landed, self.landed_time = Phase.IDLE, True, 0.0
            self._say(Severity.INFO, "landed")
        if not self.armed and not self.landed and self.ground_time >= TOUCHDOWN_TIME:
            self.landed, self.phase = True, Phase.IDLE
        if self.landed and self.armed:
            self.landed_time += self.dt
            delay = self.params["COM_DISARM_LAND"]
            if self.mode in (FlightMode.LAND, FlightMode.RTL) and delay >= 0 and self.landed_time >= delay:
                self.disarm()

    @property
    def flying_now(self):
        """The Pilot flying the vehicle in Mission right now (the PositionController also flies
        the approach to a policy leg), or None outside a mission flight."""
        return _FLYING.get(self.phase)

    def _mission_step(self, pos) -> None:
        """Gate passing in every mission phase (the tracker sees each step, as the env's rule does)."""
        track = self.mission.track
        gate = self.tracker.update(pos)
        if gate is not None:
            self.events.append(GateReached(self.mission.gate_seq[gate], gate))
        if self.tracker.done:
            self.mission_state = "complete"
            end = self.mission.end_action or END_ACTIONS[int(self.params["HX_MIS_END"])]
            self._say(Severity.INFO, f"mission complete: {end}")
            self.flying, self.leg = None, None
            {"land": self.land, "rtl": self.rtl}.get(end, self.hold)()
        elif self.phase is not Phase.APPROACH and not inside(pos, track.bounds_min, track.bounds_max):
            self._say(Severity.WARNING, "left the mission area: holding")
            self.flying, self.leg = None, None
            self.hold()
        elif gate is not None:
            self._start_leg(from_policy=self.phase is Phase.POLICY)
