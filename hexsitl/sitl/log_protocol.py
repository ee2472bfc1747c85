"""Log download over MAVLink on the vehicle side, as PX4 serves it (QGroundControl's Log Download, MAVSDK's LogFiles).

- LOG_REQUEST_LIST(start, end): the log folder is scanned afresh (a request with start 0, or
  the first one) for `DIR/*/*.ulg`, in name order (PX4's date/time names: oldest first); the
  vehicle answers one LOG_ENTRY per log in [start, end] (clamped to the logs there are) with
  id (0-based, the position in that list), num_logs, last_log_num (the last id sent),
  time_utc (the file's modification time, Unix seconds) and size (bytes on disk at the scan,
  so the log being written is listed with what it holds so far). With no logs it sends one
  LOG_ENTRY with id 0, num_logs 0, last_log_num 0, as PX4 does.
- LOG_REQUEST_DATA(id, ofs, count): LOG_DATA messages of 90 bytes (the last one shorter, its
  data zero-padded) from ofs on, up to count bytes and the listed size. An offset at or past the
  end is answered with one LOG_DATA of count 0 at that offset; an id that the last list does
  not have, or a request before any list, gets no answer (PX4 ignores both). A new request
  replaces the transfer in progress.
- LOG_REQUEST_END: stops a transfer and forgets the list. LOG_ERASE: deletes every listed log
  except the one being written (PX4 deletes its whole log folder).

LOG_DATA is streamed by `poll()`, called once per server iteration: at most `burst` messages a
call and `max_rate` messages per second of wall time, so a download shares the link with the
telemetry and does not overrun a ground station's socket.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from hexsitl.sitl.mavlink import dialect

CHUNK = 90  # bytes of LOG_DATA.data
LAST = 0xFFFF  # LOG_REQUEST_LIST.end meaning "up to the last log"


@dataclass(frozen=True)
class LogEntry:
    """One listed log: its file, size (bytes at the scan) and time (Unix seconds, modification)."""

    path: Path
    size: int
    time_utc: int


@dataclass
class _Transfer:
    link: object
    peer: tuple
    log_id: int
    entry: LogEntry
    offset: int
    remaining: int
    sent_empty: bool = False


def list_logs(log_dir) -> list[LogEntry]:
    """The .ulg files of `log_dir`'s sub-folders, oldest name first (PX4: log/YYYY-MM-DD/HH_MM_SS.ulg)."""
    root = Path(log_dir)
    if not root.is_dir():
        return []
    out = []
    for path in sorted(root.glob("*/*.ulg")):
        try:
            st = path.stat()
        except OSError:  # removed between the glob and the stat
            continue
        if path.is_file():
            out.append(LogEntry(path, int(st.st_size), int(st.st_mtime)))
    return out


class LogProtocol:
    """The vehicle side of the log protocol over the log folder `log_dir`.

    Args:
        log_dir: where the recorder writes (`recorder.UlogRecorder`).
        active: callable returning the path of the log being written, or None (kept by LOG_ERASE).
        burst: most LOG_DATA messages per `poll()`; max_rate: most LOG_DATA messages per wall second.
    """

    def __init__(self, log_dir, active: Callable[[], Path | None] | None = None, burst: int = 64,
                 max_rate: float = 8000.0):
        self.mav = dialect()
        self.log_dir = Path(log_dir)
        self.active = active if active is not None else (lambda: None)
        self.burst, self.max_rate = int(burst), float(max_rate)
        self.entries: list[LogEntry] | None = None  # the last list (None: none since start / END)
        self.transfer: _Transfer | None = None
        self._budget, self._budget_t = 0.0, time.monotonic()

    # ---- requests ----------------------------------------------------------------------------------
    def on_request_list(self, msg) -> list:
        """LOG_ENTRY messages for LOG_REQUEST_LIST(start, end)."""
        if self.entries is None or msg.start == 0:
            self.entries = list_logs(self.log_dir)
        entries, m = self.entries, self.mav
        if not entries:
            return [m.MAVLink_log_entry_message(0, 0, 0, 0, 0)]
        n = len(entries)
        first, last = min(int(msg.start), n - 1), min(int(msg.end), n - 1)
        return [m.MAVLink_log_entry_message(i, n, last, entries[i].time_utc & 0xFFFFFFFF,
                                            min(entries[i].size, 0xFFFFFFFF))
                for i in range(first, last + 1)]

    def on_request_data(self, msg, link) -> None:
        """Start streaming LOG_DATA for LOG_REQUEST_DATA(id, ofs, count) to `link` (or ignore it)."""
        entries = self.entries
        if entries is None or not 0 <= msg.id < len(entries):
            return
        entry = entries[msg.id]
        offset = int(msg.ofs)
        remaining = max(0, min(int(msg.count), entry.size - offset))
        self.transfer = _Transfer(link, (msg.get_srcSystem(), msg.get_srcComponent()), int(msg.id), entry, offset,
                                  remaining)

    def on_request_end(self, msg) -> None:
        self.transfer, self.entries = None, None

    def on_erase(self, msg) -> None:
        """Delete every log but the one being written (and empty day folders)."""
        self.transfer, self.entries = None, None
        active = self.active()
        for entry in list_logs(self.log_dir):
            if active is None or entry.path.resolve() != Path(active).resolve():
                entry.path.unlink(missing_ok=True)
                try:
                    entry.path.parent.rmdir()
                except OSError:  # not empty (the active log, other files)
                    pass

    # ---- streaming ---------------------------------------------------------------------------------
    def poll(self, now: float | None = None) -> list:
        """(link, LOG_DATA) pairs to send now: the next chunks of the transfer in progress."""
        t = self.transfer
        if t is None:
            return []
        now = time.monotonic() if now is None else now
        self._budget = min(float(self.burst), self._budget + (now - self._budget_t) * self.max_rate)
        self._budget_t = now
        out: list = []
        if t.remaining == 0:  # nothing to send: one empty LOG_DATA says so
            out.append((t.link, self.mav.MAVLink_log_data_message(t.log_id, t.offset, 0, [0] * CHUNK)))
            self.transfer = None
            return out
        try:
            with open(t.entry.path, "rb") as f:
                f.seek(t.offset)
                while t.remaining > 0 and self._budget >= 1.0:
                    data = f.read(min(CHUNK, t.remaining))
                    if not data:  # the file shrank (erased): end the transfer
                        t.remaining = 0
                        break
                    self._budget -= 1.0
                    out.append((t.link, self.mav.MAVLink_log_data_message(t.log_id, t.offset, len(data),
                                                                          list(data.ljust(CHUNK, b"\0")))))
                    t.offset += len(data)
                    t.remaining -= len(data)
        except OSError:
            t.remaining = 0
        if t.remaining == 0:
            self.transfer = None
        return out

