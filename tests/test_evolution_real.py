"""End-to-end evolution with the REAL trainer (hexsitl.learning) and hover test, at a tiny budget.

Skipped when hexsitl.learning or hexsitl.models.hover is missing. The chain checked here is
the one users take: evolve -> runs best -> evaluate the exported training folder.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from hexsitl.cli.main import cli

learning = pytest.importorskip("hexsitl.learning")
pytest.importorskip("hexsitl.models.hover")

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
