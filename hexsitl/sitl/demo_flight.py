"""A short scripted SITL flight: run `hexsitl sitl` and fly a track's gates from a MAVLink 2 ground station.

`fly_mission(policy)` is the last step of `hexsitl demo`: it starts the vehicle on loopback
(`python -m hexsitl sitl --policy P --gcs udpout:127.0.0.1:PORT --api none`), listens on PORT as a
ground station (system 255, component 190, pymavlink's MAVLink 2 `common` dialect), uploads the
gates as NAV_WAYPOINT items, arms, takes off, starts the mission, counts MISSION_ITEM_REACHED,
then switches to Hold, lands, waits for the vehicle to disarm and stops the subprocess (SIGTERM,
then SIGKILL after a grace period), also when a step fails. Every wait is bounded by one overall
wall-clock deadline; a step that does not happen in time raises `SitlError` naming what was
awaited. The ground station only accepts datagrams from 127.0.0.1, and from the first address that
sent the vehicle's HEARTBEAT.
"""

from __future__ import annotations

import collections
import math
import os
import select
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from hexsitl.errors import ConfigError, FileFormatError, SitlError
from hexsitl.sitl.geo import Home
from hexsitl.sitl.mavlink import COMPONENT_ID, SYSTEM_ID, dialect
from hexsitl.sitl.modes import CommandResult, FlightMode, LandedState

GCS_SYSTEM, GCS_COMPONENT = 255, 190  # a ground station (MAV_COMP_ID_MISSIONPLANNER)
CMD_ARM, CMD_TAKEOFF, CMD_SET_MODE = 400, 22, 176  # MAV_CMD_COMPONENT_ARM_DISARM, NAV_TAKEOFF, DO_SET_MODE
MODE_FLAG_CUSTOM = 1  # MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
ARMED_FLAG = 128  # MAV_MODE_FLAG_SAFETY_ARMED
ACK_WAIT, ACK_TRIES = 1.0, 5  # s per try, tries (the vehicle answers at once; UDP may drop)
SETTLE_MS = 2000  # simulated ms after reaching Hold (within 0.15 m) at which the takeoff altitude is read
STOP_GRACE = 10.0  # s between SIGTERM and SIGKILL
LANDED_ALTITUDE = 0.1  # m above home that counts as on the ground
AT_REST = 0.2  # m/s: Hold has stopped the body (before Land is commanded)
REST_WAIT_S = 15.0  # simulated s of Hold to wait for rest before landing anyway
AT_REST_S = 1.0  # simulated s the speed must stay below AT_REST


def _last_line(log) -> str:
    log.flush()
    log.seek(0)
    lines = [s.strip() for s in log.read().replace("\r", "\n").splitlines() if s.strip()]
    return lines[-1] if lines else ""


