"""Time of one static hover test (`hexsitl.hover`) and of the feasibility-only check, per body.

    python benchmarks/bench_hover.py [--repeats 50] [--random 3] [--json]

Bodies: the bundled hexacopter, tilted and quadcopter airframes, then the first `--random`
hover-feasible uniformly random 6-arm genomes (seeds 0, 1, ...). Each body is solved once
before timing (the CasADi solver for its rotor count is built then), then `--repeats` calls of
`hover()` and of `hover_feasible()` are timed one by one; the median and the 95th percentile
are printed in milliseconds. The figures depend on the machine and its load: they are printed,
never asserted (the test suite checks only that this script runs). docs/hover.md quotes them.
"""

from __future__ import annotations

import argparse
import json
import time


def _times(fn, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def _bodies(n_random: int):
    import numpy as np

    from hexsitl.models.airframe import Airframe
    from hexsitl.models.genome import random_genome
    from hexsitl.models.hover import hover_feasible

    bodies = [Airframe.load(name) for name in ("hexacopter", "tilted", "quadcopter")]
    seed = 0
    while sum(b.name.startswith("random") for b in bodies) < n_random and seed < 1000:
        a = Airframe.from_genome(random_genome(np.random.default_rng(seed)), name=f"random seed {seed}")
        if hover_feasible(a):
            bodies.append(a)
        seed += 1
    return bodies


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=50, help="timed calls per body and function (default 50)")
    ap.add_argument("--random", type=int, default=3, help="random feasible genomes to add (default 3)")
    ap.add_argument("--json", action="store_true", help="print the rows as JSON")
    args = ap.parse_args(argv)
    if args.repeats < 1 or args.random < 0:
        ap.error("--repeats must be at least 1 and --random at least 0")

    import numpy as np

    from hexsitl.models.hover import hover, hover_feasible

    rows = []
    for body in _bodies(args.random):
        result = hover(body)  # builds the solver of this rotor count once
        row = {"body": body.name, "rotors": body.n_rotors, "feasible": bool(result.feasible)}
        for label, fn in (("hover", lambda b=body: hover(b)), ("feasible", lambda b=body: hover_feasible(b))):
            t = np.array(_times(fn, args.repeats)) * 1e3
            row[f"{label}_median_ms"] = float(np.median(t))
            row[f"{label}_p95_ms"] = float(np.percentile(t, 95))
        rows.append(row)
    if args.json:
        print(json.dumps({"repeats": args.repeats, "rows": rows}, indent=1))
    else:
        print(f"{'body':<18} {'n':>2} {'feasible':>8} | {'hover() median':>14} {'p95':>8} | "
              f"{'feasible() median':>17} {'p95':>8}")
        for r in rows:
            print(f"{r['body']:<18} {r['rotors']:>2} {'yes' if r['feasible'] else 'no':>8} | "
                  f"{r['hover_median_ms']:>11.2f} ms {r['hover_p95_ms']:>5.2f} ms | "
                  f"{r['feasible_median_ms']:>14.2f} ms {r['feasible_p95_ms']:>5.2f} ms")
    return rows


if __name__ == "__main__":
    main()
