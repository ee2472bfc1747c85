"""Tests of PPO training and evaluation on a tiny budget: artefacts, determinism, CLI, bad folders."""

from __future__ import annotations

import csv
import json
import shutil

import numpy as np
import pytest
from click.testing import CliRunner

from hexsitl.cli.main import cli, main
from hexsitl.errors import OutputError, TrainingError
from hexsitl.learning import EvalResult, TrainConfig, evaluate, train
from hexsitl.learning import artifacts as art
from hexsitl.models.airframe import Airframe
from hexsitl.tracks import Track

# 2 rollouts of 16 envs x 64 steps; one epoch of 4 minibatches each
TINY = TrainConfig(steps=2048, n_envs=16, n_steps=64, batch_size=256, n_epochs=1, seed=0, threads=1)
TINY_CLI = ["--steps", "2048", "--n-envs", "16", "--n-steps", "64", "--batch-size", "256", "--epochs", "1",
            "--threads", "1"]
ARTEFACTS = ("model.zip", "normalisation.npz", "config.toml", "airframe.toml", "track.toml", "episodes.csv",
             "summary.json")
CRASH_NAMES = {"out_of_bounds", "nonfinite", "timeout", "finished"}


@pytest.fixture(scope="module")
def run_a(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "a"
    return train("hexacopter", "circle", TINY, out)


def csv_rows(run_dir):
    with open(run_dir / art.EPISODES, newline="") as fh:
        reader = csv.DictReader(fh)
        assert tuple(reader.fieldnames) == art.EPISODE_FIELDS
        return list(reader)


def model_parameters(run_dir) -> dict:
    from stable_baselines3 import PPO

    model = PPO.load(run_dir / art.MODEL, device="cpu")
    return {k: v.numpy().copy() for k, v in model.policy.state_dict().items()}


def test_training_writes_every_artefact(run_a):
    out = run_a.out_dir
    for name in ARTEFACTS:
        assert (out / name).is_file(), name
    assert run_a.steps == 2048
    # the config reproduces the run; airframe and track are the ones trained on
    assert TrainConfig.load(out / art.CONFIG) == TINY
    np.testing.assert_array_equal(Airframe.load(out / art.AIRFRAME).genome, Airframe.load("hexacopter").genome)
    assert Track.load(out / art.TRACK).to_dict() == Track.load("circle").to_dict()
    # normalisation statistics of the 16 observations
    norm = art.Normalisation.load(out / art.NORMALISATION)
    assert norm.mean.shape == (16,) and norm.var.shape == (16,) and norm.clip == 10.0
    assert np.all(norm.var > 0) and np.isfinite(norm.mean).all()
    # policy and value nets: 64-64-64 (16*64+64 + 2*(64*64+64) + 64*6+6 = 9,798 policy parameters)
    params = model_parameters(out)
    n_policy = sum(v.size for k, v in params.items() if k.startswith("mlp_extractor.policy_net")
                   or k.startswith("action_net"))
    assert n_policy == 9798
    # every finished episode, in order
    rows = csv_rows(out)
    assert len(rows) > 0
    steps = [int(r["step"]) for r in rows]
    assert steps == sorted(steps) and all(s % 16 == 0 and 0 < s <= 2048 for s in steps)
    assert all(1 <= int(r["length"]) <= 1200 and int(r["gates"]) >= 0 and r["crash"] in CRASH_NAMES for r in rows)
    np.testing.assert_allclose([float(r["return"]) for r in rows], run_a.episode_rewards)
    np.testing.assert_array_equal(steps, run_a.episode_steps)
    summary = json.loads((out / art.SUMMARY).read_text())
    assert summary["steps"] == 2048 and summary["episodes"] == len(rows) and summary["seed"] == 0
    assert summary["physics"] == "realistic"


def test_evaluate_a_trained_folder(run_a):
    result = evaluate(run_a.out_dir)
    assert isinstance(result, EvalResult)
    assert result.gates >= 0 and 1 <= result.steps <= 1200
    assert result.crashed == (result.crash in ("out_of_bounds", "nonfinite"))
    assert result.max_reward == pytest.approx(float(run_a.episode_rewards.max()))
    assert result.trajectory.shape[1] == 3 and result.trajectory.shape[0] == result.speeds.shape[0] >= 1
    np.testing.assert_array_equal(result.trajectory[0], Track.load("circle").start_position)
    assert set(result.to_dict()) >= {"gates", "lap_time", "max_reward", "crashed"}
    again = evaluate(run_a.out_dir)  # deterministic rollout
    assert again.to_dict() == result.to_dict()
    np.testing.assert_array_equal(again.trajectory, result.trajectory)
    zero = evaluate(run_a.out_dir, crash_means_zero=True)
    assert zero.gates == (0 if result.crashed else result.gates)


def test_same_seed_same_result_other_seed_differs(run_a, tmp_path):
    b = train("hexacopter", "circle", TINY, tmp_path / "b")
    assert (b.out_dir / art.EPISODES).read_bytes() == (run_a.out_dir / art.EPISODES).read_bytes()
    pa, pb = model_parameters(run_a.out_dir), model_parameters(b.out_dir)
    assert pa.keys() == pb.keys()
    for k in pa:
        np.testing.assert_array_equal(pa[k], pb[k], err_msg=k)
    na, nb = (art.Normalisation.load(d / art.NORMALISATION) for d in (run_a.out_dir, b.out_dir))
    np.testing.assert_array_equal(na.mean, nb.mean)
    np.testing.assert_array_equal(na.var, nb.var)

    c = train("hexacopter", "circle", TINY.replace(seed=1), tmp_path / "c")
    pc = model_parameters(c.out_dir)
    assert any(not np.array_equal(pa[k], pc[k]) for k in pa)
    assert (c.out_dir / art.EPISODES).read_bytes() != (run_a.out_dir / art.EPISODES).read_bytes()


def test_cli_train_and_evaluate(run_a, tmp_path):
    out, png = tmp_path / "cli", tmp_path / "flight.png"
    runner = CliRunner()
    result = runner.invoke(cli, ["train", "--model", "hexacopter", "--track", "circle", *TINY_CLI, "--seed", "0",
                                 "--out", str(out), "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["steps"] == 2048 and data["episodes"] == len(csv_rows(out))
    # the CLI builds the same config as the library call, so the run is the same
    assert TrainConfig.load(out / art.CONFIG) == TINY
    assert (out / art.EPISODES).read_bytes() == (run_a.out_dir / art.EPISODES).read_bytes()

    result = runner.invoke(cli, ["evaluate", str(out), "--json", "--png", str(png)])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert {"gates", "lap_time", "max_reward", "crashed"} <= set(data)
    expect = evaluate(run_a.out_dir).to_dict()
    assert {k: data[k] for k in expect} == expect
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_evaluate_rejects_missing_and_garbage_folders(run_a, tmp_path, capsys):
    with pytest.raises(TrainingError, match="no such training folder"):
        evaluate(tmp_path / "nowhere")
    partial = tmp_path / "partial"
    shutil.copytree(run_a.out_dir, partial)
    (partial / art.MODEL).unlink()
    with pytest.raises(TrainingError, match="model.zip"):
        evaluate(partial)
    garbage = tmp_path / "garbage"
    garbage.mkdir()
    for name in ARTEFACTS:
        (garbage / name).write_bytes(b"\x00 not what it should be \xff")
    with pytest.raises(TrainingError, match="cannot load the model"):
        evaluate(garbage)
    for folder in (tmp_path / "nowhere", garbage):
        with pytest.raises(SystemExit) as exc:
            main(["evaluate", str(folder), "--json"])
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and err.count("\n") == 1, err


def test_keep_best_saves_the_best_evaluated_policy_and_leaves_training_unchanged(run_a, tmp_path):
    cfg = TINY.replace(keep_best_every=1024)
    res = train("hexacopter", "circle", cfg, tmp_path / "best")
    summary = json.loads((res.out_dir / art.SUMMARY).read_text())
    records = summary["checkpoints"]
    # one evaluation after each update (1024, 2048 steps): the final policy is among them
    assert [r["steps"] for r in records] == [1024, 2048]
    best = max(records, key=lambda r: (r["gates"], r["return"]))
    assert summary["kept"] == best == res.kept
    # the saved folder holds exactly that policy and its normalisation
    ev = evaluate(res.out_dir)
    assert (ev.gates, ev.episode_return) == (best["gates"], best["return"])
    # evaluating draws no random numbers: the training itself is the plain run's
    assert (res.out_dir / art.EPISODES).read_bytes() == (run_a.out_dir / art.EPISODES).read_bytes()
    final = evaluate(run_a.out_dir)
    assert (final.gates, final.episode_return) == (records[-1]["gates"], records[-1]["return"])
    assert TrainConfig.load(res.out_dir / art.CONFIG) == cfg
    result = CliRunner().invoke(cli, ["train", *TINY_CLI, "--keep-best-every", "1024", "--out",
                                      str(tmp_path / "cli"), "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert (data["kept_steps"], data["kept_gates"]) == (best["steps"], best["gates"])
    with pytest.raises(Exception, match="keep_best_every"):
        TINY.replace(keep_best_every=0)


# -- warm starts (evolution's inheritance) ------------------------------------------------------------
def _first_update_probe(store: dict):
    """An SB3 callback recording the policy weights and normalisation when the first rollout
    ends (the weights the first PPO update starts from) and at training start."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Probe(BaseCallback):
        def _on_training_start(self):
            rms = self.training_env.obs_rms
            store["start_norm"] = (rms.mean.copy(), rms.var.copy(), float(rms.count))

        def _on_rollout_end(self):
            if "weights" not in store:
                store["weights"] = {k: v.detach().numpy().copy()
                                    for k, v in self.model.policy.state_dict().items()}

        def _on_step(self):
            return True

    return Probe()


def test_a_warm_start_begins_its_first_update_from_the_parents_weights_and_normalisation(run_a, tmp_path):
    parent = run_a.out_dir
    body = Airframe.from_genome(Airframe.load("hexacopter").genome * [1.05, 1, 1, 1, 1, 1], "5in")  # a mutant
    probe: dict = {}
    child = train(body, "circle", TINY.replace(seed=3), tmp_path / "child", callbacks=(_first_update_probe(probe),),
                  init_from=parent)
    theirs = model_parameters(parent)
    assert set(probe["weights"]) == set(theirs)
    for key, value in theirs.items():  # every tensor, the Gaussian's log std included
        np.testing.assert_array_equal(probe["weights"][key], value, err_msg=key)
    norm = art.Normalisation.load(parent / art.NORMALISATION)
    assert norm.count == pytest.approx(2048 + 16 + 1e-4)  # the parent's observations (and 16 resets)
    # learn() resets the 16 envs first, which adds their 16 observations to the parent's statistics
    assert probe["start_norm"][2] == pytest.approx(norm.count + 16)
    np.testing.assert_allclose(probe["start_norm"][0], norm.mean, atol=0.02 * np.sqrt(norm.var).max())
    np.testing.assert_allclose(probe["start_norm"][1], norm.var, rtol=0.05)
    # the child trained on from there, and says where it started
    mine = model_parameters(child.out_dir)
    assert any(not np.array_equal(mine[k], theirs[k]) for k in theirs)
    summary = json.loads((child.out_dir / art.SUMMARY).read_text())
    assert summary["warm_start"] == {"source": str(parent), "count": norm.count}
    # a cold training of the same body and seed starts elsewhere
    cold: dict = {}
    train(body, "circle", TINY.replace(seed=3), tmp_path / "cold", callbacks=(_first_update_probe(cold),))
    assert any(not np.array_equal(cold["weights"][k], theirs[k]) for k in theirs)


def test_a_warm_start_from_a_body_with_another_rotor_count_is_refused(run_a, tmp_path):
    with pytest.raises(TrainingError, match="shapes differ"):
        train("quadcopter", "circle", TINY, tmp_path / "quad", init_from=run_a.out_dir)
    with pytest.raises(TrainingError, match="no such training folder"):
        train("hexacopter", "circle", TINY, tmp_path / "x", init_from=tmp_path / "missing")


def test_train_refuses_a_folder_that_holds_something_and_replaces_it_only_when_forced(run_a, tmp_path):
    kept = tmp_path / "kept"
    kept.mkdir()
    (kept / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match="exists and is not empty"):
        train("hexacopter", "circle", TINY, kept)
    assert [p.name for p in kept.iterdir()] == ["notes.txt"] and (kept / "notes.txt").read_text() == "mine"
    with pytest.raises(OutputError, match="would replace the input"):  # its own warm-start source
        train("hexacopter", "circle", TINY, run_a.out_dir, init_from=run_a.out_dir, force=True)
    assert (run_a.out_dir / art.MODEL).is_file()
    res = train("hexacopter", "circle", TINY, kept, force=True)
    assert sorted(p.name for p in kept.iterdir()) == sorted(ARTEFACTS) and res.out_dir == kept


def test_a_warm_start_with_keep_best_also_scores_the_policy_it_started_from(run_a, tmp_path):
    res = train("hexacopter", "circle", TINY.replace(seed=4, keep_best_every=1024), tmp_path / "w",
                init_from=run_a.out_dir)
    records = json.loads((res.out_dir / art.SUMMARY).read_text())["checkpoints"]
    assert records[0]["steps"] == 0 and [r["steps"] for r in records[1:]] == [1024, 2048]
    assert res.kept["gates"] == max(r["gates"] for r in records)


@pytest.mark.parametrize("busy, expected", [(0.0, 2), (0.25, 2), (0.26, 1), (1.0, 1), (2.0, 1)])
def test_auto_threads_uses_a_second_thread_only_on_a_free_core(busy, expected):
    from hexsitl.cpu import auto_threads

    assert auto_threads(busy=busy, cores=2, online=2) == expected


def test_auto_threads_never_exceeds_the_usable_cores():
    from hexsitl.cpu import auto_threads

    assert auto_threads(busy=0.0, cores=1, online=8) == 1
    assert auto_threads(busy=0.0, cores=16, online=16) == 2  # AUTO_MAX_THREADS
