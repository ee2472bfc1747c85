"""Evolution with the optimal fitness (real time-optimal solves on circle, the stand-in trainer for the
PPO verdict): fitness and tie-break from the solve, children warm-started from their parents' flights,
the worst fitness with its reason for bodies that cannot be solved, local pool and Ray equal to an
inline run, kill -9 + resume equal to an uninterrupted run, the config field and its defaults."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from test_evolution_run import TESTS, _cli_process, _recorded, _wait_for_trainings, invoke, show_json

from hexsitl.cli.main import cli
from hexsitl.errors import ConfigError
from hexsitl.evolution.config import OPTIMAL_EVALUATOR, PRESETS, EvolutionConfig, ExecutionConfig, Fitness
from hexsitl.evolution.optimal_fitness import WARM_FILE, load_warm, score, solve_and_score
from hexsitl.evolution.results import export_best, summarise
from hexsitl.evolution.runner import evolve
from hexsitl.evolution.store import RunStore
from hexsitl.evolution.task import IndividualTask
from hexsitl.models.airframe import Airframe
from hexsitl.models.genome import random_genome
from hexsitl.models.hover import hover
from hexsitl.optimal import OptimalResult, solve_optimal
from hexsitl.tracks import Track

#: tiny: 2 + 2 bodies for 1 generation around the hexacopter (solves of about 1 CPU-s each), the
#: PPO verdict by the stand-in trainer with 2 fresh seeds
CONFIG = EvolutionConfig(track="circle", fitness="optimal", mu=2, lambda_=2, generations=1, steps=100,
                         fresh_seeds=2, fresh_initial_best=True, seed=3, init="around:hexacopter",
                         evaluator="test_evolution_standin:evaluate")
CLI = ["--track", "circle", "--fitness", "optimal", "--mu", "2", "--lambda", "2", "--generations", "1",
       "--steps", "100", "--verdict-repeats", "2", "--seed", "3", "--init", "around:hexacopter",
       "--evaluator", "test_evolution_standin:evaluate"]
SOLVES = 2 + 1 + 2  # bodies + the in-run baseline
TRAININGS = SOLVES + 3 * 2


def _files(run: Path) -> dict[str, bytes]:
    """Every artefact of a run but its store and lock: {relative path: bytes}."""
    return {p.relative_to(run).as_posix(): p.read_bytes() for p in sorted(run.rglob("*"))
            if p.is_file() and "sqlite" not in p.name and p.name != "run.lock"}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    run = tmp_path_factory.mktemp("optimal") / "run"
    evolve(CONFIG, run, ExecutionConfig(backend="inline"))
    return run, summarise(run)


def test_the_search_scores_bodies_by_their_optimal_flight_and_warm_starts_children(reference):
    run, s = reference
    assert s["status"] == "finished" and s["progress"]["trainings_done"] == TRAININGS
    with RunStore.open(run) as store:
        rows = {t.key: t for t in store.trainings()}
        bodies = {r.id: r for r in store.individuals()}
    track = Track.load(run / "track.toml")
    for key, t in rows.items():
        if t.kind not in ("individual", "baseline"):
            continue  # the verdict's trainings, below
        info = t.extra["optimal"]
        assert t.steps == 0 and t.model_path is None and info["converged"]  # solved, nothing trained
        assert t.fitness == info["fitness"] and t.extra["secondary"] == -info["total_time"]
        assert json.loads((run / key / "optimal.json").read_text())["fitness"] == info["fitness"]
        assert (run / key / "trajectory.csv").is_file() and (run / key / WARM_FILE).is_file()
    # the hexacopter's optimal fitness is the solver's own answer for it
    hexa = solve_optimal(Airframe.load("hexacopter"), track, "paper")
    assert rows["baseline/0"].fitness == hexa.fitness and rows["baseline/0"].extra["secondary"] == -hexa.total_time
    # each child's solve started from its parent's flight, which it read from the parent's folder
    children = [r for r in bodies.values() if r.parent is not None]
    assert children
    for child in children:
        t = rows[f"ind/{child.id:05d}"]
        assert t.extra["warm_start"] and t.extra["warm_from"] == f"ind/{child.parent:05d}"
        assert json.loads((run / t.key / "optimal.json").read_text())["warm_from"] == t.extra["warm_from"]
        # and the solve is the solver's, from that same start
        again = solve_optimal(Airframe.from_genome(child.genome, "5in", name=f"ind{child.id:05d}"), track, "paper",
                              warm=load_warm(run / t.extra["warm_from"] / WARM_FILE, "p", track.name, "paper"))
        assert again.fitness == t.fitness and -again.total_time == t.extra["secondary"]
    # selection: gates first, then the shorter flight (larger secondary), then the younger body
    inds = {i["id"]: i for i in s["individuals"]}
    for g in s["generations"]:
        keys = [(inds[i]["fitness"], inds[i]["secondary"]) for i in g["population"]]
        assert keys == sorted(keys, reverse=True)
        assert all(inds[i]["optimal"]["converged"] for i in g["population"])
    # the verdict: cold PPO retrainings (the run's trainer) of the final best, generation 0's best and the baseline
    fresh = [t for t in rows.values() if t.kind.startswith("fresh")]
    assert len(fresh) == 6 and all("optimal" not in t.extra and t.steps > 0 for t in fresh)
    assert {t.individual for t in fresh if t.kind == "fresh-best"} == {s["best_individual"]}
    assert {t.individual for t in fresh if t.kind == "fresh-first"} == {s["generations"][0]["population"][0]}


def test_runs_best_of_an_optimal_run_exports_the_best_verdict_retraining(reference, tmp_path):
    run, s = reference
    out = export_best(run, tmp_path / "best")
    info = json.loads((out / "evolution.json").read_text())
    verdict = s["fresh"]["best"]["fitness"]
    assert info["individual"] == s["best_individual"] and info["fitness"] == max(verdict)
    assert info["training"] == f"fresh-best/{verdict.index(max(verdict))}"
    assert (out / "model.zip").read_bytes().startswith(b"policy fresh-best/")
    text = " ".join(invoke("runs", "show", run).split())  # as one line: rich wraps to the terminal
    assert "fitness optimal" in text and "optimal gates" in text and "PPO gates" in text


def test_the_local_pool_gives_the_inline_result(tmp_path, reference):
    run = tmp_path / "run"
    invoke("evolve", *CLI, "--workers", "2", "--quiet", "--out", run)
    assert show_json(run) == reference[1]
    assert _files(run) == _files(reference[0])  # solves, trajectories and warm starts bit for bit


def test_ray_gives_the_inline_result_with_the_parents_flight_shipped(tmp_path, reference, monkeypatch):
    ray = pytest.importorskip("ray")
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")]))
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        run = evolve(CONFIG, tmp_path / "run", ExecutionConfig(backend="ray"))
    finally:
        ray.shutdown()
    assert summarise(run) == reference[1]
    assert _files(run) == _files(reference[0])


def test_kill_9_then_resume_equals_an_uninterrupted_run(tmp_path, reference):
    run = tmp_path / "run"
    # the verdict's stand-in trainings take 0.5 s each here, so the run cannot finish before the kill
    # (on an idle machine generation 1's warm-started solves take well under 0.3 s)
    proc = _cli_process(["evolve", *CLI, "--workers", "2", "--quiet", "--out", run], HEXSITL_STANDIN_SLEEP="0.5")
    _wait_for_trainings(run, 3, proc, timeout=120)  # generation 0 and the baseline recorded
    time.sleep(0.3)  # into generation 1's (warm-started) solves or the verdict
    proc.kill()
    proc.wait(timeout=10)
    assert 3 <= len(_recorded(run)) < TRAININGS
    proc = _cli_process(["evolve", "--resume", run, "--workers", "2", "--quiet"])
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert show_json(run) == reference[1]
    assert _files(run) == _files(reference[0])


def test_a_search_resumed_on_another_numeric_stack_is_refused(tmp_path, reference):
    """IPOPT's optima move with the CasADi build: a search that started on one stack does not
    go on under another (one line, exit 2, nothing lost); once the search is done, it resumes."""
    from hexsitl.evolution.runner import run as drive
    from hexsitl.evolution.runner import start_run
    from hexsitl.optimal.stack import solver_stack

    run = tmp_path / "run"
    store = start_run(run, CONFIG)
    assert store.meta("stack") == solver_stack()  # recorded at the start
    store.set_meta("stack", {"casadi": "3.0.0", "numpy": solver_stack()["numpy"]})
    store.close()
    proc = _cli_process(["evolve", "--resume", run, "--quiet"])
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 2 and len(err.strip().splitlines()) == 1, err
    assert "started on casadi 3.0.0" in err and f"this environment has casadi {solver_stack()['casadi']}" in err
    assert len(_recorded(run)) == 0 and not list(run.glob("ind/*"))  # nothing ran, nothing lost
    # a search that had finished (only the PPO verdict left) resumes on any stack
    other = tmp_path / "other"
    evolve(CONFIG, other, ExecutionConfig(backend="inline"))
    with RunStore.open(other, readonly=False) as st:
        st.set_meta("stack", {"casadi": "3.0.0", "numpy": "1.0"})
        st.set_meta("status", "interrupted")
    drive(other, ExecutionConfig(backend="inline"))


def test_the_stack_check_allows_only_a_finished_search():
    """_check_solver_stack's rule on a store stand-in: refused while any generation of the search is
    left (the last one included), allowed once generation G is recorded (only the verdict left)."""
    from hexsitl.errors import RunStoreError
    from hexsitl.evolution.runner import _check_solver_stack
    from hexsitl.optimal.stack import solver_stack

    class Store:
        run_dir, config = Path("run"), CONFIG

        def __init__(self, stack, generations):
            self.stack, self.n = stack, generations

        def meta(self, key):
            assert key == "stack"
            return self.stack

        def generations(self):
            return [object()] * self.n

    other = {"casadi": "3.0.0", "numpy": "1.0"}
    for done in range(CONFIG.generations + 1):  # generations 0 .. G-1 recorded: the search goes on
        with pytest.raises(RunStoreError, match="started on casadi 3.0.0"):
            _check_solver_stack(Store(other, done))
    _check_solver_stack(Store(other, CONFIG.generations + 1))  # 0 .. G recorded: finished
    _check_solver_stack(Store(solver_stack(), 0))  # the same stack
    _check_solver_stack(Store(None, 0))  # a run from before stacks were kept


def _task(tmp_path, genome, key="ind/00000") -> IndividualTask:
    out = tmp_path / key
    out.mkdir(parents=True)
    return IndividualTask(key=key, kind="individual", individual=0,
                          genome=tuple(tuple(float(v) for v in a) for a in genome), propeller="5in",
                          name="body", seed=0, steps=1, physics="paper", threads=1,
                          track_toml=Track.load("circle").to_toml(), out_dir=str(out))


def test_a_body_that_cannot_hover_gets_the_worst_fitness_and_its_reason(tmp_path):
    g = random_genome(np.random.default_rng(0), 6)
    assert not hover(Airframe.from_genome(g, "5in")).feasible  # (a hover test plugin may let it through)
    outcome = solve_and_score(_task(tmp_path, g))
    info = outcome.extra["optimal"]
    assert outcome.fitness == 0.0 and outcome.extra["secondary"] is None and not info["converged"]
    assert info["reason"].startswith("HoverError") and "hover" in info["reason"]
    assert json.loads((tmp_path / "ind/00000/optimal.json").read_text())["reason"] == info["reason"]
    assert not (tmp_path / "ind/00000" / WARM_FILE).exists()


def test_an_unconverged_solve_scores_the_worst_and_a_converged_one_gates_then_time():
    unconverged = OptimalResult(body="b", track="circle", physics="paper", laps=1, steady=True, converged=False,
                                status="Infeasible_Problem_Detected", reason="minimum time: IPOPT returned "
                                "Infeasible_Problem_Detected", stages=(), build_seconds=0.0, solve_seconds=0.0,
                                fitness=None, total_time=None)
    assert score(unconverged) == (0.0, None) and score(None) == (0.0, None)
    solved = solve_optimal(Airframe.load("hexacopter"), Track.load("circle"), "paper")
    assert score(solved) == (float(solved.fitness), -solved.total_time) and solved.fitness > 0


def test_the_fitness_field_its_defaults_and_refusals(tmp_path):
    assert EvolutionConfig().fitness == "ppo" and not EvolutionConfig().optimal
    assert Fitness.parse("optimal") is Fitness.OPTIMAL
    with pytest.raises(ConfigError, match="unknown fitness 'gates'"):
        EvolutionConfig(fitness="gates")
    with pytest.raises(ConfigError, match="inherit"):
        EvolutionConfig(fitness="optimal", inherit=True)
    with pytest.raises(ConfigError, match="repeats"):
        EvolutionConfig(fitness="optimal", repeats=2)
    # a config saved before the field existed loads as the paper's PPO fitness
    path = tmp_path / "old.toml"
    EvolutionConfig(seed=4).save(path)
    path.write_text("\n".join(ln for ln in path.read_text().splitlines() if not ln.startswith("fitness")))
    assert EvolutionConfig.load(path).fitness == "ppo" and EvolutionConfig.load(path).seed == 4
    # fitness optimal: K >= 10 verdict seeds with generation 0's best, unless given; PPO keeps its defaults
    quick = EvolutionConfig.preset_config("quick", fitness="optimal")
    assert quick.fresh_seeds == 10 and quick.fresh_initial_best and quick.mu == 4
    assert EvolutionConfig.preset_config("quick", fitness="optimal", fresh_seeds=4).fresh_seeds == 4
    assert EvolutionConfig.preset_config("quick").fresh_seeds == 3
    opt = PRESETS["optimal"]
    assert (opt.fitness, opt.mu, opt.lambda_, opt.generations, opt.fresh_seeds, opt.fresh_initial_best) == \
        ("optimal", 8, 8, 20, 10, True)
    assert opt.total_steps == 3 * 10 * opt.steps  # only the verdict trains
    # the CLI saves it with the run, and the search's tasks name the solver
    run = tmp_path / "run"
    invoke("evolve", *CLI, "--generations", "0", "--verdict-repeats", "0", "--backend", "inline", "--quiet",
           "--out", run)
    assert EvolutionConfig.load(run / "config.toml").fitness == "optimal"
    with RunStore.open(run) as store:
        assert store.config.fitness == "optimal" and store.config.fresh_seeds == 0
    refused = CliRunner().invoke(cli, ["evolve", "--resume", str(run), "--fitness", "ppo"])
    assert refused.exit_code != 0 and "--fitness cannot change on --resume" in str(refused.exception)
    assert OPTIMAL_EVALUATOR == "hexsitl.evolution.optimal_fitness:solve_and_score"


class _Hovers:
    """A hover-test plugin's verdict: feasible, whatever the body (so the solver meets bodies that cannot hover)."""

    feasible = True

    def to_dict(self) -> dict:
        return {"feasible": True}


