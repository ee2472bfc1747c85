"""The SITL loop: links in, vehicle step, telemetry out, paced in real time or as fast as possible.

Each iteration services every link (non-blocking, at most `max_datagrams` datagrams per link so a
flood cannot starve the simulation), advances the vehicle one control step, turns its events into
messages and sends the telemetry that is due. With a speed factor s > 0 (the HX_SIM_SPEED parameter)
simulated time runs at s x wall time and the loop waits on the sockets in between; with s = 0
(`--speed max`) it never sleeps but still services the sockets every step, so a ground station can
drive a whole flight in seconds of wall time.
"""

from __future__ import annotations

import logging
import select
import time
from dataclasses import dataclass

from hexsitl.sitl import commands
from hexsitl.sitl.events import GateReached, StatusText
from hexsitl.sitl.mavlink import COMPONENT_ID, SYSTEM_ID
from hexsitl.sitl.telemetry import Streams

log = logging.getLogger("hexsitl.sitl")
MAX_LAG = 0.5  # s: a real-time loop further behind than this stops trying to catch up


@dataclass(frozen=True)
class ServerConfig:
    """max_datagrams: per link per iteration; status_interval: s (wall) between status callbacks."""

    max_datagrams: int = 64
    status_interval: float = 0.5


class _Ctx:
    """What a command handler sees: the vehicle, the telemetry builder, home, the asking link's streams."""

    def __init__(self, server, link):
        self.vehicle, self.telemetry, self.home = server.vehicle, server.telemetry, server.home
        self.streams = server.streams[id(link)]


