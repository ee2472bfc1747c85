"""The one MAVLink 2 ground-station client: a loopback link to `hexsitl sitl`, and the demo's scripted mission flight.

`GroundStation` listens on a loopback UDP port as a ground station (system 255, component
190, pymavlink's MAVLink 2 `common` dialect); the vehicle sends to it (`hexsitl sitl --gcs
udpout:127.0.0.1:PORT`). It only accepts datagrams from 127.0.0.1, and from the first address
that sent the vehicle's HEARTBEAT, and queues every decoded message in order. It has two layers:

- probes that report what the vehicle answered and never judge it (`recv`, `poll`, `request`,
  `exchange_param`, `upload_items`, `download`, `params`): the tests use these to check
  refusals, ignored commands and signing;
- steps that raise `SitlError` when the vehicle refuses or a bounded wait runs out (`wait`,
  `command`, `set_param`, `set_mode`, `wait_mode`, `upload`): the scripted flight uses these.

`launch_vehicle` starts `python -m hexsitl sitl` for a port and `stop_vehicle` stops it (SIGTERM,
then SIGKILL after a grace period). `fly(gs, route, home, ...)` is the ground station's side of a
mission race: upload the gates as NAV_WAYPOINT items, arm, take off, start the mission, count
MISSION_ITEM_REACHED, hold until at rest, land and wait for the disarm. `fly_mission(policy)`
(the last step of `hexsitl demo`) runs the vehicle as a subprocess around `fly` and stops it also
when a step fails. Every wait of the flight is bounded by one overall wall-clock deadline; a step
that does not happen in time raises `SitlError` naming what was awaited.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import os
import select
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from hexsitl.errors import ConfigError, FileFormatError, SitlError
from hexsitl.policy.onnx import read_metadata
from hexsitl.sitl.geo import Home
from hexsitl.sitl.mavlink import COMPONENT_ID, SYSTEM_ID, dialect
from hexsitl.sitl.mission import Mission
from hexsitl.sitl.modes import CommandResult, FlightMode, LandedState
from hexsitl.sitl.params import decode_wire, encode_wire, param_table
from hexsitl.tracks import Track, load_track

GCS_SYSTEM, GCS_COMPONENT = 255, 190  # a ground station (MAV_COMP_ID_MISSIONPLANNER)
CMD_ARM, CMD_TAKEOFF, CMD_SET_MODE = 400, 22, 176  # MAV_CMD_COMPONENT_ARM_DISARM, NAV_TAKEOFF, DO_SET_MODE
MODE_FLAG_CUSTOM = 1  # MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
ARMED_FLAG = 128  # MAV_MODE_FLAG_SAFETY_ARMED
MISSION_ACCEPTED = 0  # MAV_MISSION_ACCEPTED
ACK_WAIT, ACK_TRIES = 1.0, 5  # s per try, tries (the vehicle answers at once; UDP may drop)
SETTLE_MS = 2000  # simulated ms after reaching Hold (within 0.15 m) at which the takeoff altitude is read
STOP_GRACE = 10.0  # s between SIGTERM and SIGKILL
LANDED_ALTITUDE = 0.1  # m above home that counts as on the ground
AT_REST = 0.2  # m/s: Hold has stopped the body (before Land is commanded)
REST_WAIT_S = 15.0  # simulated s of Hold to wait for rest before landing anyway
AT_REST_S = 1.0  # simulated s the speed must stay below AT_REST
SIGNING_EPOCH = 1420070400  # 2015-01-01 UTC in Unix seconds: MAVLink 2 signing timestamps count from here


def _last_line(log) -> str:
    log.flush()
    log.seek(0)
    lines = [s.strip() for s in log.read().replace("\r", "\n").splitlines() if s.strip()]
    return lines[-1] if lines else ""


class GroundStation:
    """A loopback UDP ground station: an ordered message queue with bounded waits.

    Args:
        port: loopback UDP port to listen on; 0 (default) picks a free one, kept bound (no race
            for the port with other processes), read back as `.port`.
        key: 32-byte MAVLink 2 signing key: sign outgoing frames and check incoming ones.
        trust_all: with a key, also accept frames that are unsigned or signed with another key.
        heartbeat_s: send a GCS HEARTBEAT this often while waiting (None: never, a silent probe).
        on_event: called with each string `note` adds to `events` (e.g. print).

    Records, from every message it decodes, the vehicle's simulated time (`sim_ms`, from
    time_boot_ms), its STATUSTEXTs (into `events`) and the MISSION_ITEM_REACHED seqs (`reached`).
    `deadline` (time.monotonic() seconds, default none) bounds every raising wait; `proc` and
    `log`, when set, name the vehicle process whose early exit a wait reports.
    """

    def __init__(self, port: int = 0, *, key: bytes | None = None, trust_all: bool = False,
                 heartbeat_s: float | None = 1.0, on_event: Callable[[str], object] | None = None):
        self.m = dialect()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", int(port)))
        self.sock.setblocking(False)
        self.mav = self.m.MAVLink(self, srcSystem=GCS_SYSTEM, srcComponent=GCS_COMPONENT)
        self.mav.robust_parsing = True
        if key is not None:
            self.mav.signing.secret_key = bytes(key)
            self.mav.signing.sign_outgoing = True
            self.mav.signing.allow_unsigned_callback = (lambda mav, msg_id: True) if trust_all else None
            self.mav.signing.link_id = 1
            self.mav.signing.timestamp = int((time.time() - SIGNING_EPOCH) * 100_000)  # units of 10 us
        self.events: list[str] = []
        self.reached: list[int] = []
        self.reached_ms: list[int] = []  # the vehicle's time_boot_ms when each of `reached` was heard
        self.texts: list[tuple[int, str]] = []  # (time_boot_ms heard at, text) of every STATUSTEXT
        self.on_event = on_event
        self.vehicle: tuple[str, int] | None = None  # (host, port) the vehicle sends from
        self.sim_ms = 0
        self.proc: subprocess.Popen | None = None
        self.log: IO[str] | None = None
        self.deadline = math.inf
        self.heartbeat_s = heartbeat_s
        self._pending: collections.deque = collections.deque()
        self._last_heartbeat = -math.inf

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def close(self) -> None:
        self.sock.close()

    def note(self, text: str) -> None:
        """Add `text` to the events (and pass it to on_event)."""
        self.events.append(text)
        if self.on_event is not None:
            self.on_event(text)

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
                self._record(msg)
                self._pending.append(msg)

    def _record(self, msg) -> None:
        kind = msg.get_type()
        if hasattr(msg, "time_boot_ms"):
            self.sim_ms = max(self.sim_ms, int(msg.time_boot_ms))
        if kind == "STATUSTEXT":
            self.texts.append((self.sim_ms, str(msg.text)))
            self.note(f"vehicle: {msg.text}")
        elif kind == "MISSION_ITEM_REACHED":
            self.reached.append(int(msg.seq))
            self.reached_ms.append(self.sim_ms)

    def _check_alive(self, what: str) -> None:
        rc = self.proc.poll() if self.proc is not None else None
        if rc is not None:
            tail = _last_line(self.log) if self.log is not None else ""
            raise SitlError(f"hexsitl sitl exited with status {rc} while waiting for {what}"
                            + (f": {tail}" if tail else ""))

    def poll(self):
        """The next message already received, or None (does not wait)."""
        if not self._pending:
            self._receive(0.0)
        return self._pending.popleft() if self._pending else None

    def wait(self, what: str, types: str | Iterable[str] | None, cond=None, within: float | None = None):
        """The next message of `types` (str, list, or None for any) satisfying `cond`; messages before it are dropped.

        Returns None when `within` seconds pass; raises SitlError past the overall deadline or
        when the vehicle process has exited.
        """
        wanted = None if types is None else {types} if isinstance(types, str) else set(types)
        start = time.monotonic()
        end = self.deadline if within is None else min(self.deadline, start + within)
        while True:
            while self._pending:
                msg = self._pending.popleft()
                if (wanted is None or msg.get_type() in wanted) and (cond is None or cond(msg)):
                    return msg
            now = time.monotonic()
            if now >= end:
                if end >= self.deadline:
                    raise SitlError(f"timed out waiting for {what} ({now - start:.1f} s; the flight's "
                                    f"timeout ran out)")
                return None
            self._check_alive(what)
            if self.heartbeat_s is not None and self.vehicle is not None \
                    and now - self._last_heartbeat >= self.heartbeat_s:
                self._last_heartbeat = now
                self.mav.heartbeat_send(self.m.MAV_TYPE_GCS, self.m.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self._receive(min(end - now, 0.2))

    def recv(self, types: str | Iterable[str] | None, timeout: float = 5.0, cond=None):
        """The next message of `types` satisfying `cond` within `timeout` s, or None (a probe: never raises)."""
        return self.wait(f"{types}", types, cond, within=timeout)

    # ---- probes: what the vehicle answered --------------------------------------------------------
    def request(self, command: int, *params: float, tries: int = ACK_TRIES, wait: float = ACK_WAIT):
        """COMMAND_LONG (params 1-7) until its COMMAND_ACK; the ACK's MAV_RESULT, or None without one."""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        for attempt in range(tries):
            self.mav.command_long_send(SYSTEM_ID, COMPONENT_ID, command, attempt, *p)
            ack = self.wait(f"the COMMAND_ACK of command {command}", "COMMAND_ACK",
                            lambda a: a.command == command, wait)
            if ack is not None:
                return int(ack.result)
        return None

    def exchange_param(self, name: str, wire_value: float, param_type: int, *, tries: int = ACK_TRIES,
                       wait: float = ACK_WAIT):
        """PARAM_SET of a wire value until PARAM_VALUE names `name`; that PARAM_VALUE, or None."""
        for _ in range(tries):
            self.mav.param_set_send(SYSTEM_ID, COMPONENT_ID, name.encode("ascii"), float(wire_value), int(param_type))
            echo = self.wait(f"the PARAM_VALUE of {name}", "PARAM_VALUE", lambda p: p.param_id == name, wait)
            if echo is not None:
                return echo
        return None

    def params(self, timeout: float = 5.0) -> dict:
        """PARAM_REQUEST_LIST: {name: wire value (float field)} of every PARAM_VALUE within `timeout` s."""
        self.mav.param_request_list_send(SYSTEM_ID, COMPONENT_ID)
        out: dict = {}
        count = None
        end = time.monotonic() + timeout
        while time.monotonic() < end and (count is None or len(out) < count):
            p = self.recv("PARAM_VALUE", 1.0)
            if p is not None:
                out[p.param_id] = p.param_value
                count = p.param_count
        return out

    def upload_items(self, items, within: float = 10.0, silence: float = 2.0):
        """Mission upload (MISSION_COUNT, MISSION_REQUEST_INT -> MISSION_ITEM_INT, MISSION_ACK).

        items: MissionItems. Returns the MISSION_ACK's MAV_MISSION_RESULT, or None without one
        (after `within` s, or `silence` s without a request).
        """
        items = list(items)
        types = ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"]
        self.mav.mission_count_send(SYSTEM_ID, COMPONENT_ID, len(items), 0)
        end = time.monotonic() + within
        while (left := end - time.monotonic()) > 0:
            msg = self.wait("the mission upload handshake", types, within=min(left, silence))
            if msg is None:
                return None
            if msg.get_type() == "MISSION_ACK":
                return int(msg.type)
            if 0 <= msg.seq < len(items):
                self.mav.mission_item_int_send(SYSTEM_ID, COMPONENT_ID, **items[msg.seq].message_fields())
        return None

    def download(self, timeout: float = 5.0) -> list:
        """Mission download: the MISSION_ITEM_INT messages (None for an item that did not come)."""
        self.mav.mission_request_list_send(SYSTEM_ID, COMPONENT_ID, 0)
        count = self.recv("MISSION_COUNT", timeout)
        if count is None:
            raise SitlError("no MISSION_COUNT for the mission download")
        items = []
        for seq in range(count.count):
            self.mav.mission_request_int_send(SYSTEM_ID, COMPONENT_ID, seq, 0)
            items.append(self.recv("MISSION_ITEM_INT", timeout, lambda m, s=seq: m.seq == s))
        self.mav.mission_ack_send(SYSTEM_ID, COMPONENT_ID, MISSION_ACCEPTED, 0)
        return items

    def log_entries(self, tries: int = ACK_TRIES, wait: float = 2.0) -> list:
        """LOG_REQUEST_LIST (asked again, up to `tries` times, until every entry came): the
        LOG_ENTRY messages in id order ([] without an answer; one entry with num_logs 0 when the
        vehicle has no logs)."""
        entries: dict = {}
        for _ in range(tries):
            self.mav.log_request_list_send(SYSTEM_ID, COMPONENT_ID, 0, 0xFFFF)
            entry = self.recv("LOG_ENTRY", wait)
            while entry is not None:
                entries[entry.id] = entry
                if entry.num_logs == 0 or len(entries) >= entry.num_logs:
                    return [entries[k] for k in sorted(entries)]
                entry = self.recv("LOG_ENTRY", 1.0)
        return [entries[k] for k in sorted(entries)]

    def download_log(self, log_id: int, size: int, timeout: float = 60.0, chunk: int = 90 * 512) -> bytes | None:
        """LOG_REQUEST_DATA of log `log_id` (`size` bytes), in requests of `chunk` bytes, each
        re-requested from its first missing byte until complete; the bytes, or None on timeout.
        Ends with LOG_REQUEST_END."""
        data = bytearray(size)
        have = 0
        end = time.monotonic() + timeout
        while have < size and time.monotonic() < end:
            want = min(chunk, size - have)
            self.mav.log_request_data_send(SYSTEM_ID, COMPONENT_ID, log_id, have, want)
            got: dict = {}
            while sum(got.values()) < want:
                msg = self.recv("LOG_DATA", 1.0, lambda m: m.id == log_id)
                if msg is None or msg.count == 0:
                    break
                if have <= msg.ofs < have + want:
                    data[msg.ofs:msg.ofs + msg.count] = bytes(msg.data[:msg.count])
                    got[msg.ofs] = msg.count
            while have in got:  # the contiguous prefix received
                have += got[have]
        self.mav.log_request_end_send(SYSTEM_ID, COMPONENT_ID)
        return bytes(data) if have >= size else None

    # ---- steps: raise unless the vehicle did it ----------------------------------------------------
    def command(self, what: str, command: int, *params: float) -> None:
        """COMMAND_LONG to the vehicle, retried until its COMMAND_ACK; raises unless ACCEPTED."""
        result = self.request(command, *params)
        if result is None:
            raise SitlError(f"no COMMAND_ACK of {what} after {ACK_TRIES} tries")
        if result != CommandResult.ACCEPTED:
            name = CommandResult(result).name if result in set(CommandResult) else str(result)
            note = next((e for e in reversed(self.events) if e.startswith("vehicle: ")), "")
            raise SitlError(f"the vehicle refused {what} ({name})" + (f"; {note}" if note else ""))

    def set_param(self, name: str, value) -> None:
        """PARAM_SET in the parameter's own type (INT32 bytewise), retried until PARAM_VALUE echoes it."""
        d = param_table()[name]
        echo = self.exchange_param(name, encode_wire(d, value), int(d.type))
        if echo is None:
            raise SitlError(f"no PARAM_VALUE of {name} after {ACK_TRIES} tries")
        if decode_wire(echo.param_type, echo.param_value) != d.cast(value):
            raise SitlError(f"the vehicle refused {name} = {value}")

    def set_mode(self, mode: FlightMode) -> None:
        main, sub = mode.value
        self.command(f"mode {mode.label}", CMD_SET_MODE, MODE_FLAG_CUSTOM, main, sub)

    def wait_mode(self, mode: FlightMode | None, armed: bool | None, what: str, within: float | None = None):
        """The next HEARTBEAT in `mode` (None: any) with the armed flag `armed` (None: either)."""
        def ok(hb):
            return ((mode is None or FlightMode.from_custom_mode(hb.custom_mode) is mode)
                    and (armed is None or bool(hb.base_mode & ARMED_FLAG) == armed))
        return self.wait(what, "HEARTBEAT", ok, within)

    def upload(self, items) -> None:
        """Mission upload of MissionItems, up to 3 tries; raises unless the vehicle accepts it."""
        for _ in range(3):
            result = self.upload_items(items, within=math.inf)
            if result is not None:
                if result != MISSION_ACCEPTED:
                    raise SitlError(f"the vehicle refused the mission (MAV_MISSION_RESULT {result})")
                return
        raise SitlError("no MISSION_ACK for the mission upload after 3 tries")


