"""Compact summary of a `--fitness optimal` evolution run, small enough to commit beside its lab note.

    hexsitl runs show runs/opt-circle-around --json > build/opt-circle-around.json
    python benchmarks/optimal_search_summary.py build/opt-circle-around.json \
        --what "hexsitl evolve --task circle --preset optimal --init around:hexacopter ..." \
        --out docs/results/optimal/opt-circle-around.summary.json [--bodies docs/results/optimal/around-circle]

It keeps the run's config, the per-generation table (best and mean optimal fitness, the best
body's total time: the tie-break), the final and the initial best bodies (genome, fitness, total
and steady-lap time), the bodies that did not solve (with IPOPT's reason) and every body's
(id, generation, fitness, total time). --bodies also writes the two best bodies as airframe TOML.
"""

from __future__ import annotations

import argparse
import datetime
import json
from pathlib import Path


def _key(ind) -> tuple:
    o = ind.get("optimal") or {}
    return (-(ind.get("fitness") or 0.0), o.get("total_time") or float("inf"), ind["id"])


def _body(ind) -> dict:
    o = ind.get("optimal") or {}
    return {"id": ind["id"], "generation": ind["generation"], "fitness": ind["fitness"],
            "total_time": o.get("total_time"), "steady_lap_time": o.get("steady_lap_time"),
            "genome": ind["genome"], "parent": ind.get("parent"), "mutation": ind.get("mutation")}


def _stack(run: dict) -> dict:
    """The run's numeric stack; a run started before runs kept it gets this environment's, so marked
    (right when the summary is made in the run's own environment, as the lab notes' are)."""
    if run.get("stack"):
        return {"stack": run["stack"], "stack_source": "run"}
    from hexsitl.optimal.stack import solver_stack

    return {"stack": solver_stack(), "stack_source": "summarising environment"}


def verdict(fresh: dict) -> dict:
    """The PPO verdict's retrainings (gates per fresh seed of the final best, the baseline and generation
    0's best) with the one-sided Mann-Whitney p-values of the final best against each (hexsitl.reports)."""
    import statistics

    from hexsitl.reports.stats import mann_whitney

    groups = {name: list(fresh.get(name, {}).get("fitness") or []) for name in ("best", "baseline", "initial_best")}
    out: dict = {name: {"gates": g, "median": statistics.median(g) if g else None, "best": max(g) if g else None}
                 for name, g in groups.items()}
    for other in ("baseline", "initial_best"):
        if groups["best"] and groups[other]:
            test = mann_whitney(groups["best"], groups[other], "greater")
            out[f"p_best_greater_than_{other}"] = round(test.p, 6)
            test = mann_whitney(groups["best"], groups[other], "less")
            out[f"p_best_less_than_{other}"] = round(test.p, 6)
    return out


def summarise(run: dict, what: str) -> dict:
    import hexsitl

    inds = {i["id"]: i for i in run["individuals"]}
    gens = []
    for g in run["generations"]:
        best = min((inds[i] for i in g["population"]), key=_key)
        gens.append({"generation": g["generation"], "best_fitness": g["best_fitness"],
                     "mean_fitness": g["mean_fitness"], "diversity": g["diversity"],
                     "best_id": best["id"], "best_total_time": (best.get("optimal") or {}).get("total_time")})
    first = min((i for i in inds.values() if i["generation"] == 0), key=_key)
    unsolved = [{"id": i["id"], "generation": i["generation"], "reason": (i.get("optimal") or {}).get("reason")
                 or i.get("reason")} for i in inds.values() if not (i.get("optimal") or {}).get("converged")]
    return {"what": what, "date": datetime.date.today().isoformat(), "hexsitl": hexsitl.__version__,
            **_stack(run), "verdict": verdict(run.get("fresh") or {}),
            "config": run["config"], "baseline": run.get("baseline"), "baseline_fitness": run.get("baseline_fitness"),
            "generations": gens, "best": _body(inds[run["best_individual"]]), "initial_best": _body(first),
            "unsolved": unsolved,
            "fitness_all": [[i["id"], i["generation"], i["fitness"], (i.get("optimal") or {}).get("total_time")]
                            for i in sorted(inds.values(), key=lambda i: i["id"])]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_json", help="`hexsitl runs show RUN --json` output")
    ap.add_argument("--what", required=True, help="the command that made the run")
    ap.add_argument("--out", required=True)
    ap.add_argument("--bodies", help="folder for best.toml and initial_best.toml")
    args = ap.parse_args()
    run = json.loads(Path(args.run_json).read_text())
    summary = summarise(run, args.what)
    Path(args.out).write_text(json.dumps(summary, indent=None, separators=(",", ":")) + "\n")
    if args.bodies:
        import numpy as np

        from hexsitl.models.airframe import Airframe

        folder = Path(args.bodies)
        folder.mkdir(parents=True, exist_ok=True)
        for name in ("best", "initial_best"):
            body = Airframe.from_genome(np.asarray(summary[name]["genome"], dtype=float))
            body.save(folder / f"{name}.toml")
    print("generation | best | mean | best's total time (s)")
    for g in summary["generations"]:
        print(f"{g['generation']} | {g['best_fitness']:g} | {g['mean_fitness']:.2f} | {g['best_total_time']}")
    print(f"unsolved {len(summary['unsolved'])} of {len(summary['fitness_all'])}")
    v = summary["verdict"]
    for name in ("best", "initial_best", "baseline"):
        print(f"verdict {name}: gates {v[name]['gates']} median {v[name]['median']} best {v[name]['best']}")
    print({k: p for k, p in v.items() if k.startswith("p_")})


if __name__ == "__main__":
    main()
