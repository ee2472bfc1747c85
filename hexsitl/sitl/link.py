"""UDP MAVLink links of the SITL vehicle: endpoints, robust frame parsing, signing.

Each link owns a non-blocking UDP socket and a pymavlink `MAVLink` encoder/decoder. Datagrams are
split into frames by this module (a frame never spans datagrams over UDP), so garbage, truncated,
oversized or fuzzed datagrams can only cost a bounded amount of work and never leave a parser
waiting for bytes that belong to the next datagram. Everything that is not a valid frame is
counted in `LinkStats` and dropped.

Endpoints: `udpout:HOST:PORT` sends to HOST:PORT (ground stations listen there: PX4 SITL's
14550 and 14540) and receives the replies; `udpin:HOST:PORT` listens and answers the last sender.
Signing (MAVLink 2): with a key, outgoing frames are signed and incoming frames other than
`READ_ONLY` messages are accepted only with a valid signature (pymavlink checks signature and
timestamps).
"""

from __future__ import annotations

import errno
import hashlib
import ipaddress
import socket
import time
from dataclasses import dataclass, field
from pathlib import Path

from hexsitl.errors import ConfigError, FileFormatError
from hexsitl.sitl.mavlink import COMPONENT_ID, SYSTEM_ID, dialect

MAX_DATAGRAM = 4096  # bytes: larger datagrams are dropped unread (a MAVLink frame is <= 280)
MAX_FRAME_ATTEMPTS = 16  # candidate frames tried per datagram before the rest is dropped
#: messages accepted unsigned when signing is on: they read, never change the vehicle
READ_ONLY = ("HEARTBEAT", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "MISSION_REQUEST_LIST",
             "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK", "REQUEST_DATA_STREAM",
             "SYSTEM_TIME", "TIMESYNC", "RADIO_STATUS", "LOG_REQUEST_LIST", "LOG_REQUEST_DATA",
             "LOG_REQUEST_END")


@dataclass(frozen=True)
class Endpoint:
    """kind: "udpout" (send to host:port) or "udpin" (listen on host:port)."""

    kind: str
    host: str
    port: int

    @classmethod
    def parse(cls, text: str) -> Endpoint:
        parts = str(text).split(":")
        if len(parts) != 3 or parts[0] not in ("udpout", "udpin"):
            raise ConfigError(f"link must be udpout:HOST:PORT or udpin:HOST:PORT, got {text!r}")
        try:
            port = int(parts[2])
        except ValueError:
            port = -1
        if not 0 < port < 65536:
            raise ConfigError(f"link {text!r}: port must be in 1..65535")
        try:
            host = socket.gethostbyname(parts[1] or "127.0.0.1")
        except OSError:
            raise ConfigError(f"link {text!r}: cannot resolve host {parts[1]!r}") from None
        return cls(parts[0], host, port)

    @property
    def loopback(self) -> bool:
        return ipaddress.ip_address(self.host).is_loopback

    def __str__(self) -> str:
        return f"{self.kind}:{self.host}:{self.port}"