class _GroundStation:
    """A loopback UDP ground station: an ordered message queue with deadline-bounded waits.

    Records, from every message it decodes, the vehicle's simulated time (`sim_ms`, from
    time_boot_ms), its STATUSTEXTs (into `events`) and the MISSION_ITEM_REACHED seqs (`reached`).
    """

    def __init__(self, events: list):
        self.m = dialect()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))  # kept bound: no race for the port with other processes
        self.sock.setblocking(False)
        self.mav = self.m.MAVLink(self, srcSystem=GCS_SYSTEM, srcComponent=GCS_COMPONENT)
        self.mav.robust_parsing = True
        self.events, self.reached = events, []
        self.vehicle = None  # (host, port) the vehicle sends from
        self.sim_ms = 0
        self.proc = self.log = None
        self.deadline = math.inf
        self._pending = collections.deque()
        self._last_heartbeat = -math.inf

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def close(self) -> None:
        self.sock.close()

    def write(self, buf: bytes) -> None:  # pymavlink calls this with each encoded frame
        if self.vehicle is not None:
            self.sock.sendto(buf, self.vehicle)

    # ---- receiving --------------------------------------------------------------------------------
    def _receive(self, timeout: float) -> None:
        ready, _, _ = select.select([self.sock], [], [], max(0.0, timeout))
        while ready:
            try:
                data, addr = self.sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except ConnectionRefusedError:  # ICMP of an earlier send; nothing was received
                continue
            if addr[0] != "127.0.0.1" or (self.vehicle is not None and addr != self.vehicle):
                continue
            for msg in self.mav.parse_buffer(data) or []:
                if msg.get_type() == "BAD_DATA" or msg.get_srcSystem() != SYSTEM_ID:
                    continue
                if self.vehicle is None:
                    if msg.get_type() != "HEARTBEAT":
                        continue
                    self.vehicle = addr
                self._note(msg)
                self._pending.append(msg)

    def _note(self, msg) -> None:
        kind = msg.get_type()
        if hasattr(msg, "time_boot_ms"):
            self.sim_ms = max(self.sim_ms, int(msg.time_boot_ms))
        if kind == "STATUSTEXT":
            self.events.append(f"vehicle: {msg.text}")
        elif kind == "MISSION_ITEM_REACHED":
            self.reached.append(int(msg.seq))

    def _check_alive(self, what: str) -> None:
        rc = self.proc.poll() if self.proc is not None else None
        if rc is not None:
            tail = _last_line(self.log) if self.log is not None else ""
            raise SitlError(f"hexsitl sitl exited with status {rc} while waiting for {what}"
                            + (f": {tail}" if tail else ""))

    def wait(self, what: str, types, cond=None, within: float | None = None):
        """The next message of `types` (str or list) satisfying `cond`; messages before it are dropped.

        Returns None when `within` seconds pass; raises SitlError past the overall deadline or
        when the vehicle process has exited.
        """
        types = {types} if isinstance(types, str) else set(types)
        start = time.monotonic()
        end = self.deadline if within is None else min(self.deadline, start + within)
        while True:
            while self._pending:
                msg = self._pending.popleft()
                if msg.get_type() in types and (cond is None or cond(msg)):
                    return msg
            now = time.monotonic()
            if now >= end:
                if end >= self.deadline:
                    raise SitlError(f"timed out waiting for {what} ({now - start:.1f} s; the flight's "
                                    f"timeout ran out)")
                return None
            self._check_alive(what)
            if self.vehicle is not None and now - self._last_heartbeat >= 1.0:
                self._last_heartbeat = now
                self.mav.heartbeat_send(self.m.MAV_TYPE_GCS, self.m.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self._receive(min(end - now, 0.2))

    # ---- requests ---------------------------------------------------------------------------------
    def command(self, what: str, command: int, *params: float) -> None:
        """COMMAND_LONG to the vehicle, retried until its COMMAND_ACK; raises unless ACCEPTED."""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        for attempt in range(ACK_TRIES):
            self.mav.command_long_send(SYSTEM_ID, COMPONENT_ID, command, attempt, *p)
            ack = self.wait(f"the COMMAND_ACK of {what}", "COMMAND_ACK", lambda a: a.command == command, ACK_WAIT)
            if ack is not None:
                if ack.result != CommandResult.ACCEPTED:
                    name = CommandResult(ack.result).name if ack.result in set(CommandResult) else str(ack.result)
                    note = next((e for e in reversed(self.events) if e.startswith("vehicle: ")), "")
                    raise SitlError(f"the vehicle refused {what} ({name})" + (f"; {note}" if note else ""))
                return
        raise SitlError(f"no COMMAND_ACK of {what} after {ACK_TRIES} tries")

    def set_param(self, name: str, value) -> None:
        """PARAM_SET in the parameter's own type (INT32 bytewise), retried until PARAM_VALUE echoes it."""
        from hexsitl.sitl.params import decode_wire, encode_wire, param_table

        d = param_table()[name]
        for _ in range(ACK_TRIES):
            self.mav.param_set_send(SYSTEM_ID, COMPONENT_ID, name.encode("ascii"), encode_wire(d, value), int(d.type))
            echo = self.wait(f"the PARAM_VALUE of {name}", "PARAM_VALUE", lambda p: p.param_id == name, ACK_WAIT)
            if echo is not None:
                if decode_wire(echo.param_type, echo.param_value) != d.cast(value):
                    raise SitlError(f"the vehicle refused {name} = {value}")
                return
        raise SitlError(f"no PARAM_VALUE of {name} after {ACK_TRIES} tries")

    def set_mode(self, mode: FlightMode) -> None:
        main, sub = mode.value
        self.command(f"mode {mode.label}", CMD_SET_MODE, MODE_FLAG_CUSTOM, main, sub)

    def wait_mode(self, mode: FlightMode | None, armed: bool | None, what: str):
        """The next HEARTBEAT in `mode` (None: any) with the armed flag `armed` (None: either)."""
        def ok(hb):
            return ((mode is None or FlightMode.from_custom_mode(hb.custom_mode) is mode)
                    and (armed is None or bool(hb.base_mode & ARMED_FLAG) == armed))
        return self.wait(what, "HEARTBEAT", ok)

    def upload(self, items) -> None:
        """Mission upload of MissionItems (MISSION_COUNT, MISSION_REQUEST_INT -> MISSION_ITEM_INT, MISSION_ACK)."""
        types = ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"]
        for _ in range(3):
            self.mav.mission_count_send(SYSTEM_ID, COMPONENT_ID, len(items), 0)
            while (msg := self.wait("the mission upload handshake", types, within=2.0)) is not None:
                if msg.get_type() == "MISSION_ACK":
                    if msg.type != 0:  # MAV_MISSION_ACCEPTED
                        raise SitlError(f"the vehicle refused the mission (MAV_MISSION_RESULT {msg.type})")
                    return
                if 0 <= msg.seq < len(items):
                    self.mav.mission_item_int_send(SYSTEM_ID, COMPONENT_ID, **items[msg.seq].message_fields())
        raise SitlError("no MISSION_ACK for the mission upload after 3 tries")


def _resolve_track(policy: Path, track):
    """The Track to fly: a Track, a name or file, or (None) the policy's training track."""
    from hexsitl.tracks import Track, load_track

    if isinstance(track, Track):
        return track
    if track is not None:
        return load_track(track)
    from hexsitl.sitl.pilot import read_policy_info

    info = read_policy_info(policy)
    if info.track is None:
        raise SitlError(f"{policy}: the policy's metadata carries no track; pass one")
    return info.track


def _speed_arg(speed) -> str:
    if isinstance(speed, str) and speed.strip().lower() == "max":
        return "max"
    try:
        value = float(speed)
    except (TypeError, ValueError):
        raise ConfigError(f"speed must be a positive real-time factor or 'max', got {speed!r}") from None
    if not 0 < value <= 1000:
        raise ConfigError(f"speed must be in (0, 1000] or 'max', got {speed!r}")
    return repr(value)


def _stop(proc) -> int:
    """Terminate `proc` (SIGTERM, then SIGKILL after STOP_GRACE s), reap it and return its exit status."""
    if proc.poll() is None:
        proc.terminate()
        try:
            return proc.wait(timeout=STOP_GRACE)
        except subprocess.TimeoutExpired:
            proc.kill()
    return proc.wait()


def fly_mission(policy_path, track=None, *, gates: int = 4, takeoff_alt: float = 2.0, timeout_s: float = 90.0,
                speed="max", home: Home | None = None, mission_s: float | None = None) -> dict:
    """Fly `gates` gates of `track` with the ONNX policy on a `hexsitl sitl` subprocess, then land.

    Args:
        policy_path: ONNX policy (`hexsitl export onnx`); its metadata gives the body and physics.
        track: Track, track name or file; None = the track in the policy's metadata.
        gates: MISSION_ITEM_REACHED messages to wait for (>= 1; the demo sets HX_MIS_LOOP = 1).
        takeoff_alt: m above home to take off to. timeout_s: wall-clock limit of the whole flight.
        speed: the vehicle's real-time factor, or "max" (lockstep, as fast as possible).
        home: the vehicle's home (default `Home()`), passed as --home.
        mission_s: with a value, fly the mission for at most this many simulated seconds and
            then hold and land whatever the gate count (a weak policy is a result, not an
            error); None waits for `gates` until the flight's timeout.

    Returns a JSON-friendly dict: heartbeat {type, autopilot, sysid, compid}; track (name);
    takeoff_altitude (m above home, read 2 simulated s after the vehicle reported Hold);
    gates_reached (MISSION_ITEM_REACHED seen, possibly more than `gates`); gate_seqs; landed
    (EXTENDED_SYS_STATE ON_GROUND and below 0.1 m after disarming); final_altitude (m);
    disarmed; sim_seconds (vehicle time at the end); wall_seconds; pid and exit_code of the
    subprocess (already stopped); sitl_summary (its last stderr line); events (short strings).
    Raises SitlError when a step times out, is refused, or the vehicle process exits early.
    """
    policy = Path(policy_path)
    if not policy.is_file():
        raise FileFormatError(policy, None, "no such ONNX file")
    if not (isinstance(gates, int) and gates >= 1):
        raise ConfigError(f"gates must be an integer >= 1, got {gates!r}")
    if not (math.isfinite(takeoff_alt) and 0.5 <= takeoff_alt <= 100.0):
        raise ConfigError(f"takeoff_alt must be in [0.5, 100] m above home, got {takeoff_alt!r}")
    if not (math.isfinite(timeout_s) and timeout_s > 0):
        raise ConfigError(f"timeout_s must be a positive number of seconds, got {timeout_s!r}")
    speed_arg = _speed_arg(speed)
    home = home if home is not None else Home()
    route = _resolve_track(policy, track)
    from hexsitl.sitl.mission import Mission

    items = Mission.from_track(route, home).items
    t0 = time.monotonic()
    events: list[str] = []
    result: dict = {"track": route.name}
    gs = _GroundStation(events)
    proc = None
    with tempfile.TemporaryFile("w+") as log:
        try:
            cmd = [sys.executable, "-m", "hexsitl", "sitl", "--policy", str(policy), "--speed", speed_arg,
                   "--gcs", f"udpout:127.0.0.1:{gs.port}", "--api", "none",
                   "--home", f"{home.lat!r},{home.lon!r},{home.alt!r}"]
            env = dict(os.environ, PYTHONUNBUFFERED="1")
            proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=log, env=env)
            gs.proc, gs.log, gs.deadline = proc, log, t0 + timeout_s
            result["pid"] = proc.pid
            events.append(f"started hexsitl sitl (pid {proc.pid}, speed {speed_arg})")
            _fly(gs, items, route, home, gates, takeoff_alt, result, mission_s)
        finally:
            gs.close()
            if proc is not None:
                result["exit_code"] = _stop(proc)
                result["sitl_summary"] = _last_line(log)
    result.update(sim_seconds=gs.sim_ms / 1000.0, wall_seconds=round(time.monotonic() - t0, 3), events=events)
    return result


