"""Fitness per CPU-hour of evolution runs: the search's progress against the training time it cost.

    python benchmarks/search_efficiency.py RUN... [--json]

For each run and each closed generation g it prints the CPU-slot hours spent on the trainings
of generations 0..g (the baseline included, the fresh-seed retrainings not: they are the
verdict, not the search), the env steps they trained, and the best and mean fitness of the
population after g. Compare a run with `--inherit` against the same configuration and seed
without it (docs/evolution.md, "Cold vs warm"). It trains nothing; it reads the run stores.
"""

from __future__ import annotations

import argparse
import json


def efficiency(run_dir) -> dict:
    from hexsitl.evolution.store import RunStore

    with RunStore.open(run_dir) as store:
        cfg = store.config
        by_id = {r.id: r for r in store.individuals()}
        trainings = store.trainings()
        gens = store.generations()
    rows, seconds, steps = [], 0.0, 0
    search = [t for t in trainings if t.kind in ("individual", "baseline")]
    for g in gens:
        born = [t for t in search if (t.kind == "baseline" and g.generation == 0)
                or (t.individual is not None and by_id[t.individual].generation == g.generation)]
        seconds += sum(t.seconds or 0.0 for t in born)
        steps += sum(t.steps or 0 for t in born)
        rows.append({"generation": g.generation, "cpu_hours": seconds / 3600.0, "env_steps": steps,
                     "best_fitness": g.best_fitness, "mean_fitness": g.mean_fitness,
                     "best_per_cpu_hour": g.best_fitness / max(seconds / 3600.0, 1e-9)})
    return {"run": str(run_dir), "track": cfg.track, "seed": cfg.seed, "inherit": cfg.inherit,
            "steps": cfg.steps, "inherit_steps": cfg.inherit_steps, "generations": rows}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    out = [efficiency(r) for r in args.runs]
    if args.json:
        print(json.dumps(out, indent=2))
        return
    for r in out:
        mode = f"warm ({r['inherit_steps'] / 1e6:g} M per offspring)" if r["inherit"] else "cold"
        print(f"{r['run']}: {r['track']}, seed {r['seed']}, {mode}, {r['steps'] / 1e6:g} M per cold training")
        print(f"  {'gen':>3} {'CPU-h':>6} {'env steps':>10} {'best':>5} {'mean':>6} {'best/CPU-h':>10}")
        for g in r["generations"]:
            print(f"  {g['generation']:>3} {g['cpu_hours']:>6.2f} {g['env_steps'] / 1e6:>9.1f}M "
                  f"{g['best_fitness']:>5g} "
                  f"{g['mean_fitness']:>6.2f} {g['best_per_cpu_hour']:>10.1f}")


if __name__ == "__main__":
    main()
