"""Throughput of the full racing-env step (random actions): numpy core vs compiled core vs peers.

    python benchmarks/bench_env.py                         # 1024/4096 envs, 1 and 2 threads
    python benchmarks/bench_env.py --envs 4096 --threads 2 --physics realistic --json

"Full env step" = action mapping, physics, gates, reward, termination, auto-reset and the
observation of every env, as `core.step(actions)` does (the SB3 VecEnv adds per-episode info
dicts on top). Random actions in [-1, 1] crash bodies often, so resets are part of the cost.
Each figure is the best of several timed blocks after a warm-up (robust to other processes on
the machine; the median is in --json). "cpu" is env-steps per CPU-second of this process (all
its threads): with 1 thread, the rate of one uncontended core.

Peers run in their own process from --peer-python (default /tmp/benchvenv/bin/python) when it
exists and imports them, with OMP_NUM_THREADS set to the thread count: l2f's vector1024 /
vector4096 full env step as its SB3 wrapper does it, without the Python info loop (step,
observe, reward, terminated, reset-if-done, observe), and crazyflow's ReachPosEnv vector env
(JAX CPU, its defaults; run with SCIPY_ARRAY_API=1). Target: compiled >= 2x l2f.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # idle BLAS threads spin and steal the cores

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

#: l2f's full env step on the development machine, env-steps/s (docs/conventions.md, "Peer figures")
L2F_REFERENCE = 2.1e6

_L2F = r"""
import json, sys, time
import numpy as np
import l2f
n, seconds = int(sys.argv[1]), float(sys.argv[2])
vec = getattr(l2f, f"vector{n}")
dev = l2f.Device()
rng = vec.VectorRng(); vec.initialize_rng(dev, rng, 0)
env = vec.VectorEnvironment(); vec.initialize_environment(dev, env)
par = vec.VectorParameters(); st = vec.VectorState(); nxt = vec.VectorState()
vec.sample_initial_parameters(dev, env, par, rng); vec.sample_initial_state(dev, env, par, st, rng)
obs = np.zeros((env.N_ENVIRONMENTS, env.OBSERVATION_DIM), dtype=np.float32)
rew = np.zeros(env.N_ENVIRONMENTS, dtype=np.float32); done = np.zeros(env.N_ENVIRONMENTS, dtype=bool)
acts = [np.random.default_rng(k).uniform(-1, 1, (env.N_ENVIRONMENTS, env.ACTION_DIM)).astype(np.float32)
        for k in range(8)]
def step(k):
    a = acts[k % 8]
    vec.step(dev, env, par, st, a, nxt, rng)
    vec.observe(dev, env, par, nxt, obs, rng)  # the terminal observation, as its SB3 wrapper
    vec.reward(dev, env, par, st, a, nxt, rew, rng)
    vec.terminated(dev, env, par, nxt, done, rng)
    vec.sample_initial_state_if_truncated(dev, env, par, nxt, done, rng)
    vec.observe(dev, env, par, nxt, obs, rng)
    st.assign(nxt)
for k in range(20): step(k)
rates, t_end = [], time.perf_counter() + seconds
while time.perf_counter() < t_end:
    t = time.perf_counter()
    for k in range(20): step(k)
    rates.append(20 * n / (time.perf_counter() - t))
print(json.dumps({"best": max(rates), "median": float(np.median(rates))}))
"""

_CRAZYFLOW = r"""
import json, sys, time
import numpy as np
import jax
from crazyflow.envs import ReachPosEnv
n, seconds = int(sys.argv[1]), float(sys.argv[2])
env = ReachPosEnv(num_envs=n, device="cpu")
env.reset(seed=0)
space = env.action_space
acts = [jax.numpy.asarray(np.random.default_rng(k).uniform(space.low, space.high).astype(np.float32))
        for k in range(8)]
def step(k):
    obs, rew, term, trunc, _ = env.step(acts[k % 8])
    jax.block_until_ready(rew)
for k in range(20): step(k)
rates, t_end = [], time.perf_counter() + seconds
while time.perf_counter() < t_end:
    t = time.perf_counter()
    for k in range(20): step(k)
    rates.append(20 * n / (time.perf_counter() - t))