def _fly(gs: _GroundStation, items, route, home: Home, gates: int, takeoff_alt: float, result: dict,
         mission_s: float | None = None) -> None:
    """The ground station's side of the flight; fills `result` (see fly_mission)."""
    hb = gs.wait("the vehicle's first HEARTBEAT", "HEARTBEAT")
    result["heartbeat"] = {"type": int(hb.type), "autopilot": int(hb.autopilot), "sysid": hb.get_srcSystem(),
                           "compid": hb.get_srcComponent()}
    gs.events.append(f"heartbeat: system {hb.get_srcSystem()} component {hb.get_srcComponent()} "
                     f"type {hb.type} autopilot {hb.autopilot}")
    gs.set_param("HX_MIS_LOOP", 1)  # a race: the gates repeat until enough are flown
    gs.upload(items)
    gs.events.append(f"mission uploaded: {len(items)} gates of {route.name!r} (looping)")

    gs.command("arming", CMD_ARM, 1)
    gs.events.append("armed")
    gs.command(f"takeoff to {takeoff_alt:g} m", CMD_TAKEOFF, 0, 0, 0, math.nan, 0, 0, home.alt + takeoff_alt)
    gs.wait_mode(FlightMode.TAKEOFF, True, "the Takeoff mode")
    gs.wait_mode(FlightMode.HOLD, True, f"Hold at the takeoff altitude of {takeoff_alt:g} m")
    settle = gs.sim_ms + SETTLE_MS
    pos = gs.wait("a position after the takeoff", "GLOBAL_POSITION_INT", lambda p: p.time_boot_ms >= settle)
    result["takeoff_altitude"] = pos.relative_alt / 1000.0
    gs.events.append(f"took off: {result['takeoff_altitude']:.2f} m above home")

    gs.reached.clear()
    gs.set_mode(FlightMode.MISSION)
    gs.events.append("mission started")
    mission_end = None if mission_s is None else gs.sim_ms + 1000.0 * mission_s
    while len(gs.reached) < gates:
        if mission_end is not None and gs.sim_ms >= mission_end:
            gs.events.append(f"mission time of {mission_s:g} s over: {len(gs.reached)} of {gates} gates")
            break
        msg = gs.wait(f"gate {len(gs.reached) + 1} of {gates} (MISSION_ITEM_REACHED)", "MISSION_ITEM_REACHED",
                      within=None if mission_end is None else 0.25)
        if msg is not None:
            gs.events.append(f"gate reached: item {gs.reached[-1]} at t {gs.sim_ms / 1000.0:.2f} s")

    gs.set_mode(FlightMode.HOLD)
    gs.wait_mode(FlightMode.HOLD, True, "Hold after the gates")
    gs.events.append("holding")
    # a racing policy hands over at speed: land only once Hold has brought the body to rest,
    # as a pilot would (Land descends where it starts, it does not brake)
    rest_until = gs.sim_ms + 1000.0 * REST_WAIT_S
    still = {"since": None}  # time_boot_ms since which the speed has stayed below AT_REST

    def at_rest(p) -> bool:  # still for AT_REST_S: not the turning point of an overshoot
        if math.sqrt(p.vx * p.vx + p.vy * p.vy + p.vz * p.vz) >= AT_REST:
            still["since"] = None
        elif still["since"] is None:
            still["since"] = p.time_boot_ms
        return still["since"] is not None and p.time_boot_ms - still["since"] >= 1000.0 * AT_REST_S

    gs.wait("the vehicle at rest in Hold", "LOCAL_POSITION_NED",
            lambda p: at_rest(p) or p.time_boot_ms >= rest_until)
    gs.events.append("at rest" if still["since"] is not None else
                     f"not at rest after {REST_WAIT_S:g} s of Hold: landing anyway")
    gs.set_mode(FlightMode.LAND)
    gs.wait_mode(FlightMode.LAND, True, "the Land mode")
    gs.events.append("landing")
    gs.wait_mode(None, False, "the vehicle to disarm after landing")
    result["disarmed"] = True
    gs.events.append("disarmed")
    ext = gs.wait("EXTENDED_SYS_STATE after disarming", "EXTENDED_SYS_STATE")
    pos = gs.wait("a position after disarming", "GLOBAL_POSITION_INT")
    result["final_altitude"] = pos.relative_alt / 1000.0
    on_ground = ext.landed_state == LandedState.ON_GROUND
    result["landed"] = bool(on_ground and abs(result["final_altitude"]) < LANDED_ALTITUDE)
    result["gates_reached"] = len(gs.reached)
    result["gate_seqs"] = list(gs.reached)
    gs.events.append(f"landed: {result['landed']} at {result['final_altitude']:.3f} m")
