"""Fly a running `hexsitl sitl` vehicle from a minimal pymavlink ground station.

    hexsitl sitl --policy policy.onnx &                      # sends to udp 14550
    python examples/sitl_fly_mission.py --track circle --gates 8

Uploads the track's gates as waypoints, sets the mission to repeat (HX_MIS_LOOP = 1, an INT32
parameter sent bytewise as PX4 does) when more gates are asked for than the track has, arms, takes
off to 2 m, starts the mission, prints each MISSION_ITEM_REACHED, then holds, lands and waits for
the vehicle to disarm.
"""

from __future__ import annotations

import argparse
import math
import os
import struct

os.environ["MAVLINK20"] = "1"

from pymavlink import mavutil  # noqa: E402

from hexsitl.sitl.geo import Home  # noqa: E402
from hexsitl.tracks import load_track  # noqa: E402

AUTO = 4 << 16
SUB = {"takeoff": 2, "hold": 3, "mission": 4, "rtl": 5, "land": 6}


def command(m, cmd, *p):
    m.mav.command_long_send(1, 1, cmd, 0, *(list(p) + [0.0] * (7 - len(p))))
    ack = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=3)
    print(f"command {cmd}: {'no answer' if ack is None else ack.result}")


def upload(m, track, home):
    m.mav.mission_count_send(1, 1, track.n_gates, 0)
    while True:
        msg = m.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], blocking=True, timeout=5)
        if msg is None or msg.get_type() == "MISSION_ACK":
            print("mission upload:", None if msg is None else msg.type)
            return
        g = track.gates[msg.seq]
        lat, lon, _ = home.to_int(g.position)
        m.mav.mission_item_int_send(1, 1, msg.seq, 6, 16, 0, 1, 0, g.size / 2, 0, math.degrees(g.yaw), lat, lon,
                                    -g.position[2], 0)


def set_int_param(m, name: str, value: int) -> None:
    """PARAM_SET of an INT32 parameter: its 4 bytes travel in the float field (bytewise encoding)."""
    as_float = struct.unpack("<f", struct.pack("<i", value))[0]
    m.mav.param_set_send(1, 1, name.encode(), as_float, 6)  # 6: MAV_PARAM_TYPE_INT32
    msg = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=3,
                       condition=f"PARAM_VALUE.param_id=='{name}'")
    echoed = None if msg is None else struct.unpack("<i", struct.pack("<f", msg.param_value))[0]
    print(f"{name} = {echoed}")


def wait_mode(m, sub, armed=True, timeout=30):
    m.recv_match(type="HEARTBEAT", blocking=True, timeout=timeout,
                 condition=f"HEARTBEAT.custom_mode>>24=={sub} and (HEARTBEAT.base_mode & 128)=={128 if armed else 0}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", default="udpin:127.0.0.1:14550")
    ap.add_argument("--track", default="circle")
    ap.add_argument("--home", default="52.334,4.865,0")
    ap.add_argument("--gates", type=int, default=8)
    args = ap.parse_args()
    m = mavutil.mavlink_connection(args.connect, source_system=255, source_component=190)
    print("vehicle:", m.wait_heartbeat(timeout=30))
    track = load_track(args.track)
    upload(m, track, Home.parse(args.home))
    if args.gates > track.n_gates:
        set_int_param(m, "HX_MIS_LOOP", 1)  # missions are flown once by default, as PX4 flies them
    command(m, 400, 1)  # arm
    command(m, 22, 0, 0, 0, math.nan, 0, 0, Home.parse(args.home).alt + 2.0)  # takeoff to 2 m
    wait_mode(m, SUB["hold"])
    command(m, 176, 1, 4, SUB["mission"])
    for _ in range(args.gates):
        msg = m.recv_match(type="MISSION_ITEM_REACHED", blocking=True, timeout=20)
        print("gate reached:", None if msg is None else msg.seq)
    command(m, 176, 1, 4, SUB["hold"])
    command(m, 176, 1, 4, SUB["land"])
    wait_mode(m, SUB["hold"], armed=False, timeout=60)
    print("landed and disarmed")


if __name__ == "__main__":
    main()
