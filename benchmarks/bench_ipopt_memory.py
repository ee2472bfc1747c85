"""Does MUMPS's workspace setting change the optimal solves' CPU time? (and nothing else: same arrays)

    nice python benchmarks/bench_ipopt_memory.py --tracks slalom --bodies hexacopter,mutant-2 \
        --percents 1000,100 --repeats 2

IPOPT hands MUMPS a working space of its estimate plus `mumps_mem_percent` per cent (IPOPT's
default: 1000, eleven times the estimate), allocated for each factorisation; on the large slalom
NLP (14 000 variables) the solve's system time and page faults suggested that allocation costs. This
script solves each (body, track) once per setting, the settings interleaved and repeated, in one
process (the NLPs are rebuilt for each solve, as the options are fixed at build; the build is not
timed), and prints the solves' process CPU time
(user + system, from IPOPT's stages), the minor page faults, the ratio to the first setting, and
whether every setting gave the bit-identical flight (it must: the setting moves memory, not pivots).

Bodies: `hexacopter` or labels of bench_optimal.py's bodies (random-K, mutant-K, seed 0).
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))


def airframe(label: str):
    from hexsitl.models.airframe import Airframe

    if label == "hexacopter":
        return Airframe.load("hexacopter")
    from bench_optimal import bodies

    k = int(label.split("-")[1])
    found = dict(bodies(k + 1, 0))
    if label not in found:
        raise SystemExit(f"no body {label!r} (hexacopter, random-K, mutant-K)")
    return found[label]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tracks", default="slalom,figure8")
    ap.add_argument("--bodies", default="hexacopter,mutant-2")
    ap.add_argument("--percents", default="1000,100", help="mumps_mem_percent values; the first is the reference "
                    "(1000: IPOPT's default; hexsitl uses problem.MUMPS_MEM_PERCENT)")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--physics", default="paper")
    args = ap.parse_args(argv)

    import hexsitl.optimal.grid as grid
    import hexsitl.optimal.problem as problem
    from hexsitl.optimal import OptimalConfig, solve_optimal
    from hexsitl.tracks import load_track

    original = problem.ipopt_options
    current = {"percent": None}

    def options(config, expand=True):
        out = original(config, expand)
        out["ipopt"]["mumps_mem_percent"] = int(current["percent"])
        return out

    problem.ipopt_options = options  # the free-time NLPs are built with it (cached per process: once)
    grid.ipopt_options = options
    percents = [int(p) for p in args.percents.split(",")]
    print(f"| body | track | mumps_mem_percent | solve CPU s (repeats) | minor faults (median) | CPU ratio to "
          f"{percents[0]} | identical flight |")
    print("|---|---|---|---|---|---|---|")
    for label in args.bodies.split(","):
        body = airframe(label)
        for track_name in args.tracks.split(","):
            track = load_track(track_name)
            cpu: dict[int, list[float]] = {p: [] for p in percents}
            faults: dict[int, list[int]] = {p: [] for p in percents}
            flights: dict[int, tuple] = {}
            for _ in range(args.repeats):
                for p in percents:
                    current["percent"] = p
                    problem.free_time_problem.cache_clear()  # options are fixed at build: rebuild
                    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
                    r = solve_optimal(body, track, args.physics, OptimalConfig())
                    faults[p].append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
                    cpu[p].append(sum(s.cpu_seconds for s in r.stages))
                    flight = (r.fitness, None if r.states is None else r.states.tobytes(),
                              None if r.commands is None else r.commands.tobytes())
                    if p in flights and flights[p] != flight:
                        raise SystemExit(f"{label} {track_name}: two solves with {p} % differ")
                    flights[p] = flight
            ref = statistics.median(cpu[percents[0]])
            for p in percents:
                same = flights[p] == flights[percents[0]]
                print(f"| {label} | {track_name} | {p} | {', '.join(f'{c:.1f}' for c in cpu[p])} | "
                      f"{int(statistics.median(faults[p]))} | {statistics.median(cpu[p]) / ref:.2f} | "
                      f"{'yes' if same else 'NO'} (fitness {flights[p][0]}) |", flush=True)
    return 0


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    np.seterr(all="ignore")
    sys.exit(main())
