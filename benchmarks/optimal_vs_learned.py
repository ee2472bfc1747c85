"""Learned policies' gates beside their bodies' optimal fitness: the committed lab and learning results (resumable).

    python benchmarks/optimal_vs_learned.py [--out docs/lab/data/optimal_vs_learned.json] [--skip-slalom]
        [--markdown]

Reads the PPO results committed in the repository (nothing is trained):
- docs/results/lab/lab-{circle,figure8}.summary.json: every body of the two lab evolution runs
  (its one in-run training) and the fresh-seed retrainings of the hexacopter, generation 0's
  best and the final best;
- docs/results/recheck/comparison.json: the recheck's fresh-seed trainings (hexacopter and
  generation 0's best on circle);
- docs/learning/data/*.json: the learning runs (the last checkpoint's gates of each seed).
For each (body, track, physics) it solves the time-optimal flight once (`hexsitl.optimal`, default
settings, one core) and stores it in --out, keyed by genome, propeller, track and physics, so a
killed run resumes where it stopped. --markdown prints the table (policy gates median and best
against the optimal fitness and their ratio) for docs/lab/optimal-vs-learned.md.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _key(genome, propeller: str, track: str, physics: str) -> str:
    g = [[float(v).hex() for v in arm] for arm in np.asarray(genome, dtype=float)]
    blob = json.dumps({"genome": g, "propeller": propeller, "track": track, "physics": physics}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def groups() -> list[dict]:
    """[{source, label, track, physics, genome, propeller, gates: [...]}]: one row per body's set of policies."""
    from hexsitl.models.airframe import Airframe

    rows = []
    for track in ("circle", "figure8"):
        path = ROOT / f"docs/results/lab/lab-{track}.summary.json"
        d = json.loads(path.read_text())
        cfg = d["config"]
        prop, phys = cfg["propeller"], cfg["physics"]
        inds = {i.get("id", n): i for n, i in enumerate(d["individuals"])}
        fresh = d["fresh"]
        named = {"baseline": ("hexacopter", d["baseline"]["genome"]),
                 "initial_best": (f"generation 0's best (#{fresh['initial_best']['individual']})",
                                  inds[fresh["initial_best"]["individual"]]["genome"]),
                 "best": (f"final best (#{fresh['best']['individual']})", inds[fresh["best"]["individual"]]["genome"])}
        for kind, (label, genome) in named.items():
            rows.append({"source": f"lab-{track}, fresh seeds", "label": label, "track": track, "physics": phys,
                         "genome": genome, "propeller": prop,
                         "gates": [float(x) for x in fresh[kind]["fitness"]]})
        for n, ind in inds.items():
            if ind.get("gates") is None or ind.get("genome") is None:
                continue
            rows.append({"source": f"lab-{track}, in-run (1 seed each)",
                         "label": f"#{n} (generation {ind['generation']})", "track": track, "physics": phys,
                         "genome": ind["genome"], "propeller": prop,
                         "gates": [float(ind["gates"])]})
    rc = json.loads((ROOT / "docs/results/recheck/comparison.json").read_text())
    designs = {x["label"]: x for x in rc["config"]["designs"]}
    samples = rc["samples"]["fitness"]
    for task in rc["config"]["tasks"]:
        for label, des in designs.items():
            gates = samples[task][label] if isinstance(samples.get(task), dict) else samples[label][task]
            rows.append({"source": "recheck, fresh seeds", "label": label, "track": task,
                         "physics": rc["config"]["physics"], "genome": des["genome"], "propeller": des["propeller"],
                         "gates": [float(x) for x in gates]})
    for path in sorted((ROOT / "docs/learning/data").glob("*.json")):
        d = json.loads(path.read_text())
        model = d.get("model") or d.get("airframe")
        if model is None or not d.get("runs"):
            continue
        body = Airframe.load(str(ROOT / model) if model.endswith(".toml") else model)
        rows.append({"source": f"docs/learning/data/{path.name} (last checkpoint per seed)", "label": body.name,
                     "track": d["track"], "physics": d["physics"], "genome": body.genome.tolist(),
                     "propeller": body.propeller.name,
                     "gates": [float(r["checkpoints"][-1][2]) for r in d["runs"]]})
    return rows


