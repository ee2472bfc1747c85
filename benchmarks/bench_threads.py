"""PPO training throughput at 1 and 2 torch threads, on the machine as it is and beside a CPU hog.

    python benchmarks/bench_threads.py [--seconds 20] [--repeats 1] [--json]

Each measurement is one training (paper physics, hexacopter, circle, TrainConfig's defaults
otherwise) with a wall-clock budget of --seconds (it ends after the rollout and update running
at the budget, so a collapsed training can overrun); env-steps/s counts PPO updates too (SB3's
learn time). About 2 minutes in all at the default. "hog"
runs one extra busy process (a Python spin loop) for the whole training. Before each training
the script samples the other processes' load (`busy_cores`) and notes what `threads = "auto"`
would pick then. Order per repeat: 1 and 2 threads without the hog, then both with it.
Throughput on a shared machine is noisy: run it more than once and read the ratios.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time


def one_training(threads: int, seconds: float) -> float:
    from hexsitl.learning import TrainConfig, train

    config = TrainConfig(steps=None, minutes=seconds / 60.0, physics="paper", threads=threads)
    with tempfile.TemporaryDirectory() as d:
        result = train("hexacopter", "circle", config, d)
    return result.steps / result.seconds


def measure(threads: int, seconds: float, hog: bool) -> dict:
    from hexsitl.cpu import auto_threads, busy_cores

    busy = busy_cores(0.5)
    spinner = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if hog else None
    try:
        if spinner is not None:
            time.sleep(0.5)  # let it take its core
        rate = one_training(threads, seconds)
    finally:
        if spinner is not None:
            spinner.kill()
            spinner.wait()
    return {"threads": threads, "hog": hog, "busy_before": round(busy, 2),
            "auto_would_pick": auto_threads(busy=busy + (1.0 if hog else 0.0)),
            "steps_per_second": round(rate)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    one_training(1, 1.0)  # warm-up: builds or loads the compiled libraries
    rows = []
    for repeat in range(args.repeats):
        for hog in (False, True):
            for threads in (1, 2):
                rows.append({"repeat": repeat, **measure(threads, args.seconds, hog)})
                if not args.json:
                    r = rows[-1]
                    print(f"repeat {repeat}  {'hog ' if hog else 'none'}  {threads} thread(s)  "
                          f"{r['steps_per_second']:>8,d} env-steps/s  (others busy {r['busy_before']:.2f} cores; "
                          f"auto would pick {r['auto_would_pick']})", flush=True)
    ratios = {}
    for hog in (False, True):
        one = [r["steps_per_second"] for r in rows if r["hog"] == hog and r["threads"] == 1]
        two = [r["steps_per_second"] for r in rows if r["hog"] == hog and r["threads"] == 2]
        ratios["hog" if hog else "no hog"] = [round(b / a, 2) for a, b in zip(one, two)]
    if args.json:
        print(json.dumps({"rows": rows, "ratio_2_to_1": ratios}, indent=2))
    else:
        for k, v in ratios.items():
            print(f"2 threads / 1 thread, {k}: {v}")
    return rows, ratios


if __name__ == "__main__":
    main()
