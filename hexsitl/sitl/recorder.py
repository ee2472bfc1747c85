"""The SITL flight recorder: a PX4-style ULog file for every armed flight, fed by the vehicle's per-step hook.

`UlogRecorder` is a `FlightObserver` (observer.py): the vehicle hands it a `StepRecord` after
every control step. On the step that arms the vehicle it opens a new file, named as PX4 names
its logs, `LOG_DIR/YYYY-MM-DD/HH_MM_SS.ulg` (UTC); while armed it logs the PX4 topics of
`hexsitl.ulog_topics` through `hexsitl.ulog_flight.FlightLogger` at `rate_hz` of simulated time
(default 50 Hz; the control rate is 100 Hz), every STATUSTEXT, gate pass and mode change as a
logged string, and every parameter set as a parameter change; on the step that disarms it (a
landing's auto-disarm, a forced disarm, a flight termination) it logs that step and closes the
file. The log's clock: timestamps are the vehicle's simulated time since boot (microseconds),
and its UTC is the wall clock at boot plus the simulated time, so file names, GPS time and
LOG_ENTRY dates follow the simulated flight even at `--speed max`.

What the topics hold (PX4's names and units; docs/sitl.md "Flight logs"):

- vehicle_attitude.q, vehicle_angular_velocity.xyz, vehicle_local_position (NED about home,
  acceleration as the velocity's difference over the sample interval), actuator_motors.control
  (the commands, NaN past the rotor count), vehicle_gps_position / vehicle_global_position
  (from the home position), battery_status (battery.py), vehicle_status (arming state and
  nav_state: Mission 3, Hold 4, RTL 5, Takeoff 17, Land 18);
- setpoints where the pilot has them: while the PositionController flies (Takeoff, Hold, Land,
  RTL, a mission's approach and model-based legs) the position it follows, the attitude of its
  LQR reference (the hover attitude turned to its yaw setpoint) and a zero body-rate setpoint;
  while the policy (or the optimal pilot) flies, the target gate's centre as the position
  setpoint and no attitude or rate setpoint (it commands the motors directly);
- hexsitl_pilot: who commands the motors (policy, model-based, optimal; none on the ground), the
  target gate and the gates passed in this flight.

The step itself only keeps the records that matter (one per sample, and those with events,
parameter sets or a mode change) with the battery state and mission of that moment; every
`batch` samples (0.2 s of flight at 50 Hz) they are encoded in one loop, which runs about three
times faster per sample than encoding each between two simulation steps, and the ULog writer
writes its buffer to the file every 0.2 s of flight. A vehicle killed mid-flight therefore
loses at most the last ~0.4 s; a flight that ends (disarm, or the server's close) writes all.
"""

from __future__ import annotations

import datetime as _dt
import math
import time
from pathlib import Path

import numpy as np

from hexsitl.errors import SitlError
from hexsitl.models.dynamics import Physics
from hexsitl.sitl.events import GateReached, StatusText
from hexsitl.sitl.ground import euler_to_quat
from hexsitl.sitl.modes import FlightMode, Phase, Severity
from hexsitl.sitl.observer import StepRecord
from hexsitl.ulog import LogLevel
from hexsitl.ulog_flight import FlightLogger, Sample
from hexsitl.ulog_topics import NavState, Pilot

#: vehicle_status.nav_state of each flight mode (PX4's NAVIGATION_STATE_* values)
NAV_STATES = {FlightMode.MISSION: NavState.AUTO_MISSION, FlightMode.HOLD: NavState.AUTO_LOITER,
              FlightMode.RTL: NavState.AUTO_RTL, FlightMode.TAKEOFF: NavState.AUTO_TAKEOFF,
              FlightMode.LAND: NavState.AUTO_LAND}
#: hexsitl_pilot.pilot of each leg pilot (leg_plan.Pilot names)
PILOTS = {"POLICY": Pilot.POLICY, "MODEL": Pilot.MODEL_BASED, "OPTIMAL": Pilot.OPTIMAL}
_ZERO3 = np.zeros(3)


