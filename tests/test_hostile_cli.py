"""Hostile input through the real CLI entry point (issue #14): every bad case exits with status 2
and one `error: ...` line naming the problem, prints no traceback, and leaves every file that was
there byte-identical (nothing half-written beside it either).

One world of inputs (a training folder, an ONNX policy, an evolution run, a user's notes, ...)
is built once; each case snapshots it, runs `hexsitl ARGS` in-process as the console script
does (`main`, which maps errors to exit 2), and compares.
"""

from __future__ import annotations

import json
import os
import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from hexsitl.atomic import check_file_target, output_file, output_folder
from hexsitl.cli.main import main
from hexsitl.errors import OutputError

TINY = ["--steps", "2048", "--n-envs", "16", "--n-steps", "64", "--batch-size", "256", "--epochs", "1",
        "--no-progress"]
STANDIN = ["--evaluator", "test_evolution_standin:evaluate", "--hover-test", "test_evolution_standin:hover"]
BUDGET = ["--track", "circle", "--mu", "2", "--lambda", "2", "--generations", "1", "--steps", "100",
          "--fresh-seeds", "0"]
INLINE = ["--backend", "inline", "--quiet"]
EVO = [*BUDGET, *STANDIN, *INLINE]
COMPARE = ["--designs", "quadcopter", "--tasks", "circle", "--repeats", "1", "--steps", "100",
           "--evaluator", "test_evolution_standin:evaluate", "--backend", "inline", "--quiet"]
SITL = ["--gcs", "none", "--api", "udpin:127.0.0.1:14599", "--duration", "0"]
PNG_BYTES = b"\x89PNG\r\n\x1a\n an old figure"


def run_main(args) -> tuple[int, str, str]:
    """(exit status, stdout, stderr) of `hexsitl ARGS` run in-process as the console script runs it."""
    with CliRunner().isolation() as (out, err, _):
        try:
            main([str(a) for a in args])
            code = 0
        except SystemExit as exc:
            code = exc.code
    return code, out.getvalue().decode(), err.getvalue().decode()


def snapshot(root: Path) -> dict:
    """Every path under `root` -> its bytes, "<dir>" or "-> link target".

    Left out: what SQLite's readers make beside a store (the -shm index, an empty -wal), which
    holds no data.
    """
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            rel = str(p.relative_to(root))
            if p.is_symlink():
                out[rel] = f"-> {os.readlink(p)}"
            elif p.is_dir():
                out[rel] = "<dir>"
            elif not (name.endswith("-shm") or (name.endswith("-wal") and p.stat().st_size == 0)):
                out[rel] = p.read_bytes()
    return out


# ---- the world: inputs a user keeps, and damaged variants of them ----------------------------
def _variant_folder(src: Path, dst: Path, edit) -> Path:
    shutil.copytree(src, dst)
    edit(dst)
    return dst


