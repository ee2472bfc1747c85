"""Policy inference: single-observation latency and batched throughput, onnxruntime vs torch (SB3).

    python benchmarks/bench_onnx.py [--run DIR] [--json]

Without --run it trains a tiny policy first (a few seconds); network size is what matters here
(the paper's 16-64-64-64-6 MLP), not its quality. Both back ends use one thread.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time

import numpy as np


def _time(fn, repeats):
    fn()
    t = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        t.append(time.perf_counter() - t0)
    return float(np.median(t))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", default=None)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)

    import torch

    from hexsitl.exporters.onnx_export import export_onnx
    from hexsitl.learning import TrainConfig, train
    from hexsitl.learning.evaluate import trained_policy
    from hexsitl.policy.onnx import OnnxPolicy

    torch.set_num_threads(1)
    tmp = tempfile.TemporaryDirectory()
    run = args.run
    if run is None:
        run = f"{tmp.name}/run"
        train("hexacopter", "circle", TrainConfig(steps=2048, n_envs=32, n_steps=64, batch_size=512, n_epochs=1,
                                                 physics="paper"), run)
    onnx_pol = OnnxPolicy(export_onnx(run, f"{tmp.name}/p.onnx"))
    sb3_pol = trained_policy(run)
    rng = np.random.default_rng(0)
    rows = []
    for batch in (1, 64, 1024, 16384):
        obs = rng.normal(0, 1, (batch, 16)).astype(np.float32)
        repeats = 2000 if batch == 1 else max(20, 20000 // batch)
        t_onnx = _time(lambda o=obs: onnx_pol(o), repeats)
        t_torch = _time(lambda o=obs: sb3_pol(o.astype(np.float64)), repeats)
        rows.append({"batch": batch, "onnx_us": t_onnx * 1e6, "torch_us": t_torch * 1e6,
                     "onnx_obs_per_s": batch / t_onnx, "torch_obs_per_s": batch / t_torch,
                     "speedup": t_torch / t_onnx})
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        print(f"{'batch':>6} {'onnxruntime':>14} {'torch (SB3)':>14} {'onnx obs/s':>12} {'torch obs/s':>12} "
              f"{'ratio':>6}")
        for r in rows:
            print(f"{r['batch']:>6} {r['onnx_us']:>11.1f} us {r['torch_us']:>11.1f} us {r['onnx_obs_per_s']:>12,.0f} "
                  f"{r['torch_obs_per_s']:>12,.0f} {r['speedup']:>5.1f}x")
    return rows


if __name__ == "__main__":
    main()