def log_name(utc: float) -> Path:
    """PX4's relative path of a log started at `utc` (Unix seconds): YYYY-MM-DD/HH_MM_SS.ulg."""
    t = _dt.datetime.fromtimestamp(utc, tz=_dt.timezone.utc)
    return Path(t.strftime("%Y-%m-%d")) / (t.strftime("%H_%M_%S") + ".ulg")


class UlogRecorder:
    """Writes one ULog per armed flight of `vehicle` into `log_dir` (see the module doc).

    Args:
        vehicle: the Vehicle (its body, controller, parameters, battery and mission are read).
        log_dir: the log folder (created when the first flight starts).
        home: the home position (GPS and global position).
        rate_hz: samples per second of simulated time (the STATUSTEXTs and events are all kept).
        utc_boot: UTC (Unix seconds) at the vehicle's simulated time 0; default: now.
        ver_sw: the info field ver_sw (software version).
        airframe: kept in the log's info (with the mission's gates, else `track`) so that a replay
            draws the body and the gates.

    `path` is the file being written (None between flights); `paths` every file written.
    """

    def __init__(self, vehicle, log_dir, home, *, rate_hz: float = 50.0, utc_boot: float | None = None,
                 ver_sw: str = "", airframe=None, track=None):
        if not (math.isfinite(rate_hz) and rate_hz >= 1.0):
            raise SitlError(f"the ULog rate must be at least 1 Hz, got {rate_hz!r}")
        self.v, self.log_dir, self.home = vehicle, Path(log_dir), home
        self.rate_hz = float(rate_hz)
        self.utc_boot = time.time() if utc_boot is None else float(utc_boot)
        self.ver_sw, self.airframe, self.track = ver_sw, airframe, track
        self.logger: FlightLogger | None = None
        self.paths: list[Path] = []
        self._period = 1.0 / self.rate_hz
        self._next = 0.0
        self._mode: FlightMode | None = None
        self._gates = 0
        self._last: tuple[float, np.ndarray] | None = None  # (t, velocity) of the last sample
        self._ref_q: dict[float, np.ndarray] = {}
        self.batch = 10  # samples kept before they are encoded (0.2 s at 50 Hz)
        self._pending: list = []  # (StepRecord, BatteryState or None (no sample), Mission or None)
        self._due = 0  # samples among them
        self._seen_mode: FlightMode | None = None
        self._unlogged = False
        self.failed: str | None = None  # why the last log could not be opened

    @property
    def path(self) -> Path | None:
        return None if self.logger is None else self.logger.path

    # ---- the hook --------------------------------------------------------------------------------
    def __call__(self, record: StepRecord) -> None:
        if self.logger is None:
            if not record.armed:
                self._unlogged = False
                return
            if self._unlogged or not self._open(record):
                self._unlogged = True  # this flight is not logged (the log could not be opened)
                return
        due = record.time + 1e-9 >= self._next or not record.armed
        if due:
            self._next = record.time + self._period
        if due or record.events or record.params or record.mode is not self._seen_mode:
            self._seen_mode = record.mode
            # what the vehicle holds now and the record does not: the battery, the mission flown
            self._pending.append((record, self.v.battery.state if due else None, self.v.mission))
            if due:
                self._due += 1
        if not record.armed:
            self.close()
        elif self._due >= self.batch:
            self._drain()

    def _drain(self) -> None:
        """Encode the records kept since the last drain, in order (one tight loop: about three times
        cheaper per sample than encoding each one between two simulation steps)."""
        log = self.logger
        assert log is not None
        for record, battery, mission in self._pending:
            for event in record.events:
                if isinstance(event, StatusText):
                    log.event(record.time, event.text, int(event.severity))  # MAV_SEVERITY = syslog levels
                elif isinstance(event, GateReached):
                    self._gates += 1
                    log.event(record.time, f"gate {event.gate} (item {event.seq}) passed", LogLevel.INFO)
            for name, value in record.params:
                log.param_changed(record.time, name, value)
            if record.mode is not self._mode:
                self._mode = record.mode
                log.event(record.time, f"mode {record.mode.label}", LogLevel.INFO)
            if battery is not None:
                log.sample(self._sample(record, battery, mission))
        self._pending, self._due = [], 0

    # ---- files -------------------------------------------------------------------------------------
    def _open(self, record: StepRecord) -> bool:
        utc = self.utc_boot + record.time
        path = self.log_dir / log_name(utc)
        k = 1
        while path.exists():  # two armings within one second (--speed max): PX4's name plus a counter
            path = path.with_name(f"{log_name(utc).stem}_{k}.ulg")
            k += 1
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            params = {name: self.v.params[name] for name in self.v.params.names}
            self.logger = FlightLogger(path, self.v.n, home=self.home, parameters=params, rate_hz=0.0,
                                       ver_sw=self.ver_sw, utc_start=int(self.utc_boot),
                                       start_us=int(round(record.time * 1e6)), airframe=self.airframe,
                                       track=self.v.mission.track if self.v.mission is not None else self.track)
        except OSError as exc:  # a full disk must not stop the vehicle: it flies, unlogged, and says so
            self.failed = f"{path}: {exc.strerror or exc}"
            self.v.say(Severity.ERROR, f"no flight log: {exc.strerror or exc}"[:50])
            return False
        self.paths.append(path)
        self._next, self._mode, self._seen_mode, self._gates, self._last = record.time, None, None, 0, None
        self._pending, self._due = [], 0
        return True

    def close(self) -> None:
        """Write what is kept and close the flight's file (idempotent; the server calls it at exit,
        mid-flight too)."""
        if self.logger is not None:
            self._drain()
            self.logger.close()
            self.logger = None

    # ---- one sample --------------------------------------------------------------------------------
    def _reference_attitude(self, yaw_sp: float) -> np.ndarray:
        """(4,) the attitude of the PositionController's LQR reference: its hover attitude turned to
        `yaw_sp` (it does not depend on the position setpoint; kept per yaw, which changes seldom)."""
        q = self._ref_q.get(yaw_sp)
        if q is None:
            ref = self.v.ctrl.hover_state((0.0, 0.0, 0.0), yaw_sp)
            q = ref[6:10] if self.v.physics is Physics.REALISTIC else euler_to_quat(ref[6:9])
            if len(self._ref_q) > 64:
                self._ref_q.clear()
            self._ref_q[yaw_sp] = q
        return q

    def _sample(self, r: StepRecord, battery, mission) -> Sample:
        v, x = self.v, r.state
        if v.physics is Physics.REALISTIC:
            q, rates = x[6:10], x[10:13]
        else:
            q, rates = euler_to_quat(x[6:9]), x[9:12]
        vel = x[3:6]
        acc = _ZERO3
        if self._last is not None and r.time > self._last[0]:
            acc = (vel - self._last[1]) / (r.time - self._last[0])
        self._last = (r.time, vel.copy())
        flying = r.armed and not r.landed and r.phase is not Phase.IDLE
        controller = flying and r.phase not in (Phase.POLICY, Phase.OPTIMAL)  # the PositionController commands
        pos_sp = att_sp = rate_sp = None
        if controller:
            pos_sp, att_sp, rate_sp = r.setpoint, self._reference_attitude(r.yaw_sp), _ZERO3
        elif flying and mission is not None and r.target_gate >= 0:
            gates = mission.track.gate_positions
            pos_sp = gates[min(r.target_gate, len(gates) - 1)]
        if r.pilot is not None:
            pilot = PILOTS.get(r.pilot.name, Pilot.NONE)
        else:
            pilot = Pilot.MODEL_BASED if controller else Pilot.NONE
        return Sample(t=r.time, position=x[0:3], velocity=vel, quaternion=q, rates=rates, commands=r.commands,
                      armed=r.armed, nav_state=NAV_STATES[r.mode], pilot=pilot, target_gate=r.target_gate,
                      gates_passed=self._gates, acceleration=acc, position_setpoint=pos_sp,
                      attitude_setpoint=att_sp, rates_setpoint=rate_sp, battery=battery)
