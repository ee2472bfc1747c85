"""Missions: MAVLink mission items <-> the gates the policy flies, as a `hexsitl.tracks.Track`.

Every MAV_CMD_NAV_WAYPOINT item becomes a gate at its position; its yaw (the direction it is
flown through) is param4 in degrees, or, when param4 is NaN, the horizontal direction to the
next gate (from the previous gate for the last gate of a mission that does not loop); its side is
2 x param2 (the acceptance radius) when param2 > 0, else (0 or NaN, PX4's "default") 2 m.
NAV_TAKEOFF items are implied (the vehicle takes off before the gates), NAV_LAND /
NAV_RETURN_TO_LAUNCH / NAV_LOITER_UNLIM after the gates say what happens after the last gate of
a mission flown once (without one, the HX_MIS_END parameter says), DO_CHANGE_SPEED is accepted
and ignored (the policy flies at its own speed). Any other command is refused with MAV_MISSION_UNSUPPORTED.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hexsitl.sitl.geo import Home
from hexsitl.tracks import Gate, Track

# MAV_FRAME
FRAME_GLOBAL, FRAME_LOCAL_NED, FRAME_MISSION, FRAME_GLOBAL_RELATIVE_ALT = 0, 1, 2, 3
FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT = 5, 6
GLOBAL_FRAMES = {FRAME_GLOBAL, FRAME_GLOBAL_INT}
RELATIVE_FRAMES = {FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT}
# MAV_CMD
CMD_WAYPOINT, CMD_LOITER_UNLIM, CMD_RTL, CMD_LAND, CMD_TAKEOFF = 16, 17, 20, 21, 22
CMD_CHANGE_SPEED = 178
END_ACTIONS = {CMD_LOITER_UNLIM: "hold", CMD_RTL: "rtl", CMD_LAND: "land"}
# MAV_MISSION_RESULT
ACCEPTED, ERROR, UNSUPPORTED_FRAME, UNSUPPORTED, NO_SPACE = 0, 1, 2, 3, 4
INVALID_PARAM2, INVALID_PARAM4, INVALID_PARAM5_X, INVALID_PARAM6_Y, INVALID_PARAM7 = 7, 9, 10, 11, 12
DENIED = 14

MIN_GATE_ALTITUDE = 0.5  # m above home
BOUNDS_MARGIN = 3.0  # m around the gates (and home) horizontally
MAX_ITEMS = 1000


class MissionRejected(Exception):
    """An uploaded mission that cannot be flown; `code` is the MAV_MISSION_RESULT to answer."""

    def __init__(self, code: int, text: str):
        super().__init__(text)
        self.code, self.text = code, text


@dataclass(frozen=True)
class MissionItem:
    """One mission item in MISSION_ITEM_INT form.

    x, y: latitude / longitude in 1e-7 degrees for global frames, metres x 1e4 for local ones;
    z: altitude in metres (AMSL or relative to home by frame) or NED z for local frames.
    """

    seq: int
    frame: int
    command: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = math.nan
    x: int = 0
    y: int = 0
    z: float = 0.0
    autocontinue: int = 1

    @classmethod
    def from_message(cls, msg) -> MissionItem:
        """From a MISSION_ITEM_INT or a (float) MISSION_ITEM message."""
        x, y = msg.x, msg.y
        if msg.get_type() == "MISSION_ITEM":
            scale = 1e7 if msg.frame in GLOBAL_FRAMES | RELATIVE_FRAMES else 1e4
            x, y = _to_int(x * scale), _to_int(y * scale)
        return cls(seq=int(msg.seq), frame=int(msg.frame), command=int(msg.command),
                   param1=float(msg.param1), param2=float(msg.param2), param3=float(msg.param3),
                   param4=float(msg.param4), x=int(x), y=int(y), z=float(msg.z),
                   autocontinue=int(msg.autocontinue))

    def ned(self, home: Home) -> np.ndarray:
        """(3,) NED position of a positional item."""
        if self.frame == FRAME_LOCAL_NED:
            return np.array([self.x / 1e4, self.y / 1e4, self.z])
        alt = self.z + (home.alt if self.frame in RELATIVE_FRAMES else 0.0)
        return home.to_ned(self.x / 1e7, self.y / 1e7, alt)

    def message_fields(self) -> dict:
        return dict(seq=self.seq, frame=self.frame, command=self.command, current=0,
                    autocontinue=self.autocontinue, param1=self.param1, param2=self.param2,
                    param3=self.param3, param4=self.param4, x=self.x, y=self.y, z=self.z)


def _to_int(v: float) -> int:
    return int(round(v)) if math.isfinite(v) and abs(v) < 2**31 else 2**31 - 1


@dataclass(frozen=True)
class Mission:
    """A mission the vehicle can fly: its items, and the gates as a Track.

    items: the mission items (seq 0..len-1), as uploaded or made from a track.
    track: the gates, the allowed box and whether they loop.
    gate_seq: (G,) item seq of each gate (MISSION_ITEM_REACHED and MISSION_CURRENT report it).
    end_action: after the last gate of a mission flown once: "hold", "land" or "rtl" from the
        mission's own items, or None (the vehicle's HX_MIS_END parameter decides).
    repeat: the mission starts over after its last gate (HX_MIS_LOOP = 1) and never completes.
    """

    items: tuple
    track: Track
    gate_seq: tuple
    end_action: str | None = None
    repeat: bool = False

    @property
    def n_gates(self) -> int:
        return len(self.gate_seq)

    def gate_for_seq(self, seq: int) -> int | None:
        """Index of the first gate at or after item `seq`, None past the last gate."""
        for i, s in enumerate(self.gate_seq):
            if s >= seq:
                return i
        return None

    @classmethod
    def from_track(cls, track: Track, home: Home, repeat: bool = False) -> Mission:
        """The mission whose waypoints are the track's gates (relative altitudes, param4 = yaw).

        The track keeps its own looping geometry (what the policy observes after the last
        gate); `repeat` says whether the mission starts over after it.
        """
        items = []
        for i, g in enumerate(track.gates):
            lat, lon, _ = home.to_int(g.position)
            items.append(MissionItem(seq=i, frame=FRAME_GLOBAL_RELATIVE_ALT_INT, command=CMD_WAYPOINT,
                                     param2=g.size / 2, param4=math.degrees(g.yaw), x=lat, y=lon,
                                     z=-float(g.position[2])))
        return cls(items=tuple(items), track=track, gate_seq=tuple(range(track.n_gates)), repeat=repeat)

    @classmethod
    def from_items(cls, items, home: Home, loop: bool, world_radius: float) -> Mission:
        """Check uploaded items and turn their waypoints into gates; raises MissionRejected."""
        items = tuple(items)
        positions, yaws, sizes, seqs, end = [], [], [], [], None
        for it in items:
            if it.command == CMD_WAYPOINT:
                positions.append(_checked_position(it, home, world_radius))
                if not (math.isnan(it.param4) or math.isfinite(it.param4)):
                    raise MissionRejected(INVALID_PARAM4, f"item {it.seq}: yaw must be finite or NaN")
                if not (math.isnan(it.param2) or 0.0 <= it.param2 <= 50.0):
                    raise MissionRejected(INVALID_PARAM2,
                                          f"item {it.seq}: acceptance radius must be in [0, 50] m or NaN")
                yaws.append(math.radians(it.param4) if math.isfinite(it.param4) else math.nan)
                sizes.append(2.0 * max(it.param2, 0.1) if it.param2 > 0 else 2.0)
                seqs.append(it.seq)
                end = None
            elif it.command in END_ACTIONS:
                end = END_ACTIONS[it.command]
            elif it.command not in (CMD_TAKEOFF, CMD_CHANGE_SPEED):
                raise MissionRejected(UNSUPPORTED, f"item {it.seq}: command {it.command} is not supported")
        if len(positions) < 2:
            raise MissionRejected(DENIED, f"a gate mission needs at least 2 waypoints, got {len(positions)}")
        p = np.array(positions)
        gates = tuple(Gate(tuple(p[i]), _yaw(p, i, yaws[i], loop), sizes[i]) for i in range(len(p)))
        corners = np.vstack([p, np.zeros((1, 3))])
        lo = corners.min(axis=0) - BOUNDS_MARGIN
        hi = corners.max(axis=0) + BOUNDS_MARGIN
        lo[2], hi[2] = p[:, 2].min() - 2.0, -0.3
        track = Track(name="uploaded mission", gates=gates, bounds_min=tuple(lo), bounds_max=tuple(hi),
                      start_position=(0.0, 0.0, float(p[0, 2])), start_yaw=gates[0].yaw, loop=loop)
        return cls(items=items, track=track, gate_seq=tuple(seqs), end_action=end, repeat=loop)


def _checked_position(it: MissionItem, home: Home, world_radius: float) -> np.ndarray:
    if it.frame not in GLOBAL_FRAMES | RELATIVE_FRAMES | {FRAME_LOCAL_NED}:
        raise MissionRejected(UNSUPPORTED_FRAME, f"item {it.seq}: frame {it.frame} is not supported")
    if it.frame != FRAME_LOCAL_NED:
        if not abs(it.x) <= 900_000_000:
            raise MissionRejected(INVALID_PARAM5_X, f"item {it.seq}: latitude out of range")
        if not abs(it.y) <= 1_800_000_000:
            raise MissionRejected(INVALID_PARAM6_Y, f"item {it.seq}: longitude out of range")
    if not math.isfinite(it.z):
        raise MissionRejected(INVALID_PARAM7, f"item {it.seq}: altitude must be finite")
    ned = it.ned(home)
    if not np.all(np.isfinite(ned)) or math.hypot(ned[0], ned[1]) > world_radius:
        raise MissionRejected(DENIED, f"item {it.seq}: farther than {world_radius:g} m from home")
    if -ned[2] < MIN_GATE_ALTITUDE:
        raise MissionRejected(INVALID_PARAM7, f"item {it.seq}: gates must be at least {MIN_GATE_ALTITUDE} m above home")
    return ned


def _yaw(p: np.ndarray, i: int, given: float, loop: bool) -> float:
    if math.isfinite(given):
        return given
    n = len(p)
    if i + 1 < n or loop:
        d = p[(i + 1) % n] - p[i]
    else:
        d = p[i] - p[i - 1]
    return math.atan2(d[1], d[0])
