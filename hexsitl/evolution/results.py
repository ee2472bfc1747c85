"""Reading a run: the JSON summary behind `hexsitl runs show` and the best body + policy behind `runs best`.

The summary holds no timings, host names or absolute paths unless asked for, so two runs
with the same configuration and seed summarise to equal JSON (whatever their backend,
worker count or interruptions).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from hexsitl import layout
from hexsitl.errors import RunStoreError
from hexsitl.evolution.seeds import Stream, derive_seed
from hexsitl.evolution.store import RunStore
from hexsitl.evolution.task import TaskKind


def _mean(values) -> float | None:
    return float(np.mean(values)) if len(values) else None


def _individual(rec, training) -> dict:
    t = training
    return {
        "id": rec.id, "generation": rec.generation, "parent": rec.parent,
        "genome": rec.genome.tolist(), "hover_feasible": rec.feasible,
        "trained": None if t is None else t.trained, "fitness": None if t is None else t.fitness,
        "gates": None if t is None else t.gates, "lap_time": None if t is None else t.lap_time,
        "crashed": None if t is None else t.crashed, "seed": None if t is None else t.seed,
        "steps": None if t is None else t.steps, "novelty": rec.novelty,
        "mutation": rec.mutation, "repair_moves": len(rec.repair),
        "dynamics": None if t is None else t.dynamics, "out_dir": None if t is None else t.out_dir,
        "secondary": None if t is None else (t.extra or {}).get("secondary"),
        "warm_start": None if t is None else bool((t.extra or {}).get("warm_start", False)),
        "warm_from": None if t is None else (t.extra or {}).get("warm_from"),
        "optimal": None if t is None else _optimal(t.extra),
        "reason": None if t is None else (t.extra or {}).get("reason"),
    }


#: the optimal-fitness solve's numbers a summary shows (reproducible: no timings)
_OPTIMAL_FIELDS = ("converged", "status", "reason", "fitness", "total_time", "steady_lap_time")


def _optimal(extra) -> dict | None:
    """An optimal-fitness solve's summary from a training's extra, None for a PPO training."""
    info = (extra or {}).get("optimal")
    return None if info is None else {k: info.get(k) for k in _OPTIMAL_FIELDS}


def _timings(store: RunStore) -> dict:
    rows = store.trainings()
    return {
        "created": store.meta("created"),
        "sessions": store.sessions(),
        "training_seconds": float(sum(t.seconds or 0.0 for t in rows)),
        "hosts": sorted({t.host for t in rows if t.host}),
        "trainings": {t.key: {"seconds": t.seconds, "train_seconds": t.train_seconds,
                              "eval_seconds": t.eval_seconds, "host": t.host, "finished": t.finished}
                      for t in rows},
    }


def _find(individuals, population, store) -> dict:
    """The individual heading `population`, or RunStoreError for a store that lost it."""
    found = next((i for i in individuals if population and i["id"] == population[0]), None)
    if found is None:
        raise RunStoreError(f"{store.path}: damaged run store, a generation's best body has no record")
    return found


def summarise(run_dir, timings: bool = False) -> dict:
    """The state of a run as JSON-ready data (works while the run is going on).

    Keys: status, config, stack (the numeric stack the run started on), progress, generations,
    individuals, best_individual, best_fitness,
    best_genome, baseline, baseline_fitness, fresh (the fresh-seed re-evaluation); with
    `timings`, also timings (sessions, hosts, seconds per training).
    """
    with RunStore.open(run_dir, readonly=True) as store:
        cfg = store.config
        gens = store.generations()
        trainings = store.trainings()
        by_key = {t.key: t for t in trainings}
        individuals = [_individual(r, by_key.get(f"ind/{r.id:05d}")) for r in store.individuals()]
        last = gens[-1] if gens else None
        best = None if last is None else _find(individuals, last.population, store)
        first = None if not gens else _find(individuals, gens[0].population, store)
        baseline = store.meta("baseline")
        base_fit = [t.fitness for t in trainings if t.kind == TaskKind.BASELINE.value]

        def fresh(kind: TaskKind) -> dict:
            rows = sorted((t for t in trainings if t.kind == kind.value), key=lambda t: t.replicate)
            return {"fitness": [t.fitness for t in rows], "mean": _mean([t.fitness for t in rows]),
                    "trained": [t.trained for t in rows]}

        out = {
            "format": "hexsitl-run",
            "status": store.meta("status"),
            "config": cfg.to_dict(),
            "stack": store.meta("stack"),  # CasADi's and numpy's versions at the start (None before they were kept)
            "progress": {
                "trainings_done": len(trainings), "trainings_total": cfg.total_trainings,
                "generations_done": max(0, len(gens) - 1), "generations_total": cfg.generations,
                "finished": store.meta("status") == "finished",
            },
            "generations": [{"generation": g.generation, "population": list(g.population),
                             "fitness": list(g.fitness), "best_fitness": g.best_fitness,
                             "mean_fitness": g.mean_fitness, "diversity": g.diversity,
                             "novelty": g.novelty} for g in gens],
            "individuals": individuals,
            "best_individual": None if best is None else best["id"],
            "best_fitness": None if best is None else best["fitness"],
            "best_genome": None if best is None else best["genome"],
            "baseline": {**baseline, "fitness": base_fit},
            "baseline_fitness": _mean(base_fit),
            "fresh": {
                "seeds": [derive_seed(cfg.seed, Stream.FRESH, k) for k in range(cfg.fresh_seeds)],
                "best": {"individual": None if best is None else best["id"], **fresh(TaskKind.FRESH_BEST)},
                "baseline": fresh(TaskKind.FRESH_BASELINE),
                "initial_best": {"individual": None if first is None else first["id"],
                                 **fresh(TaskKind.FRESH_FIRST)},
            },
        }
        if timings:
            out["timings"] = _timings(store)
    return out


def _first_problem(exc: OSError) -> str:
    """One line from an OSError or from shutil.Error's list of (source, destination, reason)."""
    if isinstance(exc, shutil.Error) and exc.args and isinstance(exc.args[0], list) and exc.args[0]:
        src, _, why = exc.args[0][0]
        return f"{src}: {why}"
    return f"{exc.filename}: {exc.strerror}" if exc.filename else str(exc)


