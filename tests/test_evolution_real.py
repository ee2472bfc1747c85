"""End-to-end evolution with the REAL trainer (hexsitl.learning) and hover test, at a tiny budget.

The chain checked here is the one users take: evolve -> runs best -> evaluate the exported training folder.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from hexsitl import learning
from hexsitl.cli.main import cli

# one PPO rollout of 32 envs x 64 steps per training; 2 + 1 offspring + 1 baseline + 2 fresh
TINY_REAL = ["--track", "circle", "--mu", "2", "--lambda", "1", "--generations", "1", "--steps", "2048",
             "--fresh-seeds", "1", "--seed", "1", "--threads", "1",
             "--set", "train_options.n_envs=32", "--set", "train_options.n_steps=64",
             "--set", "train_options.batch_size=512", "--set", "train_options.n_epochs=1"]


def test_real_training_evolution_exports_an_evaluable_best_body(tmp_path):
    run, best = tmp_path / "run", tmp_path / "best"
    runner = CliRunner()
    result = runner.invoke(cli, ["evolve", *TINY_REAL, "--workers", "2", "--quiet", "--out", str(run)],
                           catch_exceptions=False)
    assert result.exit_code == 0, result.output
    s = json.loads(runner.invoke(cli, ["runs", "show", str(run), "--json"]).output)
    assert s["progress"]["finished"] and s["progress"]["trainings_done"] == 6
    for ind in s["individuals"]:
        if ind["trained"]:
            folder = run / ind["out_dir"]
            assert (folder / "model.zip").is_file() and (folder / "normalisation.npz").is_file()
            assert ind["steps"] == 2048 and ind["dynamics"] is not None
            assert ind["fitness"] == ind["gates"] >= 0
    assert s["baseline_fitness"] is not None and len(s["fresh"]["baseline"]["fitness"]) == 1
    result = runner.invoke(cli, ["runs", "best", str(run), "--out", str(best)], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    ev = learning.evaluate(best)  # the exported folder is a training folder: same fitness again
    assert ev.gates == s["best_fitness"]
    from hexsitl.models.airframe import Airframe

    assert np.array_equal(Airframe.load(best / "airframe.toml").genome, np.array(s["best_genome"]))


def _tiny_task(tmp_path, **kw):
    from hexsitl.evolution.task import IndividualTask
    from hexsitl.models.airframe import Airframe
    from hexsitl.tracks import Track

    genome = tuple(map(tuple, Airframe.load("hexacopter").genome))
    options = (("batch_size", 512), ("n_envs", 32), ("n_epochs", 1), ("n_steps", 64))
    import tomli_w

    return IndividualTask("ind/00000", "individual", 0, genome, "5in", "ind00000", 11, 2048, "paper", 1,
                          tomli_w.dumps(Track.load("circle").to_dict()), str(tmp_path / "ind"),
                          train_options=options, **kw)


def test_repeats_train_a_body_r_times_and_score_the_mean(tmp_path):
    from hexsitl.evolution.evaluator import train_and_evaluate
    from hexsitl.learning import evaluate

    task = _tiny_task(tmp_path, repeats=3)
    out = train_and_evaluate(task)
    reps = out.extra["repeats"]
    assert [r["seed"] for r in reps] == [task.repeat_seed(r) for r in range(3)] and len({r["seed"] for r in reps}) == 3
    assert reps[0]["seed"] == task.seed
    for r, rec in enumerate(reps):  # each repeat is a whole training folder, evaluated by value
        assert evaluate(tmp_path / "ind" / f"repeat{r}").gates == rec["gates"]
    assert out.fitness == pytest.approx(np.mean([r["gates"] for r in reps]))
    assert out.extra["secondary"] == pytest.approx(np.mean([r["episode_return"] for r in reps]))
    kept = out.extra["kept_repeat"]
    assert out.model_path.endswith(f"repeat{kept}/model.zip")
    assert max((r["gates"], r["episode_return"]) for r in reps) == (reps[kept]["gates"], reps[kept]["episode_return"])
    assert out.steps == sum(r["steps"] for r in reps)


def test_the_secondary_score_is_the_evaluation_flights_return(tmp_path):
    from hexsitl.evolution.evaluator import train_and_evaluate
    from hexsitl.learning import evaluate

    out = train_and_evaluate(_tiny_task(tmp_path))
    ev = evaluate(tmp_path / "ind")
    assert out.extra["secondary"] == ev.episode_return and out.fitness == ev.gates
    assert out.extra["warm_start"] is False and "repeats" not in out.extra


def test_runs_best_of_a_run_with_repeats_exports_the_kept_repeat(tmp_path):
    run, best = tmp_path / "run", tmp_path / "best"
    runner = CliRunner()
    args = [a if a != "1" or i != TINY_REAL.index("--generations") + 1 else "0" for i, a in enumerate(TINY_REAL)]
    result = runner.invoke(cli, ["evolve", *args, "--fresh-seeds", "0", "--repeats", "2", "--workers", "2",
                                 "--quiet", "--out", str(run)], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    s = json.loads(runner.invoke(cli, ["runs", "show", str(run), "--json"]).output)
    result = runner.invoke(cli, ["runs", "best", str(run), "--out", str(best)], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    ind = next(i for i in s["individuals"] if i["id"] == s["best_individual"])
    kept = learning.evaluate(best)  # a whole training folder: the kept repeat's policy
    gates = [learning.evaluate(run / ind["out_dir"] / f"repeat{r}").gates for r in range(2)]
    assert kept.gates == max(gates) and ind["fitness"] == pytest.approx(np.mean(gates))