class Server:
    """Runs a Vehicle behind MAVLink links. Build with `hexsitl.sitl.builder.build_server`."""

    def __init__(self, vehicle, links, telemetry, params, param_protocol, mission_protocol, home,
                 config: ServerConfig | None = None, flight_log=None, status=None, recorder=None,
                 log_protocol=None):
        self.vehicle, self.links, self.telemetry, self.home = vehicle, list(links), telemetry, home
        self.params, self.param_protocol, self.mission_protocol = params, param_protocol, mission_protocol
        self.config = config if config is not None else ServerConfig()
        self.flight_log, self.status = flight_log, status
        self.recorder, self.log_protocol = recorder, log_protocol  # the ULog recorder and log download
        self.streams = {id(link): Streams() for link in self.links}
        self.handler_errors = 0
        self.running = False
        self._last_status = -1.0
        self._seen = (None, None, None)
        self._anchor: tuple[float, float, float] | None = None  # (wall s, simulated s, speed) of the pace
        param_protocol.on_change = self._param_changed

    # ---- the loop -------------------------------------------------------------------------------
    def run(self, duration: float | None = None) -> None:
        """Run until `stop()` (or KeyboardInterrupt), or for `duration` simulated seconds."""
        self.running = True
        end = None if duration is None else self.vehicle.time + duration
        try:
            while self.running and (end is None or self.vehicle.time < end - 1e-9):
                self.iterate()
        finally:
            self.running = False

    def stop(self) -> None:
        self.running = False

    def iterate(self) -> None:
        """One control step: service links, step the vehicle, send events and due telemetry, pace."""
        self.service()
        self.vehicle.step()
        self._publish_events()
        wall = time.monotonic()
        for link in self.links:
            for msg_id in self.streams[id(link)].due(self.vehicle.time, wall):
                link.send(self.telemetry.build(msg_id))
        if self.flight_log is not None:
            self.flight_log.sample(self.vehicle)
        if self.log_protocol is not None:
            for link, msg in self.log_protocol.poll(wall):
                link.send(msg)
        if self.status is not None and wall - self._last_status >= self.config.status_interval:
            self._last_status = wall
            self.status(self)
        self._pace()

    def _pace(self) -> None:
        speed = self.params["HX_SIM_SPEED"]
        now = time.monotonic()
        if speed <= 0:
            self._anchor = None
            return
        if self._anchor is None or self._anchor[2] != speed:
            self._anchor = (now, self.vehicle.time, speed)
        t0, s0, _ = self._anchor
        target = t0 + (self.vehicle.time - s0) / speed
        if now - target > MAX_LAG:
            self._anchor = (now, self.vehicle.time, speed)
            return
        while now < target:
            ready, _, _ = select.select(self.links, [], [], target - now)
            if ready:
                self.service()
            now = time.monotonic()

    def service(self) -> None:
        """Read and handle what every link has (bounded), and retry stalled mission uploads."""
        now = time.monotonic()
        for link in self.links:
            for msg in link.receive(self.config.max_datagrams):
                try:
                    self.handle(link, msg, now)
                except Exception:  # a bug must not take the vehicle down; it is counted and logged
                    self.handler_errors += 1
                    log.exception("error handling %s", msg.get_type())
        reply = self.mission_protocol.poll(now)
        if reply.messages and self.mission_protocol.link is not None:
            self._apply_mission_reply(self.mission_protocol.link, reply)

    # ---- dispatch -------------------------------------------------------------------------------
    def handle(self, link, msg, now: float) -> None:
        kind = msg.get_type()
        target = getattr(msg, "target_system", 0)
        if target not in (0, SYSTEM_ID) or getattr(msg, "target_component", 0) not in (0, COMPONENT_ID):
            return
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            result, replies = commands.handle(_Ctx(self, link), msg)
            m = self.telemetry.m
            link.send(m.MAVLink_command_ack_message(msg.command, int(result), 0, 0, msg.get_srcSystem(),
                                                   msg.get_srcComponent()))
            for r in replies:
                link.send(r)
            self._publish_events()
        elif kind == "SET_MODE":
            main, sub = (msg.custom_mode >> 16) & 0xFF, (msg.custom_mode >> 24) & 0xFF
            if msg.base_mode & 1:
                commands.apply_mode(_Ctx(self, link), main, sub)
                self._publish_events()
        elif kind == "PARAM_REQUEST_LIST":
            self._send_params(link, self.param_protocol.request_list(msg))
        elif kind == "PARAM_REQUEST_READ":
            self._send_params(link, self.param_protocol.request_read(msg))
        elif kind == "PARAM_SET":
            self._send_params(link, self.param_protocol.set(msg))
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._apply_mission_reply(link, self.mission_protocol.on_item(msg, now))
        else:
            handler = {"MISSION_COUNT": lambda: self.mission_protocol.on_count(msg, now, link),
                       "MISSION_REQUEST_LIST": lambda: self.mission_protocol.on_request_list(msg),
                       "MISSION_REQUEST_INT": lambda: self.mission_protocol.on_request(msg),
                       "MISSION_REQUEST": lambda: self.mission_protocol.on_request(msg),
                       "MISSION_CLEAR_ALL": lambda: self.mission_protocol.on_clear(msg)}.get(kind)
            if handler is not None:
                self._apply_mission_reply(link, handler())
            elif kind.startswith("LOG_") and self.log_protocol is not None:
                self._handle_log(link, msg, kind)
            elif kind == "MISSION_SET_CURRENT":
                self.vehicle.set_current(msg.seq)
                self._broadcast(self.telemetry.build(self.telemetry.m.MAVLINK_MSG_ID_MISSION_CURRENT))

    def _handle_log(self, link, msg, kind: str) -> None:
        """LOG_REQUEST_LIST / LOG_REQUEST_DATA / LOG_REQUEST_END / LOG_ERASE (log_protocol.py)."""
        lp = self.log_protocol
        if kind == "LOG_REQUEST_LIST":
            for r in lp.on_request_list(msg):
                link.send(r)
        elif kind == "LOG_REQUEST_DATA":
            lp.on_request_data(msg, link)
        elif kind == "LOG_REQUEST_END":
            lp.on_request_end(msg)
        elif kind == "LOG_ERASE":
            lp.on_erase(msg)

    def _send_params(self, link, answer) -> None:
        replies, note = answer
        for r in replies:
            link.send(r)
        if note:
            self._broadcast(self.telemetry.status_text(4, note))

    def _param_changed(self, name, value) -> None:
        self.vehicle.param_changed(name)
        if self.flight_log is not None:
            self.flight_log.event(self.vehicle.time, f"param {name} = {value:g}")

    def _apply_mission_reply(self, link, reply) -> None:
        for r in reply.messages:
            link.send(r)
        if reply.mission is not None:
            self.vehicle.set_mission(reply.mission)
        elif reply.cleared:
            self.vehicle.set_mission(None)
        if reply.note:
            self._broadcast(self.telemetry.status_text(6, reply.note))
        if reply.mission is not None or reply.cleared:
            self._broadcast(self.telemetry.build(self.telemetry.m.MAVLINK_MSG_ID_MISSION_CURRENT))

    # ---- events ---------------------------------------------------------------------------------
    def _broadcast(self, msg) -> None:
        for link in self.links:
            link.send(msg)

    def _publish_events(self) -> None:
        v, t = self.vehicle, self.telemetry
        events, v.events = v.events, []
        for e in events:
            if isinstance(e, StatusText):
                self._broadcast(t.status_text(int(e.severity), e.text))
            elif isinstance(e, GateReached):
                self._broadcast(t.item_reached(e.seq))
                self._broadcast(t.build(t.m.MAVLINK_MSG_ID_MISSION_CURRENT))
            if self.flight_log is not None:
                self.flight_log.event(v.time, e)
        seen = (v.mode, v.armed, v.terminated)
        if seen != self._seen:
            self._seen = seen
            self._broadcast(t.build(t.m.MAVLINK_MSG_ID_HEARTBEAT))
            if self.flight_log is not None:
                self.flight_log.event(v.time, f"mode {v.mode.label} armed {v.armed} terminated {v.terminated}")

    def close(self) -> None:
        for link in self.links:
            link.close()
        if self.flight_log is not None:
            self.flight_log.close()
        if self.recorder is not None:
            self.recorder.close()
