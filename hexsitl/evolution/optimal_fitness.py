"""The optimal-fitness evaluator: a body's time-optimal flight (`hexsitl.optimal`) as its fitness, no training.

Selected by `EvolutionConfig.fitness = "optimal"` for the search's tasks (the bodies and the
in-run baseline); the fresh-seed verdict still trains by PPO. The fitness is the solved flight's
optimal fitness (gates within the 12 s fitness flight) and the tie-break score ("secondary")
minus its total time (s), so selection ranks by gates, then by the shorter flight. A body whose
solve does not converge, that cannot hover, or whose track the solver refuses gets fitness 0
and no tie-break score (it ranks below every solved body), with the reason in `extra.optimal`.

A solve starts from its parent's free-time solution when the task names the parent's solve
folder (`task.warm_start`, shipped to Ray workers like an inherited policy): that folder holds
`warm.npz`, written by every converged solve.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib as _toml
else:  # pragma: no cover
    import tomli as _toml

from hexsitl.errors import HexsitlError
from hexsitl.evolution.evaluator import SECONDARY
from hexsitl.evolution.task import IndividualOutcome, IndividualTask
from hexsitl.models.airframe import Airframe
from hexsitl.optimal import OptimalConfig, OptimalResult, solve_optimal
from hexsitl.optimal.io import SUMMARY, TRAJECTORY, write_trajectory
from hexsitl.tracks import Track

#: the free-time solution a child's solve starts from: X (nx, N+1), V (n, N), H (S,), intervals (S,)
WARM_FILE = "warm.npz"
#: the key of the solve's summary in IndividualOutcome.extra
OPTIMAL_KEY = "optimal"
#: the settings of every search solve (the package's defaults, recorded with each result)
SEARCH_CONFIG = OptimalConfig()


def save_warm(result: OptimalResult, path) -> Path:
    """Write a converged result's free-time solution (bit-exact float64) for a child's warm start."""
    if result.warm is None:
        raise ValueError(f"{result.body}: no free-time solution to save ({result.reason})")
    X, V, H, intervals = result.warm
    path = Path(path)
    with path.open("wb") as fh:
        np.savez(fh, X=np.asarray(X, float), V=np.asarray(V, float), H=np.asarray(H, float),
                 intervals=np.asarray(intervals, np.int64))
    return path


def load_warm(path, body: str, track: str, physics: str) -> OptimalResult:
    """A parent's saved solution as the `warm=` argument of `solve_optimal` (only `.warm` is read)."""
    with np.load(Path(path)) as z:
        warm = (z["X"], z["V"], z["H"], tuple(int(i) for i in z["intervals"]))
    return OptimalResult(body=body, track=track, physics=physics, laps=SEARCH_CONFIG.laps, steady=True,
                         converged=True, status="Solve_Succeeded", reason=None, stages=(), build_seconds=0.0,
                         solve_seconds=0.0, warm=warm)


def _summary(result: OptimalResult) -> dict:
    """The result's reproducible numbers (no timings: they go to the outcome's seconds)."""
    d = result.to_dict()
    return {"converged": result.converged, "status": result.status, "reason": result.reason,
            "fitness": result.fitness, "total_time": result.total_time, "lap_times": list(result.lap_times),
            "steady_lap_time": result.steady_lap_time, "peak_speed": result.peak_speed,
            "peak_tilt_deg": d["peak_tilt_deg"], "stages": [[s.name, s.status, s.iterations] for s in result.stages],
            "cpu_limited": result.cpu_limited, "stack": d["stack"]}


def _failure(reason: str, status: str) -> dict:
    from hexsitl.optimal.stack import solver_stack

    return {"converged": False, "status": status, "reason": reason, "fitness": None, "total_time": None,
            "stack": solver_stack()}


def solve_body(airframe: Airframe, track: Track, physics: str,
               warm: OptimalResult | None = None) -> tuple[OptimalResult | None, dict]:
    """(result or None, its reproducible summary) of the search's solve of one body; never raises for
    a body that cannot be solved: the summary then says why (converged False, reason)."""
    try:
        result = solve_optimal(airframe, track, physics, SEARCH_CONFIG, warm=warm)
    except HexsitlError as exc:  # a body that cannot hover, a track the solver refuses
        return None, _failure(f"{type(exc).__name__}: {exc}", "refused")
    except (RuntimeError, ValueError, ArithmeticError) as exc:  # CasADi's evaluation errors (a non-finite
        # model value), numerical failures of an extreme body: recorded as its reason, the run goes on
        first = str(exc).splitlines()[0] if str(exc) else ""
        return None, _failure(f"solver error: {type(exc).__name__}: {first}", "error")
    return result, _summary(result)


def solve_and_score(task: IndividualTask) -> IndividualOutcome:
    """The evaluator of fitness "optimal": solve the body's time-optimal flight on the task's track.

    Writes optimal.json (the summary below), and for a converged solve trajectory.csv and warm.npz, into
    task.out_dir. Never raises for a body that cannot be solved: it gets fitness 0, no tie-break
    score, and the reason (`extra.optimal.reason`).
    """
    out = Path(task.out_dir)
    track = Track.from_dict(_toml.loads(task.track_toml), source=f"{task.key} track")
    airframe = Airframe.from_genome(task.genome_array(), task.propeller, name=task.name)
    warm = None
    if task.warm_start is not None and (Path(task.warm_start) / WARM_FILE).is_file():
        warm = load_warm(Path(task.warm_start) / WARM_FILE, task.name, track.name, task.physics)
    start, cpu = time.perf_counter(), time.process_time()
    result, info = solve_body(airframe, track, task.physics, warm)
    seconds, cpu_seconds = time.perf_counter() - start, time.process_time() - cpu
    fitness, secondary = score(result)
    if secondary is not None and result is not None:
        write_trajectory(result, out / TRAJECTORY)
        save_warm(result, out / WARM_FILE)
    (out / SUMMARY).write_text(json.dumps({**info, "warm_from": task.warm_from if warm else None}, indent=2)
                               + "\n", encoding="utf-8")
    extra = {OPTIMAL_KEY: info, SECONDARY: secondary, "warm_start": warm is not None,
             "warm_from": task.warm_from if warm is not None else None, "solve_cpu_seconds": cpu_seconds}
    return IndividualOutcome(
        fitness=fitness, gates=int(fitness), lap_time=result.steady_lap_time if secondary is not None and result
        else None, max_reward=None, crashed=False, steps=0, train_seconds=seconds, eval_seconds=0.0,
        episode_rewards=np.zeros(0), episode_steps=np.zeros(0, dtype=np.int64), extra=extra)


def score(result: OptimalResult | None) -> tuple[float, float | None]:
    """(fitness, tie-break score) of a solve: (optimal fitness, -total time in s) when converged;
    the worst, (0, None), for an unconverged solve or none at all (None: the solver refused the body).

    Selection compares the fitness first and the tie-break score second (`operators.truncation`,
    `operators.tournament`); None ranks below every number.
    """
    if result is None or not result.converged or result.fitness is None or result.total_time is None:
        return 0.0, None
    return float(result.fitness), -float(result.total_time)


__all__ = ["OPTIMAL_KEY", "SEARCH_CONFIG", "WARM_FILE", "load_warm", "save_warm", "score", "solve_and_score",
           "solve_body"]