def _onnx_with_input(path: Path, size: int) -> None:
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    w = numpy_helper.from_array(np.zeros((6, size), dtype=np.float32), "W")
    b = numpy_helper.from_array(np.zeros(6, dtype=np.float32), "b")
    graph = helper.make_graph([helper.make_node("Gemm", ["obs", "W", "b"], ["motor_commands"], transB=1)], "g",
                              [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", size])],
                              [helper.make_tensor_value_info("motor_commands", TensorProto.FLOAT, ["batch", 6])],
                              [w, b])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.save(model, path)


def _onnx_with_meta(src: Path, dst: Path, key: str, value: str) -> None:
    import onnx

    model = onnx.load(src)
    for entry in model.metadata_props:
        if entry.key == key:
            entry.value = value
    onnx.save(model, dst)


def _half_spin_airframe(policy: Path) -> str:
    import onnx

    meta = {e.key: e.value for e in onnx.load(policy).metadata_props}
    body = json.loads(meta["hexsitl.airframe"])
    body["genome"][0][5] = 0.5
    return json.dumps(body)


def _break_genomes(run: Path) -> None:
    with sqlite3.connect(run / "run.sqlite") as conn:
        conn.execute("UPDATE individuals SET genome = 'not json'")
    conn.close()


def _half_spin(run: Path) -> None:
    """Every stored genome with a spin of 0.5 on arm 0: neither cw nor ccw."""
    with sqlite3.connect(run / "run.sqlite") as conn:
        for key, text in conn.execute("SELECT id, genome FROM individuals").fetchall():
            genome = json.loads(text)
            genome[0][5] = 0.5
            conn.execute("UPDATE individuals SET genome = ? WHERE id = ?", (json.dumps(genome), key))
    conn.close()


def _dangle_best_folder(run: Path) -> None:
    from hexsitl.evolution.results import summarise

    s = summarise(run)
    best = next(i for i in s["individuals"] if i["id"] == s["best_individual"])
    os.symlink("/nonexistent/hexsitl", run / best["out_dir"] / "dangling")


@pytest.fixture(scope="module")
def world(tmp_path_factory, tiny_run):
    from importlib import resources

    from hexsitl.evolution.config import EvolutionConfig, ExecutionConfig
    from hexsitl.evolution.runner import evolve
    from hexsitl.exporters.onnx_export import export_onnx
    from hexsitl.models.airframe_io import resolve_airframe_path

    w = tmp_path_factory.mktemp("world")
    run = shutil.copytree(tiny_run, w / "run")
    export_onnx(run, w / "policy.onnx")
    cfg = EvolutionConfig(track="circle", mu=2, lambda_=2, generations=1, steps=100, fresh_seeds=0, seed=2,
                          evaluator="test_evolution_standin:evaluate", hover_test="test_evolution_standin:hover")
    evolve(cfg, w / "evo", ExecutionConfig(backend="inline"))
    (w / "notes" / "sub").mkdir(parents=True)
    (w / "notes" / "notes.txt").write_text("a user's notes\n")
    (w / "notes" / "sub" / "a.txt").write_text("more\n")
    (w / "flight.jsonl").write_text('{"t": 0.0, "event": "an old flight"}\n')
    (w / "old.png").write_bytes(PNG_BYTES)
    for name in ("old.onnx", "old.h", "old.params", "old.fmu"):
        (w / name).write_bytes(b"an old export\n")
    shutil.copy(resolve_airframe_path("hexacopter"), w / "af.toml")
    (w / "key.bin").write_bytes(b"\xff" * 17)
    _variant_folder(run, w / "run_garbage_norm", lambda d: (d / "normalisation.npz").write_bytes(b"garbage"))
    _variant_folder(run, w / "run_no_norm", lambda d: (d / "normalisation.npz").unlink())
    _variant_folder(run, w / "run_nan_norm", lambda d: np.savez(d / "normalisation.npz", mean=np.full(16, np.nan),
                                                               var=np.ones(16), clip=10.0, eps=1e-8))
    circle = (resources.files("hexsitl.tracks") / "data" / "circle.toml").read_text()
    (w / "huge_gate.toml").write_text(circle.replace("size = 2.0", "size = 1e300", 1))
    (w / "huge_yaw.toml").write_text(circle.replace("yaw = 0.0\nsize", "yaw = 1e300\nsize", 1))
    _onnx_with_input(w / "input12.onnx", 12)
    _onnx_with_meta(w / "policy.onnx", w / "half_spin.onnx", "hexsitl.airframe",
                    _half_spin_airframe(w / "policy.onnx"))
    _onnx_with_meta(w / "policy.onnx", w / "rate0.onnx", "hexsitl.control_rate_hz", "0")
    _variant_folder(w / "evo", w / "evo_bad_genome", _break_genomes)
    _variant_folder(w / "evo", w / "evo_dangling", _dangle_best_folder)
    _variant_folder(w / "evo", w / "evo_half_spin", _half_spin)
    return w


@pytest.fixture(scope="module")
def readonly(world):
    """A folder nobody may write in (root ignores modes, so then /sys, where mkdir is refused)."""
    if os.geteuid() == 0:
        return Path("/sys/hexsitl-hostile-test")
    ro = world / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    return ro


# ---- the cases: (args with {w} = the world and {ro} = a read-only folder, words the line names) ---
DATA = {  # an existing target: refused, or replaced only after the new result is complete
    "train onto a user's folder": (["train", *TINY, "--out", "{w}/notes"], "not empty"),
    "train onto the current folder": (["train", *TINY, "--out", ".", "--force"], "current folder"),
    "train onto a folder, bad option": (["train", *TINY, "--batch-size", "0", "--out", "{w}/notes"], "--batch-size"),
    "train --force, bad setting": (["train", *TINY, "--batch-size", "100", "--out", "{w}/notes", "--force"],
                                   "multiple of batch_size"),
    "train --force, training fails": (["train", *TINY, "--model", "nosuch", "--out", "{w}/notes", "--force"],
                                      "unknown airframe"),
    "evolve onto a training folder": (["evolve", *EVO, "--out", "{w}/run"], "not empty"),
    "evolve onto a run": (["evolve", *EVO, "--out", "{w}/evo"], "already holds a run"),
    "evolve --force, bad plugin": (["evolve", *BUDGET, "--evaluator", "nosuch:fn", "--hover-test",
                                    "test_evolution_standin:hover", *INLINE, "--out", "{w}/notes", "--force"],
                                   "cannot import"),
    "compare onto a user's folder": (["compare", *COMPARE, "--out", "{w}/notes"], "not empty"),
    "sitl onto an old flight log": (["sitl", "--policy", "{w}/policy.onnx", *SITL, "--log", "{w}/flight.jsonl"],
                                    "exists"),
    "runs best onto a user's folder": (["runs", "best", "{w}/evo", "--out", "{w}/notes"], "not empty"),
    "runs best onto its own run": (["runs", "best", "{w}/evo", "--out", "{w}/evo", "--force"], "would replace"),
    "runs best, copy fails": (["runs", "best", "{w}/evo_dangling", "--out", "{w}/new_best"], "cannot copy"),
    "runs best, body fails": (["runs", "best", "{w}/evo_half_spin", "--out", "{w}/new_best"], "dir = 0.5"),
    "report onto a user's folder": (["report", "{w}/evo", "--out", "{w}/notes"], "not empty"),
    "report onto its run": (["report", "{w}/evo", "--out", "{w}", "--force"], "would replace"),
    "export onnx onto a file": (["export", "onnx", "{w}/run", "--out", "{w}/old.onnx"], "exists"),
    "export c-header onto a file": (["export", "onnx", "{w}/run", "--format", "c-header", "--out", "{w}/old.h"],
                                    "exists"),
    "export px4 onto a file": (["export", "px4", "hexacopter", "--out", "{w}/old.params"], "exists"),
    "export fmu onto a file": (["export", "fmu", "hexacopter", "--out", "{w}/old.fmu"], "exists"),
    "evaluate --png onto a file": (["evaluate", "{w}/run", "--png", "{w}/old.png"], "exists"),
    "airframe --png onto a file": (["airframe", "show", "hexacopter", "--png", "{w}/old.png"], "exists"),
    "track --png onto a file": (["track", "show", "circle", "--png", "{w}/old.png"], "exists"),
}
PATHS = {  # output paths that cannot be written as asked
    "train under a file": (["train", *TINY, "--out", "{w}/af.toml/run"], "is a file"),
    "train in a read-only folder": (["train", *TINY, "--out", "{ro}/run"], "cannot"),
    "report in a read-only folder": (["report", "{w}/evo", "--out", "{ro}/report"], "cannot"),
    "runs best in a read-only folder": (["runs", "best", "{w}/evo", "--out", "{ro}/best"], "cannot"),
    "runs best onto a file": (["runs", "best", "{w}/evo", "--out", "{w}/af.toml"], "is a file"),
    "export onnx in a read-only folder": (["export", "onnx", "{w}/run", "--out", "{ro}/p.onnx"], "cannot"),
    "export onnx to newdir/": (["export", "onnx", "{w}/run", "--out", "{w}/newdir/"], "names a folder"),
    "export onnx onto a folder": (["export", "onnx", "{w}/run", "--out", "{w}/notes"], "directory"),
    "export onnx under a file": (["export", "onnx", "{w}/run", "--out", "{w}/af.toml/p.onnx"], "is a file"),
    "c-header into a .onnx name": (["export", "onnx", "{w}/run", "--format", "c-header", "--out", "{w}/p.onnx"],
                                   ".h"),
    "onnx into a .h name": (["export", "onnx", "{w}/run", "--out", "{w}/p.h"], ".onnx"),
    "evaluate --png a.jpg": (["evaluate", "{w}/run", "--png", "{w}/a.jpg"], ".png"),
    "track --png in a read-only folder": (["track", "show", "circle", "--png", "{ro}/t.png"], "cannot"),
    "airframe --png under a file": (["airframe", "show", "hexacopter", "--png", "{w}/af.toml/a.png"], "is a file"),
    "px4 to newdir/": (["export", "px4", "hexacopter", "--out", "{w}/newdir/"], "names a folder"),
    "sitl log under a file": (["sitl", "--policy", "{w}/policy.onnx", *SITL, "--log", "{w}/af.toml/f.jsonl"],
                              "is a file"),
}
NUMBERS = {  # numeric options: zero, negative, NaN, infinite and huge
    "train --steps 0": (["train", *TINY, "--steps", "0", "--out", "{w}/t"], "--steps"),
    "train --minutes 0": (["train", *TINY, "--minutes", "0", "--out", "{w}/t"], "--minutes"),
    "train --minutes nan": (["train", *TINY, "--minutes", "nan", "--out", "{w}/t"], "not a finite number"),
    "train --minutes inf": (["train", *TINY, "--minutes", "inf", "--out", "{w}/t"], "not a finite number"),
    "train --batch-size 0": (["train", *TINY, "--batch-size", "0", "--out", "{w}/t"], "--batch-size"),
    "train --n-steps 0": (["train", *TINY, "--n-steps", "0", "--out", "{w}/t"], "--n-steps"),
    "train --n-envs 0": (["train", *TINY, "--n-envs", "0", "--out", "{w}/t"], "--n-envs"),
    "train --epochs 0": (["train", *TINY, "--epochs", "0", "--out", "{w}/t"], "--epochs"),
    "train --seed -1": (["train", *TINY, "--seed", "-1", "--out", "{w}/t"], "--seed"),
    "train --seed 2**40": (["train", *TINY, "--seed", str(2**40), "--out", "{w}/t"], "--seed"),
    "train --threads 0": (["train", *TINY, "--threads", "0", "--out", "{w}/t"], "--threads"),
    "train --steps abc": (["train", *TINY, "--steps", "abc", "--out", "{w}/t"], "--steps"),
    "hover --random 0": (["hover", "--random", "0"], "--random"),
    "hover --arms -2": (["hover", "--random", "5", "--arms", "-2"], "--arms"),
    "hover --arms 100": (["hover", "--random", "5", "--arms", "100"], "--arms"),
    "hover --seed -1": (["hover", "--random", "5", "--seed", "-1"], "--seed"),
    "export onnx --opset 0": (["export", "onnx", "{w}/run", "--out", "{w}/x.onnx", "--opset", "0"], "--opset"),
    "export onnx --opset 99": (["export", "onnx", "{w}/run", "--out", "{w}/x.onnx", "--opset", "99"], "opset 99"),
    "export fmu --dt nan": (["export", "fmu", "hexacopter", "--out", "{w}/x.fmu", "--dt", "nan"], "dt"),
    "export fmu --dt 1e300": (["export", "fmu", "hexacopter", "--out", "{w}/x.fmu", "--dt", "1e300"],
                              "'--dt': 1e+300 is not in the range 0<x<=0.1"),
    "export fmu --dt 0": (["export", "fmu", "hexacopter", "--out", "{w}/x.fmu", "--dt", "0"], "--dt"),
    "export fmu --substeps 1e6": (["export", "fmu", "hexacopter", "--out", "{w}/x.fmu", "--substeps", "1000000"],
                                  "--substeps"),
    "export px4 --vehicle-id 0": (["export", "px4", "hexacopter", "--out", "{w}/x.params", "--vehicle-id", "0"],
                                  "--vehicle-id"),
    "sitl --duration -1": (["sitl", "--policy", "{w}/policy.onnx", "--gcs", "none", "--duration", "-1"],
                           "--duration"),
    "sitl --duration nan": (["sitl", "--policy", "{w}/policy.onnx", "--gcs", "none", "--duration", "nan"],
                            "not a finite number"),
    "report --dpi 0": (["report", "{w}/evo", "--out", "{w}/r", "--dpi", "0"], "--dpi"),
    "compare --alpha nan": (["compare", *COMPARE, "--alpha", "nan", "--out", "{w}/c"], "not a finite number"),
    "evolve --mu 0": (["evolve", *EVO, "--mu", "0", "--out", "{w}/e"], "--mu"),
    "evolve n_epochs=0": (["evolve", *BUDGET, "--hover-test", "test_evolution_standin:hover", *INLINE,
                           "--set", "train_options.n_epochs=0", "--out", "{w}/e"], "n_epochs"),
}
FILES = {  # policy files, run folders and keys that are damaged or do not fit
    "evaluate an ONNX of input 12": (["evaluate", "{w}/input12.onnx"], "[batch, 16]"),
    "evaluate garbage normalisation": (["evaluate", "{w}/run_garbage_norm"], "normalisation"),
    "evaluate NaN normalisation": (["evaluate", "{w}/run_nan_norm"], "finite"),
    "evaluate without normalisation": (["evaluate", "{w}/run_no_norm"], "missing normalisation.npz"),
    "export without normalisation": (["export", "onnx", "{w}/run_no_norm", "--out", "{w}/x.onnx"],
                                     "missing normalisation.npz"),
    "export garbage normalisation": (["export", "onnx", "{w}/run_garbage_norm", "--out", "{w}/x.onnx"],
                                     "normalisation"),
    "evaluate control rate 0": (["evaluate", "{w}/rate0.onnx"], "control_rate_hz"),
    "sitl control rate 0": (["sitl", "--policy", "{w}/rate0.onnx", *SITL], "control_rate_hz"),
    "evaluate on another body": (["evaluate", "{w}/run", "--model", "quadcopter"], "4 rotors"),
    "runs best, non-JSON genome": (["runs", "best", "{w}/evo_bad_genome", "--out", "{w}/b"], "does not parse"),
    "runs show, non-JSON genome": (["runs", "show", "{w}/evo_bad_genome"], "does not parse"),
    "report, non-JSON genome": (["report", "{w}/evo_bad_genome", "--out", "{w}/r"], "does not parse"),
    "sitl signing key of 17 bytes": (["sitl", "--policy", "{w}/policy.onnx", *SITL, "--signing-key", "{w}/key.bin"],
                                     "32 raw bytes"),
}
VALUES = {  # values that parse but make no sense
    "track with a gate of 1e300 m": (["track", "show", "{w}/huge_gate.toml"], "gates[0].size"),
    "track with a yaw of 1e300 rad": (["track", "show", "{w}/huge_yaw.toml"], "gates[0].yaw"),
    "policy body with spin 0.5": (["evaluate", "{w}/half_spin.onnx"], "dir = 0.5"),
    "train on a gate of 1e300 m": (["train", *TINY, "--track", "{w}/huge_gate.toml", "--out", "{w}/t"], "size"),
}
MESSAGES = {  # the line names the thing, what is wrong and what to do
    "evaluate an airframe file": (["evaluate", "{w}/af.toml"], "is a file, not a training folder"),
    "evaluate an evolution run": (["evaluate", "{w}/evo"], "runs best"),
    "airframe show a folder": (["airframe", "show", "{w}/run"], "a folder, not an airframe file"),
    "export an evolution run": (["export", "onnx", "{w}/evo", "--out", "{w}/x.onnx"], "runs best"),
    "evolve --resume --force": (["evolve", "--resume", "{w}/evo", "--force"], "--force"),
}
CASES = {f"{kind}: {name}": case for kind, group in (("data", DATA), ("path", PATHS), ("number", NUMBERS),
                                                     ("file", FILES), ("value", VALUES),
                                                     ("message", MESSAGES))
         for name, case in group.items()}


@pytest.mark.parametrize("name", list(CASES))
def test_hostile_input_is_one_line_exit_2_and_loses_nothing(name, world, readonly, monkeypatch):
    args, words = CASES[name]
    monkeypatch.chdir(world)
    before = snapshot(world)
    code, out, err = run_main([a.format(w=world, ro=readonly) for a in args])
    assert code == 2, (code, out, err)
    assert "Traceback" not in out + err
    assert err.startswith("error: ") and err.count("\n") == 1, err
    assert words in err, err
    assert snapshot(world) == before


# ---- what --force and the atomic writes promise ----------------------------------------------
def test_train_force_replaces_a_folder_whole_and_reports_wall_time(tmp_path):
    out = tmp_path / "notes"
    out.mkdir()
    (out / "notes.txt").write_text("old")
    code, stdout, err = run_main(["train", *TINY, "--out", out, "--force"])
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == sorted(["model.zip", "normalisation.npz", "config.toml",
                                                            "airframe.toml", "track.toml", "episodes.csv",
                                                            "summary.json"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes"]  # no temporary sibling left
    assert "s of PPO" in stdout and f"-> {out}" in stdout


def test_evolve_and_runs_best_force_replace_and_resume_still_works(tmp_path, world):
    run, best = tmp_path / "run", tmp_path / "best"
    shutil.copytree(world / "run", run)
    assert run_main(["evolve", *EVO, "--out", run, "--force"])[0] == 0
    assert not (run / "model.zip").exists() and (run / "run.sqlite").is_file()
    assert run_main(["evolve", "--resume", run, "--quiet"])[0] == 0
    best.mkdir()
    (best / "x").write_text("old")
    assert run_main(["runs", "best", run, "--out", best, "--force"])[0] == 0
    assert not (best / "x").exists() and json.loads((best / "evolution.json").read_text())["individual"] >= 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["best", "run"]


def test_evolve_without_a_terminal_prints_whole_progress_lines(tmp_path):
    code, out, err = run_main(["evolve", *BUDGET, *STANDIN, "--backend", "inline", "--out", tmp_path / "run"])
    assert code == 0, err
    lines = [line.split() for line in err.splitlines() if line.endswith(" trainings")]
    assert lines and lines[-1][-2].split("/")[0] == lines[-1][-2].split("/")[1] and "…" not in err


def test_a_failed_write_leaves_nothing_and_force_replaces_only_at_the_end(tmp_path):
    target = tmp_path / "a" / "b" / "out"
    with pytest.raises(KeyboardInterrupt):
        with output_folder(target) as tmp:
            (tmp / "half").write_text("x")
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []  # nor the parents it made
    old = tmp_path / "old"
    old.mkdir()
    (old / "keep").write_text("k")
    with output_folder(old, force=True) as tmp:
        (tmp / "new").write_text("n")
        assert (old / "keep").read_text() == "k"  # untouched until the new folder is complete
    assert [p.name for p in old.iterdir()] == ["new"] and sorted(p.name for p in tmp_path.iterdir()) == ["old"]
    f = tmp_path / "f.txt"
    f.write_text("v1")
    with pytest.raises(RuntimeError):
        with output_file(f, force=True) as tmp:
            tmp.write_text("half")
            raise RuntimeError
    assert f.read_text() == "v1" and sorted(p.name for p in tmp_path.iterdir()) == ["f.txt", "old"]
    with output_file(f, force=True) as tmp:
        tmp.write_text("v2")
    assert f.read_text() == "v2"
    with pytest.raises(OutputError, match="is a folder"):
        check_file_target(old, force=True)


def test_the_console_script_says_one_line_and_the_solver_says_nothing(tmp_path):
    """In a real process: a usage error is one line naming the command; CasADi prints no warning."""
    import subprocess
    import sys

    def hexsitl(*args):
        return subprocess.run([sys.executable, "-m", "hexsitl", *map(str, args)], capture_output=True, text=True,
                              timeout=120, cwd=tmp_path)

    r = hexsitl("train", "--steps", "0", "--out", tmp_path / "t")
    assert r.returncode == 2 and r.stderr == ("error: Invalid value for '--steps': 0 is not in the range x>=1. "
                                              "(see 'hexsitl train --help')\n")
    r = hexsitl("hover", "quadcopter", "--mode", "level")
    assert r.returncode == 0 and "feasible       yes" in r.stdout and r.stderr == "", r.stderr
    assert list(tmp_path.iterdir()) == []