def always_hovers(airframe, mode: str = "free") -> _Hovers:
    """Hover-test plugin that lets every body through."""
    return _Hovers()


def test_a_body_the_solver_refuses_scores_zero_in_a_run_and_its_child_solves_cold(tmp_path):
    from hexsitl.evolution.population import draw_initial

    base = EvolutionConfig(track="circle", fitness="optimal", mu=1, lambda_=1, generations=1, fresh_seeds=0,
                           baseline_replicates=0, hover_test="test_evolution_optimal:always_hovers",
                           evaluator="test_evolution_standin:evaluate")
    # the first run seed whose initial body cannot hover (the plugin lets it through)
    seed = next(s for s in range(50) if not hover(Airframe.from_genome(
        draw_initial(base.replace(seed=s), 0, always_hovers).genome, "5in")).feasible)
    run = evolve(base.replace(seed=seed), tmp_path / "run", ExecutionConfig(backend="inline"))
    with RunStore.open(run) as store:
        rows = {t.individual: t for t in store.trainings("individual")}
        bodies = {r.id: r for r in store.individuals()}
    refused = rows[0].extra
    assert rows[0].trained and rows[0].fitness == 0.0 and refused["secondary"] is None
    assert not refused["optimal"]["converged"] and refused["optimal"]["reason"].startswith("HoverError")
    assert bodies[1].parent == 0 and not rows[1].extra["warm_start"]  # no flight to start from: cold
    child = rows[1].extra["optimal"]
    if hover(Airframe.from_genome(bodies[1].genome, "5in")).feasible:
        assert child["converged"] == (rows[1].fitness > 0)
    else:
        assert child["reason"].startswith("HoverError") and rows[1].fitness == 0.0
    s = summarise(run)
    assert s["individuals"][0]["optimal"]["reason"] == refused["optimal"]["reason"]


def test_an_outcome_solved_on_another_stack_is_refused_before_it_is_recorded():
    """A Ray worker with another CasADi build: its solve would mix two solvers in one search."""
    from types import SimpleNamespace

    from hexsitl.errors import RunStoreError
    from hexsitl.evolution.runner import _check_outcome_stack
    from hexsitl.optimal.stack import solver_stack

    class Store:
        def meta(self, key):
            assert key == "stack"
            return {"casadi": solver_stack()["casadi"], "numpy": solver_stack()["numpy"]}  # an older run's keys

    def outcome(stack):
        return SimpleNamespace(extra={"optimal": {"fitness": 50, "stack": stack}})

    _check_outcome_stack(Store(), "ind/00001", outcome(solver_stack()))
    _check_outcome_stack(Store(), "ind/00001", SimpleNamespace(extra={}))  # a PPO training: no solve
    with pytest.raises(RunStoreError, match="ind/00001 was solved on"):
        _check_outcome_stack(Store(), "ind/00001", outcome({**solver_stack(), "casadi": "3.0.0"}))
