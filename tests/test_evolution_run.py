"""End-to-end tests of evolution runs through the CLI with the stand-in trainer: the algorithm's
invariants, equal summaries for equal seeds, kill -9 / Ctrl-C and resume, failures, Ray equals local."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from hexsitl.cli.main import cli
from hexsitl.evolution.config import EvolutionConfig, ExecutionConfig
from hexsitl.evolution.results import summarise
from hexsitl.evolution.runner import evolve
from hexsitl.evolution.store import RunStore
from hexsitl.models.airframe import Airframe, motor_geometry
from hexsitl.models.collision import overlapping_pairs
from hexsitl.models.genome import GENES

TESTS = Path(__file__).resolve().parent
STANDIN = ["--evaluator", "test_evolution_standin:evaluate", "--hover-test", "test_evolution_standin:hover"]
TINY = ["--track", "circle", "--mu", "4", "--lambda", "4", "--generations", "2", "--steps", "100",
        "--fresh-seeds", "2", "--seed", "5", *STANDIN]
CONFIG = EvolutionConfig(track="circle", mu=4, lambda_=4, generations=2, steps=100, fresh_seeds=2,
                         seed=5, evaluator="test_evolution_standin:evaluate",
                         hover_test="test_evolution_standin:hover")

INHERIT = CONFIG.replace(inherit=True, inherit_steps=40, fresh_initial_best=True, generations=3)
INHERIT_CLI = [*TINY[:TINY.index("--generations")], "--generations", "3",
               *TINY[TINY.index("--generations") + 2:], "--inherit", "--inherit-steps", "40",
               "--set", "fresh_initial_best=true"]


def invoke(*args):
    result = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return result.output


def show_json(run):
    return json.loads(invoke("runs", "show", run, "--json"))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted run of CONFIG (inline backend) and its summary."""
    run = tmp_path_factory.mktemp("reference") / "run"
    evolve(CONFIG, run, ExecutionConfig(backend="inline"))
    return run, summarise(run)


def test_tiny_evolution_end_to_end_through_the_cli(tmp_path, reference):
    run = tmp_path / "run"
    out = invoke("evolve", *TINY, "--workers", "2", "--quiet", "--out", run)
    assert "best       individual" in out and "hexsitl runs show" in out
    s = show_json(run)
    for key in ("generations", "individuals", "best_fitness", "best_genome", "baseline_fitness", "fresh",
                "progress"):
        assert key in s
    assert s == reference[1]  # the local pool (2 workers) gives what the inline backend gives
    assert s["progress"] == {"trainings_done": 17, "trainings_total": 17, "generations_done": 2,
                             "generations_total": 2, "finished": True}
    assert len(s["generations"]) == 3 and len(s["individuals"]) == 4 + 2 * 4
    inds = {i["id"]: i for i in s["individuals"]}
    with RunStore.open(run) as store:
        records = {r.id: r for r in store.individuals()}
        assert store.config == CONFIG
    for i in inds.values():  # every body is collision-free
        assert not overlapping_pairs(motor_geometry(np.array(i["genome"]))[0], 0.127)
        if i["generation"] == 0:
            assert i["parent"] is None and i["hover_feasible"]
    previous = None
    for g in s["generations"]:
        pop = g["population"]
        assert [inds[k]["fitness"] for k in pop] == g["fitness"]
        assert g["fitness"] == sorted(g["fitness"], reverse=True)
        assert g["best_fitness"] == max(g["fitness"]) and g["mean_fitness"] == pytest.approx(np.mean(g["fitness"]))
        if previous is not None:  # truncation: the best mu of parents + offspring
            born = [k for k, i in inds.items() if i["generation"] == g["generation"]]
            pool = previous["population"] + born
            assert sorted(inds[k]["fitness"] for k in pop) == sorted(inds[k]["fitness"] for k in pool)[-4:]
            for k in born:  # offspring: one mutation of a parent, then the repair
                parent = records[inds[k]["parent"]]
                assert parent.id in previous["population"]
                m = records[k].mutation
                assert parent.genome[m["arm"], GENES.index(m["gene"])] == m["old"]
                changed = {(a, b) for a, b in np.argwhere(records[k].genome != parent.genome)}
                allowed = {(m["arm"], GENES.index(m["gene"]))} | {
                    (mv["arm"], GENES.index(mv["gene"])) for mv in records[k].repair}
                assert changed <= allowed
        previous = g
    last = s["generations"][-1]
    assert s["best_individual"] == last["population"][0] and s["best_fitness"] == last["fitness"][0]
    assert s["baseline"]["name"] == "hexacopter" and s["baseline_fitness"] == s["baseline"]["fitness"][0]
    assert len(s["fresh"]["seeds"]) == 2 and len(s["fresh"]["best"]["fitness"]) == 2
    assert len(s["fresh"]["baseline"]["fitness"]) == 2
    assert all(i["dynamics"]["max_reward"] is not None for i in inds.values())
    # runs best: the body and its policy as a training folder
    best = tmp_path / "best"
    invoke("runs", "best", run, "--out", best)
    body = Airframe.load(best / "airframe.toml")
    assert np.array_equal(body.genome, np.array(s["best_genome"]))
    assert (best / "model.zip").read_bytes().startswith(b"policy ind/")
    assert json.loads((best / "evolution.json").read_text())["individual"] == s["best_individual"]
    # the human-readable summary renders
    text = invoke("runs", "show", run, "--timings")
    assert "progress  17/17 trainings, 2/2 generations" in text and "baseline  hexacopter" in text


