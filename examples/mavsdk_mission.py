"""A PX4 user's MAVSDK-Python (4.x) app against `hexsitl sitl`: a 4-waypoint mission, then RTL.

It starts the vehicle itself (a `hexsitl sitl` subprocess sending to MAVSDK's UDP port), then,
with nothing but MAVSDK's public API: waits for the autopilot and its health, uploads four
waypoints 3 m north / east / south / west of home at 2.5 m, arms, starts the mission (the
vehicle takes off first), follows the mission progress to N/N and `is_mission_finished`, commands
RTL and waits until it has landed and disarmed. It prints the wall time of each step.

    .venv/bin/python examples/mavsdk_mission.py --policy tests/fixtures/sitl_policy.onnx [--speed 1|max]
                                                [--mission square|track]

The 4-waypoint square is not the policy's track (its legs are longer than the policy's gate
spacing), so in the default HX_PILOT = 0 (auto) the model-based controller flies it; with
`--mission track` the waypoints are the policy's own gates, which the policy flies. See
docs/sitl.md, "Who flies a mission". tests/test_sitl_mavsdk.py runs this flow at --speed max.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import os
import socket
import subprocess
import sys
import time

SQUARE = ((3.0, 0.0), (0.0, 3.0), (-3.0, 0.0), (0.0, -3.0))  # m north, east of home
ALTITUDE = 2.5  # m above home
HOME = (52.334, 4.865, 0.0)


def square_items(home=HOME, points=SQUARE, altitude=ALTITUDE):
    """MAVSDK MissionItems of `points` (m north, east) around `home` (lat, lon, alt)."""
    from mavsdk.asyncio.plugins.mission import MissionItem

    lat0, lon0 = home[0], home[1]
    m_per_deg_lat = 111_320.0  # plenty for 3 m (the vehicle uses WGS-84; items are compared as sent)
    m_per_deg_lon = m_per_deg_lat * math.cos(math.radians(lat0))
    items = []
    for north, east in points:
        items.append(MissionItem(latitude_deg=lat0 + north / m_per_deg_lat, longitude_deg=lon0 + east / m_per_deg_lon,
                                 relative_altitude_m=altitude, speed_m_s=float("nan"), is_fly_through=True,
                                 acceptance_radius_m=1.0, yaw_deg=float("nan"),
                                 camera_action=MissionItem.CameraAction.NONE,
                                 vehicle_action=MissionItem.VehicleAction.NONE))
    return items


def track_items(policy, home=HOME):
    """MAVSDK MissionItems at the gates of the policy's own training track (its ONNX metadata),
    yaw = the direction each gate is flown through: a mission the policy flies itself."""
    from mavsdk.asyncio.plugins.mission import MissionItem

    from hexsitl.policy.onnx import read_metadata
    from hexsitl.sitl.geo import Home

    track = read_metadata(policy, "sitl").track
    h = Home(*home)
    items = []
    for g in track.gates:
        lat, lon, _ = h.to_global(g.position)
        items.append(MissionItem(latitude_deg=float(lat), longitude_deg=float(lon),
                                 relative_altitude_m=-float(g.position[2]), speed_m_s=float("nan"),
                                 is_fly_through=True, acceptance_radius_m=g.size / 2,
                                 yaw_deg=math.degrees(g.yaw), camera_action=MissionItem.CameraAction.NONE,
                                 vehicle_action=MissionItem.VehicleAction.NONE))
    return items


async def _first(agen, cond, timeout):
    """The first item of the async generator `agen` satisfying `cond`, within `timeout` s (wall)."""
    async def scan():
        async for item in agen:
            if cond(item):
                return item
    try:
        return await asyncio.wait_for(scan(), timeout)
    finally:
        await agen.aclose()


async def connect(port: int, timeout: float = 30.0):
    """(Mavsdk, System) of the first autopilot heard on udpin port `port`."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk

    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
    system = await mavsdk.first_autopilot(timeout_s=timeout)
    if system is None:
        mavsdk.destroy()
        raise RuntimeError(f"no autopilot on udp port {port} within {timeout:g} s")
    return mavsdk, system


