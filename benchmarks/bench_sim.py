"""Benchmark of the batched simulator: body-steps/s against l2f, crazyflow and RotorPy.

Usage: python benchmarks/bench_sim.py [--json] [--quick] [--no-peers] [--peer-python PATH]
(the same as `hexsitl bench sim`; `make bench` runs it). The measuring code is
`hexsitl.bench.throughput`; peers run one per subprocess from `hexsitl/bench/peers.py`.

       python benchmarks/bench_sim.py --contention [--batch 4096] [--hogs 1] [--seconds 1]
                                      [--repeats 3] [--json]

measures instead how the C side's threads (hexsitl/csrc/pool.c) behave when another process
holds a core: the compiled Simulator (realistic, 6 rotors) and the compiled env core, at 1 and 2
threads, each without and with --hogs busy-looping processes started by this script. It prints
steps/s and the ratios with/without the hogs and 2 threads/1 thread. A ratio 2t/1t far below
1 under a hog is the collapse that a spinning or barrier-waiting thread pool shows; figures
depend on the machine and its load (nothing here is asserted).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time


def _rate(step, n: int, seconds: float, repeats: int) -> float:
    """Best steps/s (body- or env-steps: n per call) over `repeats` runs of about `seconds` each."""
    from hexsitl.bench.peers import best_rate

    return best_rate(step, seconds, repeats) * n


def _workloads(batch: int):
    """name -> {threads: step function} for the compiled Simulator and the compiled env core."""
    import numpy as np

    from hexsitl.env.config import EnvConfig
    from hexsitl.models.airframe import Airframe
    from hexsitl.simulator import Simulator
    from hexsitl.tracks import Track

    body = Airframe.standard(6)
    out = {"simulator": {}, "env core": {}}
    for threads in (1, 2):
        sim = Simulator([body] * batch, threads=threads)
        if sim.backend != "compiled":
            raise SystemExit("the contention benchmark needs a C compiler")
        x, u = sim.initial_state(0.3), np.full((batch, 6), 0.3)
        out["simulator"][threads] = lambda sim=sim, x=x, u=u: sim.step(x, u, out=x)
        from hexsitl.env.ccore import CompiledRaceCore

        core = CompiledRaceCore(body, Track.load("circle"), EnvConfig(), n_envs=batch, threads=threads)
        act = np.random.default_rng(0).uniform(-0.4, 0.0, (batch, 6))
        out["env core"][threads] = lambda core=core, act=act: core.step(act)
    return out


def _hogs(count: int) -> list[subprocess.Popen]:
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(count)]


def _stop(procs: list[subprocess.Popen]):
    for proc in procs:  # only the processes this script started
        proc.kill()
        proc.wait()


def contention(argv) -> dict:
    import argparse

    ap = argparse.ArgumentParser(prog="bench_sim.py --contention", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--contention", action="store_true")
    ap.add_argument("--batch", type=int, default=4096, help="bodies / envs (default 4096)")
    ap.add_argument("--hogs", type=int, default=1, help="busy-looping processes (default 1)")
    ap.add_argument("--seconds", type=float, default=1.0, help="seconds per run (default 1)")
    ap.add_argument("--repeats", type=int, default=3, help="runs per figure, best kept (default 3)")
    ap.add_argument("--json", action="store_true", help="print the measurements as JSON")
    args = ap.parse_args(argv)
    if args.batch < 1 or args.hogs < 1 or args.repeats < 1 or args.seconds <= 0:
        ap.error("--batch, --hogs, --repeats must be at least 1 and --seconds positive")
    loads = [os.getloadavg()[0]]
    work = _workloads(args.batch)
    rows = []
    for name, by_threads in work.items():
        rates = {}
        for hogged in (False, True):
            hogs = _hogs(args.hogs) if hogged else []
            try:
                if hogs:
                    time.sleep(0.2)  # let the hogs get their cores
                for threads, step in by_threads.items():
                    rates[(threads, hogged)] = _rate(step, args.batch, args.seconds, args.repeats)
            finally:
                _stop(hogs)
        for threads in (1, 2):
            rows.append({"workload": name, "threads": threads, "free": rates[(threads, False)],
                         "hogged": rates[(threads, True)],
                         "hogged_over_free": rates[(threads, True)] / rates[(threads, False)]})
        rows.append({"workload": name, "threads": "2/1",
                     "free": rates[(2, False)] / rates[(1, False)],
                     "hogged": rates[(2, True)] / rates[(1, True)]})
    loads.append(os.getloadavg()[0])
    summary = {"batch": args.batch, "hogs": args.hogs, "cores": os.cpu_count(),
               "load_average_1min": loads, "rows": rows}
    if args.json:
        print(json.dumps(summary, indent=1))
        return summary
    print(f"batch {args.batch}, {args.hogs} hog(s), {os.cpu_count()} cores, load average "
          f"{loads[0]:.2f} -> {loads[1]:.2f}; M steps/s, best of {args.repeats} x {args.seconds:g} s")
    print(f"{'workload':<10} {'threads':>7} {'free':>9} {'hogged':>9} {'hogged/free':>12}")
    for r in rows:
        if r["threads"] == "2/1":
            print(f"{r['workload']:<10} {'2t/1t':>7} {r['free']:>9.2f} {r['hogged']:>9.2f}")
        else:
            print(f"{r['workload']:<10} {r['threads']:>7} {r['free'] / 1e6:>9.2f} "
                  f"{r['hogged'] / 1e6:>9.2f} {r['hogged_over_free']:>12.2f}")
    return summary


if __name__ == "__main__":
    if "--contention" in sys.argv[1:]:
        contention(sys.argv[1:])
    else:
        from hexsitl.bench.throughput import main

        main()