# ---- the vehicle process --------------------------------------------------------------------------
def sitl_command(policy: Path, port: int, *extra: str, speed: str = "max", api: str = "none") -> list[str]:
    """The `python -m hexsitl sitl` command line of a vehicle that sends to the ground station on `port`."""
    return [sys.executable, "-m", "hexsitl", "sitl", "--policy", str(policy), "--gcs", f"udpout:127.0.0.1:{port}",
            "--api", api, "--speed", speed, *extra]


def launch_vehicle(policy: Path, port: int, *extra: str, speed: str = "max", api: str = "none",
                   stdout=subprocess.DEVNULL, stderr=None, text: bool = False) -> subprocess.Popen:
    """Start `hexsitl sitl` for the ground station on `port` (stdin closed, unbuffered output)."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(sitl_command(policy, port, *extra, speed=speed, api=api), stdin=subprocess.DEVNULL,
                            stdout=stdout, stderr=stderr, env=env, text=text)


def stop_vehicle(proc: subprocess.Popen, grace: float = STOP_GRACE) -> int:
    """Terminate `proc` (SIGTERM, then SIGKILL after `grace` s), reap it and return its exit status."""
    if proc.poll() is None:
        proc.terminate()
        try:
            return proc.wait(timeout=grace)
        except subprocess.TimeoutExpired:
            proc.kill()
    return proc.wait()


# ---- the scripted mission race ------------------------------------------------------------------
@dataclass(frozen=True)
class VehicleIdentity:
    """What the vehicle's first HEARTBEAT said: MAV_TYPE, MAV_AUTOPILOT, system and component id."""

    type: int
    autopilot: int
    sysid: int
    compid: int