async def fly(system, items=None, timeout: float = 300.0) -> dict:
    """The mission flow on a connected `system`; returns what it saw and the wall time of each step."""
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.mission import MissionAsync, MissionPlan
    from mavsdk.asyncio.plugins.telemetry import LandedState, TelemetryAsync

    items = square_items() if items is None else items
    action, mission, telemetry = ActionAsync(system), MissionAsync(system), TelemetryAsync(system)
    times, out = {}, {}
    t0 = time.monotonic()

    def mark(name):
        times[name] = round(time.monotonic() - t0, 2)

    out["health"] = await _first(telemetry.subscribe_health(),
                                 lambda h: h.is_global_position_ok and h.is_home_position_ok, 30)
    mark("healthy")
    await mission.upload_mission(MissionPlan(items))
    out["downloaded"] = (await mission.download_mission()).mission_items
    mark("uploaded")
    await action.arm()
    mark("armed")
    await mission.start_mission()
    progress = []

    def seen(p):
        progress.append((p.current, p.total))
        return p.total > 0 and p.current == p.total

    await _first(mission.subscribe_mission_progress(), seen, timeout)
    out["progress"] = progress
    mark("mission finished")
    out["finished"] = await mission.is_mission_finished()
    await action.return_to_launch()
    mark("rtl")
    await _first(telemetry.subscribe_landed_state(), lambda s: s == LandedState.ON_GROUND, timeout)
    mark("landed")
    out["armed_after"] = await _first(telemetry.subscribe_armed(), lambda a: not a, 60)
    mark("disarmed")
    out["times"] = times
    return out


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_vehicle(policy, port: int, speed: str = "1", extra=()):
    """A `hexsitl sitl` subprocess sending its --api link to udp `port` (stderr to a pipe)."""
    cmd = [sys.executable, "-m", "hexsitl", "sitl", "--policy", str(policy), "--speed", speed, "--gcs", "none",
           "--api", f"udpout:127.0.0.1:{port}", "--home", ",".join(repr(x) for x in HOME), *extra]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, env=env)


def stop_vehicle(proc) -> str:
    """Stop the vehicle (SIGTERM, then SIGKILL); returns its stderr."""
    if proc.poll() is None:
        proc.terminate()
    try:
        _, err = proc.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
    return err


async def run(policy, speed: str = "1", timeout: float = 300.0, mission: str = "square") -> dict:
    """Start the vehicle, fly the flow, stop the vehicle; the result of `fly` plus its stderr.

    mission: "square" (4 waypoints 3 m around home) or "track" (the policy's own gates).
    """
    items = square_items() if mission == "square" else track_items(policy)
    port = free_port()
    proc = start_vehicle(policy, port, speed)
    mavsdk = None
    try:
        mavsdk, system = await connect(port)
        result = await fly(system, items, timeout=timeout)
    finally:
        if mavsdk is not None:
            mavsdk.destroy()
        err = stop_vehicle(proc)
    result["sitl_stderr"] = err
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", required=True, help="ONNX policy (hexsitl export onnx)")
    ap.add_argument("--speed", default="1", help="the vehicle's real-time factor, or max")
    ap.add_argument("--mission", choices=["square", "track"], default="square",
                    help="square: 4 waypoints 3 m around home; track: the policy's own gates")
    args = ap.parse_args()
    result = asyncio.run(run(args.policy, args.speed, mission=args.mission))
    for name, t in result["times"].items():
        print(f"{t:8.2f} s  {name}")
    last = result["progress"][-1]
    print(f"mission progress {last[0]}/{last[1]}, finished {result['finished']}, "
          f"disarmed {not result['armed_after']}")
    flown = {name for name in ("(policy)", "(model-based)") if name in result["sitl_stderr"]}
    print("pilots seen in the vehicle's status line:", ", ".join(sorted(flown)) or "none")


if __name__ == "__main__":
    main()
