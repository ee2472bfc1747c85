"""Optuna study of the training recipe: maximise the worst cell's fitness over tracks, seeds and bodies.

    pip install optuna      # the study's one extra dependency
    python benchmarks/study_learning.py --storage sqlite:///runs/study/learning.db --study race-4M \\
        --base race --tracks shuttlerun,slalom,figure8,circle --seeds 0,1 --steps 4000000 --trials 10
    python benchmarks/study_learning.py --storage sqlite:///runs/study/learning.db --study race-4M --summary

A trial draws PPO's settings, the start distribution, the episode length, the discount, the
network size and the shaping (`suggest`, `--space full`) or only the few fields the
measurements point to (`--space focus`: noise, update count, gate bonus, rest starts, hover bias,
training box; a new study first runs the measured leads, LEADS) on top of the --base recipe, then trains one cell per
track x body x seed (hexsitl.bench.learning_cells: keep-best, the paper's fitness flight from
the track's start at rest evaluated every --eval-every steps). Its value is the WORST cell's
gates at --steps as a fraction of that track's target (circle 54, figure8 45, slalom 40,
shuttlerun 10): 1.0 means every seed of every track met its target. After each cell the
running worst is reported, and a median pruner stops a trial whose worst is already below the
median of the completed trials' at the same cell (put the hard tracks first), every value capped
at 1.0 first, so a trial whose every cell so far met its target is never stopped. Every cell's gates
are stored with the trial (user attribute "cells"), and with --results the whole record of every
cell a trial trains goes to a results file like grid_learning.py's. A cell whose very training (same settings, seed,
budget and evaluations, under whatever recipe name) is already in --results or a --reuse file is
taken from there instead of trained again (marked * in --summary).

The study lives in the --storage database (SQLite: resumable, and readable with optuna's own
tools, e.g. `optuna trials --storage ... --study-name ...` or optuna-dashboard). Rerunning the
command adds --trials more trials. A worker beats a heartbeat into the database (--heartbeat s);
the trial of a worker killed mid-way, silent for 5 heartbeats, is failed by the next worker that
starts a trial or finishes a cell, and enqueued again with its parameters (at most MAX_RETRY
times; behind the trials already waiting), and with --results the cells it had finished are not
trained again. Trials of workers that ran without a heartbeat (before it was added) are requeued
with `--fail-stale`, while no other worker runs.
--summary prints the trials, the best one and the parameter importances (with --plot FILE, a bar
chart of them).
"""

from __future__ import annotations

import argparse
import inspect
import json
import math
import os
import statistics
import sys
import warnings
from pathlib import Path

from hexsitl.bench.learning_cells import (
    TARGETS,
    Cell,
    append_result,
    find_record,
    freeze,
    gates_at,
    load_results,
    run_cell,
)
from hexsitl.learning.recipes import RECIPES


def suggest(trial, rollout: int) -> dict:
    """TrainConfig overrides drawn for `trial` (`rollout` = n_envs x n_steps, which the minibatch divides)."""
    lr = trial.suggest_float("learning_rate", 1e-4, 3e-3, log=True)
    width = trial.suggest_categorical("width", [64, 128, 256])
    depth = trial.suggest_int("depth", 2, 3)
    minibatches = trial.suggest_categorical("minibatches", [2, 4, 8])
    speed = trial.suggest_float("gate_speed", 0.0, 4.0)
    xy = trial.suggest_categorical("bounds_xy", [0.0, 0.5, 1.0, 2.0])
    z = trial.suggest_categorical("bounds_z", [0.0, 0.5, 4.5])
    return {
        "learning_rate": lr,
        "final_learning_rate": lr * trial.suggest_float("lr_decay", 0.03, 1.0, log=True),
        "gamma": trial.suggest_categorical("gamma", [0.99, 0.995, 0.998, 0.999]),
        "gae_lambda": trial.suggest_categorical("gae_lambda", [0.9, 0.95, 0.98]),
        "n_epochs": trial.suggest_int("n_epochs", 3, 10),
        "batch_size": max(2, rollout // minibatches),
        "clip_range": trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3]),
        "ent_coef": trial.suggest_categorical("ent_coef", [0.0, 1e-4, 1e-3, 1e-2]),
        "net_arch": [width] * depth,
        "log_std_init": trial.suggest_categorical("log_std_init", [-2.0, -1.5, -1.0, -0.5, 0.0]),
        "hover_bias": trial.suggest_categorical("hover_bias", [False, True]),
        "rest_start": trial.suggest_float("rest_start", 0.0, 0.5),
        "random_gate": trial.suggest_float("random_gate", 0.5, 1.0),
        "gate_speed": [0.0, speed],
        "bounds_margin": [xy, xy, z],
        "episode_steps": trial.suggest_categorical("episode_steps", [400, 800, 1200]),
        "gate_bonus": trial.suggest_float("gate_bonus", 0.0, 2.0),
        "start_attitude": [math.pi / 9, math.pi / 9,
                           trial.suggest_categorical("start_yaw", [math.pi / 4, math.pi / 2, math.pi])],
    }


