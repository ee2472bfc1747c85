"""The navigator: flies the mission gate by gate (PX4's navigator), once the commander is in Mission mode.

It owns the mission (snapped to the policy's own track when those are its gates), the gate
tracker, the leg plan (`leg_plan.plan_legs`: who flies each leg) and the leg in flight. Each leg
is flown by the pilot the plan gives it: the ONNX policy (handed over at a settled hover at its
entry point, ENTRY_OFFSET before the gate, after the PositionController's approach), the
PositionController (`model_leg.ModelLeg`), or the optimal pilot (`optimal_pilot.OptimalPilot`,
HX_PILOT = 3, its own track only): its trajectory starts where Takeoff leaves the vehicle (the
takeoff point, MIS_TAKEOFF_ALT above home, moved up to START_REACH into the track's bounds:
`optimal_pilot.trajectory_start`, and the commander's takeoff climbs to that height; else the
track start), so after a takeoff the body is already
settled there and the tracker races at once; from anywhere else the PositionController brings
the body to the trajectory's start state (its position and yaw, at rest: the same settled
hand-over as a policy's). The tracker flies the trajectory with its clock at 0 from that step
("optimal: race start" STATUSTEXT), through every gate of the mission as it loops; a body more
than TRACK_LOST m off the reference is handed back to the commander (hold). The optimal pilot is
made, solved and checked (`preflight.check_optimal`) on first need (`optimal_preflight`: when
the vehicle starts in optimal mode or HX_PILOT becomes 3), again on the ground when
MIS_TAKEOFF_ALT moved its start (at the next arming or Mission), and otherwise kept.
Its phases are APPROACH, POLICY, MODEL_LEG and OPTIMAL (`PHASES`); at the mission's end, or when
the body leaves the mission area, it hands back to the commander (end action, or hold).

A new pilot kind plugs in here: a `Pilot` value in leg_plan, a branch in `start_leg` that sets
up its leg and phase, and one in `command` that returns its motor commands (or the setpoint
the PositionController follows); the optimal pilot is the worked example.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from hexsitl.env.config import StartConfig
from hexsitl.sitl.events import GateReached
from hexsitl.sitl.gates import GateTracker
from hexsitl.sitl.ground import inside
from hexsitl.sitl.leg_plan import LegPlan, Pilot, PilotMode, plan_legs
from hexsitl.sitl.model_leg import ModelLeg
from hexsitl.sitl.modes import FlightMode, Phase, Severity
from hexsitl.sitl.optimal_pilot import TRACK_LOST, OptimalPilot, trajectory_start
from hexsitl.sitl.preflight import PreflightResult, check_optimal, inside_box, start_yaw

if TYPE_CHECKING:
    from hexsitl.sitl.vehicle import Vehicle

#: m before the target gate, against its normal, where the policy takes over: where hexsitl's
#: training episodes start (StartConfig.gate_offset), so the hand-over is a state it trained from
ENTRY_OFFSET = StartConfig().gate_offset
#: m and m/s: the approach hands over only once the body hovers this still at the entry point
#: (the fitness flight starts from rest; a policy is not asked to catch a drifting body)
ENTRY_SETTLED = 0.05
#: s within ARRIVED of the entry point after which the policy takes over even if not that still
ENTRY_PATIENCE = 3.0
#: rad: the optimal pilot takes a settled body without an approach only when it also faces the
#: trajectory's start yaw this closely
ENTRY_YAW = 0.05
#: who flies in each mission phase (the PositionController also flies the approach to a policy leg)
FLYING = {Phase.POLICY: Pilot.POLICY, Phase.APPROACH: Pilot.MODEL, Phase.MODEL_LEG: Pilot.MODEL,
          Phase.OPTIMAL: Pilot.OPTIMAL}
#: phases of Mission mode in which the gate tracker follows the body
MISSION_PHASES = frozenset(FLYING)
#: HX_MIS_END values
END_ACTIONS = ("hold", "land", "rtl")


def same_gates(a, b, tol: float = 0.05) -> bool:
    """Whether tracks `a` and `b` have the same gate positions (within tol m), in order."""
    pa, pb = np.asarray(a.gate_positions), np.asarray(b.gate_positions)
    return pa.shape == pb.shape and bool(np.all(np.abs(pa - pb) <= tol))


#: the STATUSTEXT with which the optimal leg starts its clock (followed by its gates and the optimum)
RACE_START = "optimal: race start"
#: the optimal pilot's leg-plan STATUSTEXT, the first it says in Mission (`ensure_plan`)
OPTIMAL_PLAN = "pilot optimal: "
#: every pilot mode's leg-plan STATUSTEXT starts so (`pilot auto: all legs policy`): said in Mission's first step
PLAN = "pilot "
#: the STATUSTEXT with which the policy takes a leg over from the approach (followed by the gate)
POLICY_TAKEOVER = "policy: takes over at gate "


class Navigator:
    """Mission navigation of one vehicle (see the module doc).

    State: mission (Mission or None), tracker (GateTracker or None), mission_state ("not started",
    "active", "complete"), plan (LegPlan or None: made at the next leg start), leg (the ModelLeg
    in flight, or None), flying (the Pilot of the leg in flight, or None), arrived_time (s within
    ARRIVED of the entry point), optimal (the OptimalPilot, None until first needed),
    optimal_check (its PreflightResult, None until run), optimal_step (control steps since the
    optimal leg started).
    """

    PHASES = MISSION_PHASES

    def __init__(self, vehicle: Vehicle, mission=None):
        self.v = vehicle
        self.mission = self.own_geometry(self.looped(mission))
        self.optimal: OptimalPilot | None = None
        self.optimal_check: PreflightResult | None = None
        self.optimal_step = 0
        self._policy_yaw: float | None = None  # the policy's start yaw (entry_yaw), solved on first need
        self.reset()

    def reset(self) -> None:
        """Boot state: the mission kept, its tracker at the first gate, no plan, no leg."""
        self.tracker = self._tracker(self.mission)
        self.mission_state = "not started"
        self.plan: LegPlan | None = None
        self.leg: ModelLeg | None = None
        self.flying: Pilot | None = None
        self.arrived_time = 0.0

    @staticmethod
    def _tracker(mission) -> GateTracker | None:
        return GateTracker(mission.track, once=not mission.repeat) if mission is not None else None

    @property
    def target_seq(self) -> int:
        """Mission item seq of the target gate (0 without a mission)."""
        if self.mission is None or self.tracker is None:
            return 0
        g = min(self.tracker.target, self.mission.n_gates - 1)
        return self.mission.gate_seq[g]

    @property
    def flying_now(self) -> Pilot | None:
        """The Pilot flying the vehicle in Mission right now (the PositionController also flies
        the approach to a policy leg), or None outside a mission flight."""
        return FLYING.get(self.v.phase)

    # ---- the mission and its geometry -----------------------------------------------------------
    def pilot_track(self):
        """The track the policy was trained on (its ONNX metadata), or None."""
        return getattr(getattr(self.v.pilot, "contract", None), "track", None)

    def looped(self, mission):
        """`mission` repeating or flown once as HX_MIS_LOOP says (None stays None)."""
        if mission is None:
            return None
        return dataclasses.replace(mission, repeat=self.v.params["HX_MIS_LOOP"] == 1)

    def loop_changed(self) -> None:
        """HX_MIS_LOOP changed: the mission repeats or not from now on."""
        if self.mission is not None:
            self.mission = self.looped(self.mission)
            assert self.tracker is not None
            self.tracker.once = not self.mission.repeat

    def own_geometry(self, mission):
        """The mission, its gates snapped to the policy's own track when they are those gates.

        A ground station sends waypoints as 1e-7 degree integers (about 1 cm), so the policy's
        own track comes back a few millimetres off; learned racing policies can be that
        sensitive (docs/sitl.md). Gates within 5 cm of the policy's, in order, are replaced by the
        policy's exact track (its looping geometry too, so the policy sees what it trained on;
        whether the mission repeats stays the mission's); everything else stays as uploaded.
        """
        own = self.pilot_track()
        if mission is None or own is None or not same_gates(own, mission.track):
            return mission
        return dataclasses.replace(mission, track=own)

    def is_own_track(self) -> bool:
        """Whether the mission's gates are the policy's own track (snapped by own_geometry)."""
        own = self.pilot_track()
        return self.mission is not None and own is not None and self.mission.track.gates == own.gates

    def entry_point(self) -> np.ndarray:
        """(3,) NED point where the policy takes over: ENTRY_OFFSET before the target gate,
        kept inside the mission area; for the optimal pilot, its trajectory's start."""
        assert self.mission is not None and self.tracker is not None
        if self.flying is Pilot.OPTIMAL and self.optimal is not None:
            return np.array(self.optimal.start[0:3], dtype=float)
        track, k = self.mission.track, self.tracker.target
        own = self.pilot_track()
        if k == 0 and self.is_own_track():
            point = np.asarray(own.start_position, dtype=float)  # the fitness flight's start
        else:
            point = track.gate_positions[k] - ENTRY_OFFSET * track.gate_normals[k]
        return inside_box(track, point)

    def entry_yaw(self) -> float | None:
        """The yaw (rad, the PositionController's) the body must face at the entry point, or None
        for any: the optimal trajectory's start yaw, or the fitness start's for a policy taking
        over at gate 0 of its own track (the state its preflight check flew from)."""
        assert self.tracker is not None
        v = self.v
        if self.flying is Pilot.OPTIMAL and self.optimal is not None:
            return float(v.ctrl.body_yaw(self.optimal.start[None])[0])
        if self.flying is Pilot.POLICY and self.tracker.target == 0 and self.is_own_track():
            if self._policy_yaw is None:  # one hover solve per vehicle (its body and track are fixed)
                self._policy_yaw = start_yaw(v.ctrl, v.sim.airframes[0], v.config, self.pilot_track())
            return self._policy_yaw
        return None

    def set_mission(self, mission) -> None:
        """Replace the mission (None: clear it); a mission in flight restarts at its first gate."""
        v = self.v
        self.mission = mission = self.own_geometry(mission)
        self.tracker = self._tracker(mission)
        self.mission_state = "not started"
        self.plan = None
        if v.commander.mode is FlightMode.MISSION:
            if mission is None:
                v.commander.hold()
            elif v.phase in MISSION_PHASES:
                self.enter()

    def set_current(self, seq: int) -> bool:
        """Make the gate of mission item `seq` (or the next gate after it) the target."""
        if self.mission is None:
            return False
        gate = self.mission.gate_for_seq(int(seq))
        if gate is None:
            return False
        assert self.tracker is not None
        self.tracker.reset(gate)
        if self.v.commander.mode is FlightMode.MISSION and self.v.phase in MISSION_PHASES:
            self.enter()  # the leg towards the new target, with its pilot
        return True

    # ---- the optimal pilot ----------------------------------------------------------------------
    def optimal_start(self):
        """(3,) NED m where the optimal trajectory starts (the takeoff point), or None (the track
        start); None also without a track."""
        track = self.pilot_track()
        return None if track is None else trajectory_start(track, self.v.params["MIS_TAKEOFF_ALT"])

    def optimal_preflight(self) -> PreflightResult:
        """The optimal pilot's PreflightResult: made, solved and checked on the first call (the
        body and physics the vehicle flies, the policy's own track, from `optimal_start`), then
        kept; made again on the ground when MIS_TAKEOFF_ALT moved the start. A new verdict clears
        the leg plan."""
        start = self.optimal_start()
        moved = self.optimal is not None and self.optimal.start_position != (
            None if start is None else tuple(float(x) for x in start))
        if self.optimal_check is None or (moved and self.v.commander.landed):
            track = self.pilot_track()
            if track is None:
                self.optimal_check = PreflightResult(False, "no track to fly (the policy names none)", 0.0, 0)
            else:
                self.optimal = OptimalPilot(self.v.sim.airframes[0], track, self.v.config, start=start)
                self.optimal_check = check_optimal(self.optimal)
            self.plan = None
        return self.optimal_check

    def _start_optimal(self) -> None:
        """The optimal leg begins: its clock at 0 from this step."""
        assert self.optimal is not None
        self.v.phase = Phase.OPTIMAL
        self.optimal_step = 0
        p = self.optimal  # the trajectory's gates in 12 s from its start, and the body's optimal fitness
        self.v.say(Severity.INFO, f"{RACE_START}, {p.fitness} in 12 s (optimum {p.optimum})")

    # ---- flying the legs ------------------------------------------------------------------------
    def activate(self) -> None:
        """Mission mode begins: a finished tracker starts over, the legs are planned afresh."""
        assert self.tracker is not None
        if self.tracker.done:
            self.tracker.reset(0)
        self.mission_state = "active"
        self.plan, self.flying = None, None

    def ensure_plan(self) -> LegPlan:
        v = self.v
        if self.plan is None:
            assert self.mission is not None
            mode = v.commander.pilot_mode
            unfit = None
            if mode is PilotMode.OPTIMAL:
                check = self.optimal_preflight()
                unfit = None if check.ok else check.reason
            self.plan = plan_legs(mode, self.mission.track, self.pilot_track(), self.is_own_track(),
                                  v.commander.policy_fit(), optimal_unfit=unfit)
            v.say(Severity.INFO, f"pilot {mode.name.lower()}: {self.plan.summary()}")
        return self.plan

    def enter(self) -> None:
        """Start the leg towards the target gate with its pilot."""
        assert self.tracker is not None
        self.tracker.resync(self.v.kin[0])  # the tracker did not see the body outside Mission
        self.start_leg(from_policy=False)

    def start_leg(self, from_policy: bool) -> None:
        """Fly towards the target gate: the policy (from a settled hover at its entry point, unless
        it is already flying) or a model-based leg."""
        v = self.v
        plan = self.ensure_plan()
        assert self.mission is not None and self.tracker is not None
        k = self.tracker.target
        pilot = plan.pilots[k]
        if pilot is not self.flying:
            why = plan.reasons[k]
            v.say(Severity.INFO, f"leg {k}: {pilot.value}" + (f", {why}" if why and pilot is Pilot.MODEL else ""))
            self.flying = pilot
        if pilot is Pilot.MODEL:
            self.leg = ModelLeg(self.mission.track, k)
            if v.phase not in (Phase.APPROACH, Phase.MODEL_LEG):  # no setpoint to follow on from
                v.start_ramp(self.leg.goal(v.kin[0]))
            v.phase = Phase.MODEL_LEG
            return
        self.leg = None
        if from_policy:
            return
        pos, entry = v.kin[0], self.entry_point()
        if np.linalg.norm(pos - entry) <= ENTRY_SETTLED and np.linalg.norm(v.state[3:6]) < ENTRY_SETTLED \
                and self._facing_start():
            self._hand_over()
        else:
            v.phase = Phase.APPROACH
            self.arrived_time = 0.0
            v.start_ramp(entry)
            yaw = self.entry_yaw()
            if yaw is not None:  # face the start yaw, as the pilot's start state does
                v.yaw_sp = yaw

    def _facing_start(self) -> bool:
        """Whether the body faces the entry yaw within ENTRY_YAW (always true where any yaw does)."""
        yaw = self.entry_yaw()
        if yaw is None:
            return True
        err = yaw - self.v.relative_yaw()
        return abs((err + np.pi) % (2 * np.pi) - np.pi) < ENTRY_YAW

    def _hand_over(self) -> None:
        """The approach is done: the planned pilot takes the vehicle (and says so: a ground station
        times a race from this STATUSTEXT, as the fitness flight counts from its start)."""
        if self.flying is Pilot.OPTIMAL:
            self._start_optimal()
        else:
            assert self.tracker is not None
            self.v.phase = Phase.POLICY
            self.v.say(Severity.INFO, f"{POLICY_TAKEOVER}{self.tracker.target}")

    def command(self) -> np.ndarray | None:
        """The motor commands (n,) of the leg's pilot this step, or None when the vehicle's
        PositionController flies (its goal updated for a model-based leg)."""
        v = self.v
        if v.phase is Phase.POLICY:
            assert self.mission is not None and self.tracker is not None
            u = v.pilot.act(v.state, self.mission.track, self.tracker.target)
            if np.all(np.isfinite(u)):
                return u
            v.say(Severity.ERROR, "policy output not finite: holding")
            v.commander.hold()
        elif v.phase is Phase.MODEL_LEG:
            assert self.leg is not None
            v.goal = self.leg.goal(v.state[0:3])
        elif v.phase is Phase.OPTIMAL:
            return self._optimal_command()
        return None

    def _optimal_command(self) -> np.ndarray | None:
        """The optimal pilot's commands this step, or None after handing back to the commander."""
        v, pilot, k = self.v, self.optimal, self.optimal_step
        assert pilot is not None
        if pilot.ended(k):
            v.say(Severity.INFO, "optimal: the trajectory ends: holding")
        elif (off := pilot.off_track(k, v.state)) > TRACK_LOST:
            v.say(Severity.WARNING, f"optimal: {off:.1f} m off the trajectory: holding")
        else:
            self.optimal_step += 1
            return pilot.act(k, v.state)
        self.flying, self.leg = None, None
        v.commander.hold()
        return None

    def _impatient(self) -> bool:
        """Within ARRIVED of the entry point for ENTRY_PATIENCE s (counted in `arrived_time`)."""
        self.arrived_time += self.v.dt
        return self.arrived_time >= ENTRY_PATIENCE

    def _settled(self) -> bool:
        v = self.v
        return bool(np.linalg.norm(v.state[0:3] - v.goal) < ENTRY_SETTLED
                    and np.linalg.norm(v.state[3:6]) < ENTRY_SETTLED)

    def step(self, pos) -> None:
        """After a control step in a mission phase: gate passing (the tracker sees each step, as the
        env's rule does), the mission's end, the mission area, the next leg, the policy hand-over."""
        v = self.v
        assert self.mission is not None and self.tracker is not None
        track = self.mission.track
        gate = self.tracker.update(pos)
        if gate is not None:
            v.emit(GateReached(self.mission.gate_seq[gate], gate))
        if self.tracker.done:
            self.mission_state = "complete"
            end = self.mission.end_action or END_ACTIONS[int(v.params["HX_MIS_END"])]
            v.say(Severity.INFO, f"mission complete: {end}")
            self.flying, self.leg = None, None
            v.commander.end_mission(end)
        elif v.phase is not Phase.APPROACH and not inside(pos, track.bounds_min, track.bounds_max):
            v.say(Severity.WARNING, "left the mission area: holding")
            self.flying, self.leg = None, None
            v.commander.hold()
        elif gate is not None:
            self.start_leg(from_policy=v.phase in (Phase.POLICY, Phase.OPTIMAL))
        if v.phase is Phase.APPROACH and v.arrived():
            settled = self._settled()
            ready = settled and self._facing_start()
            if ready or self._impatient():
                if not ready:
                    why = "not settled" if not settled else "not facing the entry yaw"
                    v.say(Severity.WARNING, f"{why} after {ENTRY_PATIENCE:g} s: handing over anyway")
                self._hand_over()
