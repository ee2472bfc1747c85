"""Throughput benchmark of the batched simulator (body-steps/s), with peer simulators for scale.

hexsitl is measured in this process: `Simulator.step` in place on a batch of standard
hexacopters with random commands, after a warm-up, best of a few timed repeats (the machine may
be shared). Peers (l2f, crazyflow, RotorPy) run one per subprocess with the interpreter given
(default: this one), from the standalone script `hexsitl/bench/peers.py`, so that a missing or
failing peer only leaves its rows out. Ratios are against l2f's best dynamics-step rate when l2f
was measured.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

FULL_BATCHES = (1, 16, 256, 4096, 65536)
QUICK_BATCHES = (1, 256, 4096)
PEERS = ("l2f", "crazyflow", "rotorpy")


@dataclass(frozen=True)
class BenchConfig:
    """What to measure.

    Attributes:
        batches: batch sizes N for hexsitl.
        physics: hexsitl physics settings to measure.
        threads: thread counts to measure (hexsitl and l2f).
        min_time: seconds of stepping per timed repeat.
        repeats: timed repeats per case; the best counts.
        peers: peer simulators to try.
        peer_python: interpreter that has the peers installed.
        peer_timeout: seconds before a peer's subprocess is abandoned.
    """

    batches: tuple[int, ...] = FULL_BATCHES
    physics: tuple[str, ...] = ("realistic", "paper")
    threads: tuple[int, ...] = (1, 2)
    min_time: float = 0.5
    repeats: int = 3
    peers: tuple[str, ...] = PEERS
    peer_python: str = field(default_factory=lambda: sys.executable)
    peer_timeout: float = 600.0

    @classmethod
    def quick(cls, **overrides) -> BenchConfig:
        """A run of a few seconds: small batches, short repeats."""
        base = dict(batches=QUICK_BATCHES, min_time=0.05, repeats=2, peer_timeout=120.0)
        base.update(overrides)
        return cls(**base)


@dataclass(frozen=True)
class Measurement:
    """One row: `steps_per_s` body-steps (env-steps for peers' env variants) per second."""

    sim: str
    variant: str
    threads: int
    batch: int
    steps_per_s: float
    note: str = ""


def time_steps(step, min_time: float, repeats: int) -> float:
    """Best calls/s of `step()` over `repeats` runs of at least `min_time` s each (after warm-up)."""
    warm_end = time.perf_counter() + min(0.2, min_time)
    while time.perf_counter() < warm_end:
        step()
    best = 0.0
    for _ in range(repeats):
        calls, start = 0, time.perf_counter()
        end = start + min_time
        while True:
            for _ in range(8):
                step()
            calls += 8
            now = time.perf_counter()
            if now >= end:
                break
        best = max(best, calls / (now - start))
    return best


def measure_hexsitl(physics: str, batch: int, threads: int, min_time: float, repeats: int) -> Measurement:
    """Body-steps/s of `Simulator.step` for N standard hexacopters under random commands.

    Commands are the hover command times U(0.8, 1.2) per rotor and step, so bodies tumble
    gently instead of leaving the envelope (the paper model's Euler angles would reach their
    singularity under full-range random commands, and flagged bodies do less work).
    """
    from hexsitl.models.airframe import Airframe
    from hexsitl.models.dynamics import PhysicsConfig
    from hexsitl.simulator import Simulator

    body = Airframe.standard()
    sim = Simulator([body] * batch, PhysicsConfig(physics=physics), threads=threads)
    prop = body.propeller
    u_hover = body.weight / (body.n_rotors * prop.max_thrust)  # about 0.073 for this body
    x0 = sim.initial_state()
    if physics == "realistic":
        x0[:, 13:] = prop.omega_max * np.sqrt(u_hover)
    rng = np.random.default_rng(0)
    commands = u_hover * rng.uniform(0.8, 1.2, (8, batch, sim.nu))  # random, but flyable
    x = x0.copy()
    state = {"k": 0}

    def step():
        k = state["k"] = (state["k"] + 1) & 255
        if k == 0:
            x[...] = x0  # every 256 steps, back to the start: bodies stay in a typical regime
        sim.step(x, commands[k & 7], out=x)

    rate = time_steps(step, min_time, repeats) * batch
    return Measurement("hexsitl", physics, threads, batch, rate, sim.backend)


def run_peer(name: str, config: BenchConfig, threads: int) -> list[Measurement]:
    """Rows measured by one peer in its own subprocess ([] if it is missing or fails)."""
    script = Path(__file__).with_name("peers.py")
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), SCIPY_ARRAY_API="1")
    env.pop("PYTHONPATH", None)
    cmd = [config.peer_python, str(script), name, "--threads", str(threads),
           "--min-time", str(config.min_time), "--repeats", str(config.repeats)]
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=config.peer_timeout)
    except subprocess.TimeoutExpired:
        return [Measurement(name, "timeout", threads, 0, float("nan"), f"> {config.peer_timeout:.0f} s")]
    rows = []
    for line in res.stdout.splitlines():
        if line.startswith("{"):
            d = json.loads(line)
            rows.append(Measurement(d["sim"], d["variant"], threads, d["batch"], d["steps_per_s"], d.get("note", "")))
    if not rows:
        tail = (res.stderr.strip().splitlines() or ["no output"])[-1][:120]
        rows.append(Measurement(name, "unavailable", threads, 0, float("nan"), tail))
    return rows


