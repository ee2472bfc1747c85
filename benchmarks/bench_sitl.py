"""Benchmark of the MAVLink SITL vehicle: policy inference per step, vehicle step, real-time factor
in fast mode (without and with the ULog recorder, and their ratio), telemetry rates achieved and
command latency seen by a pymavlink ground station.

    .venv/bin/python benchmarks/bench_sitl.py [--policy tests/fixtures/sitl_policy.onnx] [--seconds 5] [--json OUT]
    .venv/bin/python benchmarks/bench_sitl.py --ulog-only   # just the recorder's cost
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "fixtures"))


def bench_inference(policy, n=3000) -> dict:
    from hexsitl.sitl.policy_pilot import OnnxPilot
    from hexsitl.tracks import load_track

    pilot = OnnxPilot(policy)
    track = pilot.contract.track or load_track("circle")
    from hexsitl.models.dynamics import initial_state

    x = initial_state(pilot.contract.physics.physics, pilot.n)
    x[2] = -2.0
    for _ in range(100):
        pilot.act(x, track, 0)
    t = []
    for _ in range(n):
        t0 = time.perf_counter()
        pilot.act(x, track, 0)
        t.append(time.perf_counter() - t0)
    t.sort()
    return {"policy_step_us_median": 1e6 * t[n // 2], "policy_step_us_p99": 1e6 * t[int(n * 0.99)]}


def bench_fast_mode(policy, seconds: float, log_dir=None) -> dict:
    """In-process server at --speed max (no ground station): vehicle flying the mission; with
    `log_dir`, the ULog recorder writes the flight there (as `hexsitl sitl` does by default)."""
    from hexsitl.sitl.builder import build_server

    server = build_server(policy, gcs="udpout:127.0.0.1:9", api=None, speed=0.0, log_dir=log_dir)
    v = server.vehicle
    assert v.params.set("HX_MIS_LOOP", 1) is None  # laps for the whole measurement (missions fly once by default)
    v.param_changed("HX_MIS_LOOP")
    try:
        v.arm()
        v.takeoff(2.0)
        server.run(6.0)
        v.start_mission()
        gates0 = v.tracker.passed
        t0, c0, s0 = time.perf_counter(), time.process_time(), v.time
        server.run(seconds)
        wall = time.perf_counter() - t0
        cpu = time.process_time() - c0
        sent = server.links[0].stats.sent
    finally:
        server.close()
    steps = (v.time - s0) / v.dt
    return {"fast_mode_realtime_factor": (v.time - s0) / wall, "fast_mode_step_us": 1e6 * wall / steps,
            "fast_mode_step_cpu_us": 1e6 * cpu / steps,
            "fast_mode_gates_per_sim_s": (v.tracker.passed - gates0) / seconds, "messages_sent": sent}


def bench_ulog(policy, seconds: float, rounds: int = 5) -> dict:
    """The recorder's cost: fast-mode step time (this process's CPU time per step, which other load on
    a shared machine inflates least) without and with the ULog, alternated `rounds` times, best of
    each, and their ratio."""
    plain, logged, size = [], [], 0
    for _ in range(rounds):
        plain.append(bench_fast_mode(policy, seconds)["fast_mode_step_cpu_us"])
        with tempfile.TemporaryDirectory() as d:
            logged.append(bench_fast_mode(policy, seconds, log_dir=d)["fast_mode_step_cpu_us"])
            size = sum(p.stat().st_size for p in Path(d).rglob("*.ulg"))
    return {"step_cpu_us_without_ulog": min(plain), "step_cpu_us_with_ulog": min(logged),
            "ulog_step_ratio": min(logged) / min(plain), "ulog_bytes_per_sim_s": size / (6.0 + seconds)}


def bench_link(policy, speed: str, seconds: float) -> dict:
    """A subprocess `hexsitl sitl` and a pymavlink GCS: message rates and command round trips."""
    from sitl_gcs import Gcs, run_sitl, stop

    with run_sitl(policy=policy, speed=speed) as (proc, port, _):
        gcs = Gcs(port)
        gcs.heartbeat()
        counts, first_ms, last_ms = {}, None, None
        t0 = time.monotonic()
        while time.monotonic() - t0 < seconds:
            msg = gcs.m.recv_match(blocking=True, timeout=0.2)
            if msg is None or msg.get_srcSystem() != 1:
                continue
            counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
            if msg.get_type() == "ATTITUDE":
                first_ms = msg.time_boot_ms if first_ms is None else first_ms
                last_ms = msg.time_boot_ms
        wall = time.monotonic() - t0
        rtt = []
        for _ in range(50):
            t1 = time.perf_counter()
            if gcs.command(510, 30, retries=1) is not None:  # GET_MESSAGE_INTERVAL
                rtt.append(time.perf_counter() - t1)
        gcs.close()
        stop(proc)
    sim = (last_ms - first_ms) / 1000 if first_ms is not None and last_ms > first_ms else math.nan
    rates = {k: round(c / wall, 1) for k, c in sorted(counts.items())}
    return {"speed": speed, "wall_rates_hz": rates,
            "attitude_per_sim_s": round(counts.get("ATTITUDE", 0) / sim, 1) if sim == sim else None,
            "command_rtt_ms_median": 1e3 * statistics.median(rtt) if rtt else None,
            "command_rtt_ms_max": 1e3 * max(rtt) if rtt else None}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", type=Path, default=ROOT / "tests" / "fixtures" / "sitl_policy.onnx")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--ulog-only", action="store_true", help="measure only the ULog recorder's cost")
    args = ap.parse_args(argv)
    if args.ulog_only:
        result = {"ulog": bench_ulog(args.policy, 20.0)}
        print(json.dumps(result, indent=2))
        return
    result = {"inference": bench_inference(args.policy), "fast_mode": bench_fast_mode(args.policy, 20.0),
              "ulog": bench_ulog(args.policy, 20.0),
              "link_realtime": bench_link(args.policy, "1", args.seconds),
              "link_max": bench_link(args.policy, "max", args.seconds)}
    print(json.dumps(result, indent=2))
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
