"""Training recipes: the paper recipe is today's training, recipes select and round-trip everywhere,
the training extras do what they say on both env cores, and the grid and study scripts run."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from env_backends import BACKENDS

from hexsitl.bench.learning_cells import (
    Cell,
    find_record,
    freeze,
    gates_at,
    run_cell,
    score,
    settings_digest,
    table,
    worst_over_median,
)
from hexsitl.cli.main import cli
from hexsitl.env.config import EnvConfig, StartConfig
from hexsitl.env.extras import Extras, ExtrasCore, wrap
from hexsitl.env.factory import make_core
from hexsitl.errors import ConfigError
from hexsitl.evolution.config import EvolutionConfig
from hexsitl.learning import TrainConfig
from hexsitl.learning import artifacts as art
from hexsitl.learning.evaluate import evaluation_config
from hexsitl.learning.recipes import RECIPES, RUN_FIELDS
from hexsitl.learning.train import env_config_for, extras_for
from hexsitl.reports.compare_config import CompareConfig, resolve_design
from hexsitl.tracks import Track

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
TINY = dict(n_envs=16, n_steps=64, batch_size=256, n_epochs=1)

#: hexsitl 0.2.0's TrainConfig defaults, the training every result so far was made with
TODAY = {"n_envs": 512, "n_steps": 64, "batch_size": 8192, "n_epochs": 5, "learning_rate": 1e-3,
         "final_learning_rate": 1e-4, "gamma": 0.999, "gae_lambda": 0.95, "clip_range": 0.2, "ent_coef": 0.0,
         "vf_coef": 0.5, "max_grad_norm": 0.5, "net_arch": (64, 64, 64), "log_std_init": 0.0, "hover_bias": False,
         "normalize_obs": True, "start_random": True, "random_gate": 1.0, "bounds_margin": (2.0, 2.0, 4.5),
         "keep_best_every": None}


def test_the_paper_recipe_is_todays_training_and_the_env_it_implies():
    cfg = TrainConfig()
    assert cfg.recipe == "paper" and cfg.recipe_changes() == {}
    assert {k: getattr(cfg, k) for k in TODAY} == TODAY
    # the env of the paper recipe is the env every training had: StartConfig's and EnvConfig's defaults
    env = env_config_for(cfg.replace(physics="paper"))
    assert env == EnvConfig(physics="paper", start=StartConfig(enabled=True), bounds_margin=(2.0, 2.0, 4.5))
    assert not extras_for(cfg).active


def test_every_field_is_the_runs_own_or_set_by_every_recipe():
    fields = {f.name for f in dataclasses.fields(TrainConfig)}
    for recipe in RECIPES.values():
        assert set(recipe.settings) | set(RUN_FIELDS) == fields, recipe.name
        assert not set(recipe.settings) & set(RUN_FIELDS)
        TrainConfig(recipe=recipe.name)  # each recipe is a valid config


def test_a_recipe_gives_its_values_and_given_fields_override_them():
    race = RECIPES["race"]
    cfg = TrainConfig(recipe="race", n_epochs=7, seed=3)
    assert cfg.n_epochs == 7 and cfg.seed == 3
    assert cfg.rest_start == race["rest_start"] > 0 and cfg.keep_best_every == race["keep_best_every"]
    assert cfg.recipe_changes() == {"n_epochs": 7}
    # replacing the recipe brings the new recipe's values; the run's own fields stay
    back = cfg.replace(recipe="paper")
    assert back.n_epochs == 5 and back.rest_start == 0.0 and back.seed == 3 and back.recipe_changes() == {}
    assert cfg.replace(seed=4).n_epochs == 7  # other replacements keep the values
    with pytest.raises(ConfigError, match="unknown recipe 'fast'; known: paper, race"):
        TrainConfig(recipe="fast")
    with pytest.raises(ConfigError, match="rest_start"):
        TrainConfig(rest_start=1.5)
    with pytest.raises(ConfigError, match="gate_speed"):
        TrainConfig(gate_speed=(2.0, 1.0))


def test_configs_round_trip_and_a_file_without_a_recipe_is_paper(tmp_path):
    cfg = TrainConfig(recipe="race", steps=4096, n_epochs=7, gate_speed=(0.5, 2.0), keep_best_every=None)
    cfg.save(tmp_path / "race.toml")
    assert TrainConfig.load(tmp_path / "race.toml") == cfg
    # a config.toml written before recipes (every field of the time, no recipe, no new field)
    old = {k: v for k, v in TrainConfig(steps=4096, seed=2).to_dict().items()
           if k in TODAY or k in ("steps", "seed", "physics", "threads", "backend")}
    (tmp_path / "old.toml").write_text(TrainConfig.HEADER + "\n".join(
        f"{k} = {json.dumps(list(v) if isinstance(v, tuple) else v)}" for k, v in old.items() if v is not None))
    loaded = TrainConfig.load(tmp_path / "old.toml")
    assert loaded.recipe == "paper" and loaded == TrainConfig(steps=4096, seed=2)


def test_evolution_and_comparison_select_a_recipe_through_train_options(tmp_path):
    evo = EvolutionConfig(train_options={"recipe": "race", "n_epochs": 3})
    evo.save(tmp_path / "evo.toml")
    assert EvolutionConfig.load(tmp_path / "evo.toml") == evo
    trained = TrainConfig(steps=evo.steps, seed=0, physics=evo.physics, threads=evo.threads, **evo.train_options_dict)
    assert trained.recipe == "race" and trained.rest_start == RECIPES["race"]["rest_start"] and trained.n_epochs == 3
    assert TrainConfig(**dict(EvolutionConfig().train_options)).recipe == "paper"  # no recipe: paper
    cmp = CompareConfig(designs=(resolve_design("hexacopter"),), train_options={"recipe": "race"})
    cmp.save(tmp_path / "cmp.toml")
    assert CompareConfig.load(tmp_path / "cmp.toml") == cmp
    assert dict(cmp.evolution_config("circle").train_options) == {"recipe": "race"}


def test_hexsitl_train_recipe_option(tmp_path):
    args = ["train", "--steps", "2048", "--n-envs", "16", "--n-steps", "64", "--batch-size", "256", "--epochs",
            "1", "--threads", "1", "--no-progress", "--json", "--recipe", "race", "--out", str(tmp_path / "r")]
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 0, res.output
    assert json.loads(res.output)["recipe"] == "race"
    cfg = TrainConfig.load(tmp_path / "r" / art.CONFIG)
    assert cfg.recipe == "race" and cfg.recipe_changes() == {"n_envs": 16, "batch_size": 256, "n_epochs": 1}
    summary = json.loads((tmp_path / "r" / art.SUMMARY).read_text())
    assert summary["recipe"] == "race" and len(summary["checkpoints"]) == 1  # race keeps the best
    res = CliRunner().invoke(cli, args[:-4] + ["--recipe", "fast", "--out", str(tmp_path / "f")])
    assert res.exit_code == 2 and "fast" in res.output


# ---- the training extras ---------------------------------------------------------------------------
def _core(backend, extras: Extras, n=64, track="shuttlerun", physics="paper"):
    config = EnvConfig(physics=physics, start=StartConfig(enabled=True, random_gate=0.5))
    return wrap(make_core("hexacopter", track, config, n_envs=n, seed=5, backend=backend), extras)


@pytest.mark.parametrize("backend", BACKENDS)
def test_no_extras_is_the_core_itself(backend):
    core = _core(backend, Extras())
    assert not isinstance(core, ExtrasCore) and type(core).__name__.endswith("RaceCore")


@pytest.mark.parametrize("physics", ["paper", "realistic"])
def test_rest_starts_are_the_fitness_flights_start(physics):
    core = _core("numpy", Extras(rest_start=1.0), physics=physics)
    fitness = make_core("hexacopter", "shuttlerun", evaluation_config(physics), n_envs=1, seed=0)
    fitness.reset(0)
    np.testing.assert_array_equal(core.states, np.repeat(fitness.states, 64, axis=0))
    assert np.all(core.target == 0)
    np.testing.assert_array_equal(core.d_prev, np.full(64, fitness.d_prev[0]))
    np.testing.assert_array_equal(core.observe(), np.repeat(fitness.observe(), 64, axis=0))
    # about the share asked for, redrawn every episode
    half = _core("numpy", Extras(rest_start=0.5), n=2000)
    at_rest = np.all(half.states[:, 3:6] == 0, axis=1)
    assert 0.45 < at_rest.mean() < 0.55


def test_gate_starts_fly_into_their_gate_at_the_speed_asked():
    base, fast = _core("numpy", Extras(), n=400), _core("numpy", Extras(gate_speed=(2.0, 3.0)), n=400)
    dv = fast.states[:, 3:6] - base.states[:, 3:6]
    np.testing.assert_array_equal(fast.states[:, 0:3], base.states[:, 0:3])
    moved = np.any(dv != 0, axis=1)
    track = Track.load("shuttlerun")
    at_gate = np.linalg.norm(base.states[:, 0:2] - np.asarray(track.start_position)[:2], axis=1) > 0.5
    np.testing.assert_array_equal(moved, at_gate)  # only the random-gate starts (about half)
    speed = np.linalg.norm(dv[moved], axis=1)
    assert speed.min() >= 2.0 and speed.max() <= 3.0
    normals = track.gate_normals[base.target[moved]]
    np.testing.assert_allclose(dv[moved], speed[:, None] * normals, atol=1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
def test_gate_bonus_adds_its_reward_per_gate_and_both_cores_agree(backend):
    """Hover-ish random actions for 300 steps: the bonus is the only reward difference, per gate passed."""
    extras = Extras(rest_start=0.3, gate_speed=(0.0, 3.0), gate_bonus=2.0)
    plain, shaped = _core(backend, Extras(rest_start=0.3, gate_speed=(0.0, 3.0))), _core(backend, extras)
    reference = _core("numpy", extras)
    rng = np.random.default_rng(1)
    passed_total = 0
    for _ in range(300):
        a = rng.uniform(-0.2, 0.6, (64, 6))
        gates = np.array(plain.gates)
        p, s, r = plain.step(a), shaped.step(a), reference.step(a)
        after = np.array(plain.gates)
        after[p.done_idx] = p.ep_gates
        np.testing.assert_array_equal(s.reward - p.reward, 2.0 * (after - gates))
        np.testing.assert_array_equal(s.reward, r.reward)
        np.testing.assert_array_equal(s.obs, r.obs)
        np.testing.assert_array_equal(s.ep_return, p.ep_return)  # the recorded return stays the paper's
        passed_total += int((after - gates).sum())
    assert passed_total > 0


# ---- the grid and the study ---------------------------------------------------------------------
def test_a_grid_cell_records_keep_best_gates_per_budget(tmp_path):
    cell = Cell(recipe="paper", track="shuttlerun", seed=0, steps=4096, eval_every=2048,
                overrides=tuple(sorted(TINY.items())))
    rec = run_cell(cell, tmp_path / "cell")
    assert [c["steps"] for c in rec["checkpoints"]] == [2048, 4096] and rec["rollout"] == 1024
    assert gates_at(rec, 2048) == rec["checkpoints"][0]["gates"]
    assert gates_at(rec, 4096) == max(c["gates"] for c in rec["checkpoints"]) and gates_at(rec, 8192) is None
    assert score([rec], 4096) == gates_at(rec, 4096) / 10
    assert worst_over_median([30, 40, 50]) == 0.75 and worst_over_median([0, 0]) is None
    text = table([rec], (2048, 4096))
    assert "| paper+batch_size=256" in text and "worst (worst/median)" in text


def test_the_table_groups_one_training_spelled_two_ways_under_its_shortest_label():
    def rec(label, seed, settings, gates):
        return {"label": label, "physics": "paper", "track": "slalom", "body": "hexacopter", "seed": seed,
                "steps": 8192, "rollout": 1024, "checkpoints": [{"steps": 8192, "gates": gates}],
                "train_gates_per_12s": 1.0, "train_episode_s": 1.0, "settings": settings}

    a = rec("race+gate_bonus=3", 1, {"gate_bonus": 3, "net_arch": [64, 64], "hover_bias": True}, 30)
    b = rec("race+gate_bonus=3.0+hover_bias=true", 0, {"gate_bonus": 3.0, "net_arch": [64.0, 64], "hover_bias": True},
            20)
    c = rec("race", 0, {"gate_bonus": 0.0, "net_arch": [64, 64], "hover_bias": True}, 10)
    for r, digest in ((a, "aaaa"), (b, "bbbb"), (c, "cccc")):
        r["key"] = f"{r['label']}|paper|slalom|hexacopter|seed={r['seed']}|steps=8192|every=8192|settings={digest}"
    text = table([b, a, c], (8192,))
    rows = [line for line in text.splitlines()[2:]]
    assert [r.split(" | ")[0] for r in rows] == ["| race"] * 2 + ["| race+gate_bonus=3"] * 3
    assert "| race+gate_bonus=3 | slalom | hexacopter | worst (worst/median) | **20** (0.80) |" in text
    # a recipe that changed: the old and the new "race" are two groups, told apart by their digests
    new_race = dict(c, label="race", seed=1, settings=dict(c["settings"], gate_bonus=3.0), key=c["key"][:-4] + "dddd")
    names = {line.split(" | ")[0] for line in table([c, new_race, a], (8192,)).splitlines()[2:]}
    assert names == {"| race [settings cccc]", "| race [settings dddd]"}


def test_grid_queues_side_by_side_append_to_one_results_file_without_losing_a_record(tmp_path):
    """Two grid queues (processes) append to one results file at once: every record survives."""
    results, go = tmp_path / "grid.json", tmp_path / "go"
    code = ("import os, sys, time; from hexsitl.bench.learning_cells import append_result\n"
            "open(sys.argv[1] + '.' + sys.argv[2] + '.ready', 'w').close()\n"
            "while not os.path.exists(sys.argv[3]): time.sleep(0.001)\n"
            "for i in range(150): append_result(sys.argv[1], {'key': sys.argv[2] + str(i), 'gates': i})\n")
    procs = [subprocess.Popen([sys.executable, "-c", code, str(results), tag, str(go)]) for tag in ("a", "b")]
    while len(list(tmp_path.glob("*.ready"))) < 2 and all(p.poll() is None for p in procs):
        time.sleep(0.01)
    go.touch()  # both imported: they append at the same time
    assert [p.wait(timeout=300) for p in procs] == [0, 0]
    keys = sorted(r["key"] for r in json.loads(results.read_text())["cells"])
    assert keys == sorted(f"{t}{i}" for t in "ab" for i in range(150))
    assert not list(tmp_path.glob("*.tmp"))


def test_cell_keys_follow_the_settings_not_the_recipes_name():
    race = TrainConfig(recipe="race", seed=1, threads=2)
    spelled_out = TrainConfig(**dict(RECIPES["race"].settings), seed=7, physics="paper")  # paper + every race value
    assert spelled_out.recipe == "paper" and settings_digest(spelled_out) == settings_digest(race)
    assert settings_digest(race) != settings_digest(race.replace(gamma=0.99))
    a, b = Cell("race", "slalom", 0), Cell("paper", "slalom", 0, overrides=tuple(sorted(
        (k, v) for k, v in RECIPES["race"].settings.items() if v != RECIPES["paper"][k])))
    assert a.key.split("settings=")[1] == b.key.split("settings=")[1] and a.key != b.key


def test_a_record_stands_for_the_same_training_whatever_its_overrides_spell():
    """find_record: a record of the race recipe spelled as paper + overrides, with ints for floats
    (another digest, so its key differs), is race's training; another seed, budget, track,
    evaluation, physics, body, setting or thread count is not."""
    spelled = {k: (int(v) if isinstance(v, float) and v.is_integer() else list(v) if isinstance(v, tuple) else v)
               for k, v in RECIPES["race"].settings.items() if v != RECIPES["paper"][k]}
    assert any(isinstance(v, int) and not isinstance(v, bool) for v in spelled.values())
    as_paper = Cell("paper", "slalom", 0, steps=4096, overrides=freeze(spelled))
    record = {"key": as_paper.key, "threads": 1,  # what run_cell writes
              "settings": json.loads(json.dumps({k: v for k, v in as_paper.config().to_dict().items()
                                                 if k not in RUN_FIELDS}))}
    race = Cell("race", "slalom", 0, steps=4096)
    assert record["key"].rsplit("settings=", 1)[1] != race.key.rsplit("settings=", 1)[1]
    assert find_record([record], race) is record and find_record([record], race, threads=1) is record
    assert find_record([record], race, threads=2) is None
    for other in (Cell("race", "slalom", 1, steps=4096), Cell("race", "slalom", 0, steps=8192),
                  Cell("race", "circle", 0, steps=4096), Cell("race", "slalom", 0, steps=4096, eval_every=2048),
                  Cell("race", "slalom", 0, steps=4096, physics="realistic"),
                  Cell("race", "slalom", 0, steps=4096, body="quadcopter"),
                  Cell("race", "slalom", 0, steps=4096, overrides=(("gamma", 0.99),))):
        assert find_record([record], other) is None, other


def test_the_study_takes_a_measured_cell_instead_of_training_it_again(tmp_path):
    """A study writes its cells to --results; another study given that file as --reuse runs the same
    lead from it (no training folder, the same gates, marked reused), and its summary says so."""
    pytest.importorskip("optuna")
    db, results = f"sqlite:///{tmp_path}/f.db", tmp_path / "cells.json"
    base = [sys.executable, str(BENCHMARKS / "study_learning.py"), "--storage", db, "--space", "focus",
            "--tracks", "shuttlerun", "--seeds", "0", "--steps", "1024", "--eval-every", "1024",
            "--fix=n_envs=16", "--fix=n_steps=64"]
    first = subprocess.run(base + ["--study", "one", "--runs", str(tmp_path / "r1"), "--results", str(results)],
                           capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr[-2000:]
    second = subprocess.run(base + ["--study", "two", "--runs", str(tmp_path / "r2"), "--reuse", str(results)],
                            capture_output=True, text=True, timeout=300)
    assert second.returncode == 0, second.stderr[-2000:]
    import optuna

    (a,), (b,) = (optuna.load_study(study_name=n, storage=db).trials[0].user_attrs["cells"] for n in ("one", "two"))
    assert not a["reused"] and b["reused"] and a["gates"] == b["gates"] and a["checkpoints"] == b["checkpoints"]
    assert len(json.loads(results.read_text())["cells"]) == 1
    assert (tmp_path / "r1").is_dir() and not (tmp_path / "r2").exists()
    assert f"shut0:{b['gates']}*" in second.stdout and "taken from a results file" in second.stdout


def test_a_trial_killed_mid_way_is_retried_and_keeps_its_finished_cells(tmp_path):
    """kill -9 a worker after its trial's first cell: the next worker fails the silent trial (its
    heartbeat stopped), runs its parameters again, takes the first cell from --results and trains
    only the second."""
    pytest.importorskip("optuna")
    import optuna

    db, results = f"sqlite:///{tmp_path}/k.db", tmp_path / "cells.json"
    args = [sys.executable, str(BENCHMARKS / "study_learning.py"), "--storage", db, "--study", "k",
            "--tracks", "shuttlerun,circle", "--seeds", "0", "--steps", "40960", "--eval-every", "40960",
            "--heartbeat", "1", "--results", str(results), "--runs", str(tmp_path / "runs"),
            "--fix=n_envs=16", "--fix=n_steps=64", "--fix=n_epochs=1"]
    worker = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 300
    while not results.is_file() and worker.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    worker.kill()
    worker.wait()
    assert worker.returncode == -9, "the worker ended before its first cell was recorded"
    (first,) = json.loads(results.read_text())["cells"]
    assert first["track"] == "shuttlerun"
    (killed,) = optuna.load_study(study_name="k", storage=db).trials
    assert killed.state.name == "RUNNING"
    time.sleep(6)  # past the grace period of 5 heartbeats
    res = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    trials = optuna.load_study(study_name="k", storage=db).trials
    assert [t.state.name for t in trials[:2]] == ["FAIL", "COMPLETE"] and trials[1].params == killed.params
    a, b = trials[1].user_attrs["cells"]
    assert a["reused"] and a["checkpoints"] == [[c["steps"], c["gates"]] for c in first["checkpoints"]]
    assert not b["reused"] and b["track"] == "circle"
    assert [r["track"] for r in json.loads(results.read_text())["cells"]] == ["shuttlerun", "circle"]
    retried = tmp_path / "runs" / "k" / f"trial{trials[1].number:04d}"
    assert (retried / "circle-hexacopter-seed0").is_dir() and not (retried / "shuttlerun-hexacopter-seed0").exists()


def test_a_cell_past_its_target_never_prunes_its_trial(tmp_path):
    """The pruner compares running worsts capped at 1 (a met target is no reason to stop a trial),
    the trial's value is the uncapped worst: a measured 30-gate shuttlerun cell (target 10) after
    three completed trials whose first cells scored more (40, 50, 60 gates) is not pruned."""
    pytest.importorskip("optuna")
    import optuna

    sys.path.insert(0, str(BENCHMARKS))
    from study_learning import LEADS, suggest_focus

    fixed = {"n_envs": 16, "n_steps": 64}

    class Draw:  # what optuna's enqueued lead 0 draws
        def suggest_categorical(self, name, choices):
            return LEADS[0][name]

    cell = Cell(recipe="race", track="shuttlerun", seed=0, steps=1024, eval_every=1024,
                overrides=freeze({**suggest_focus(Draw(), 16 * 64), **fixed}))
    measured = {"key": cell.key, "threads": 1, "steps": 1024, "rollout": 1024, "seconds": 1.0,
                "checkpoints": [{"steps": 1024, "gates": 30}], "train_gates_per_12s": 30.0,
                "settings": json.loads(json.dumps({k: v for k, v in cell.config().to_dict().items()
                                                   if k not in RUN_FIELDS}))}
    (tmp_path / "m.json").write_text(json.dumps({"cells": [measured]}))
    db = f"sqlite:///{tmp_path}/p.db"
    before = optuna.create_study(study_name="p", storage=db, direction="maximize")
    for gates in (40, 50, 60):
        before.add_trial(optuna.trial.create_trial(value=gates / 10, intermediate_values={0: gates / 10}))
    before.enqueue_trial(LEADS[0])
    res = subprocess.run([sys.executable, str(BENCHMARKS / "study_learning.py"), "--storage", db, "--study", "p",
                          "--space", "focus", "--tracks", "shuttlerun", "--seeds", "0", "--steps", "1024",
                          "--eval-every", "1024", "--reuse", str(tmp_path / "m.json"), "--runs", str(tmp_path / "r"),
                          "--fix=n_envs=16", "--fix=n_steps=64"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    t = optuna.load_study(study_name="p", storage=db).trials[3]
    assert t.state.name == "COMPLETE" and t.user_attrs["cells"][0]["reused"]
    assert t.intermediate_values == {0: 3.0} and t.value == 3.0


def test_fail_stale_requeues_a_trial_whose_worker_had_no_heartbeat(tmp_path):
    """A trial left RUNNING by a worker without a heartbeat: --fail-stale fails it and enqueues its
    parameters again, once."""
    pytest.importorskip("optuna")
    import optuna

    sys.path.insert(0, str(BENCHMARKS))
    from study_learning import LEADS, suggest_focus

    db = f"sqlite:///{tmp_path}/s.db"
    args = [sys.executable, str(BENCHMARKS / "study_learning.py"), "--storage", db, "--study", "s", "--space", "focus",
            "--tracks", "shuttlerun", "--seeds", "0", "--steps", "1024", "--eval-every", "1024",
            "--runs", str(tmp_path / "runs"), "--fix=n_envs=16", "--fix=n_steps=64"]
    res = subprocess.run(args + ["--trials", "0"], capture_output=True, text=True, timeout=300)  # enqueues LEADS
    assert res.returncode == 0, res.stderr[-2000:]
    study = optuna.load_study(study_name="s", storage=db)  # no heartbeat
    orphan = study.ask()
    suggest_focus(orphan, 1024)  # a worker drew lead 0, then died
    res = subprocess.run(args + ["--trials", "1", "--fail-stale"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    trials = optuna.load_study(study_name="s", storage=db).trials
    assert trials[0].state.name == "FAIL" and trials[1].state.name == "COMPLETE" and trials[1].params == LEADS[1]
    again = [t for t in trials if t.system_attrs.get("retry_history") == [0]]
    assert len(again) == 1 and again[0].state.name == "WAITING" and again[0].params == LEADS[0]


def test_study_objective_runs_and_resumes_from_its_database(tmp_path):
    pytest.importorskip("optuna")
    args = [sys.executable, str(BENCHMARKS / "study_learning.py"), "--storage", f"sqlite:///{tmp_path}/s.db",
            "--study", "smoke", "--tracks", "shuttlerun", "--seeds", "0", "--steps", "2048", "--eval-every",
            "1024", "--runs", str(tmp_path / "runs")] + [f"--fix={k}={v}" for k, v in TINY.items() if k != "batch_size"]
    for _ in range(2):
        res = subprocess.run(args, capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr[-2000:]
    import optuna

    study = optuna.load_study(study_name="smoke", storage=f"sqlite:///{tmp_path}/s.db")
    assert [t.state.name for t in study.trials] == ["COMPLETE", "COMPLETE"]
    for t in study.trials:
        (cell,) = t.user_attrs["cells"]
        assert cell["track"] == "shuttlerun" and t.value == cell["gates"] / 10
        assert [s for s, _ in cell["checkpoints"]] == [1024, 2048]
        assert t.user_attrs["overrides"]["n_envs"] == 16
    assert study.trials[0].params != study.trials[1].params  # the resumed run drew a new trial
    assert math.isfinite(study.best_value)


def test_the_focused_study_starts_with_the_measured_leads(tmp_path):
    pytest.importorskip("optuna")
    sys.path.insert(0, str(BENCHMARKS))
    from study_learning import LEADS

    db = f"sqlite:///{tmp_path}/f.db"
    args = [sys.executable, str(BENCHMARKS / "study_learning.py"), "--storage", db, "--study", "focus",
            "--space", "focus", "--tracks", "shuttlerun", "--seeds", "0", "--steps", "1024", "--eval-every", "1024",
            "--runs", str(tmp_path / "runs"), "--fix=n_envs=16", "--fix=n_steps=64"]
    for _ in range(2):
        res = subprocess.run(args, capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr[-2000:]
    import optuna

    study = optuna.load_study(study_name="focus", storage=db)
    done = [t for t in study.trials if t.state.name == "COMPLETE"]
    assert [t.params for t in done] == LEADS[:2]  # enqueued once, run in order
    assert sum(t.state.name == "WAITING" for t in study.trials) == len(LEADS) - 2
    first = done[0].user_attrs["overrides"]
    assert first["batch_size"] == 16 * 64 // LEADS[0]["minibatches"] and first["bounds_margin"] == [0.0, 0.0, 0.0]
    assert first["log_std_init"] == LEADS[0]["log_std_init"] and first["gate_bonus"] == LEADS[0]["gate_bonus"]
