"""Tests of `hexsitl compare`: design resolution and config, a tiny comparison end to end with a stand-in
trainer (stores, paired seeds, table, figures, page), resume after a failure and after kill -9, and one
real tiny-budget PPO comparison."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import tomllib
from click.testing import CliRunner

from hexsitl.cli.main import cli
from hexsitl.errors import ConfigError, TrainingError
from hexsitl.evolution.config import ExecutionConfig
from hexsitl.evolution.store import RunStore
from hexsitl.evolution.task import IndividualOutcome, IndividualTask
from hexsitl.models.airframe import Airframe
from hexsitl.reports.compare import COMPARE_KIND, compare, replicate_seed, resume_compare, task_dir
from hexsitl.reports.compare_config import CompareConfig, build_config, resolve_design
from hexsitl.reports.compare_data import comparison_table, load_comparison, radar_values
from hexsitl.reports.compare_report import write_compare_report
from hexsitl.reports.stats import mann_whitney

TESTS = Path(__file__).resolve().parent
STANDIN = "test_compare:standin"


def standin_outcome(genome, seed: int, track_toml: str) -> tuple[int, float | None, float]:
    """(gates, lap time, max reward) of the stand-in: upright thrust pays, the seed adds 0..2 gates."""
    up = np.cos(np.asarray(genome, dtype=float)[:, 4]).mean()  # mean upward component of the thrust axes
    n_gates = len(tomllib.loads(track_toml)["gates"])
    gates = int(round(50 * up)) + seed % 3 + n_gates // 4  # hexacopter 51..53 on circle, tilted 48..50
    lap = 12.0 * n_gates / gates if gates >= n_gates else None
    return gates, lap, gates + 0.5


def standin(task: IndividualTask) -> IndividualOutcome:
    """A deterministic fake trainer for comparisons (see standin_outcome); log and failure hooks by env."""
    log = os.environ.get("HEXSITL_COMPARE_LOG")
    if log:
        with open(log, "a") as fh:
            fh.write(f"{task.out_dir}\n")
    if task.out_dir.endswith(os.environ.get("HEXSITL_COMPARE_FAIL", "\0")):
        raise RuntimeError("stand-in told to fail")
    time.sleep(float(os.environ.get("HEXSITL_COMPARE_SLEEP", "0")))
    gates, lap, best = standin_outcome(task.genome_array(), task.seed, task.track_toml)
    rewards = np.linspace(0.0, best, 30)
    Path(task.out_dir, "model.zip").write_bytes(b"policy")
    return IndividualOutcome(float(gates), gates, lap, best, False, task.steps, 0.0, 0.0, rewards,
                             np.arange(1, 31) * 100, model_path=str(Path(task.out_dir, "model.zip")))


def _config(**kw) -> CompareConfig:
    base = dict(tasks=("circle", "shuttlerun"), repeats=4, steps=100, evaluator=STANDIN)
    return build_config(["tilted", "q=quadcopter"], **{**base, **kw})


# ---- designs and config ----------------------------------------------------------------------------
def test_designs_resolve_from_names_files_training_folders_and_runs(tmp_path):
    tilted = Airframe.load("tilted")
    d = resolve_design("tilted")
    assert d.label == "tilted" and np.array_equal(np.array(d.genome), tilted.genome) and d.propeller == "5in"
    tilted.save(tmp_path / "my body.toml")
    assert resolve_design(str(tmp_path / "my body.toml")).label == "my-body"
    assert resolve_design(f"mine={tmp_path / 'my body.toml'}").label == "mine"
    (tmp_path / "best").mkdir()
    tilted.save(tmp_path / "best" / "airframe.toml")
    assert resolve_design(str(tmp_path / "best")).genome == d.genome
    from hexsitl.evolution.config import EvolutionConfig
    from hexsitl.evolution.runner import evolve

    run = tmp_path / "evo"
    evolve(EvolutionConfig(mu=2, lambda_=1, generations=1, steps=10, fresh_seeds=0, seed=2,
                           evaluator="test_evolution_standin:evaluate", hover_test="test_evolution_standin:hover"),
           run, ExecutionConfig(backend="inline"))
    with RunStore.open(run) as store:
        best = store.generations()[-1].population[0]
        genome = next(r.genome for r in store.individuals() if r.id == best)
    r = resolve_design(str(run))
    assert r.label == "evo" and np.array_equal(np.array(r.genome), genome) and f"individual {best}" in r.source
    (tmp_path / "nothing").mkdir()
    with pytest.raises(ConfigError, match="without run.sqlite"):
        resolve_design(str(tmp_path / "nothing"))


def test_config_baseline_first_duplicates_and_round_trip(tmp_path):
    cfg = _config(train_options={"n_envs": 32})
    assert [d.label for d in cfg.designs] == ["hexacopter", "tilted", "q"] and cfg.baseline == "hexacopter"
    assert cfg.train_options == (("n_envs", 32),)
    assert [d.label for d in build_config(["hexacopter", "tilted"]).designs] == ["hexacopter", "tilted"]
    cfg.save(tmp_path / "c.toml")
    assert CompareConfig.load(tmp_path / "c.toml") == cfg
    evo = cfg.evolution_config("shuttlerun")
    assert (evo.track, evo.steps, evo.evaluator, evo.train_options) == ("shuttlerun", 100, STANDIN, (("n_envs", 32),))
    with pytest.raises(ConfigError, match="unique"):
        build_config(["tilted", "tilted"])
    with pytest.raises(ConfigError, match="repeats"):
        _config(repeats=0)
    with pytest.raises(ConfigError, match="without repeats"):
        _config(tasks=("circle", "circle"))
    with pytest.raises(ConfigError, match="label"):
        resolve_design("tilted", label="bad/label")


# ---- a tiny comparison end to end ----------------------------------------------------------------
@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("cmp") / "cmp"
    result = CliRunner().invoke(cli, ["compare", "--designs", "tilted,q=quadcopter", "--tasks", "circle,shuttlerun",
                                      "--repeats", "4", "--steps", "100", "--evaluator", STANDIN, "--workers", "2",
                                      "--quiet", "--out", str(out)], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return out, result.output


def test_every_design_trains_k_times_on_every_task_with_paired_seeds(finished):
    out, output = finished
    cfg = CompareConfig.load(out / "compare.toml")
    assert cfg == _config()
    seeds = [replicate_seed(cfg, r) for r in range(4)]
    assert len(set(seeds)) == 4
    for task in cfg.tasks:
        folder = task_dir(out, cfg, task)
        track = (folder / "track.toml").read_text()
        with RunStore.open(folder, check=True) as store:
            assert store.config == cfg.evolution_config(task) and store.meta("status") == "finished"
            rows = {t.key: t for t in store.trainings(COMPARE_KIND)}
        assert sorted(rows) == sorted(f"{d}/{r}" for d in ("hexacopter", "tilted", "q") for r in range(4))
        for d in cfg.designs:
            for r in range(4):
                t = rows[f"{d.label}/{r}"]
                gates, lap, best = standin_outcome(d.genome, seeds[r], track)
                assert (t.seed, t.fitness, t.lap_time, t.max_reward) == (seeds[r], gates, lap, best)
                assert t.replicate == r and (folder / d.label / str(r) / "model.zip").is_file()
                assert t.dynamics is not None
    lines = output.splitlines()
    assert lines[-1].startswith("report") and [ln.split()[:2] for ln in lines[:-1]] == [
        ["circle", "tilted"], ["circle", "q"], ["shuttlerun", "tilted"], ["shuttlerun", "q"]]


def test_table_radar_and_boxes_are_the_recorded_samples(finished):
    out, _ = finished
    comp = load_comparison(out)
    assert comp.designs == ("hexacopter", "tilted", "q") and comp.done == comp.total == 24
    rows = comparison_table(comp)
    assert [(r.task, r.design) for r in rows] == [("circle", "tilted"), ("circle", "q"),
                                                   ("shuttlerun", "tilted"), ("shuttlerun", "q")]
    fit = comp.samples["fitness"]
    for r in rows:
        x, y = fit[r.task][r.design], fit[r.task]["hexacopter"]
        expected = mann_whitney(x, y)
        assert (r.test.u, r.test.p) == (expected.u, expected.p) and r.n == r.n_baseline == 4
        assert r.median == np.median(x) and r.baseline_max == np.max(y)
    tilted = next(r for r in rows if r.design == "tilted" and r.task == "circle")
    assert tilted.test.u == 0.0 and tilted.test.effect == 0.0  # always fewer gates than the hexacopter
    assert tilted.test.p < 0.05 and tilted.p_holm == pytest.approx(4 * tilted.test.p)  # ties: normal approx.
    assert tilted.verdict == "no significant difference"  # 4 tests: Holm multiplies the smallest p by 4
    q = next(r for r in rows if r.design == "q" and r.task == "circle")
    assert q.test.effect == 0.5 and q.verdict == "no significant difference"  # flat too: equal gates
    radar = radar_values(comp, "median")
    assert list(radar["tilted"]) == [np.median(fit[t]["tilted"]) for t in comp.tasks]
    assert list(radar_values(comp, "max")["hexacopter"]) == [np.max(fit[t]["hexacopter"]) for t in comp.tasks]
    lap = comp.samples["lap_time"]["circle"]["hexacopter"]  # circle: 4 gates, a lap for every training
    assert np.all(np.isfinite(lap))
    report = out / "report"
    for name in ("radar_max.png", "radar_median.png", "box_fitness.png", "box_lap_time.png", "box_max_reward.png"):
        data = (report / name).read_bytes()
        assert data.startswith(b"\x89PNG\r\n\x1a\n") and len(data) > 1000
    page = (report / "index.html").read_text()
    assert "https://" not in page and "http://" not in page and "<script" not in page and "<link" not in page
    assert page.count('src="data:image/png;base64,') == 5
    blob = json.loads((report / "comparison.json").read_text())
    assert blob["rows"][0]["test"]["u"] == rows[0].test.u and blob["done"] == 24
    assert (report / "comparison.csv").read_text().splitlines()[0].startswith("task,design,n,median")


def test_resume_trains_only_what_is_missing_after_a_failure(tmp_path, monkeypatch):
    out, log = tmp_path / "cmp", tmp_path / "log"
    monkeypatch.setenv("HEXSITL_COMPARE_LOG", str(log))
    monkeypatch.setenv("HEXSITL_COMPARE_FAIL", os.path.join("circle", "q", "1"))
    cfg = _config(repeats=2)
    with pytest.raises(TrainingError, match="stand-in told to fail"):
        compare(cfg, out, ExecutionConfig(backend="inline"))
    first = log.read_text().split()
    assert load_comparison(out).done == len(first) - 1  # all but the failed one recorded
    monkeypatch.delenv("HEXSITL_COMPARE_FAIL")
    log.unlink()
    resume_compare(out, ExecutionConfig(backend="inline"))
    second = log.read_text().split()
    assert len(second) == 12 - (len(first) - 1) and str(out / "tasks" / "circle" / "q" / "1") in second
    assert not set(second) & set(first[:-1])  # nothing recorded is trained again
    assert load_comparison(out).done == 12
    log.unlink()
    resume_compare(out, ExecutionConfig(backend="inline"))  # finished: nothing to train
    assert not log.exists()
    files = write_compare_report(out)
    assert files.html.is_file()
    result = CliRunner().invoke(cli, ["compare", "--resume", str(out), "--repeats", "3"])
    assert result.exit_code != 0 and "cannot change on --resume" in str(result.exception)


def test_kill_9_then_resume_gives_the_uninterrupted_result(tmp_path, finished):
    out = tmp_path / "cmp"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")]),
           "HEXSITL_COMPARE_SLEEP": "0.3"}
    args = [sys.executable, "-m", "hexsitl.cli.main", "compare", "--backend", "inline", "--quiet"]
    spec = ["--designs", "tilted,q=quadcopter", "--tasks", "circle,shuttlerun", "--repeats", "4", "--steps", "100",
            "--evaluator", STANDIN]
    proc = subprocess.Popen(args + spec + ["--out", str(out)], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    deadline = time.monotonic() + 300  # a guard against a hang only; a loaded machine just takes longer
    while time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.2)
        if (out / "compare.toml").exists() and 2 <= load_comparison(out).done:
            break
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    partial = load_comparison(out).done
    assert 2 <= partial < 24
    env.pop("HEXSITL_COMPARE_SLEEP")
    done = subprocess.run(args + ["--resume", str(out)], env=env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    a, b = load_comparison(out), load_comparison(finished[0])
    for task in a.tasks:
        for d in a.designs:
            np.testing.assert_array_equal(a.samples["fitness"][task][d], b.samples["fitness"][task][d])


# ---- the real trainer at a tiny budget -------------------------------------------------------------
def test_real_tiny_budget_comparison(tmp_path):
    out = tmp_path / "real"
    result = CliRunner().invoke(cli, [
        "compare", "--designs", "tilted", "--tasks", "circle", "--repeats", "1", "--steps", "4096",
        "--set", "train_options.n_envs=32", "--set", "train_options.n_steps=64",
        "--set", "train_options.batch_size=512", "--set", "train_options.n_epochs=1",
        "--workers", "2", "--quiet", "--out", str(out)], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    comp = load_comparison(out)
    assert comp.done == 2
    cfg = comp.config
    with RunStore.open(task_dir(out, cfg, "circle")) as store:
        for t in store.trainings(COMPARE_KIND):
            assert t.trained and t.steps == 4096 and t.dynamics is not None and t.fitness == t.gates >= 0
            assert (out / "tasks" / "circle" / t.model_path).is_file()
            rewards, steps = store.curve(t.key)
            assert rewards.size > 0 and steps[-1] <= 4096
    [row] = comparison_table(comp)
    assert row.n == row.n_baseline == 1 and math.isfinite(row.test.u)
    assert (out / "report" / "index.html").is_file()


def test_the_designs_optimal_fitness_beside_their_gates_cached_and_solved(tmp_path, finished, monkeypatch):
    from hexsitl.optimal import solve_optimal
    from hexsitl.reports.compare_report import limit_rows
    from hexsitl.tracks import Track

    monkeypatch.setenv("HEXSITL_CACHE_DIR", str(tmp_path / "cache"))  # an empty cache of optima
    cached = tmp_path / "cache" / "optimal"

    out, _ = finished  # realistic physics: the default reads the cache only, and nothing is cached
    comp = load_comparison(out)
    assert limit_rows(out, comp, "off") == []
    rows = limit_rows(out, comp, "cached")
    assert len(rows) == 2 * 3 and all(r["optimum"] is None for r in rows) and not cached.exists()
    assert rows[0]["median"] == np.median(comp.samples["fitness"][rows[0]["task"]][rows[0]["design"]])
    # a paper-physics comparison, solved on --resume --optimal solve, then read from its cache
    small = tmp_path / "small"
    args = ["compare", "--designs", "q=quadcopter", "--tasks", "circle", "--repeats", "2", "--steps", "100",
            "--physics", "paper", "--evaluator", STANDIN, "--backend", "inline", "--quiet"]
    result = CliRunner().invoke(cli, [*args, "--out", str(small)], catch_exceptions=False)
    assert result.exit_code == 0 and "optimum" not in result.output
    result = CliRunner().invoke(cli, ["compare", "--resume", str(small), "--optimal", "solve", "--quiet"],
                                catch_exceptions=False)
    assert result.exit_code == 0, result.output
    data = json.loads((small / "report" / "comparison.json").read_text())
    track = Track.load("circle")
    for r in data["limits"]:
        truth = solve_optimal(Airframe.load({"q": "quadcopter"}.get(r["design"], r["design"])), track, "paper")
        assert r["optimal_fitness"] == truth.fitness and r["optimum"]["source"] == "solved"
        assert r["median_ratio"] == r["median"] / truth.fitness
    assert "optimum" in result.output
    assert len(list(cached.glob("*.json"))) == len(data["limits"])  # a record per design and task
    again = limit_rows(small, load_comparison(small), "cached")
    assert [r["optimal_fitness"] for r in again] == [r["optimal_fitness"] for r in data["limits"]]
    assert {r["optimum"]["source"] for r in again} == {"cache"}
    assert "Learned vs limit" in (small / "report" / "index.html").read_text()
