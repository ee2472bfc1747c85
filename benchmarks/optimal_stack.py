"""How much the optimal fitness moves with the numeric stack (CasADi/IPOPT/MUMPS and numpy builds).

    python benchmarks/optimal_stack.py [--bodies 5] [--tracks circle,figure8] [--out build/optimal_stack.jsonl]
    PYTHONPATH=/tmp/casadi-3.8.1 python benchmarks/optimal_stack.py ...   # another CasADi, same rows file
    python benchmarks/optimal_stack.py --report --out build/optimal_stack.jsonl

Solves the hexacopter and bench_optimal.py's first N random bodies and N mutants (the same
genomes, seed 0) on each track, paper physics, one core, and appends one JSON row per solve
(stack, body, track, fitness, total time, stages) to --out; a rerun with the same stack skips
what is there. --report prints each (body, track)'s fitness by stack, and how many differ.
A solve is bit-identical on one stack (tests/test_optimal.py); this measures what changes across
stacks: IPOPT's path, and so the local optimum it stops at.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
from pathlib import Path


def _bench_bodies(n: int):
    spec = importlib.util.spec_from_file_location("bench_optimal", Path(__file__).with_name("bench_optimal.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.bodies(n, 0)


def _rows(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.is_file() else []


def report(rows: list[dict]) -> None:
    stacks = sorted({r["stack_label"] for r in rows})
    table: dict[tuple, dict] = {}
    for r in rows:
        table.setdefault((r["body"], r["track"]), {})[r["stack_label"]] = r
    print(f"{'body':>12} {'track':>9} " + " ".join(f"{s:>22}" for s in stacks))
    differ = 0
    for (body, track), by in sorted(table.items()):
        cells = [by.get(s) for s in stacks]
        values = [None if c is None else c["fitness"] for c in cells]
        differ += len({v for v in values if v is not None}) > 1
        print(f"{body:>12} {track:>9} " + " ".join(
            f"{'-' if c is None else str(c['fitness']) + ' (' + str(c['total_time']) + ' s)':>22}" for c in cells))
    print(f"{differ} of {len(table)} (body, track) pairs give different optimal fitness across {len(stacks)} stacks")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bodies", type=int, default=5)
    ap.add_argument("--tracks", default="circle,figure8")
    ap.add_argument("--out", type=Path, default=Path("build/optimal_stack.jsonl"))
    ap.add_argument("--report", action="store_true", help="print the table of --out and exit")
    args = ap.parse_args(argv)
    rows = _rows(args.out)
    if args.report:
        report(rows)
        return
    from hexsitl.models.airframe import Airframe
    from hexsitl.optimal import OptimalConfig, solve_optimal
    from hexsitl.optimal.stack import solver_stack
    from hexsitl.tracks import Track

    stack = solver_stack()
    label = f"casadi {stack['casadi']}, numpy {stack['numpy']}"
    done = {(r["body"], r["track"]) for r in rows if r["stack_label"] == label}
    bodies = [("hexacopter", Airframe.load("hexacopter"))] + _bench_bodies(args.bodies)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    for name, body in bodies:
        for track_name in args.tracks.split(","):
            if (name, track_name) in done:
                continue
            r = solve_optimal(body, Track.load(track_name), "paper", OptimalConfig())
            row = {"stack_label": label, "stack": stack, "body": name, "track": track_name,
                   "converged": r.converged, "fitness": r.fitness,
                   "total_time": None if r.total_time is None else round(r.total_time, 4),
                   "stages": [[s.name, s.status, s.iterations] for s in r.stages]}
            with args.out.open("a") as fh:
                fh.write(json.dumps(row) + "\n")
            print(f"{label}: {name:>10} {track_name:>8} fitness {r.fitness} total {row['total_time']} s", flush=True)
    report(_rows(args.out))


if __name__ == "__main__":
    main()