#: the focused space (`--space focus`): the few fields the measurements point to (docs/lab/learning-runs.md),
#: each over the values measured so far and their middles; every other field is the --base recipe's
FOCUS = {
    "log_std_init": [-1.0, -0.5, 0.0],  # race -1 learns slalom/shuttlerun, paper's 0 learns circle/figure8 faster
    "n_epochs": [5, 10],  # with minibatches 8 / 4: paper's 10 gradient steps per rollout up to race's 40
    "minibatches": [4, 8],
    "gate_bonus": [0.0, 1.0, 3.0],  # 3 lifted both failed figure8 seeds of the paper recipe
    "rest_start": [0.0, 0.25, 0.5],
    "hover_bias": [False, True],
    "bounds": ["fitness", "paper"],  # the training box: the fitness flight's own (race) or paper's margins
}

#: how often a trial killed mid-way is enqueued again (a trial that kills its worker every time stops)
MAX_RETRY = 2

#: the leads the focused study starts with (enqueued in this order before the sampler draws): race itself
#: as it was when the study began (without the gate bonus of 3 it took from lead 4, focus-8M's best trial),
#: race with the paper's noise (log std 0), with the paper's update count (5 epochs of 4 minibatches), with
#: both (the paper's PPO on race's starts, box and hover bias), race with the gate bonus of 3, and the last
#: with the gate bonus of 3
_RACE = {"log_std_init": -1.0, "n_epochs": 10, "minibatches": 8, "gate_bonus": 0.0, "rest_start": 0.25,
         "hover_bias": True, "bounds": "fitness"}
LEADS = [
    _RACE,
    {**_RACE, "log_std_init": 0.0},
    {**_RACE, "n_epochs": 5, "minibatches": 4},
    {**_RACE, "log_std_init": 0.0, "n_epochs": 5, "minibatches": 4},
    {**_RACE, "gate_bonus": 3.0},
    {**_RACE, "log_std_init": 0.0, "n_epochs": 5, "minibatches": 4, "gate_bonus": 3.0},
]

BOUNDS = {"fitness": [0.0, 0.0, 0.0], "paper": [2.0, 2.0, 4.5]}


