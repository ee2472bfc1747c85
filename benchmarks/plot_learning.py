"""Plot learning curves saved by bench_learning.py --json (gates in the 12 s evaluation).

    python benchmarks/bench_learning.py --track figure8 --minutes 3 --seeds 0,1,2,3,4 --json > f8.json
    python benchmarks/plot_learning.py f8.json [more.json ...] --out docs/learning

One PNG per JSON file, named after it: gates against training wall-clock (left) and against
env steps (right), one line per seed. Where docs/conventions.md ("Peer figures") gives the public
code's curve for the same track in paper physics (circle, figure8), it is drawn in black for
comparison.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

#: the public code's learning curves on the development machine (docs/conventions.md, "Peer figures"):
#: (env steps, seconds, gates)
PUBLIC_CODE = {
    "circle": [(2e6, 166, 2), (4e6, 330, 48), (6e6, 493, 58), (8e6, 657, 65), (10e6, 820, 67)],
    "figure8": [(2e6, 172, 3), (6e6, 494, 7), (8e6, 655, 40), (10e6, 816, 47), (12e6, 977, 52)],
}


def plot_file(path: Path, out_dir: Path, dpi: int = 100) -> Path:
    """Write out_dir/<stem>.png for one bench_learning JSON file and return its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    out = out_dir / f"{path.stem}.png"
    fig = learning_figure(json.loads(path.read_text()))
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out


def learning_figure(data: dict):
    """The figure of one bench_learning JSON document (a pyplot figure; close it after saving).

    The public code's curve is drawn on the env-steps panel only: its wall-clock times were
    measured on another machine and lie outside this panel's range (and would not compare).
    """
    import matplotlib.pyplot as plt

    fig, (ax_t, ax_s) = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    runs = data["runs"]
    for run in runs:
        cps = run["checkpoints"]
        t = [0.0] + [c[0] for c in cps]
        s = [0.0] + [c[1] / 1e6 for c in cps]
        g = [0] + [c[2] for c in cps]
        ax_t.plot(t, g, marker="o", ms=3, label=f"seed {run['seed']}")
        ax_s.plot(s, g, marker="o", ms=3)
    peer = data.get("physics") == "paper" and data.get("model") == "hexacopter"
    ref = PUBLIC_CODE.get(data["track"]) if peer else None
    if ref:
        ax_s.plot([r[0] / 1e6 for r in ref], [r[2] for r in ref], "k--", marker="s", ms=3,
                  label="public code (docs/conventions.md)")
    if data.get("target"):
        ax_t.axhline(data["target"], color="grey", lw=0.8, ls=":", label=f"target {data['target']} gates")
        ax_s.axhline(data["target"], color="grey", lw=0.8, ls=":")
    ax_t.set_xlabel("training wall-clock [s]")
    ax_s.set_xlabel("env steps [millions]")
    ax_t.set_ylabel("gates in the 12 s evaluation")
    ax_t.set_xlim(left=0)
    ax_s.set_xlim(left=0)
    ax_t.set_ylim(bottom=-1)  # gates are never negative; -1 keeps the points at 0 visible
    threads = data.get("threads")
    n = len(runs)
    reached = sum(any(c[2] >= data["target"] for c in r["checkpoints"]) for r in runs) if data.get("target") else None
    result = (f": {reached} of {n} seeds reach {data['target']} gates" if reached is not None
              else f": {n} seed{'s' * (n != 1)}")
    fig.suptitle(f"{Path(str(data['model'])).stem}, {data['track']}, {data['physics']} physics"
                 + (f", {threads} thread{'s' * (threads != 1)}" if threads else "") + result)
    ax_t.legend(fontsize=7, loc="upper left")
    if ref:
        ax_s.legend(fontsize=7, loc="upper left")
    for ax in (ax_t, ax_s):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("files", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, default=Path("."))
    ap.add_argument("--dpi", type=int, default=80)
    args = ap.parse_args(argv)
    for f in args.files:
        print(plot_file(f, args.out, args.dpi))


if __name__ == "__main__":
    main()
