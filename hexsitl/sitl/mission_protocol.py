"""The MAVLink mission protocol on the vehicle side: upload, download and clear.

Upload: MISSION_COUNT -> (MISSION_REQUEST_INT seq -> MISSION_ITEM_INT seq)* -> MISSION_ACK.
A request that gets no item within `retry_after` seconds (wall time) is sent again, up to
`max_retries` times, then the transfer is cancelled. Download: MISSION_REQUEST_LIST ->
MISSION_COUNT, then each MISSION_REQUEST_INT / MISSION_REQUEST is answered with the item.
Fence and rally plans are not supported: their downloads report 0 items, uploads of more than
0 items are refused with MAV_MISSION_UNSUPPORTED.

Handlers return a `Reply`: messages for the asking peer, and an optional new mission
(`cleared` when the mission was removed), which the caller hands to the vehicle.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hexsitl.sitl.mavlink import dialect
from hexsitl.sitl.mission import ACCEPTED, MAX_ITEMS, NO_SPACE, UNSUPPORTED, Mission, MissionItem, MissionRejected

TYPE_MISSION = 0
TYPE_ALL = 255
OPERATION_CANCELLED = 15
INVALID_SEQUENCE = 13


@dataclass
class Reply:
    messages: list = field(default_factory=list)
    mission: Mission | None = None
    cleared: bool = False
    note: str | None = None


@dataclass
class _Upload:
    peer: tuple  # (sysid, compid)
    count: int
    items: list
    last_request: float
    retries: int = 0


class MissionProtocol:
    """Vehicle side of the mission protocol.

    Args:
        home: the home position (waypoints are converted around it).
        mission_source: callable returning the current Mission (or None) for downloads.
        settings: callable returning (loop: bool, world_radius: float) at upload time.
    """

    def __init__(self, home, mission_source, settings, retry_after: float = 0.5, max_retries: int = 8):
        self.mav = dialect()
        self.home = home
        self.mission_source = mission_source
        self.settings = settings
        self.retry_after = retry_after
        self.max_retries = max_retries
        self.upload: _Upload | None = None
        self.link = None  # the link of the upload in progress

    # ---- upload -------------------------------------------------------------------------------
    def on_count(self, msg, now: float, link=None) -> Reply:
        peer = _peer(msg)
        mtype = getattr(msg, "mission_type", TYPE_MISSION)
        if mtype != TYPE_MISSION:
            return Reply([self._ack(peer, ACCEPTED if msg.count == 0 else UNSUPPORTED, mtype)])
        if msg.count == 0:
            self.upload = None
            return Reply([self._ack(peer, ACCEPTED)], cleared=True)
        if msg.count > MAX_ITEMS:
            return Reply([self._ack(peer, NO_SPACE)], note=f"mission of {msg.count} items refused: at most {MAX_ITEMS}")
        self.upload = _Upload(peer=peer, count=int(msg.count), items=[], last_request=now)
        self.link = link
        return Reply([self._request(peer, 0)])

    def on_item(self, msg, now: float) -> Reply:
        up, peer = self.upload, _peer(msg)
        if up is None or peer != up.peer or getattr(msg, "mission_type", TYPE_MISSION) != TYPE_MISSION:
            return Reply()
        expected = len(up.items)
        if msg.seq != expected:
            return Reply([self._request(peer, expected)]) if msg.seq > expected else Reply()
        up.items.append(MissionItem.from_message(msg))
        up.last_request, up.retries = now, 0
        if len(up.items) < up.count:
            return Reply([self._request(peer, len(up.items))])
        self.upload = None
        loop, radius = self.settings()
        try:
            mission = Mission.from_items(up.items, self.home, loop, radius)
        except MissionRejected as exc:
            return Reply([self._ack(peer, exc.code)], note=f"mission refused: {exc.text}")
        return Reply([self._ack(peer, ACCEPTED)], mission=mission,
                     note=f"mission of {len(up.items)} items accepted: {mission.n_gates} gates")

    def poll(self, now: float) -> Reply:
        """Re-request a missing item or cancel a stalled upload (call regularly)."""
        up = self.upload
        if up is None or now - up.last_request < self.retry_after:
            return Reply()
        if up.retries >= self.max_retries:
            self.upload = None
            return Reply([self._ack(up.peer, OPERATION_CANCELLED)], note="mission upload timed out")
        up.retries += 1
        up.last_request = now
        return Reply([self._request(up.peer, len(up.items))])

    # ---- download and clear -------------------------------------------------------------------
    def on_request_list(self, msg) -> Reply:
        mtype = getattr(msg, "mission_type", TYPE_MISSION)
        n = len(self._items()) if mtype == TYPE_MISSION else 0
        sysid, compid = _peer(msg)
        return Reply([self.mav.MAVLink_mission_count_message(sysid, compid, n, mtype)])

    def on_request(self, msg) -> Reply:
        """MISSION_REQUEST_INT (answered with MISSION_ITEM_INT) or MISSION_REQUEST (MISSION_ITEM)."""
        m, peer = self.mav, _peer(msg)
        mtype = getattr(msg, "mission_type", TYPE_MISSION)
        items = self._items() if mtype == TYPE_MISSION else ()
        if not 0 <= msg.seq < len(items):
            return Reply([self._ack(peer, INVALID_SEQUENCE, mtype)])
        f = items[msg.seq].message_fields()
        if msg.get_type() == "MISSION_REQUEST_INT":
            return Reply([m.MAVLink_mission_item_int_message(peer[0], peer[1], mission_type=mtype, **f)])
        if f["frame"] != 1:
            f["x"], f["y"] = f["x"] / 1e7, f["y"] / 1e7
        else:
            f["x"], f["y"] = f["x"] / 1e4, f["y"] / 1e4
        return Reply([m.MAVLink_mission_item_message(peer[0], peer[1], mission_type=mtype, **f)])

    def on_clear(self, msg) -> Reply:
        mtype = getattr(msg, "mission_type", TYPE_MISSION)
        cleared = mtype in (TYPE_MISSION, TYPE_ALL)
        if cleared:
            self.upload = None
        return Reply([self._ack(_peer(msg), ACCEPTED, mtype)], cleared=cleared)

    # ---- helpers ------------------------------------------------------------------------------
    def _items(self):
        mission = self.mission_source()
        return mission.items if mission is not None else ()

    def _request(self, peer, seq):
        return self.mav.MAVLink_mission_request_int_message(peer[0], peer[1], seq, TYPE_MISSION)

    def _ack(self, peer, result, mtype=TYPE_MISSION):
        return self.mav.MAVLink_mission_ack_message(peer[0], peer[1], result, mtype)


def _peer(msg) -> tuple:
    return (msg.get_srcSystem(), msg.get_srcComponent())