def suggest_focus(trial, rollout: int) -> dict:
    """TrainConfig overrides of the focused space (FOCUS) drawn for `trial`."""
    draw = {k: trial.suggest_categorical(k, v) for k, v in FOCUS.items()}
    out = {k: draw[k] for k in ("log_std_init", "n_epochs", "gate_bonus", "rest_start", "hover_bias")}
    out["batch_size"] = max(2, rollout // draw["minibatches"])
    out["bounds_margin"] = BOUNDS[draw["bounds"]]
    return out


SPACES = {"full": suggest, "focus": suggest_focus}


def objective_cells(args) -> list[tuple[str, str, int]]:
    """(track, body, seed) of every cell of a trial, in order (tracks first to last)."""
    return [(track, body, int(seed)) for track in args.tracks.split(",") for body in args.bodies.split(",")
            for seed in args.seeds.split(",")]


def make_objective(args, fixed: dict):
    """The optuna objective of `args` (fixed: overrides every trial takes as they are)."""
    import optuna

    def objective(trial) -> float:
        from hexsitl.learning import TrainConfig

        recipe = RECIPES[args.base]
        rollout = fixed.get("n_envs", recipe["n_envs"]) * fixed.get("n_steps", recipe["n_steps"])
        overrides = {**SPACES[args.space](trial, rollout), **fixed}
        TrainConfig(recipe=args.base, steps=args.steps, **overrides)  # refuse a bad draw before training
        trial.set_user_attr("overrides", overrides)
        trial.set_user_attr("cells", [])  # a retried trial starts with its own cells, not its failed run's
        worst, cells = math.inf, []
        for i, (track, body, seed) in enumerate(objective_cells(args)):
            cell = Cell(recipe=args.base, track=track, seed=seed, body=body, physics=args.physics, steps=args.steps,
                        eval_every=args.eval_every, overrides=freeze(overrides))
            known = [r for path in ([args.results] if args.results else []) + args.reuse for r in load_results(path)]
            record = find_record(known, cell, threads=args.threads)
            reused = record is not None
            if record is None:
                out = Path(args.runs) / args.study / f"trial{trial.number:04d}" / \
                    f"{track}-{Path(body).stem}-seed{seed}"
                record = run_cell(cell, out, threads=args.threads)
                if args.results:
                    append_result(args.results, record)
            gates = gates_at(record, args.steps) or 0
            cells.append({"track": track, "body": body, "seed": seed, "gates": gates, "reused": reused,
                          "checkpoints": [[c["steps"], c["gates"]] for c in record["checkpoints"]],
                          "train_gates_per_12s": record["train_gates_per_12s"], "seconds": record["seconds"]})
            trial.set_user_attr("cells", cells)
            fail_stale(trial.study)  # another worker's trial whose worker died: failed, enqueued again
            worst = min(worst, gates / TARGETS.get(track, 1))
            trial.report(worst, i)
            if trial.should_prune():
                raise optuna.TrialPruned()
        return worst

    return objective


def capped_median_pruner(n_startup_trials: int):
    """optuna's median rule on values capped at 1.0: a trial is stopped when its running worst is
    below the median of the completed trials' at the same cell, every value capped at 1.0 first
    (a cell past its target is as good as one that just met it, so it never prunes a trial)."""
    import optuna

    class CappedMedianPruner(optuna.pruners.BasePruner):
        def prune(self, study, trial) -> bool:
            step = trial.last_step
            if step is None:
                return False
            done = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
            others = [min(t.intermediate_values[step], 1.0) for t in done if step in t.intermediate_values]
            if len(done) < n_startup_trials or not others:
                return False
            return min(trial.intermediate_values[step], 1.0) < statistics.median(others)

    return CappedMedianPruner()


def fail_stale(study) -> None:
    """optuna's fail_stale_trials (experimental since 2.9, its warning silenced)."""
    import optuna

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        optuna.storages.fail_stale_trials(study)


def retry_callback(max_retry: int):
    """optuna's callback that enqueues a stale trial again (renamed in optuna 4.9: both spellings)."""
    import optuna

    cls = getattr(optuna.storages, "RetryHeartbeatStaleTrialCallback", None) or \
        optuna.storages.RetryFailedTrialCallback
    return cls(max_retry=max_retry)


def open_storage(url: str, heartbeat: int):
    """The study's RDB storage: a heartbeat every `heartbeat` s, a trial silent for 5 of them
    failed and enqueued again, and SQLite given 60 s to wait for another worker's lock."""
    import optuna

    kwargs = {"heartbeat_interval": heartbeat, "grace_period": 5 * heartbeat}
    callback = retry_callback(MAX_RETRY)
    if "heartbeat_stale_trial_callback" in inspect.signature(optuna.storages.RDBStorage).parameters:
        kwargs["heartbeat_stale_trial_callback"] = callback
    else:  # optuna < 4.9
        kwargs["failed_trial_callback"] = callback
    engine = {"connect_args": {"timeout": 60}} if url.startswith("sqlite") else None
    return optuna.storages.RDBStorage(url, engine_kwargs=engine, **kwargs), callback


def summary(study, plot: str | None) -> None:
    import optuna

    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    for t in study.trials:
        cells = " ".join(f"{c['track'][:4]}{c['seed']}:{c['gates']}{'*' if c.get('reused') else ''}"
                         for c in t.user_attrs.get("cells", []))
        value = "" if t.value is None else f"{t.value:.3f}"
        print(f"trial {t.number:3d} {t.state.name:8s} {value:>6s}  {cells}")
    if any(c.get("reused") for t in study.trials for c in t.user_attrs.get("cells", [])):
        print("(*: a cell measured before, taken from a results file)")
    if not done:
        print("no completed trial yet")
        return
    best = study.best_trial
    print(f"best: trial {best.number}, worst cell {best.value:.3f} of its target; overrides "
          f"{json.dumps(best.user_attrs.get('overrides'))}")
    if len(done) >= 3:
        importances = optuna.importance.get_param_importances(study)
        print("importance: " + ", ".join(f"{k} {v:.2f}" for k, v in importances.items()))
        if plot:
            import matplotlib

            matplotlib.use("Agg")
            from optuna.visualization.matplotlib import plot_param_importances

            ax = plot_param_importances(study)
            ax.figure.savefig(plot, dpi=120, bbox_inches="tight")
            print(f"wrote {plot}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--storage", default="sqlite:///runs/study/learning.db")
    ap.add_argument("--study", default="race-4M", help="study name in the storage")
    ap.add_argument("--base", default="race", help="recipe the trials' draws override")
    ap.add_argument("--tracks", default="shuttlerun,slalom,figure8,circle")
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--bodies", default="hexacopter")
    ap.add_argument("--physics", default="paper", choices=["paper", "realistic"])
    ap.add_argument("--steps", type=int, default=4_000_000, help="env-step budget of every cell")
    ap.add_argument("--eval-every", type=int, default=1_000_000)
    ap.add_argument("--trials", type=int, default=1, help="trials to add in this run")
    ap.add_argument("--space", default="full", choices=sorted(SPACES),
                    help="full: every setting (suggest); focus: the fields the measurements point to, its leads "
                         "(LEADS) enqueued first in a new study")
    ap.add_argument("--fix", action="append", default=[], help="override every trial takes: field=JSON value")
    ap.add_argument("--results", default=None,
                    help="results file (JSON, as grid_learning.py's) every trained cell is appended to, and taken "
                         "from when a later trial asks for the same training")
    ap.add_argument("--reuse", action="append", default=[],
                    help="results file whose cells stand in for a trial's cell of the same training (same settings, "
                         "seed, budget and evaluations, whatever their recipe's name), instead of training it again")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--runs", default="runs/study", help="where the trained folders go")
    ap.add_argument("--summary", action="store_true", help="print the study and exit")
    ap.add_argument("--plot", default=None, help="with --summary: parameter importances figure (PNG)")
    ap.add_argument("--fail-stale", action="store_true",
                    help="mark every RUNNING trial FAIL first and enqueue it again (only while no other worker "
                         "runs: for trials of workers without a heartbeat)")
    ap.add_argument("--heartbeat", type=int, default=60,
                    help="s between a worker's heartbeats; a trial silent for 5 of them is failed and retried")
    args = ap.parse_args(argv)
    try:
        import optuna
    except ImportError:
        print("the study needs optuna: pip install optuna", file=sys.stderr)
        return 2
    if args.storage.startswith("sqlite:///"):
        Path(args.storage[len("sqlite:///"):]).parent.mkdir(parents=True, exist_ok=True)
    pruner = capped_median_pruner(n_startup_trials=3)
    # a worker beats every --heartbeat s; a trial whose worker fell silent (killed) is failed by another
    # worker and enqueued again with its parameters (its finished cells, with --results, come back)
    storage, retry = open_storage(args.storage, args.heartbeat)
    study = optuna.create_study(study_name=args.study, storage=storage, direction="maximize",
                                pruner=pruner, load_if_exists=True)
    # seeded by the trials so far and the process: a resumed study does not redraw its first trials, and
    # two workers started together do not draw the same
    study = optuna.create_study(study_name=args.study, storage=storage, direction="maximize",
                                sampler=optuna.samplers.TPESampler(seed=len(study.trials) * 100_003 + os.getpid()),
                                pruner=pruner,
                                load_if_exists=True)
    if args.summary:
        summary(study, args.plot)
        return 0
    if args.fail_stale:
        for t in study.trials:
            if t.state == optuna.trial.TrialState.RUNNING:
                failed = study.tell(t.number, state=optuna.trial.TrialState.FAIL, skip_if_finished=True)
                retried = {n for x in study.trials for n in x.system_attrs.get("retry_history", [])}
                if failed.state == optuna.trial.TrialState.FAIL and failed.number not in retried:
                    retry(study, failed)  # not if its heartbeat's callback enqueued it already
    fixed = {}
    for kv in args.fix:
        k, v = kv.split("=", 1)
        fixed[k] = json.loads(v)
    if args.space == "focus" and not study.trials:
        for lead in LEADS:
            study.enqueue_trial(lead, skip_if_exists=True)  # a worker started at the same moment
    study.set_user_attr("setup", {k: v for k, v in vars(args).items() if k not in ("trials", "summary", "plot")})
    try:
        study.optimize(make_objective(args, fixed), n_trials=args.trials)
    except optuna.exceptions.UpdateFinishedTrialError as err:  # our heartbeat went silent: another worker failed it
        print(f"this worker's trial was failed by another worker (its heartbeat fell silent) and is enqueued "
              f"again; its finished cells are in --results: {err}", file=sys.stderr)
        return 3
    summary(study, None)
    return 0


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    sys.exit(main())
