"""Does a body's optimal fitness predict how well PPO learns it? Spearman over many bodies (resumable).

    nice python benchmarks/optimum_predicts_learning.py --bodies 15 --seeds 0,1,2 --steps 8000000 \
        --track circle [--recipe paper] [--results benchmarks/results/optimum_predicts_learning.json]
    python benchmarks/optimum_predicts_learning.py --report --track circle [--png FILE.png]

Bodies: the hexacopter, N hover-feasible random bodies and N hexacopter mutants (1-3 gene
mutations), the same ones benchmarks/bench_optimal.py draws (fixed seed). Each is written once to
benchmarks/results/bodies/<label>.toml (small files, meant to be committed, so that a clean clone
trains the very same bodies). Every (body, seed) is one PPO training of --steps env steps with the
paper's fitness evaluated every --eval-every steps, keep-best (hexsitl.bench.learning_cells, the
learning grid's cells); a finished training is appended to --results at once, and a rerun skips
what is there, so a killed run resumes (the training in progress starts again). The trainings go
seed by seed over all bodies, so a run stopped early has every body at the same number of seeds.
`--shard K/N` runs queue K of N: every N-th training from the K-th, a fixed split, so queues
started or restarted at different times never share one (one process per core, same --results).

--report solves (or reads from hexsitl's cache of optima) each body's optimal fitness on the track
and prints, per body, the median and best PPO gates over its seeds at --steps, then Spearman's rho
between the optimal fitness and the median gates with its two-sided p-value (scipy), over the
bodies that have every seed; --png draws the scatter plot.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))  # bench_optimal's bodies

BODY_DIR = Path("benchmarks/results/bodies")
#: a training "learned" the track when its fitness flight passes more gates than this (failed trainings
#: keep 0-4 on circle: they never flew the fitness flight's start at rest; docs/lab/learning-runs.md)
LEARNED = 10


def body_files(n: int, seed: int = 0) -> list[tuple[str, str]]:
    """[(label, TOML path relative to the repository)]: hexacopter, then n random, n mutants (written once)."""
    from bench_optimal import bodies

    out = [("hexacopter", "hexacopter")]
    for label, airframe in bodies(n, seed):
        path = BODY_DIR / f"{label}.toml"
        if not (ROOT / path).exists():
            (ROOT / BODY_DIR).mkdir(parents=True, exist_ok=True)
            airframe.save(ROOT / path)
        out.append((label, str(path)))
    return out


def shard(text: str) -> tuple[int, int]:
    """(K, N) of a `--shard K/N` (queue K of N, 0 <= K < N); SystemExit with the reason otherwise."""
    try:
        k, n = (int(v) for v in text.split("/"))
    except ValueError:
        raise SystemExit(f"--shard {text!r}: expected K/N, e.g. 0/2") from None
    if not 0 <= k < n:
        raise SystemExit(f"--shard {text}: K must be in 0..N-1")
    return k, n


def train_all(args) -> None:
    from hexsitl.bench.learning_cells import Cell, append_result, load_results, run_cell

    files = body_files(args.bodies)
    done = {r["key"] for r in load_results(args.results)}
    cells = [(label, Cell(recipe=args.recipe, track=args.track, seed=int(s), body=path, physics=args.physics,
                          steps=args.steps, eval_every=args.eval_every))
             for s in args.seeds.split(",") for label, path in files]
    k, n = shard(args.shard)
    left = sum(c.key not in done for _, c in cells)
    # queue k of n takes every n-th of ALL the trainings (a fixed split, whatever is done already), so
    # queues started or restarted at different times never share a training
    todo = [(label, c) for label, c in cells[k::n] if c.key not in done]
    print(f"{len(todo)} trainings to run in this queue ({left} left, {len(cells) - left} in {args.results})",
          flush=True)
    for i, (label, cell) in enumerate(todo, 1):
        t0 = time.time()
        out = Path(args.runs) / f"{cell.label}-{cell.physics}-{cell.track}" / label / f"seed{cell.seed}"
        record = run_cell(cell, out, threads=args.threads)
        record["body_label"] = label
        append_result(args.results, record)
        print(f"[{i}/{len(todo)}] {label} seed {cell.seed}: {record['kept']['gates']} gates "
              f"({time.time() - t0:.0f} s)", flush=True)


def report(args) -> dict:
    from scipy.stats import spearmanr

    from hexsitl.bench.learning_cells import gates_at, load_results
    from hexsitl.models.airframe_io import load_airframe
    from hexsitl.reports.optimum import OptimumCache, OptimumMode, body_optimum
    from hexsitl.tracks import load_track

    seeds = [int(s) for s in args.seeds.split(",")]
    records = [r for r in load_results(args.results)
               if r["track"] == args.track and r["physics"] == args.physics and r["label"] == args.recipe]
    by_body: dict[str, dict[int, int]] = {}
    for r in records:
        g = gates_at(r, args.steps)
        if g is not None:
            by_body.setdefault(r["body"], {})[r["seed"]] = g
    course = load_track(args.track)
    rows = []
    for body, gates in sorted(by_body.items()):
        if not all(s in gates for s in seeds):
            continue
        frame = load_airframe(body)
        opt = body_optimum(frame.genome, frame.propeller.name, course.to_toml(), args.physics, OptimumCache(),
                           OptimumMode.SOLVE, frame.name)
        values = [gates[s] for s in seeds]
        rows.append({"body": body, "optimal_fitness": None if opt is None else opt.fitness,
                     "gates": values, "median": statistics.median(values), "best": max(values)})
    usable = [r for r in rows if r["optimal_fitness"] is not None]
    rho, p = (spearmanr([r["optimal_fitness"] for r in usable], [r["median"] for r in usable])
              if len(usable) >= 3 else (float("nan"), float("nan")))
    print(f"| body | optimal fitness | PPO gates (seeds {args.seeds}) | median | best | median / optimum |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        share = "-" if not r["optimal_fitness"] else f"{100 * r['median'] / r['optimal_fitness']:.0f} %"
        print(f"| {Path(r['body']).stem} | {r['optimal_fitness']} | {', '.join(map(str, r['gates']))} | "
              f"{r['median']:g} | {r['best']} | {share} |")
    print(f"\nSpearman rho = {rho:.3f}, p = {p:.3g} (two-sided), n = {len(usable)} bodies with {len(seeds)} seeds "
          f"each at {args.steps / 1e6:g} M steps, {args.track}, {args.physics} physics, recipe {args.recipe}")
    # secondary readings (exploratory, not the test): against the best seed, and the learned trainings alone
    extra = {}
    if len(usable) >= 3:
        extra["best"] = spearmanr([r["optimal_fitness"] for r in usable], [r["best"] for r in usable])
        print(f"against the best of the seeds: rho = {extra['best'][0]:.3f}, p = {extra['best'][1]:.3g}")
    trainings = [(r["optimal_fitness"], g) for r in usable for g in r["gates"]]
    learned = [(o, g) for o, g in trainings if g > LEARNED]
    if trainings:
        print(f"trainings that learned (> {LEARNED} gates): {len(learned)} of {len(trainings)}", end="")
        if len(learned) >= 3:
            extra["learned"] = spearmanr([o for o, _ in learned], [g for _, g in learned])
            print(f"; over those, optimal fitness against gates: rho = {extra['learned'][0]:.3f}, "
                  f"p = {extra['learned'][1]:.3g}", end="")
        print()
    if args.png and usable:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5.5, 4.2))
        for r in usable:
            ax.scatter(r["optimal_fitness"], r["median"], color="tab:blue" if "random" in r["body"] else
                       "tab:orange" if "mutant" in r["body"] else "black", s=22)
            ax.vlines(r["optimal_fitness"], min(r["gates"]), max(r["gates"]), color="0.7", lw=1, zorder=0)
        ax.set_xlabel("optimal fitness (gates in 12 s)")
        ax.set_ylabel(f"PPO gates, median of {len(seeds)} seeds (bar: range)")
        ax.set_title(f"{args.track}: Spearman rho = {rho:.2f} (p = {p:.2g}, n = {len(usable)})\n"
                     "black: hexacopter, orange: mutants, blue: random bodies", fontsize=9)
        fig.tight_layout()
        fig.savefig(args.png, dpi=120)
    return {"rows": rows, "rho": rho, "p": p,
            **{f"{k}_rho_p": [float(v[0]), float(v[1])] for k, v in extra.items()}}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bodies", type=int, default=15, help="random bodies and mutants, each")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--steps", type=int, default=8_000_000)
    ap.add_argument("--eval-every", type=int, default=1_000_000)
    ap.add_argument("--track", default="circle")
    ap.add_argument("--physics", default="paper", choices=["paper", "realistic"])
    ap.add_argument("--recipe", default="paper")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--results", default="benchmarks/results/optimum_predicts_learning.json")
    ap.add_argument("--runs", default="runs/optimum-predicts-learning")
    ap.add_argument("--shard", default="0/1", help="K/N: run every N-th training left, from the K-th (N queues "
                    "side by side, e.g. 0/2 and 1/2 on two cores)")
    ap.add_argument("--report", action="store_true")
    ap.add_argument("--png", default=None)
    ap.add_argument("--json", action="store_true", help="with --report: print the rows as JSON too")
    args = ap.parse_args(argv)
    os.chdir(ROOT)
    if args.report:
        out = report(args)
        if args.json:
            print(json.dumps(out, indent=1, default=float))
        return 0
    train_all(args)
    return 0


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    sys.exit(main())