@dataclass(frozen=True)
class MissionFlight:
    """What a scripted mission flight saw, as the ground station heard it.

    track: the track's name. heartbeat: the vehicle's identity. takeoff_altitude: m above home,
    read 2 simulated s after the vehicle reported Hold. gates_reached: MISSION_ITEM_REACHED
    messages seen (possibly more than asked for); gate_seqs: their seqs in order. landed:
    EXTENDED_SYS_STATE ON_GROUND and below 0.1 m after disarming; final_altitude (m); disarmed.
    sim_seconds: the vehicle's time at the end; wall_seconds: the flight's wall time. pid,
    exit_code and sitl_summary (its last stderr line): the vehicle process when the flight
    started it (fly_mission), else None. events: short strings in order. gate_times: the
    vehicle's time (s since boot) when each of gate_seqs was heard; texts: (time, text) of
    every STATUSTEXT heard from the mission's start (times as heard: within one telemetry
    period, 20 ms, after the vehicle's step).
    """

    track: str
    heartbeat: VehicleIdentity
    takeoff_altitude: float
    gates_reached: int
    gate_seqs: tuple[int, ...]
    landed: bool
    final_altitude: float
    disarmed: bool
    sim_seconds: float
    wall_seconds: float
    events: tuple[str, ...]
    pid: int | None = None
    exit_code: int | None = None
    sitl_summary: str | None = None
    gate_times: tuple[float, ...] = ()
    texts: tuple[tuple[float, str], ...] = ()

    def to_dict(self) -> dict:
        """A JSON-friendly dict of every field (tuples as lists)."""
        d = dataclasses.asdict(self)
        d.update(gate_seqs=list(self.gate_seqs), events=list(self.events), gate_times=list(self.gate_times),
                 texts=[list(t) for t in self.texts])
        return d

    def gates_within(self, start: float, seconds: float) -> int:
        """Gates heard in (start, start + seconds] of the vehicle's time (s)."""
        return sum(start < t <= start + seconds for t in self.gate_times)

    def text_time(self, prefix: str) -> float | None:
        """The vehicle's time (s) of the first STATUSTEXT starting with `prefix`, or None."""
        return next((t for t, text in self.texts if text.startswith(prefix)), None)


