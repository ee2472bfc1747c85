"""The train/evaluation gap of finished trainings: do the training episodes and the fitness flight agree?

    python benchmarks/fitness_gap.py RUN_OR_TRAINING... [--kinds fresh-baseline,baseline] [--last 200] [--json]

For every training folder (given directly, or the trainings of an evolution run of the given
kinds) it prints, side by side:

* train: mean gates of the last N training episodes (N = --last), and the same as a rate per
  12 s of flight (gates / episode length x 1200 steps), because training episodes that crash
  early pass fewer gates for that reason alone;
* final: the fitness flight of the final policy (the last keep-best evaluation, when the
  training kept one);
* kept: the fitness flight of the saved policy (what evolution scores);
* ratio: kept / train-rate, and whether it is within 20 % (ratio >= 0.8).

It trains nothing: it reads episodes.csv and summary.json (and evaluates the saved policy
only when summary.json holds no keep-best record).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from hexsitl import layout


def training_folders(paths, kinds) -> list[tuple[str, Path]]:
    out = []
    for p in map(Path, paths):
        if (p / layout.RUN_STORE).is_file():
            from hexsitl.evolution.store import RunStore

            with RunStore.open(p) as store:
                for t in store.trainings():
                    if t.kind in kinds and t.trained and t.model_path:
                        out.append((f"{p.name}:{t.key}", p / Path(t.model_path).parent))
        else:
            out.append((p.name, p))
    return out


def gap(folder: Path, last: int) -> dict:
    from hexsitl.learning import artifacts as art

    eps = art.read_episodes(folder / art.EPISODES)
    gates, length = eps["gates"][-last:].astype(float), eps["length"][-last:].astype(float)
    summary = json.loads((folder / art.SUMMARY).read_text())
    if summary.get("kept"):
        kept = int(summary["kept"]["gates"])
        final = int(summary["checkpoints"][-1]["gates"])
    else:
        from hexsitl.learning import evaluate

        kept = final = int(evaluate(folder).gates)
    rate = float(np.mean(gates / np.maximum(length, 1.0) * 1200.0))
    return {"steps": int(summary["steps"]), "train_gates": float(gates.mean()), "train_rate_12s": rate,
            "final": final, "kept": kept, "ratio": kept / rate if rate > 0 else None,
            "within_20pct": bool(rate > 0 and kept >= 0.8 * rate)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("paths", nargs="+")
    ap.add_argument("--kinds", default="fresh-baseline,baseline")
    ap.add_argument("--last", type=int, default=200, help="training episodes averaged")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    rows = [{"training": name, **gap(folder, args.last)}
            for name, folder in training_folders(args.paths, set(args.kinds.split(",")))]
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    print(f"{'training':<36} {'steps':>9} {'train':>6} {'train/12s':>9} {'final':>5} {'kept':>5} {'ratio':>6}  "
          "within 20%")
    for r in rows:
        ratio = "-" if r["ratio"] is None else f"{r['ratio']:.2f}"
        print(f"{r['training']:<36} {r['steps'] / 1e6:>8.1f}M {r['train_gates']:>6.1f} {r['train_rate_12s']:>9.1f} "
              f"{r['final']:>5} {r['kept']:>5} {ratio:>6}  {'yes' if r['within_20pct'] else 'no'}")
    print(f"within 20 %: {sum(r['within_20pct'] for r in rows)} of {len(rows)}")


if __name__ == "__main__":
    main()
