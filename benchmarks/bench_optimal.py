"""Solve rate and time of the time-optimal flight over bodies and tracks, plus its checks (resumable).

    python benchmarks/bench_optimal.py [--bodies N] [--tracks circle,slalom,shuttlerun,figure8]
        [--physics paper] [--seed 0] [--out build/bench_optimal.jsonl] [--refine] [--thrust] [--interleave]
        [--airframes hexacopter,quadcopter,tilted] [--report]

Bodies: N hover-feasible random genomes (6 arms, fixed seed) and N mutants of the hexacopter
(1-3 gene mutations by the evolution's operator), each on every track, one core per solve. Each
(body, track) appends one JSON line to --out as it finishes; a rerun skips what is there, so a
killed run resumes. At the end it prints the solve rate (converged and replaying in the
simulator within 1 cm and 1 degree), the solve-time distribution (median, 95th percentile, max;
wall and process CPU, since a shared machine's load inflates wall time; the NLP build apart),
the tracker's gates against the optimal fitness, and `hexsitl bench sim --quick --no-peers` for comparing machines.
--refine re-solves each track's hexacopter with 2x the nodes per gate (the total time should move
< 1 %); --thrust sweeps the hexacopter's maximum thrust (k_f x 0.6 .. 1.5) on circle and fits
the steady lap time's exponent against thrust-to-weight (published: about -0.57).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

TRACKS = ("circle", "slalom", "shuttlerun", "figure8")


def bodies(n: int, seed: int):
    """[(label, Airframe)]: n hover-feasible random bodies and n hexacopter mutants (deterministic)."""
    from hexsitl.errors import HexsitlError
    from hexsitl.evolution.operators import mutate
    from hexsitl.models.airframe import Airframe
    from hexsitl.models.genome import random_genome
    from hexsitl.models.hover import hover

    out = []
    rng = np.random.default_rng(seed)
    while sum(1 for label, _ in out if label.startswith("random")) < n:
        try:
            body = Airframe.from_genome(random_genome(rng))
        except HexsitlError:
            continue
        if hover(body).feasible:
            out.append((f"random-{len(out)}", body))
    base = Airframe.load("hexacopter")
    rng = np.random.default_rng(seed + 1)
    for i in range(n):
        genome = base.genome.copy()
        for _ in range(int(rng.integers(1, 4))):
            genome, _ = mutate(genome, rng)
        try:
            body = Airframe.from_genome(genome)
        except HexsitlError:
            continue
        if hover(body).feasible:
            out.append((f"mutant-{i}", body))
    return out


def one(label, body, track, physics, config=None) -> dict:
    from hexsitl.models.dynamics import PhysicsConfig
    from hexsitl.optimal import OptimalConfig, solve_optimal
    from hexsitl.optimal.validate import replay_errors

    phys = PhysicsConfig(physics)
    start = time.perf_counter()
    try:
        r = solve_optimal(body, track, phys, config or OptimalConfig())
    except Exception as exc:  # a crash is a finding of the benchmark, recorded, never fatal
        return {"body": label, "track": track.name, "converged": False, "crash": f"{type(exc).__name__}: {exc}",
                "wall": time.perf_counter() - start}
    row = {**r.to_dict(), "body": label, "airframe": r.body, "wall": time.perf_counter() - start}
    if r.converged:
        pos, att = replay_errors(r, body, phys)
        row["replay_pos"], row["replay_att"] = pos, att
        row["validated"] = bool(pos < 0.01 and att < np.radians(1.0))
        from hexsitl.optimal.tracker import track_flight

        row["tracker_gates"], row["tracker_end"] = track_flight(r, body, track, phys)
    return row


def _done(path: Path) -> dict:
    rows = {}
    if path.is_file():
        for line in path.read_text().splitlines():
            if line.strip():
                r = json.loads(line)
                rows[(r.get("kind", "solve"), r["body"], r["track"])] = r
    return rows


def _append(path: Path, row: dict) -> None:
    with path.open("a") as fh:
        fh.write(json.dumps(row) + "\n")


def bench_sim_rate() -> str:
    proc = subprocess.run([sys.executable, "-m", "hexsitl", "bench", "sim", "--quick", "--no-peers"],
                          capture_output=True, text=True)
    return (proc.stdout or proc.stderr).strip()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bodies", type=int, default=100)
    ap.add_argument("--tracks", default=",".join(TRACKS))
    ap.add_argument("--physics", default="paper", choices=("paper", "realistic"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="build/bench_optimal.jsonl")
    ap.add_argument("--refine", action="store_true")
    ap.add_argument("--thrust", action="store_true")
    ap.add_argument("--no-sim", action="store_true", help="skip `hexsitl bench sim`")
    ap.add_argument("--airframes", default=None,
                    help="comma-separated bundled airframe names (or TOML paths) to solve instead of the random "
                         "bodies and mutants (e.g. realistic physics for the bundled airframes)")
    ap.add_argument("--report", action="store_true", help="print the report of --out and exit (solves nothing)")
    ap.add_argument("--interleave", action="store_true",
                    help="solve random-0, mutant-0, random-1, ... (a run stopped early has both kinds)")
    args = ap.parse_args(argv)
    from hexsitl.models.airframe import Airframe
    from hexsitl.optimal import OptimalConfig
    from hexsitl.tracks import Track

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    done = _done(out)
    if args.report:
        report(done, args)
        return
    tracks = [Track.load(t) for t in args.tracks.split(",")]
    if args.airframes:
        todo = [(Path(a).stem if a.endswith(".toml") else a, Airframe.load(a)) for a in args.airframes.split(",")]
    else:
        todo = bodies(args.bodies, args.seed)
    if args.interleave:
        todo.sort(key=lambda item: (int(item[0].rsplit("-", 1)[1]) if item[0][-1].isdigit() else 0, item[0]))
    for label, body in todo:
        for track in tracks:
            if ("solve", label, track.name) in done:
                continue
            row = {"kind": "solve", "physics": args.physics, **one(label, body, track, args.physics)}
            _append(out, row)
            done[("solve", label, track.name)] = row
            print(f"{label:>10} {track.name:>10}: {row.get('status', row.get('crash'))} fitness {row.get('fitness')} "
                  f"solve {row.get('solve_seconds')} s build {row.get('build_seconds')} s", flush=True)
    hexa = Airframe.load("hexacopter")
    if args.refine:
        for track in tracks:
            key = ("refine", "hexacopter", track.name)
            if key in done:
                continue
            rows = [one("hexacopter", hexa, track, args.physics, OptimalConfig(nodes_per_gate=k)) for k in (8, 16)]
            t1, t2 = rows[0].get("total_time"), rows[1].get("total_time")
            row = {"kind": "refine", "body": "hexacopter", "track": track.name, "total_8": t1, "total_16": t2,
                   "status": [r.get("status") for r in rows],
                   "change": None if not (t1 and t2) else abs(t2 - t1) / t1}
            _append(out, row)
            done[key] = row
            print(f"refine {track.name}: {row}", flush=True)
    if args.thrust:
        circle = Track.load("circle")
        for scale in (0.6, 0.8, 1.0, 1.2, 1.5):
            key = ("thrust", f"kf x {scale}", "circle")
            if key in done:
                continue
            prop = dataclasses.replace(hexa.propeller, k_f=hexa.propeller.k_f * scale)
            body = Airframe.from_genome(hexa.genome, propeller=prop, name=f"hexacopter-kf{scale}")
            from hexsitl.models.hover import hover

            twr = hover(body).thrust_to_weight
            r = one(f"kf x {scale}", body, circle, args.physics)
            row = {"kind": "thrust", "body": f"kf x {scale}", "track": "circle", "scale": scale, "twr": twr,
                   "steady_lap_time": r.get("steady_lap_time"), "status": r.get("status")}
            _append(out, row)
            done[key] = row
            print(f"thrust x {scale}: twr {twr:.2f} steady lap {row['steady_lap_time']} s", flush=True)
    report(done, args)


def _guess(row) -> str:
    """Which of the solver's first-stage guesses (hexsitl.optimal.solve.GUESSES) a converged row came from."""
    names = [st.get("name", "") for st in row.get("stages") or []
             if st.get("name", "").startswith(("fixed times", "minimum time"))]
    last = names[-1] if names else ""
    for label in ("hover attitude, half speed", "hover attitude"):
        if label in last:
            return label
    return ""


