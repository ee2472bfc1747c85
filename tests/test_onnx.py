"""ONNX controllers: graph validity, metadata, parity with SB3, flying the file, C header and C observation."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

onnx = pytest.importorskip("onnx")
ort = pytest.importorskip("onnxruntime")

from hexsitl.errors import FileFormatError, TrainingError  # noqa: E402
from hexsitl.exporters.onnx_export import export_onnx  # noqa: E402
from hexsitl.learning import evaluate  # noqa: E402
from hexsitl.learning.evaluate import trained_policy  # noqa: E402
from hexsitl.models.dynamics import PhysicsConfig  # noqa: E402
from hexsitl.observation import (  # noqa: E402
    OBS_LAYOUT,
    OBS_NAMES,
    observe,  # noqa: E402
)
from hexsitl.policy.onnx import OnnxPolicy, read_metadata  # noqa: E402

# the contract's keys, spelled out here so that a change of one in hexsitl.policy.contract fails
KEYS = ("hexsitl.version", "hexsitl.airframe", "hexsitl.observation", "hexsitl.action",
        "hexsitl.control_rate_hz", "hexsitl.physics", "hexsitl.track", "hexsitl.training")


@pytest.fixture(scope="module")
def exported(tiny_run, tmp_path_factory):
    return export_onnx(tiny_run, tmp_path_factory.mktemp("onnx") / "policy.onnx")


def test_graph_is_valid_with_dynamic_batch_and_metadata(exported, tiny_run):
    model = onnx.load(str(exported))
    onnx.checker.check_model(model, full_check=True)
    (inp,), (out,) = model.graph.input, model.graph.output
    assert inp.name == "obs" and out.name == "motor_commands"
    assert [d.dim_param or d.dim_value for d in inp.type.tensor_type.shape.dim] == ["batch", 16]
    assert [d.dim_param or d.dim_value for d in out.type.tensor_type.shape.dim] == ["batch", 6]
    meta = {p.key: p.value for p in model.metadata_props}
    assert set(meta) == set(KEYS)
    airframe = json.loads(meta["hexsitl.airframe"])
    assert np.array(airframe["genome"]).shape == (6, 6)
    # the full physics the policy trained with (the paper preset's defaults), and its rate
    assert json.loads(meta["hexsitl.physics"]) == {"physics": "paper", "dt": 0.01, "substeps": 1,
                                                   "inertia_clamp": None, "motor_tau": 0.04,
                                                   "drag": [4.85e-05, 7.28e-05]}
    assert json.loads(meta["hexsitl.physics"]) == PhysicsConfig("paper").to_dict()
    assert meta["hexsitl.control_rate_hz"] == "100"
    assert json.loads(meta["hexsitl.training"])["seed"] == 3
    assert json.loads(meta["hexsitl.track"])["name"] == "circle"
    layout = json.loads(meta["hexsitl.observation"])
    assert layout["layout"] == OBS_LAYOUT == "hexsitl-gate-race-16/1"
    assert layout["size"] == 16 and layout["names"] == list(OBS_NAMES) and len(layout["units"]) == 16
    action = json.loads(meta["hexsitl.action"])
    assert action["size"] == 6 and action["range"] == [0.0, 1.0]
    assert action["mapping"] == "clip((a + 1) / 2, 0, 1) of the deterministic policy action a"


def test_readers_see_what_the_exporter_wrote(exported, tiny_run):
    from hexsitl.exporters.onnx_export import policy_metadata

    written = policy_metadata(tiny_run)
    pol, info = OnnxPolicy(exported), read_metadata(exported)
    assert pol.contract == written
    assert pol.physics == "paper" and pol.physics_config == PhysicsConfig("paper") and pol.control_rate_hz == 100.0
    assert info == written
    assert (info.physics, info.control_rate_hz, info.n_rotors) == (PhysicsConfig("paper"), 100.0, 6)
    assert info.airframe.same_body(written.airframe) and info.track.name == "circle"


def test_parity_with_sb3_over_10000_random_observations(exported, tiny_run):
    rng = np.random.default_rng(0)
    obs = rng.normal(0.0, 3.0, (10_000, 16)).astype(np.float32)
    onnx_u = OnnxPolicy(exported)(obs)
    sb3_u = trained_policy(tiny_run)(obs.astype(np.float64))
    assert onnx_u.shape == (10_000, 6)
    assert np.all((onnx_u >= 0) & (onnx_u <= 1))
    assert np.max(np.abs(onnx_u - sb3_u)) < 1e-5


def test_any_batch_size(exported):
    pol = OnnxPolicy(exported)
    for n in (1, 7, 256):
        assert pol(np.zeros((n, 16))).shape == (n, 6)


def test_evaluating_the_onnx_file_gives_the_sb3_fitness(exported, tiny_run):
    a = evaluate(tiny_run)
    b = evaluate(exported)
    assert (a.gates, a.steps, a.crash) == (b.gates, b.steps, b.crash)
    assert b.episode_return == pytest.approx(a.episode_return, abs=1e-3)
    np.testing.assert_allclose(b.trajectory, a.trajectory, atol=1e-4)


def test_corrupted_onnx_is_a_clear_error(tmp_path):
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"\x08\x07garbage" * 10)
    with pytest.raises(FileFormatError, match="bad.onnx"):
        OnnxPolicy(bad)
    proc = subprocess.run([sys.executable, "-m", "hexsitl", "evaluate", str(bad)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr


def test_exporting_a_missing_run_is_a_clear_error(tmp_path):
    with pytest.raises(TrainingError):
        export_onnx(tmp_path / "nothing", tmp_path / "p.onnx")
    proc = subprocess.run([sys.executable, "-m", "hexsitl", "export", "onnx", str(tmp_path), "--out",
                           str(tmp_path / "p.onnx")], capture_output=True, text=True)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1


def test_standalone_example_runs_with_onnxruntime_alone(exported):
    proc = subprocess.run([sys.executable, "examples/run_onnx_policy.py", str(exported)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert "motor commands" in proc.stdout


gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")

_OBS_MAIN = r"""
#include <stdio.h>
#include "hexsitl_observation.h"
int main(void) {
    double v[28];
    while (1) {
        for (int i = 0; i < 28; ++i) if (scanf("%lf", &v[i]) != 1) return 0;
        float o[16];
        hexsitl_observation(v, v + 3, v + 6, v + 9, v + 12, v[15], v + 16, v[19], (int)v[20], o);
        for (int i = 0; i < 16; ++i) printf("%.9g ", o[i]);
        printf("\n");
    }
}
"""


@gcc
def test_c_observation_builder_equals_numpy(tmp_path):
    from importlib import resources

    header = resources.files("hexsitl.exporters") / "c" / "hexsitl_observation.h"
    shutil.copy(str(header), tmp_path / "hexsitl_observation.h")
    (tmp_path / "main.c").write_text(_OBS_MAIN)
    subprocess.run(["gcc", "-O2", "-I", str(tmp_path), str(tmp_path / "main.c"), "-lm", "-o", str(tmp_path / "obs")],
                   check=True)
    rng = np.random.default_rng(1)
    n = 200
    states = np.zeros((n, 12))
    states[:, 0:6] = rng.normal(0, 2, (n, 6))
    states[:, 6:9] = rng.uniform(-np.pi, np.pi, (n, 3)) * [1, 0.45, 1]
    states[:, 9:12] = rng.normal(0, 2, (n, 3))
    gates = rng.normal(0, 3, (2, 3))
    yaws = rng.uniform(-4, 4, 2)
    expected = observe(states, "paper", gates, yaws, np.zeros(n, int), loop=True)
    lines = [" ".join(repr(float(v))
                      for v in np.concatenate([s, gates[0], [yaws[0]], gates[1], [yaws[1]], [1.0], np.zeros(7)]))
             for s in states]
    out = subprocess.run([str(tmp_path / "obs")], input="\n".join(lines) + "\n", capture_output=True, text=True,
                         check=True)
    got = np.array([[float(v) for v in line.split()] for line in out.stdout.strip().splitlines()])
    np.testing.assert_allclose(got, expected, rtol=1e-6, atol=1e-5)


_POLICY_MAIN = r"""
#include <stdio.h>
#include "policy.h"
int main(void) {
    float o[16], u[HEXSITL_N_ACT];
    while (1) {
        for (int i = 0; i < 16; ++i) if (scanf("%f", &o[i]) != 1) return 0;
        hexsitl_policy(o, u);
        for (int i = 0; i < HEXSITL_N_ACT; ++i) printf("%.9g ", u[i]);
        printf("\n");
    }
}
"""


@gcc
def test_c_header_export_matches_onnxruntime(tiny_run, exported, tmp_path):
    from click.testing import CliRunner

    from hexsitl.cli.main import cli

    res = CliRunner().invoke(cli, ["export", "onnx", str(tiny_run), "--format", "c-header",
                                   "--out", str(tmp_path / "policy.h")])
    assert res.exit_code == 0, res.output
    (tmp_path / "main.c").write_text(_POLICY_MAIN)
    subprocess.run(["gcc", "-O2", "-std=c99", "-Wall", "-Werror", "-Wno-unused-function", "-I", str(tmp_path),
                    str(tmp_path / "main.c"), "-lm", "-o", str(tmp_path / "pol")], check=True)
    obs = np.random.default_rng(2).normal(0, 2, (500, 16)).astype(np.float32)
    lines = "\n".join(" ".join(repr(float(v)) for v in row) for row in obs) + "\n"
    out = subprocess.run([str(tmp_path / "pol")], input=lines, capture_output=True, text=True, check=True)
    got = np.array([[float(v) for v in line.split()] for line in out.stdout.strip().splitlines()])
    np.testing.assert_allclose(got, OnnxPolicy(exported)(obs), atol=1e-5)
