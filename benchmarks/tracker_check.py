"""Why the optimal flight's tracker falls short on a body: open-loop and closed-loop flights in the env (resumable).

    python benchmarks/tracker_check.py [--tracks circle,shuttlerun] [--bodies 5] [--seed 0]
        [--only random-2,mutant-0] [--cache build/tracker_check]

For the benchmark's bodies (`bench_optimal.bodies`: N hover-feasible random bodies and N hexacopter
mutants, fixed seeds) it solves each track's optimum (paper physics, default settings; the result is
pickled under --cache, so a rerun skips the solve) and flies, in the racing env from the fitness start:
- ff-solved: the solved commands open loop (start-up lap + one steady lap), gates against the solver's;
- ff-12s: the 12 s command sequence (steady lap repeated) open loop: gates, end, and the step where
  the position first leaves the reference by 1 cm;
- tracker: the closed-loop tracker (`tracker.track_flight`): gates, end reason, and its diagnostics
  (largest position error from the reference, share of steps with a command clipped to [0, 1]); ref_sat is
  the share of the solved commands within 1e-6 of 0 or 1.
- crossing margins: the smallest distance of a crossing's steps from the gate plane, and how many
  crossings have the step before or after outside the opening (a step early or late loses the gate);
- with --noise S: the tracker with Gaussian noise of std S on every command (seeded).
One line per (body, track); the summary counts the bodies at >= 95 % of the optimal fitness.
"""

from __future__ import annotations

import argparse
import pickle
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))


def solved(label, body, track, cache: Path):
    """The optimum of (body, track) in paper physics, from the cache or solved (and cached)."""
    from hexsitl.models.dynamics import PhysicsConfig
    from hexsitl.optimal import OptimalConfig, solve_optimal

    path = cache / f"{track.name}_{label}.pkl"
    if path.is_file():
        return pickle.loads(path.read_bytes()), 0.0
    start = time.process_time()
    r = solve_optimal(body, track, PhysicsConfig("paper"), OptimalConfig())
    cpu = time.process_time() - start
    path.write_bytes(pickle.dumps(dataclass_without_warm(r)))
    return r, cpu


def dataclass_without_warm(r):
    import dataclasses

    return dataclasses.replace(r, warm=None)


def open_loop(commands, reference, airframe, track, physics):
    """(gates, end, first step with a position error > 1 cm or None) of commands flown open loop in the env."""
    from hexsitl.actions import commands_to_actions
    from hexsitl.env.config import CrashReason
    from hexsitl.env.factory import make_core
    from hexsitl.optimal.plan import fitness_env

    core = make_core(airframe, track, fitness_env(physics), n_envs=1, seed=0, backend="numpy")
    core.reset(0)
    leave = None
    for k, u in enumerate(commands):
        out = core.step(commands_to_actions(u[None]))
        if out.done_idx.size:
            return int(out.ep_gates[0]), CrashReason(int(out.ep_crash[0])).name.lower(), leave
        off = np.abs(core.states[0, 0:3] - reference[k + 1, 0:3]).max() if k + 1 < reference.shape[0] else 0.0
        if leave is None and off > 0.01:
            leave = k + 1
    return int(core.gates[0]), "end", leave


def crossing_margins(result, track) -> tuple[float, int]:
    """(smallest distance (m) of a crossing's two steps from the gate plane, crossings whose step before
    or after is outside the gate's opening): how far the solved flight's gate passes are from the env
    rule's edges. A tracker that is that far off along the normal crosses a step early or late, and
    then the opening test is made at that step's position."""
    f = result.flight()
    p, gates = f.states[:, 0:3], track.gate_positions
    normals, half = track.gate_normals, track.gate_sizes / 2
    near, edge = np.inf, 0
    for i, k in enumerate(f.crossings):
        g = i % gates.shape[0]
        s_before, s_after = np.dot(p[k - 1] - gates[g], normals[g]), np.dot(p[k] - gates[g], normals[g])
        near = min(near, -s_before, s_after)
        for j in (k - 1, k + 1):
            if 0 <= j < p.shape[0] and not np.all(np.abs(p[j] - gates[g]) < half[g]):
                edge += 1
                break
    return float(near), edge