def load_signing_key(path) -> bytes:
    """A 32-byte MAVLink 2 secret key from a file: 32 raw bytes, 64 hex digits, or a passphrase
    (key = SHA-256 of the stripped text, as MAVProxy's `signing setup PASSPHRASE`)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise FileFormatError(path, None, f"cannot read the signing key: {exc.strerror}") from None
    if len(data) == 32:
        return data
    try:
        text = data.decode("utf-8", errors="strict").strip() if data else ""
    except UnicodeDecodeError:
        raise FileFormatError(path, None, f"{len(data)} bytes that are not text: a signing key file holds "
                                          "32 raw bytes, 64 hex digits or a UTF-8 passphrase") from None
    if not text:
        raise FileFormatError(path, None, "empty signing key file")
    try:
        if len(text) == 64:
            return bytes.fromhex(text)
    except ValueError:
        pass
    return hashlib.sha256(text.encode("utf-8")).digest()


def signing_timestamp(now: float | None = None) -> int:
    """MAVLink signing timestamp: 10 microsecond units since 2015-01-01 00:00 UTC."""
    return int(((time.time() if now is None else now) - 1420070400.0) * 1e5)


@dataclass
class LinkStats:
    datagrams: int = 0
    frames: int = 0
    bad_frames: int = 0
    oversized: int = 0
    unknown_ids: int = 0
    rejected_unsigned: int = 0
    sent: int = 0
    send_errors: int = 0
    peers: dict = field(default_factory=dict)  # (sysid, compid) -> wall time last heard


class Link:
    """One MAVLink link. `receive(limit)` -> decoded messages; `send(msg)` encodes and sends."""

    def __init__(self, endpoint: Endpoint, link_id: int = 0, signing_key: bytes | None = None):
        self.endpoint, self.link_id = endpoint, link_id
        self.stats = LinkStats()
        self.m = dialect()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.peer = None
        if endpoint.kind == "udpin":
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                self.sock.bind((endpoint.host, endpoint.port))
            except OSError as exc:
                self.sock.close()
                raise ConfigError(f"cannot listen on {endpoint}: {exc.strerror}") from None
        else:
            self.peer = (endpoint.host, endpoint.port)
            self.sock.bind(("127.0.0.1" if endpoint.loopback else "0.0.0.0", 0))
        self.mav = self.m.MAVLink(self, srcSystem=SYSTEM_ID, srcComponent=COMPONENT_ID)
        self.signed = signing_key is not None
        if signing_key is not None:
            s = self.mav.signing
            s.secret_key, s.link_id, s.sign_outgoing = bytes(signing_key), link_id, True
            s.timestamp = signing_timestamp()
            allowed = {getattr(self.m, f"MAVLINK_MSG_ID_{n}") for n in READ_ONLY}
            s.allow_unsigned_callback = lambda mav, msg_id: msg_id in allowed

    # pymavlink calls write() with each encoded frame
    def write(self, buf: bytes) -> None:
        if self.peer is None:
            return
        try:
            self.sock.sendto(buf, self.peer)
            self.stats.sent += 1
        except OSError as exc:  # full buffer, unreachable peer: the datagram is lost, as on a radio
            if exc.errno not in (errno.EAGAIN, errno.ENOBUFS, errno.ECONNREFUSED, errno.EHOSTUNREACH,
                                 errno.ENETUNREACH, errno.EPERM):
                raise
            self.stats.send_errors += 1

    def send(self, msg) -> None:
        self.mav.send(msg)

    def fileno(self) -> int:
        return self.sock.fileno()

    def close(self) -> None:
        self.sock.close()

    def receive(self, limit: int = 64) -> list:
        """Up to `limit` datagrams' worth of valid messages (non-blocking)."""
        out = []
        for _ in range(limit):
            try:
                data, addr = self.sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:  # ICMP errors surface here on some systems; nothing was received
                if exc.errno in (errno.ECONNREFUSED, errno.ECONNRESET):
                    continue
                raise
            self.stats.datagrams += 1
            if len(data) > MAX_DATAGRAM:
                self.stats.oversized += 1
                continue
            msgs = self._decode_datagram(data)
            if msgs and self.endpoint.kind == "udpin":
                self.peer = addr
            out.extend(msgs)
        return out

    def _decode_datagram(self, data: bytes) -> list:
        m, st = self.m, self.stats
        msgs, i, attempts, n = [], 0, 0, len(data)
        while i < n and attempts < MAX_FRAME_ATTEMPTS:
            j = _next_magic(data, i)
            if j < 0:
                break
            if data[j] == 0xFD:
                if n - j < 12:
                    break
                length = data[j + 1] + 12 + (13 if data[j + 2] & 1 else 0)
                bad_flags = data[j + 2] & ~1
            else:
                if n - j < 8:
                    break
                length, bad_flags = data[j + 1] + 8, 0
            if j + length > n or bad_flags:
                st.bad_frames += 1
                attempts += 1
                i = j + 1
                continue
            attempts += 1
            try:
                msg = self.mav.decode(bytearray(data[j:j + length]))
            except m.MAVError as exc:
                if "signature" in str(getattr(exc, "message", exc)):
                    st.rejected_unsigned += 1
                else:
                    st.bad_frames += 1
                i = j + 1
                continue
            i = j + length
            if msg.get_type() == "UNKNOWN" or isinstance(msg, m.MAVLink_unknown):
                st.unknown_ids += 1
                continue
            src = (msg.get_srcSystem(), msg.get_srcComponent())
            if src == (SYSTEM_ID, COMPONENT_ID):
                continue
            st.frames += 1
            if msg.get_type() == "HEARTBEAT":
                st.peers[src] = time.monotonic()
            msgs.append(msg)
        return msgs

    def active_peers(self, timeout: float = 5.0) -> list:
        now = time.monotonic()
        return sorted(p for p, t in self.stats.peers.items() if now - t < timeout)


def _next_magic(data: bytes, start: int) -> int:
    a, b = data.find(b"\xfd", start), data.find(b"\xfe", start)
    if a < 0:
        return b
    if b < 0:
        return a
    return min(a, b)