def test_same_seed_gives_equal_summaries_and_another_seed_does_not(tmp_path, reference):
    a, b = tmp_path / "a", tmp_path / "b"
    invoke("evolve", *TINY, "--backend", "inline", "--quiet", "--out", a)
    invoke("evolve", *[x if x != "5" else "6" for x in TINY], "--backend", "inline", "--quiet", "--out", b)
    assert show_json(a) == reference[1]
    assert show_json(b)["best_genome"] != reference[1]["best_genome"]


def _cli_process(args, **env):
    environment = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")]),
                   **env}
    # SIGINT back to its default: a shell that starts CI in the background ignores it, and a
    # process that inherits an ignored SIGINT never sees Ctrl-C
    return subprocess.Popen([sys.executable, "-m", "hexsitl", *map(str, args)], env=environment,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _wait_for_trainings(run, count, proc, timeout=60.0):
    """Poll the store (a concurrent reader) until `count` trainings are recorded."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        assert proc.poll() is None, proc.communicate()
        if (run / "run.sqlite").exists():
            try:
                with RunStore.open(run) as store:
                    if len(store.training_keys()) >= count:
                        return store.training_keys()
            except Exception:
                pass  # the store is being created
        time.sleep(0.05)
    raise AssertionError(f"{count} trainings not recorded within {timeout} s")


def _started(log: Path) -> list[tuple[str, int]]:
    lines = [ln.split() for ln in log.read_text().splitlines()]
    return [(key, int(pid)) for word, key, pid in lines if word == "start"]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is dead too
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def _recorded(run) -> set[str]:
    with RunStore.open(run) as store:
        return store.training_keys()


def test_ctrl_c_and_kill_9_then_resume_equals_an_uninterrupted_run(tmp_path, reference):
    run, log = tmp_path / "run", tmp_path / "trainings.log"
    env = dict(HEXSITL_STANDIN_SLEEP="0.4", HEXSITL_STANDIN_LOG=str(log))
    # 1. Ctrl-C during the initial population: clean stop, exit 130, a hint to resume
    proc = _cli_process(["evolve", *TINY, "--workers", "2", "--quiet", "--out", run], **env)
    _wait_for_trainings(run, 2, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert f"hexsitl evolve --resume {run}" in err
    stops = [(_recorded(run), len(_started(log)))]
    # 2. resume, then kill -9 in the middle of generation 1
    proc = _cli_process(["evolve", "--resume", run, "--workers", "2", "--quiet"], **env)
    _wait_for_trainings(run, 7, proc)
    time.sleep(0.2)  # let the workers get into their next (half-written) trainings
    proc.kill()
    proc.wait(timeout=10)
    stops.append((_recorded(run), len(_started(log))))
    with RunStore.open(run) as store:
        assert store.meta("status") == "running"  # killed: nobody could mark it
    workers = {pid for _, pid in _started(log)}
    deadline = time.monotonic() + 10
    while any(_alive(p) for p in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(_alive(p) for p in workers), "workers outlived their killed parent"
    # 3. resume to the end (no sleeping): the result equals the uninterrupted run
    proc = _cli_process(["evolve", "--resume", run, "--workers", "2", "--quiet"], HEXSITL_STANDIN_LOG=str(log))
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert show_json(run) == reference[1]
    starts = [key for key, _ in _started(log)]
    for recorded, position in stops:  # what was recorded at a stop never ran again
        assert 2 <= len(recorded) < 17
        assert not recorded & set(starts[position:])
    assert set(starts) == _recorded(run)
    assert len(starts) > 17  # the trainings in flight at each stop restarted
    for key in ("ind/00000", "ind/00006", "baseline/0", "fresh-best/1"):  # no half-written artefact left
        assert (run / key / "model.zip").read_bytes().startswith(b"policy ")
    with RunStore.open(run) as store:
        outcomes = [s["outcome"] for s in store.sessions()]
    assert outcomes == ["interrupted", None, "finished"]


def test_a_failing_training_stops_the_run_with_one_line_and_resume_finishes(tmp_path, reference):
    run = tmp_path / "run"
    proc = _cli_process(["evolve", *TINY, "--backend", "inline", "--quiet", "--out", run],
                        HEXSITL_STANDIN_FAIL="ind/00005")
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 2
    [line] = err.strip().splitlines()  # one line, naming the training, the error and where
    assert line.startswith("error: training ind/00005 failed: RuntimeError: stand-in told to fail "
                           "on ind/00005 (test_evolution_standin.py:")
    with RunStore.open(run) as store:
        assert store.meta("status") == "failed" and "ind/00005" not in store.training_keys()
    proc = _cli_process(["evolve", "--resume", run, "--backend", "inline", "--quiet"])
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert show_json(run) == reference[1]


def test_offspring_failing_the_hover_test_get_fitness_zero_untrained(tmp_path):
    cfg = CONFIG.replace(hover_test="test_evolution_standin:hover_lottery", generations=3)
    run = evolve(cfg, tmp_path / "run", ExecutionConfig(backend="inline"))
    with RunStore.open(run) as store:
        bodies = {r.id: r for r in store.individuals()}
        trainings = {t.individual: t for t in store.trainings("individual")}
    infeasible = [i for i, r in bodies.items() if not r.feasible]
    assert infeasible and all(bodies[i].generation > 0 for i in infeasible)
    for i in infeasible:
        t = trainings[i]
        assert not t.trained and t.fitness == 0.0 and t.out_dir is None
        assert not (run / f"ind/{i:05d}").exists()
    cfg2 = cfg.replace(train_infeasible=True)
    run2 = evolve(cfg2, tmp_path / "run2", ExecutionConfig(backend="inline"))
    with RunStore.open(run2) as store:
        assert all(t.trained for t in store.trainings())


def test_resume_refuses_result_options_and_out_refuses_an_existing_run(tmp_path, reference):
    run = reference[0]
    result = CliRunner().invoke(cli, ["evolve", "--resume", str(run), "--steps", "5"])
    assert result.exit_code != 0 and "--steps cannot change on --resume" in str(result.exception)
    result = CliRunner().invoke(cli, ["evolve", *TINY, "--out", str(run)])
    assert "already holds a run" in str(result.exception)
    result = CliRunner().invoke(cli, ["evolve", *TINY])
    assert "exactly one of --out RUN" in str(result.exception)
    invoke("evolve", "--resume", run, "--quiet")  # a finished run: nothing to do
    assert summarise(run) == reference[1]


def test_ray_backend_equals_local(tmp_path, reference, inherit_reference, monkeypatch):
    """Ray (one local instance for both runs) gives the local result, with inheritance too: the
    parent's policy folder is shipped to the worker."""
    ray = pytest.importorskip("ray")
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")]))
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        run = evolve(CONFIG, tmp_path / "run", ExecutionConfig(backend="ray"))
        warm = evolve(INHERIT, tmp_path / "warm", ExecutionConfig(backend="ray"))
    finally:
        ray.shutdown()
    assert summarise(warm) == inherit_reference[1]
    for i in inherit_reference[1]["individuals"]:
        assert ((warm / i["out_dir"] / "model.zip").read_bytes()
                == (inherit_reference[0] / i["out_dir"] / "model.zip").read_bytes())
    assert summarise(run) == reference[1]
    files = sorted(p.relative_to(run).as_posix() for p in run.rglob("*") if p.is_file() and "sqlite" not in p.name)
    ref_files = sorted(p.relative_to(reference[0]).as_posix() for p in reference[0].rglob("*")
                       if p.is_file() and "sqlite" not in p.name)
    assert files == ref_files
    assert (run / "ind/00003/model.zip").read_bytes() == (reference[0] / "ind/00003/model.zip").read_bytes()


def test_every_knob_is_settable_from_the_cli_and_saved(tmp_path):
    run = tmp_path / "run"
    invoke("evolve", "--preset", "paper", "--task", "figure8", "--mu", "2", "--lambda", "1",
           "--generations", "0", "--steps", "100", "--fresh-seeds", "0", *STANDIN, "--backend", "inline",
           "--set", "mutation_sigma=0.1", "--set", "crash_means_zero=true", "--set", "baseline_replicates=2",
           "--set", "train_options.n_envs=64", "--quiet", "--out", run)
    cfg = EvolutionConfig.load(run / "config.toml")
    assert cfg == RunStore.open(run).config
    assert (cfg.preset, cfg.track, cfg.mu, cfg.lambda_, cfg.steps) == ("paper", "figure8", 2, 1, 100)
    assert cfg.mutation_sigma == 0.1 and cfg.crash_means_zero and cfg.baseline_replicates == 2
    assert cfg.train_options_dict == {"n_envs": 64}
    s = summarise(run)
    assert len(s["baseline"]["fitness"]) == 2
    assert s["baseline_fitness"] == pytest.approx(np.mean(s["baseline"]["fitness"]))
    assert s["fresh"] == {"seeds": [], "best": {"individual": s["best_individual"], "fitness": [],
                                                "mean": None, "trained": []},
                          "baseline": {"fitness": [], "mean": None, "trained": []},
                          "initial_best": {"individual": s["best_individual"], "fitness": [],
                                           "mean": None, "trained": []}}


def test_a_run_that_has_not_trained_yet_can_be_inspected(tmp_path):
    from hexsitl.errors import RunStoreError
    from hexsitl.evolution.results import export_best
    from hexsitl.evolution.runner import start_run

    start_run(tmp_path / "run", CONFIG).close()
    s = show_json(tmp_path / "run")
    assert s["status"] == "created" and s["best_fitness"] is None and s["generations"] == []
    assert s["progress"]["trainings_done"] == 0
    assert "progress  0/17 trainings" in invoke("runs", "show", tmp_path / "run")
    with pytest.raises(RunStoreError, match="no generation finished yet"):
        export_best(tmp_path / "run", tmp_path / "best")


def test_config_file_start_and_help(tmp_path):
    path = CONFIG.replace(generations=0, fresh_seeds=0, seed=9).save(tmp_path / "evo.toml")
    invoke("evolve", "--config", path, "--backend", "inline", "--quiet", "--out", tmp_path / "run")
    assert RunStore.open(tmp_path / "run").config == EvolutionConfig.load(path)
    result = CliRunner().invoke(cli, ["evolve", "--config", str(path), "--preset", "quick", "--out",
                                      str(tmp_path / "other")])
    assert "give --preset or --config, not both" in str(result.exception)
    top = invoke("--help")
    assert "evolve" in top and "runs" in top
    assert "--resume" in invoke("evolve", "--help") and "--json" in invoke("runs", "show", "--help")


def test_one_writer_per_run(tmp_path):
    import fcntl

    from hexsitl.errors import RunStoreError
    from hexsitl.evolution.runner import run as drive
    from hexsitl.evolution.runner import start_run

    start_run(tmp_path / "run", CONFIG).close()
    with open(tmp_path / "run" / "run.lock", "a+") as held:  # another process holds the run
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(RunStoreError, match="being run by another process"):
            drive(tmp_path / "run", ExecutionConfig(backend="inline"))
    drive(tmp_path / "run", ExecutionConfig(backend="inline"))  # released: it runs
    assert summarise(tmp_path / "run")["progress"]["finished"]


# -- warm-start inheritance, tie-breaks, the initial population's best ----------------------------
@pytest.fixture(scope="module")
def inherit_reference(tmp_path_factory):
    run = tmp_path_factory.mktemp("inherit") / "run"
    evolve(INHERIT, run, ExecutionConfig(backend="inline"))
    return run, summarise(run)


def test_inheritance_warm_starts_offspring_from_their_parents_policy_and_nothing_else(inherit_reference):
    run, s = inherit_reference
    inds = {i["id"]: i for i in s["individuals"]}
    with RunStore.open(run) as store:
        assert store.config == INHERIT and store.config.inherit
        trainings = {t.key: t for t in store.trainings()}
    offspring = [i for i in inds.values() if i["generation"] > 0]
    assert offspring
    for i in inds.values():
        t = trainings[f"ind/{i['id']:05d}"]
        if i["generation"] == 0:
            assert not i["warm_start"] and i["warm_from"] is None and t.extra["task_steps"] == 100
            continue
        parent = f"ind/{i['parent']:05d}"
        assert i["warm_start"] and i["warm_from"] == parent and t.extra["task_steps"] == 40
        # the child's policy is built on its parent's kept policy file, byte for byte
        mine = (run / i["out_dir"] / "model.zip").read_bytes()
        assert mine.endswith(b" warm from " + (run / inds[i["parent"]]["out_dir"] / "model.zip").read_bytes())
    for key, t in trainings.items():  # the baseline and every fresh-seed claim train cold at the cold budget
        if not key.startswith("ind/"):
            assert not t.extra["warm_start"] and t.extra["task_steps"] == 100, key


def test_fresh_retraining_of_generation_zeros_best_uses_the_same_fresh_seeds(inherit_reference):
    run, s = inherit_reference
    first = s["fresh"]["initial_best"]
    assert first["individual"] == s["generations"][0]["population"][0]
    with RunStore.open(run) as store:
        rows = {t.key: t for t in store.trainings()}
    if first["individual"] == s["best_individual"]:
        assert first["fitness"] == []  # the same body: nothing more to test
    else:
        assert len(first["fitness"]) == 2
        for r in range(2):
            assert rows[f"fresh-first/{r}"].seed == rows[f"fresh-best/{r}"].seed == s["fresh"]["seeds"][r]
            assert rows[f"fresh-first/{r}"].individual == first["individual"]
    assert s["progress"]["trainings_total"] == 4 + 1 + 3 * 4 + 3 * 2


def test_truncation_and_tournaments_use_the_secondary_score_in_a_run(inherit_reference):
    run, s = inherit_reference
    inds = {i["id"]: i for i in s["individuals"]}
    for g in s["generations"]:
        keys = [(inds[i]["fitness"], inds[i]["secondary"]) for i in g["population"]]
        assert keys == sorted(keys, reverse=True)  # best first: gates, then the secondary score


def test_kill_9_then_resume_with_inheritance_equals_an_uninterrupted_run(tmp_path, inherit_reference):
    run, log = tmp_path / "run", tmp_path / "trainings.log"
    env = dict(HEXSITL_STANDIN_SLEEP="0.3", HEXSITL_STANDIN_LOG=str(log))
    proc = _cli_process(["evolve", *INHERIT_CLI, "--workers", "2", "--quiet", "--out", run], **env)
    _wait_for_trainings(run, 9, proc)  # inside generation 1 or 2: warm-started children recorded
    time.sleep(0.2)
    proc.kill()
    proc.wait(timeout=10)
    assert 9 <= len(_recorded(run)) < 23
    proc = _cli_process(["evolve", "--resume", run, "--workers", "2", "--quiet"])
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert show_json(run) == inherit_reference[1]
    for i in inherit_reference[1]["individuals"]:
        assert ((run / i["out_dir"] / "model.zip").read_bytes()
                == (inherit_reference[0] / i["out_dir"] / "model.zip").read_bytes())


def test_init_around_an_airframe_starts_from_its_mutants(tmp_path):
    cfg = CONFIG.replace(init="around:hexacopter", init_mutations=2, generations=0, fresh_seeds=0)
    run = evolve(cfg, tmp_path / "run", ExecutionConfig(backend="inline"))
    hexa = Airframe.load("hexacopter").genome
    with RunStore.open(run) as store:
        bodies = store.individuals(0)
    assert len(bodies) == 4 and sum(not np.allclose(b.genome, hexa) for b in bodies) >= 3
    for b in bodies:
        changes = b.mutation["mutations"]
        assert len(changes) == 2 and b.parent is None
        changed = {(c["arm"], GENES.index(c["gene"])) for c in changes} | {
            (m["arm"], GENES.index(m["gene"])) for m in b.repair}
        diff = {(int(a), int(k)) for a, k in zip(*np.nonzero(~np.isclose(b.genome, hexa)))}
        assert diff <= changed  # only the mutated (or repaired) genes differ (a gene may change back)
    result = CliRunner().invoke(cli, ["evolve", *TINY, "--init", "around:quadcopter", "--out", str(tmp_path / "q")])
    assert result.exit_code != 0 and "4 arms" in str(result.exception)
    result = CliRunner().invoke(cli, ["evolve", *TINY, "--init", "nearby", "--out", str(tmp_path / "n")])
    assert result.exit_code != 0 and "around:AIRFRAME" in str(result.exception)


def test_lab_preset_inheritance_and_repeats_are_settable_from_the_cli_and_saved(tmp_path):
    run = tmp_path / "run"
    invoke("evolve", "--preset", "lab", "--mu", "2", "--lambda", "1", "--generations", "1", "--steps", "100",
           "--fresh-seeds", "1", "--inherit", "--inherit-steps", "30", "--repeats", "2",
           "--init", "around:hexacopter", *STANDIN, "--backend", "inline", "--quiet", "--out", run)
    cfg = EvolutionConfig.load(run / "config.toml")
    assert (cfg.preset, cfg.inherit, cfg.inherit_steps, cfg.repeats, cfg.init) == (
        "lab", True, 30, 2, "around:hexacopter")
    assert cfg.train_options_dict == {"keep_best_every": 1_000_000, "random_gate": 0.75}
    result = CliRunner().invoke(cli, ["evolve", "--resume", str(run), "--no-inherit"])
    assert result.exit_code != 0 and "--inherit cannot change on --resume" in str(result.exception)



@pytest.mark.parametrize("option, spec", [("--evaluator", "os:getcwd"), ("--hover-test", "os.path:join")])
def test_a_plugin_of_the_wrong_kind_is_refused_before_the_run_folder_exists(tmp_path, option, spec):
    from hexsitl.cli.main import main

    args = [a for a in TINY]
    i = args.index(option)
    args[i + 1] = spec
    with pytest.raises(SystemExit) as exit_:
        main(["evolve", *args, "--out", str(tmp_path / "run"), "--quiet"])
    assert exit_.value.code == 2 and not (tmp_path / "run").exists()


def test_init_around_a_file_resumes_from_the_runs_own_copy(tmp_path):
    from hexsitl.evolution.runner import run as drive
    from hexsitl.evolution.runner import start_run

    body = tmp_path / "mine.toml"
    Airframe.load("hexacopter").save(body)
    cfg = CONFIG.replace(init=f"around:{body}", generations=0, fresh_seeds=0)
    start_run(tmp_path / "run", cfg).close()
    assert np.array_equal(Airframe.load(tmp_path / "run" / "init.toml").genome, Airframe.load(body).genome)
    body.unlink()  # the original is gone before generation 0 is drawn: the run's copy is used
    drive(tmp_path / "run", ExecutionConfig(backend="inline"))
    again = evolve(CONFIG.replace(init="around:hexacopter", generations=0, fresh_seeds=0), tmp_path / "b",
                   ExecutionConfig(backend="inline"))
    with RunStore.open(tmp_path / "run") as a, RunStore.open(again) as b:
        assert [r.genome.tolist() for r in a.individuals()] == [r.genome.tolist() for r in b.individuals()]


def test_a_paper_run_from_before_the_inertia_change_is_not_resumed(tmp_path):
    """A run store without the inertia-model record (hexsitl < 0.2.0) would mix two paper inertias."""
    from hexsitl.errors import RunStoreError
    from hexsitl.evolution.runner import STORE_INERTIA_MODELS, resume, start_run

    store = start_run(tmp_path / "run", CONFIG)
    assert store.meta("inertia_model") == STORE_INERTIA_MODELS
    store.set_meta("status", "interrupted")
    with store._transaction() as c:  # as a 0.1.0 store: no record
        c.execute("DELETE FROM meta WHERE key='inertia_model'")
    store.close()
    with pytest.raises(RunStoreError, match="older than 0.2.0.*start a new run"):
        resume(tmp_path / "run", ExecutionConfig(backend="inline"))
    s = show_json(tmp_path / "run")  # the refused resume trained nothing and the run stays readable
    assert s["progress"]["trainings_done"] == 0 and s["status"] == "interrupted"