def run(config: BenchConfig, progress=None) -> dict:
    """All measurements plus machine information, as a JSON-friendly dict."""
    rows: list[Measurement] = []
    start = machine_info()
    say = progress or (lambda text: None)
    for physics in config.physics:
        for threads in config.threads:
            for batch in config.batches:
                rows.append(measure_hexsitl(physics, batch, threads, config.min_time, config.repeats))
                say(f"hexsitl {physics} threads={threads} N={batch}: {rows[-1].steps_per_s / 1e6:.3f} M/s")
    for name in config.peers:
        for threads in config.threads:
            found = run_peer(name, config, threads)
            rows.extend(found)
            say(f"{name} threads={threads}: {len(found)} rows")
    machine = dict(start, load_average_end=machine_info()["load_average"])
    results = [asdict(r) for r in rows]
    for r in results:  # strict JSON: no NaN
        if not np.isfinite(r["steps_per_s"]):
            r["steps_per_s"] = None
    return {"machine": machine, "config": asdict(config), "results": results}


def machine_info() -> dict:
    try:
        load = os.getloadavg()
    except OSError:
        load = (float("nan"),) * 3
    cpu = ""
    try:
        cpu = next((ln.split(":", 1)[1].strip() for ln in Path("/proc/cpuinfo").read_text().splitlines()
                    if ln.startswith("model name")), "")
    except OSError:
        pass
    return {"cpu": cpu or platform.processor(), "cores": os.cpu_count(), "python": platform.python_version(),
            "load_average": [round(v, 2) for v in load], "date": time.strftime("%Y-%m-%d %H:%M")}


def reference_rate(results: list[dict]) -> float | None:
    """The ratio's denominator: l2f's best dynamics-step rate over the thread counts measured.

    The best, not the same-thread-count rate, so that an l2f run hurt by busy cores (its OpenMP
    barrier suffers most) does not flatter hexsitl.
    """
    rates = [r["steps_per_s"] for r in results
             if r["sim"] == "l2f" and r["variant"] == "dynamics step" and r["steps_per_s"]]
    return max(rates) if rates else None


def format_table(report: dict) -> str:
    """A Markdown table of the report: M steps/s and the ratio to l2f's dynamics step."""
    ref = reference_rate(report["results"])
    lines = ["| simulator | variant | threads | batch | M steps/s | x l2f dynamics | note |",
             "|---|---|---|---|---|---|---|"]
    for r in report["results"]:
        rate = r["steps_per_s"]  # None: the peer was not measured
        ratio = f"{rate / ref:.2f}" if ref and rate else "-"
        value = f"{rate / 1e6:.3f}" if rate else "-"
        lines.append(f"| {r['sim']} | {r['variant']} | {r['threads']} | {r['batch'] or '-'} | {value} "
                     f"| {ratio} | {r['note']} |")
    m = report["machine"]
    lines.append("")
    lines.append(f"{m['cpu']}, {m['cores']} cores, Python {m['python']}, {m['date']}; load average "
                 f"{' '.join(str(v) for v in m['load_average'])} at the start, "
                 f"{' '.join(str(v) for v in m.get('load_average_end', ()))} at the end.")
    if ref:
        lines.append(f"Ratios are against l2f's best dynamics step, {ref / 1e6:.3f} M steps/s.")
    return "\n".join(lines)


def main(argv=None):
    """Command-line entry of benchmarks/bench_sim.py: [--json] [--quick] [--no-peers] [--peer-python P]."""
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.add_argument("--quick", action="store_true", help="a few seconds instead of minutes")
    parser.add_argument("--no-peers", action="store_true", help="measure hexsitl only")
    parser.add_argument("--peer-python", default=os.environ.get("HEXSITL_BENCH_PYTHON", sys.executable),
                        help="interpreter with l2f, crazyflow, rotorpy installed")
    args = parser.parse_args(argv)
    make = BenchConfig.quick if args.quick else BenchConfig
    config = make(peers=() if args.no_peers else PEERS, peer_python=args.peer_python)
    report = run(config, progress=None if args.json else (lambda s: print(s, file=sys.stderr)))
    print(json.dumps(report, indent=2) if args.json else format_table(report))
    return report