def export_best(run_dir, out_dir, *, force: bool = False) -> Path:
    """Write the best body and its policy as a training folder (for evaluate, export and sitl).

    DIR receives a copy of the best individual's training folder (model, normalisation,
    configs, episodes), airframe.toml (the body) and evolution.json (where it came from). In an
    optimal-fitness run (no training during the search) the policy is that of the best body's
    fresh-seed PPO retraining with the most gates (the lowest replicate on a tie). It
    is written beside DIR and renamed into place when complete, so a failure leaves nothing.

    Raises:
        RunStoreError: no generation closed yet, or the best body has no trained policy.
        ConfigError: DIR exists and is not empty (unless `force`), or is or holds the run.
    """
    from hexsitl.atomic import check_folder_target, output_folder
    from hexsitl.models.airframe import Airframe

    run_dir, out_dir = Path(run_dir), Path(out_dir)
    check_folder_target(out_dir, force=force, protect=(run_dir,))
    with RunStore.open(run_dir, readonly=True) as store:
        gens = store.generations()
        if not gens:
            raise RunStoreError(f"{run_dir}: no generation finished yet, so no best body")
        best_id = gens[-1].population[0]
        record = next((r for r in store.individuals() if r.id == best_id), None)
        optimal = store.config.optimal
        if optimal:  # the search solved; the policies are the verdict's cold retrainings
            verdict = [t for t in store.trainings(TaskKind.FRESH_BEST.value) if t.trained]
            training = max(verdict, key=lambda t: (t.fitness, -(t.replicate or 0)), default=None)
        else:
            training = next((t for t in store.trainings(TaskKind.INDIVIDUAL.value) if t.individual == best_id),
                            None)
        propeller = store.config.propeller
    if record is None:
        raise RunStoreError(f"{run_dir}: damaged run store, the best body (individual {best_id}) has no record")
    if optimal and training is None:
        raise RunStoreError(f"{run_dir}: an optimal-fitness run trains no policy during the search, and the best "
                            f"body (individual {best_id}) has no fresh-seed PPO retraining yet")
    if training is None or not training.trained or training.out_dir is None:
        raise RunStoreError(f"{run_dir}: the best body (individual {best_id}) was never trained")
    # the kept policy's folder: the training folder, or its best repeat's (ind/NNNNN/repeatK)
    source = run_dir / (Path(training.model_path).parent if training.model_path else training.out_dir)
    if not source.is_dir():
        raise RunStoreError(f"{run_dir}: training folder {source} of individual {best_id} is missing")
    body = Airframe.from_genome(record.genome, propeller, name=f"ind{best_id:05d}")
    info = {"run": str(run_dir.resolve()), "individual": best_id, "generation": record.generation,
            "fitness": training.fitness, "seed": training.seed, "genome": record.genome.tolist(),
            "training": training.key}
    with output_folder(out_dir, force=force, protect=(run_dir,)) as tmp:
        try:
            shutil.copytree(source, tmp, dirs_exist_ok=True)
        except (shutil.Error, OSError) as exc:
            raise RunStoreError(f"{run_dir}: cannot copy the training folder {source} of individual "
                                f"{best_id} ({_first_problem(exc)})") from None
        body.save(tmp / layout.AIRFRAME)
        (tmp / layout.EVOLUTION_ORIGIN).write_text(json.dumps(info, indent=2) + "\n")
    return out_dir


__all__ = ["export_best", "summarise"]
