"""Cost of building a compiled simulator: a cold compile against a load from the disk cache.

    python benchmarks/bench_build.py [--physics paper|realistic] [--rotors 6] [--repeats 3]
                                     [--workers N] [--json]

Each measurement is a fresh Python process that constructs one `Simulator` (imports are not
timed) with HEXSITL_CACHE_DIR pointing at a temporary folder: "cold" starts from an empty folder
(the C code is generated and compiled), "disk cache" reuses the folder the cold run filled (the
library is only loaded). Printed: the median seconds of each over --repeats rounds and their
ratio. The build counters (compiled / disk hits) are printed alongside so a run shows which path
it took. With --workers N (N > 1), a last round starts N such processes at once on one empty
folder, as a pool of cold training workers would: it prints their summed counters (one compile,
N - 1 disk hits after waiting on the build lock) and the slowest process's seconds. Figures
depend on the machine and its load; the test suite checks the cache by those counters, never by
time.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

_CHILD = r"""
import json, sys, time
from hexsitl import cbuild
from hexsitl.models.airframe import Airframe
from hexsitl.models.dynamics import PhysicsConfig
from hexsitl.simulator import Simulator
physics, rotors = sys.argv[1], int(sys.argv[2])
body, config = Airframe.standard(rotors), PhysicsConfig(physics=physics)
t0 = time.perf_counter()
sim = Simulator(body, config)
seconds = time.perf_counter() - t0
stats = getattr(cbuild, "STATS", None)
print(json.dumps({"seconds": seconds, "backend": sim.backend,
                  "compiled": getattr(stats, "compiled", None), "disk_hits": getattr(stats, "disk_hits", None),
                  "waited": getattr(stats, "waited", None)}))
"""


def _start(cache: str, physics: str, rotors: int) -> subprocess.Popen:
    env = dict(os.environ, HEXSITL_CACHE_DIR=cache)
    return subprocess.Popen([sys.executable, "-c", _CHILD, physics, str(rotors)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _result(proc: subprocess.Popen) -> dict:
    out, err = proc.communicate()
    if proc.returncode != 0:
        raise SystemExit(f"simulator construction failed:\n{err[-2000:]}")
    return json.loads(out.strip().splitlines()[-1])


def _construct(cache: str, physics: str, rotors: int) -> dict:
    return _result(_start(cache, physics, rotors))


def _concurrent(workers: int, physics: str, rotors: int) -> dict:
    """N cold processes at once on one empty cache: summed counters, slowest seconds."""
    with tempfile.TemporaryDirectory(prefix="hexsitl-bench-build-") as cache:
        results = [_result(p) for p in [_start(cache, physics, rotors) for _ in range(workers)]]
    total = {k: sum(r[k] or 0 for r in results) for k in ("compiled", "disk_hits", "waited")}
    return dict(total, workers=workers, slowest_seconds=max(r["seconds"] for r in results))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--physics", choices=("paper", "realistic"), default="realistic")
    ap.add_argument("--rotors", type=int, default=6, help="rotor count of the standard body (default 6)")
    ap.add_argument("--repeats", type=int, default=3, help="rounds of cold + cached (default 3)")
    ap.add_argument("--workers", type=int, default=1,
                    help="also start this many cold processes at once on one cache (default 1: not)")
    ap.add_argument("--json", action="store_true", help="print the measurements as JSON")
    args = ap.parse_args(argv)
    if args.repeats < 1 or args.workers < 1:
        ap.error("--repeats and --workers must be at least 1")

    rounds = []
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory(prefix="hexsitl-bench-build-") as cache:
            cold = _construct(cache, args.physics, args.rotors)
            cached = _construct(cache, args.physics, args.rotors)
        rounds.append({"cold": cold, "disk_cache": cached})
    cold_s = statistics.median(r["cold"]["seconds"] for r in rounds)
    cached_s = statistics.median(r["disk_cache"]["seconds"] for r in rounds)
    summary = {"physics": args.physics, "rotors": args.rotors, "cold_seconds": cold_s,
               "disk_cache_seconds": cached_s, "ratio": cold_s / cached_s if cached_s > 0 else None,
               "rounds": rounds}
    if args.workers > 1:
        summary["concurrent"] = _concurrent(args.workers, args.physics, args.rotors)
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        last = rounds[-1]
        print(f"{args.physics} physics, {args.rotors} rotors, median of {args.repeats}:")
        print(f"  cold (generate + compile) {cold_s:8.3f} s   compiled {last['cold']['compiled']}, "
              f"disk hits {last['cold']['disk_hits']}, backend {last['cold']['backend']}")
        print(f"  disk cache (load only)    {cached_s:8.3f} s   compiled {last['disk_cache']['compiled']}, "
              f"disk hits {last['disk_cache']['disk_hits']}")
        if summary["ratio"]:
            print(f"  ratio {summary['ratio']:.1f}x")
        if "concurrent" in summary:
            c = summary["concurrent"]
            print(f"  {c['workers']} cold processes at once: compiled {c['compiled']}, disk hits "
                  f"{c['disk_hits']} ({c['waited']} after waiting for the lock), slowest "
                  f"{c['slowest_seconds']:.3f} s")
    return summary


if __name__ == "__main__":
    main()