def report(done: dict, args) -> None:
    solves = [r for (k, _, _), r in done.items() if k == "solve"]
    print(f"\n{len(solves)} solves ({args.physics} physics)")
    for track in sorted({r["track"] for r in solves}):
        rows = [r for r in solves if r["track"] == track]
        ok = [r for r in rows if r.get("converged") and r.get("validated")]
        t = np.array([r["solve_seconds"] for r in rows if r.get("solve_seconds") is not None])
        cpu = np.array([r["solve_cpu_seconds"] for r in rows if r.get("solve_cpu_seconds") is not None])
        b = np.array([r["build_seconds"] for r in rows if r.get("build_seconds") is not None])
        fails = sorted({str(r.get("status", r.get("crash"))) for r in rows if r not in ok})
        tracked = [r["tracker_gates"] / r["fitness"] for r in ok if r.get("tracker_gates") is not None and r["fitness"]]
        if tracked:
            print(f"{track:>10}: tracker gates / optimal fitness: median {np.median(tracked):.2f}, "
                  f">= 0.95 in {sum(1 for x in tracked if x >= 0.95)}/{len(tracked)}")
        guesses = [_guess(r) for r in ok]
        print(f"{track:>10}: solved from the guess: " + ", ".join(
            f"{g or 'level'} {guesses.count(g)}" for g in ("", "hover attitude", "hover attitude, half speed")))
        print(f"{track:>10}: solved {len(ok)}/{len(rows)} ({100 * len(ok) / max(len(rows), 1):.0f} %)  "
              f"solve wall s median {np.median(t):.1f} p95 {np.percentile(t, 95):.1f} max {t.max():.1f}  "
              f"CPU s median {np.median(cpu):.1f} p95 {np.percentile(cpu, 95):.1f} max {cpu.max():.1f}  "
              f"build s median {np.median(b):.2f}  failures: {', '.join(fails) or 'none'}")
    for track in sorted({r["track"] for r in solves}):
        parts: dict[str, list[float]] = {}
        for r in solves:
            if r["track"] == track:
                for st in r.get("stages") or []:
                    kind = st["name"].split(" (")[0]
                    parts.setdefault(kind, []).append(st["cpu_seconds"])
        if parts:
            print(f"{track:>10}: CPU s by stage (solves, median, total): " + "; ".join(
                f"{k} {len(v)}, {np.median(v):.1f}, {sum(v):.0f}" for k, v in parts.items()))
    thrust = sorted((r for (k, _, _), r in done.items() if k == "thrust" and r.get("steady_lap_time")),
                    key=lambda r: r["scale"])
    if len(thrust) >= 2:
        x = np.log([r["twr"] for r in thrust])
        y = np.log([r["steady_lap_time"] for r in thrust])
        slope = np.polyfit(x, y, 1)[0]
        laps = ", ".join(f"{r['twr']:.1f}: {r['steady_lap_time']:.2f}" for r in thrust)
        print(f"thrust sweep (TWR: steady lap s) {laps}; fitted exponent {slope:.2f} (published about -0.57)")
    for (k, _, track), r in done.items():
        if k == "refine":
            print(f"refine {track}: {r['total_8']} -> {r['total_16']} s (change {r['change']})")
    if not args.no_sim:
        print("\nhexsitl bench sim --quick --no-peers (for comparing machines):")
        print(bench_sim_rate())


if __name__ == "__main__":
    main()