print(json.dumps({"best": max(rates), "median": float(np.median(rates))}))
"""


def measure_core(backend: str, physics: str, n_envs: int, threads: int, seconds: float,
                 model: str, track: str) -> dict:
    """Env-steps/s of core.step with random actions: best and median of timed blocks."""
    from hexsitl.env.config import EnvConfig
    from hexsitl.env.factory import make_core

    core = make_core(model, track, EnvConfig(physics=physics), n_envs=n_envs, seed=0,
                     threads=threads, backend=backend)
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-1, 1, (n_envs, core.n_act)) for _ in range(8)]
    block = max(2, int(2e5 // n_envs)) if backend == "compiled" else 5
    for k in range(10):
        core.step(actions[k % 8])
    rates, cpu_rates, resets, t_end = [], [], 0, time.perf_counter() + seconds
    while time.perf_counter() < t_end or len(rates) < 3:
        t, c = time.perf_counter(), time.process_time()
        for k in range(block):
            resets += core.step(actions[k % 8]).done_idx.size
        rates.append(block * n_envs / (time.perf_counter() - t))
        cpu_rates.append(block * n_envs / max(time.process_time() - c, 1e-9))
    steps = len(rates) * block * n_envs
    return {"best": max(rates), "median": float(np.median(rates)),
            "per_cpu_second": max(cpu_rates), "reset_fraction": resets / steps}


def measure_peer(name: str, python: str, n_envs: int, threads: int, seconds: float) -> dict:
    """Env-steps/s of a peer in its own process, or {"error": why}."""
    script = {"l2f": _L2F, "crazyflow": _CRAZYFLOW}[name]
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), OPENBLAS_NUM_THREADS="1")
    if name == "crazyflow":
        env["SCIPY_ARRAY_API"] = "1"
        env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen="
                            + ("true" if threads > 1 else "false")
                            + f" intra_op_parallelism_threads={threads}").strip()
    try:
        res = subprocess.run([python, "-c", script, str(n_envs), str(seconds)], env=env,
                             capture_output=True, text=True, timeout=300 + 10 * seconds)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return {"error": str(exc).splitlines()[0]}
    if res.returncode != 0:
        lines = (res.stderr or res.stdout).strip().splitlines()
        return {"error": lines[-1] if lines else f"exit status {res.returncode}"}
    return json.loads(res.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--envs", type=int, nargs="+", default=[1024, 4096])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--physics", nargs="+", default=["realistic", "paper"], choices=["realistic", "paper"])
    ap.add_argument("--seconds", type=float, default=1.5, help="timed seconds per measurement")
    ap.add_argument("--model", default="hexacopter")
    ap.add_argument("--track", default="circle")
    ap.add_argument("--no-numpy", action="store_true", help="skip the numpy reference core")
    ap.add_argument("--peer-python", default="/tmp/benchvenv/bin/python")
    ap.add_argument("--no-peers", action="store_true")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    peers = [] if args.no_peers or not Path(args.peer_python).exists() else ["l2f", "crazyflow"]

    rows = []
    for n in args.envs:
        for th in args.threads:
            peer = {p: measure_peer(p, args.peer_python, n, th, args.seconds) for p in peers}
            for physics in args.physics:
                row = {"envs": n, "threads": th, "physics": physics,
                       "compiled": measure_core("compiled", physics, n, th, args.seconds,
                                                args.model, args.track)}
                if not args.no_numpy:
                    row["numpy"] = measure_core("numpy", physics, n, th, min(args.seconds, 1.0),
                                                args.model, args.track)
                row.update(peer)
                rows.append(row)
    if args.json:
        print(json.dumps({"rows": rows, "l2f_reference": L2F_REFERENCE, "load": os.getloadavg()}, indent=1))
    else:
        print_table(rows, peers)


def _rate(d):
    return d.get("best") if isinstance(d, dict) else None


def print_table(rows, peers):
    def fmt(v):
        return f"{v / 1e6:8.3f}" if v else "       -"

    head = f"{'envs':>5} {'thr':>3} {'physics':>9} | {'compiled':>8} {'cpu':>8} {'numpy':>8} {'x numpy':>7}"
    head += "".join(f" {p:>9} {'x ' + p:>8}" for p in peers) + f" | {'x l2f ref':>9}"
    print("full env step, M env-steps/s (best block; random actions; load "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
    print(head)
    print("-" * len(head))
    for r in rows:
        c, n = _rate(r["compiled"]), _rate(r.get("numpy"))
        cpu = r["compiled"].get("per_cpu_second")
        line = f"{r['envs']:>5} {r['threads']:>3} {r['physics']:>9} | {fmt(c)} {fmt(cpu)} {fmt(n)} "
        line += f"{c / n:7.1f}" if n else "      -"
        for p in peers:
            v = _rate(r.get(p))
            line += f" {fmt(v)} " + (f"{c / v:8.2f}" if v else "       -")
        line += f" | {c / L2F_REFERENCE:9.2f}"
        print(line)
    for p in peers:
        errors = {r[p]["error"] for r in rows if "error" in r.get(p, {})}
        for e in errors:
            print(f"{p}: not measured ({e})")
    print(f"target: compiled >= 2x l2f's full env step ({2 * L2F_REFERENCE / 1e6:.1f} M/s by docs/conventions.md)")


if __name__ == "__main__":
    sys.exit(main())