def noisy_tracker(result, airframe, track, physics, sigma: float, seed: int = 0) -> tuple[int, str]:
    """(gates, end) of the tracker with Gaussian noise of std sigma added to every command U (clipped to
    [0, 1]): how much disturbance the tracked flight tolerates."""
    from hexsitl.actions import commands_to_actions
    from hexsitl.env.config import CrashReason
    from hexsitl.env.factory import make_core
    from hexsitl.optimal.plan import fitness_env
    from hexsitl.optimal.tracker import gains

    x_ref, v_ref, K = gains(result, airframe, physics)
    rng = np.random.default_rng(seed)
    core = make_core(airframe, track, fitness_env(physics), n_envs=1, seed=0, backend="numpy")
    core.reset(0)
    for k in range(v_ref.shape[0]):
        err = core.states[0] - x_ref[k]
        err[6:9] = (err[6:9] + np.pi) % (2 * np.pi) - np.pi  # paper physics' Euler angles
        u = np.clip(np.clip(v_ref[k] - K[k] @ err, 0, 1) + sigma * rng.standard_normal(v_ref.shape[1]), 0, 1)
        out = core.step(commands_to_actions(u[None]))
        if out.done_idx.size:
            return int(out.ep_gates[0]), CrashReason(int(out.ep_crash[0])).name.lower()
    return int(core.gates[0]), "running"


def check(label, body, track, cache: Path, noise: float = 0.0) -> dict:
    from hexsitl.models.dynamics import PhysicsConfig
    from hexsitl.optimal import tracker
    from hexsitl.optimal.gates import tile_steady
    from hexsitl.optimal.validate import env_gates, fitness_commands

    phys = PhysicsConfig("paper")
    r, cpu = solved(label, body, track, cache)
    row = {"body": label, "track": track.name, "fitness": r.fitness, "solve_cpu": round(cpu, 1)}
    if not r.converged:
        return {**row, "reason": r.reason}
    f = r.flight()
    row["ff_solved"], row["solver_gates"] = env_gates(r, body, track, phys)
    U12 = fitness_commands(r)
    X12 = tile_steady(f.states, f.steady_start, U12.shape[0] + 1)
    row["ff12_gates"], row["ff12_end"], row["ff12_leave"] = open_loop(U12, X12, body, track, phys)
    row["ref_sat"] = round(float(np.mean((f.commands <= 1e-6) | (f.commands >= 1 - 1e-6))), 3)
    flown = tracker.fly(r, body, track, phys)
    row.update({"tracker_gates": flown.gates, "tracker_end": flown.end,
                "tracker_pos_err": float(f"{flown.position_error().max():.2g}"),
                "tracker_clipped": round(float(flown.clipped.mean()), 3)})
    row["ok"] = bool(r.fitness and flown.gates >= 0.95 * r.fitness)
    near, edge = crossing_margins(r, track)
    row["crossing_plane_m"], row["crossings_at_edge"] = float(f"{near:.2g}"), edge
    if noise > 0:
        row["noisy_gates"], row["noisy_end"] = noisy_tracker(r, body, track, phys, noise)
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tracks", default="circle,shuttlerun")
    ap.add_argument("--bodies", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--only", default="", help="comma-separated body labels (default: all)")
    ap.add_argument("--cache", default="build/tracker_check")
    ap.add_argument("--noise", type=float, default=0.0,
                    help="also fly the tracker with this std of Gaussian noise on every command U")
    args = ap.parse_args(argv)
    from bench_optimal import bodies

    from hexsitl.tracks import Track

    cache = Path(args.cache)
    cache.mkdir(parents=True, exist_ok=True)
    only = {s for s in args.only.split(",") if s}
    todo = [(lab, b) for lab, b in bodies(args.bodies, args.seed) if not only or lab in only]
    for name in args.tracks.split(","):
        track = Track.load(name)
        rows = []
        for label, body in todo:
            row = check(label, body, track, cache, args.noise)
            rows.append(row)
            print("  ".join(f"{k}={v}" for k, v in row.items()), flush=True)
        ok = sum(1 for r in rows if r.get("ok"))
        noisy = sum(1 for r in rows if r.get("fitness") and r.get("noisy_gates", -1) >= 0.95 * r["fitness"])
        solved = sum(1 for r in rows if r.get("fitness") is not None)
        print(f"{name}: tracker >= 95 % of the optimal fitness in {ok}/{len(rows)} ({solved} solved)"
              + (f"; with command noise {args.noise}: {noisy}/{len(rows)}" if args.noise > 0 else ""), flush=True)


if __name__ == "__main__":
    main()