def inertia_change(genome, propeller) -> float:
    """How far paper physics' inertia moved in 0.2.0 for this body: |I_full - I_paper| / |I_full| (Frobenius);
    0.1.0's paper physics flew the full tensor, 0.2.0 drops each rod's own products of inertia."""
    from hexsitl.models.airframe import Airframe

    body = Airframe.from_genome(np.asarray(genome, float), propeller)
    return float(np.linalg.norm(body.inertia - body.paper_inertia) / np.linalg.norm(body.inertia))


def solve(genome, propeller, track, physics) -> dict:
    from hexsitl.errors import HexsitlError
    from hexsitl.models.airframe import Airframe
    from hexsitl.optimal import solve_optimal
    from hexsitl.tracks import Track

    start = time.perf_counter()
    try:
        r = solve_optimal(Airframe.from_genome(np.asarray(genome, float), propeller), Track.load(track), physics)
    except HexsitlError as exc:
        return {"converged": False, "fitness": None, "reason": f"{type(exc).__name__}: {exc}"}
    return {"converged": r.converged, "fitness": r.fitness, "total_time": r.total_time, "reason": r.reason,
            "lap_times": list(r.lap_times), "solve_cpu_seconds": r.to_dict()["solve_cpu_seconds"],
            "wall_seconds": round(time.perf_counter() - start, 2)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs/lab/data/optimal_vs_learned.json"))
    ap.add_argument("--skip-slalom", action="store_true", help="leave slalom's optimum out (minutes per solve)")
    ap.add_argument("--markdown", action="store_true")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    data = json.loads(out.read_text()) if out.is_file() else {"optima": {}, "rows": []}
    rows = groups()
    for row in rows:
        row["inertia_change"] = inertia_change(row["genome"], row["propeller"]) if row["physics"] == "paper" else 0.0
        row["key"] = _key(row["genome"], row["propeller"], row["track"], row["physics"])
        if row["key"] in data["optima"] or (args.skip_slalom and row["track"] == "slalom"):
            continue
        data["optima"][row["key"]] = opt = solve(row["genome"], row["propeller"], row["track"], row["physics"])
        _write(out, data, rows)
        print(f"{row['track']:>10} {row['label'][:40]:>40}: optimum {opt['fitness']} "
              f"({opt.get('reason') or 'converged'})", flush=True)
    _write(out, data, rows)
    if args.markdown:
        print(markdown(data))


def _write(out: Path, data: dict, rows: list[dict]) -> None:
    """The optima and the rows (without genomes: the committed files they come from hold them)."""
    data["rows"] = [{k: v for k, v in r.items() if k != "genome"} for r in rows]
    out.write_text(json.dumps(data, indent=1) + "\n")


def markdown(data) -> str:
    lines = ["| source | body | track | physics | policies | gates median | gates best | optimal fitness | "
             "best / optimum | any policy above? | paper inertia 0.1.0 vs now |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in data["rows"]:
        opt = data["optima"].get(row["key"])
        g = np.asarray(row["gates"], float)
        fit = None if opt is None else opt.get("fitness")
        ratio = "" if not fit else f"{100 * g.max() / fit:.0f} %"
        above = "" if not fit else ("**yes**" if g.max() > fit else "no")
        shown = fit if fit is not None else "not solved"
        lines.append(f"| {row['source']} | {row['label']} | {row['track']} | {row['physics']} | {g.size} | "
                     f"{np.median(g):g} | {g.max():g} | {shown} | {ratio} | {above} | {row['inertia_change']:.1%} |")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