def _resolve_track(policy: Path, track) -> Track:
    """The Track to fly: a Track, a name or file, or (None) the policy's training track."""
    if isinstance(track, Track):
        return track
    if track is not None:
        return load_track(track)
    info = read_metadata(policy, "sitl")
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


def _check_flight(gates: int, takeoff_alt: float) -> None:
    if not (isinstance(gates, int) and gates >= 1):
        raise ConfigError(f"gates must be an integer >= 1, got {gates!r}")
    if not (math.isfinite(takeoff_alt) and 0.5 <= takeoff_alt <= 100.0):
        raise ConfigError(f"takeoff_alt must be in [0.5, 100] m above home, got {takeoff_alt!r}")


def fly_mission(policy_path, track=None, *, gates: int = 4, takeoff_alt: float = 2.0, timeout_s: float = 90.0,
                speed="max", home: Home | None = None, mission_s: float | None = None,
                log=None, ulog_dir=None, pilot: str | None = None) -> MissionFlight:
    """Fly `gates` gates of `track` with the ONNX policy on a `hexsitl sitl` subprocess, then land.

    Args:
        policy_path: ONNX policy (`hexsitl export onnx`); its metadata gives the body and physics.
        track: Track, track name or file; None = the track in the policy's metadata.
        gates: MISSION_ITEM_REACHED messages to wait for (>= 1; the mission loops, HX_MIS_LOOP = 1).
        takeoff_alt: m above home to take off to. timeout_s: wall-clock limit of the whole flight.
        speed: the vehicle's real-time factor, or "max" (lockstep, as fast as possible).
        home: the vehicle's home (default `Home()`), passed as --home.
        mission_s: with a value, fly the mission for at most this many simulated seconds and
            then hold and land whatever the gate count (a weak policy is a result, not an
            error); None waits for `gates` until the flight's timeout.
        log: a new file for the vehicle's JSON-lines flight log (`hexsitl sitl --log`; its
            parameters persist beside it as LOG.params.toml); None writes none.
        ulog_dir: the vehicle's ULog folder (`hexsitl sitl --log-dir`); None: no ULog.
        pilot: `hexsitl sitl --pilot` (auto, policy, model, optimal); None: the vehicle's default.

    Returns the MissionFlight, its process fields filled (the subprocess is already stopped).
    Raises SitlError when a step times out, is refused, or the vehicle process exits early.
    """
    policy = Path(policy_path)
    if not policy.is_file():
        raise FileFormatError(policy, None, "no such ONNX file")
    _check_flight(gates, takeoff_alt)
    if not (math.isfinite(timeout_s) and timeout_s > 0):
        raise ConfigError(f"timeout_s must be a positive number of seconds, got {timeout_s!r}")
    speed_arg = _speed_arg(speed)
    home = home if home is not None else Home()
    route = _resolve_track(policy, track)
    t0 = time.monotonic()
    gs = GroundStation()
    proc = None
    flown: MissionFlight | None = None
    with tempfile.TemporaryFile("w+") as stderr:
        try:
            extra = ["--home", f"{home.lat!r},{home.lon!r},{home.alt!r}"]
            if log is not None:
                extra += ["--log", str(log)]
            extra += ["--no-ulog"] if ulog_dir is None else ["--log-dir", str(ulog_dir)]
            if pilot is not None:
                extra += ["--pilot", str(pilot)]
            proc = launch_vehicle(policy, gs.port, *extra, speed=speed_arg, stderr=stderr)
            gs.proc, gs.log, gs.deadline = proc, stderr, t0 + timeout_s
            gs.note(f"started hexsitl sitl (pid {proc.pid}, speed {speed_arg})")
            flown = fly(gs, route, home, gates=gates, takeoff_alt=takeoff_alt, mission_s=mission_s, loop=True)
        finally:
            gs.close()
            if proc is not None:
                exit_code = stop_vehicle(proc)
                summary = _last_line(stderr)
    assert flown is not None and proc is not None  # fly returned, so the vehicle was started
    return dataclasses.replace(flown, wall_seconds=round(time.monotonic() - t0, 3), events=tuple(gs.events),
                               pid=proc.pid, exit_code=exit_code, sitl_summary=summary)


