"""Learning grid: recipe x track x seed x body, gates of the keep-best policy at 4, 8, 12, 16 M steps.

    python benchmarks/grid_learning.py --recipe paper --tracks circle,figure8,slalom,shuttlerun \\
        --seeds 0,1,2,3,4 --steps 16000000 --results benchmarks/results/learning_grid.json
    python benchmarks/grid_learning.py --table --results benchmarks/results/learning_grid.json

Each cell is one training to --steps with the paper's fitness (the 12 s flight from the track's
start, at rest) evaluated every --eval-every env steps and the best kept (hexsitl.bench.learning_cells):
the gates at a budget are those keep-best holds by then in that training. A finished cell is
appended to --results at once (a small JSON file, meant to be committed); a rerun of the same
command skips the cells already there, so a killed grid resumes where it stopped (the cell in
progress starts again). The trained folders go to --runs (under runs/, ignored by git).
`--set field=value` (JSON values) overrides a recipe's field, and the override is part of the
cell's label. --table prints the Markdown table of the results file (gates per budget, then per
group the worst seed and worst/median); with --table, --results may name several files,
comma-separated (two grids run side by side each write their own file).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from hexsitl.bench.learning_cells import BUDGETS, Cell, append_result, freeze, load_results, run_cell, table


def cells(args) -> list[Cell]:
    overrides = {}
    for kv in args.set:
        k, v = kv.split("=", 1)
        overrides[k] = json.loads(v)
    return [Cell(recipe=recipe, track=track, seed=int(seed), body=body, physics=args.physics, steps=args.steps,
                 eval_every=args.eval_every, overrides=freeze(overrides))
            for recipe in args.recipe.split(",") for body in args.bodies.split(",")
            for track in args.tracks.split(",") for seed in args.seeds.split(",")]


def optima(records) -> dict:
    """(body, track, physics) -> the body's optimal fitness (None: no optimum), for every group of `records`."""
    from hexsitl.models.airframe_io import load_airframe
    from hexsitl.reports.optimum import OptimumCache, OptimumMode, body_optimum
    from hexsitl.tracks import load_track

    out = {}
    for body, track, physics in sorted({(r["body"], r["track"], r["physics"]) for r in records}):
        frame, course = load_airframe(body), load_track(track)
        opt = body_optimum(frame.genome, frame.propeller.name, course.to_toml(), physics, OptimumCache(),
                           OptimumMode.SOLVE, frame.name)
        out[(body, track, physics)] = None if opt is None else opt.fitness
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--recipe", default="paper", help="recipe name(s), comma-separated")
    ap.add_argument("--tracks", default="circle,figure8,slalom,shuttlerun")
    ap.add_argument("--seeds", default="0,1,2,3,4")
    ap.add_argument("--bodies", default="hexacopter", help="airframe names or TOML paths, comma-separated")
    ap.add_argument("--physics", default="paper", choices=["paper", "realistic"])
    ap.add_argument("--steps", type=int, default=BUDGETS[-1], help="env-step budget of every cell")
    ap.add_argument("--eval-every", type=int, default=1_000_000, help="keep-best evaluation interval (env steps)")
    ap.add_argument("--budgets", default=",".join(str(b) for b in BUDGETS), help="budgets of the table")
    ap.add_argument("--set", action="append", default=[], help="TrainConfig override field=JSON value")
    ap.add_argument("--threads", default="1", help="torch threads per training (1, 2 or auto)")
    ap.add_argument("--results", default="benchmarks/results/learning_grid.json")
    ap.add_argument("--runs", default="runs/grid", help="where the trained folders go")
    ap.add_argument("--table", action="store_true", help="print the results' table and exit")
    ap.add_argument("--optimum", action="store_true",
                    help="with --table: each group's median and worst seed as shares of the body's optimal fitness "
                         "(hexsitl.optimal's cache; solved, one core, where not cached)")
    args = ap.parse_args(argv)
    budgets = tuple(int(b) for b in args.budgets.split(","))
    if args.table:  # --results may name several files (grids run side by side each write their own)
        records = [r for path in args.results.split(",") for r in load_results(path)]
        print(table(records, budgets, optima(records) if args.optimum else None))
        return 0
    threads = args.threads if args.threads == "auto" else int(args.threads)
    done = {r["key"] for r in load_results(args.results)}
    todo = [c for c in cells(args) if c.key not in done]
    print(f"{len(todo)} cells to train ({len(done)} in {args.results})", flush=True)
    for i, cell in enumerate(todo, 1):
        out = Path(args.runs) / cell.label.replace("/", "_") / f"{cell.physics}-{cell.track}-{Path(cell.body).stem}" \
            / f"seed{cell.seed}"
        t0 = time.time()
        record = run_cell(cell, out, threads=threads)
        append_result(args.results, record)
        marks = ", ".join(f"{c['steps'] / 1e6:.1f} M: {c['gates']}" for c in record["checkpoints"])
        print(f"[{i}/{len(todo)}] {cell.key}: {time.time() - t0:.0f} s, {record['steps'] / record['seconds']:,.0f} "
              f"steps/s; gates {marks}", flush=True)
    return 0


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    sys.exit(main())
