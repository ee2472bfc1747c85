"""End-to-end PPO throughput (env steps/s, updates included): hexsitl's defaults vs the reference pipeline.

    python benchmarks/bench_train.py [--threads 2] [--recipes paper,race] [--json]

reference: SB3 PPO over the plain-numpy vector env (hexsitl's NumpyRaceCore, the readable
reference core), 100 envs, n_steps 1000, batch 1000, 10 epochs, lr 3e-4, no normalisation,
paper physics -- the public code's settings. hexsitl: the compiled core with each named recipe
(`--recipes`, default the default one; docs/learning.md, "Recipes"), keep-best's evaluations
included where the recipe keeps the best. All measured in the same run on the same machine.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time


def measure(config, label):
    from hexsitl.learning import train

    with tempfile.TemporaryDirectory() as d:
        t0 = time.time()
        res = train("hexacopter", "circle", config, d)
        wall = time.time() - t0
    return {"pipeline": label, "steps": res.steps, "learn_seconds": res.seconds, "wall_seconds": wall,
            "steps_per_second": res.steps / res.seconds}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--recipes", default=None, help="comma-separated recipe names (default: the default recipe)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    from hexsitl.learning import TrainConfig
    from hexsitl.learning.recipes import DEFAULT_RECIPE

    ref = TrainConfig(steps=300_000, physics="paper", n_envs=100, n_steps=1000, batch_size=1000, n_epochs=10,
                      learning_rate=3e-4, normalize_obs=False, start_random=True, threads=args.threads,
                      backend="numpy")
    names = [n.strip() for n in (args.recipes or DEFAULT_RECIPE).split(",") if n.strip()]
    rows = [measure(ref, "reference settings, numpy core")]
    for name in names:
        ours = TrainConfig(steps=3_000_000, physics="paper", threads=args.threads, recipe=name)
        row = measure(ours, f"hexsitl recipe {name}, compiled core")
        row["ratio_vs_reference"] = row["steps_per_second"] / rows[0]["steps_per_second"]
        rows.append(row)
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        for r in rows:
            ratio = f"  {r['ratio_vs_reference']:.1f}x the reference" if "ratio_vs_reference" in r else ""
            print(f"{r['pipeline']:<40} {r['steps']:>10,d} steps  {r['steps_per_second']:>9,.0f} steps/s{ratio}")
    return rows


if __name__ == "__main__":
    main()