def fly(gs: GroundStation, route: Track, home: Home, *, gates: int, takeoff_alt: float = 2.0,
        mission_s: float | None = None, loop: bool = True) -> MissionFlight:
    """The ground station's side of a mission race with a vehicle that sends to `gs` (see fly_mission).

    loop: set HX_MIS_LOOP = 1 so that the gates repeat until enough are flown (else the mission
    is flown once, as PX4 flies it). Bounded by `gs.deadline`; notes each step in `gs.events`.
    """
    _check_flight(gates, takeoff_alt)
    t0 = time.monotonic()
    items = Mission.from_track(route, home).items
    hb = gs.wait("the vehicle's first HEARTBEAT", "HEARTBEAT")
    identity = VehicleIdentity(int(hb.type), int(hb.autopilot), hb.get_srcSystem(), hb.get_srcComponent())
    gs.note(f"heartbeat: system {identity.sysid} component {identity.compid} "
            f"type {identity.type} autopilot {identity.autopilot}")
    if loop:
        gs.set_param("HX_MIS_LOOP", 1)  # a race: the gates repeat until enough are flown
    gs.upload(items)
    gs.note(f"mission uploaded: {len(items)} gates of {route.name!r}" + (" (looping)" if loop else ""))

    gs.command("arming", CMD_ARM, 1)
    gs.note("armed")
    gs.command(f"takeoff to {takeoff_alt:g} m", CMD_TAKEOFF, 0, 0, 0, math.nan, 0, 0, home.alt + takeoff_alt)
    gs.wait_mode(FlightMode.TAKEOFF, True, "the Takeoff mode")
    gs.wait_mode(FlightMode.HOLD, True, f"Hold at the takeoff altitude of {takeoff_alt:g} m")
    settle = gs.sim_ms + SETTLE_MS
    pos = gs.wait("a position after the takeoff", "GLOBAL_POSITION_INT", lambda p: p.time_boot_ms >= settle)
    takeoff_altitude = pos.relative_alt / 1000.0
    gs.note(f"took off: {takeoff_altitude:.2f} m above home")

    gs.reached.clear()
    gs.reached_ms.clear()
    gs.texts.clear()
    gs.set_mode(FlightMode.MISSION)
    gs.note("mission started")
    mission_end = None if mission_s is None else gs.sim_ms + 1000.0 * mission_s
    while len(gs.reached) < gates:
        if mission_end is not None and gs.sim_ms >= mission_end:
            gs.note(f"mission time of {mission_s:g} s over: {len(gs.reached)} of {gates} gates")
            break
        msg = gs.wait(f"gate {len(gs.reached) + 1} of {gates} (MISSION_ITEM_REACHED)", "MISSION_ITEM_REACHED",
                      within=None if mission_end is None else 0.25)
        if msg is not None:
            gs.note(f"gate reached: item {gs.reached[-1]} at t {gs.sim_ms / 1000.0:.2f} s")

    gs.set_mode(FlightMode.HOLD)
    gs.wait_mode(FlightMode.HOLD, True, "Hold after the gates")
    gs.note("holding")
    # a racing policy hands over at speed: land only once Hold has brought the body to rest,
    # as a pilot would (Land descends where it starts, it does not brake)
    rest_until = gs.sim_ms + 1000.0 * REST_WAIT_S
    still: dict = {"since": None}  # time_boot_ms since which the speed has stayed below AT_REST

    def at_rest(p) -> bool:  # still for AT_REST_S: not the turning point of an overshoot
        if math.sqrt(p.vx * p.vx + p.vy * p.vy + p.vz * p.vz) >= AT_REST:
            still["since"] = None
        elif still["since"] is None:
            still["since"] = p.time_boot_ms
        return still["since"] is not None and p.time_boot_ms - still["since"] >= 1000.0 * AT_REST_S

    gs.wait("the vehicle at rest in Hold", "LOCAL_POSITION_NED",
            lambda p: at_rest(p) or p.time_boot_ms >= rest_until)
    gs.note("at rest" if still["since"] is not None else
            f"not at rest after {REST_WAIT_S:g} s of Hold: landing anyway")
    gs.set_mode(FlightMode.LAND)
    gs.wait_mode(FlightMode.LAND, True, "the Land mode")
    gs.note("landing")
    gs.wait_mode(None, False, "the vehicle to disarm after landing")
    gs.note("disarmed")
    ext = gs.wait("EXTENDED_SYS_STATE after disarming", "EXTENDED_SYS_STATE")
    pos = gs.wait("a position after disarming", "GLOBAL_POSITION_INT")
    final_altitude = pos.relative_alt / 1000.0
    landed = bool(ext.landed_state == LandedState.ON_GROUND and abs(final_altitude) < LANDED_ALTITUDE)
    gate_seqs = tuple(gs.reached)  # every MISSION_ITEM_REACHED since the mission started, until landed
    gs.note(f"landed: {landed} at {final_altitude:.3f} m")
    return MissionFlight(track=route.name, heartbeat=identity, takeoff_altitude=takeoff_altitude,
                         gates_reached=len(gate_seqs), gate_seqs=gate_seqs, landed=landed,
                         final_altitude=final_altitude, disarmed=True, sim_seconds=gs.sim_ms / 1000.0,
                         wall_seconds=round(time.monotonic() - t0, 3), events=tuple(gs.events),
                         gate_times=tuple(ms / 1000.0 for ms in gs.reached_ms),
                         texts=tuple((ms / 1000.0, text) for ms, text in gs.texts))
