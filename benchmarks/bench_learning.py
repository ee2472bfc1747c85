"""Learning-curve benchmark: gates passed in the 12 s evaluation vs training wall-clock and steps.

    python benchmarks/bench_learning.py --track circle --physics paper --seeds 0,1,2,3,4 --minutes 2
    python benchmarks/bench_learning.py --reference ...   # the reference PPO sizes (100 x 1000, batch 1000, 10 epochs)

Prints one row per checkpoint (seed, seconds, steps, gates) and a summary: for each seed the
gates at the end and the first time it reached --target gates. Evaluation time is excluded.
Wall-clock budgets; the step-budget grid of track x seed x body is benchmarks/grid_learning.py.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time

REFERENCE = dict(n_envs=100, n_steps=1000, batch_size=1000, n_epochs=10, gamma=0.999)


def run(model, track, physics, seed, minutes, every, threads, overrides, recipe="paper"):
    from hexsitl.learning import TrainConfig, train
    from hexsitl.learning.checkpoints import checkpoint_callback

    cfg = TrainConfig(steps=None, minutes=minutes, seed=seed, physics=physics, threads=threads, recipe=recipe,
                      **overrides)
    records: list = []
    with tempfile.TemporaryDirectory() as d:
        from hexsitl.env.factory import resolve_inputs

        af, trk = resolve_inputs(model, track)
        cb = checkpoint_callback(af, trk, physics, every, records, stop_after_seconds=60 * minutes)
        t0 = time.time()
        res = train(af, trk, cfg, d, callbacks=[cb])
        wall = time.time() - t0
    return records, res.steps, wall


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default="hexacopter")
    ap.add_argument("--track", default="circle")
    ap.add_argument("--physics", default="paper", choices=["paper", "realistic"])
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--minutes", type=float, default=2.0)
    ap.add_argument("--every", type=float, default=20.0, help="checkpoint interval, training seconds")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--target", type=int, default=54)
    ap.add_argument("--reference", action="store_true", help="use the reference PPO sizes")
    ap.add_argument("--recipe", default="paper", help="training recipe (docs/learning.md, \"Recipes\")")
    ap.add_argument("--set", action="append", default=[], help="TrainConfig override key=value")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    overrides = dict(REFERENCE) if args.reference else {}
    for kv in args.set:
        k, v = kv.split("=", 1)
        overrides[k] = json.loads(v)
    results = []
    for seed in [int(s) for s in args.seeds.split(",")]:
        records, steps, wall = run(args.model, args.track, args.physics, seed, args.minutes, args.every,
                                   args.threads, overrides, args.recipe)
        first = next((t for t, _, g in records if g >= args.target), None)
        results.append({"seed": seed, "checkpoints": records, "steps": steps, "wall_seconds": wall,
                        "final_gates": records[-1][2] if records else None, "reached_target_at_s": first})
        if not args.json:
            for t, s, g in records:
                print(f"seed {seed}  {t:7.1f} s  {s:>10,d} steps  {g:3d} gates")
            print(f"seed {seed}: {steps:,} steps in {wall:.0f} s wall ({steps / wall:,.0f} steps/s incl. eval); "
                  f"target {args.target} gates reached at {first} s")
    summary = {"model": args.model, "track": args.track, "physics": args.physics, "recipe": args.recipe,
               "minutes": args.minutes,
               "threads": args.threads, "overrides": overrides, "target": args.target, "runs": results,
               "seeds_reaching_target": sum(r["reached_target_at_s"] is not None for r in results)}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"{summary['seeds_reaching_target']}/{len(results)} seeds reached {args.target} gates "
              f"within {args.minutes} min")
    return summary


if __name__ == "__main__":
    main()
