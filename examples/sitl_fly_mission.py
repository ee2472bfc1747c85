"""Fly a running `hexsitl sitl` vehicle from hexsitl's pymavlink ground station.

    hexsitl sitl --policy policy.onnx &                      # sends to udp 14550
    python examples/sitl_fly_mission.py --track circle --gates 8

Listens on udp 127.0.0.1:14550 (hexsitl.sitl.ground_station.GroundStation), uploads the track's
gates as waypoints, sets the mission to repeat (HX_MIS_LOOP = 1, an INT32 parameter sent
bytewise as PX4 does) when more gates are asked for than the track has, arms, takes off to 2 m,
starts the mission, prints each step and MISSION_ITEM_REACHED, then holds, lands and waits for
the vehicle to disarm. --mission-s ends the mission after that many simulated seconds whatever
the gate count; --timeout bounds the whole flight in wall-clock seconds.
"""

from __future__ import annotations

import argparse
import time

from hexsitl.sitl.geo import Home
from hexsitl.sitl.ground_station import GroundStation, fly
from hexsitl.tracks import load_track


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--port", type=int, default=14550, help="loopback UDP port the vehicle sends to")
    ap.add_argument("--track", default="circle")
    ap.add_argument("--home", default="52.334,4.865,0")
    ap.add_argument("--gates", type=int, default=8)
    ap.add_argument("--mission-s", type=float, default=None, help="simulated seconds of mission at most")
    ap.add_argument("--timeout", type=float, default=300.0, help="wall-clock seconds for the whole flight")
    args = ap.parse_args()
    track, home = load_track(args.track), Home.parse(args.home)
    gs = GroundStation(args.port, on_event=print)
    gs.deadline = time.monotonic() + args.timeout
    try:
        flight = fly(gs, track, home, gates=args.gates, mission_s=args.mission_s,
                     loop=args.gates > track.n_gates)  # missions are flown once by default, as PX4 flies them
    finally:
        gs.close()
    print(f"{flight.gates_reached} gates {list(flight.gate_seqs)}; landed {flight.landed}, "
          f"disarmed {flight.disarmed}")


if __name__ == "__main__":
    main()
