"""The action mapping (hexsitl.actions): its values, and every copy of it against the Python one.

Copies that cannot call the Python function are checked here for the same actions: the ONNX
graph, the C policy header and the compiled env core (hexsitl/csrc/env_core.c); the numpy env
core and the policies call it. A change to one side fails one of these tests.
"""

from __future__ import annotations

import ctypes
import shutil
from importlib.util import find_spec

import numpy as np
import pytest
from env_backends import BACKENDS

from hexsitl import actions
from hexsitl.actions import actions_to_commands

# in range, on its ends and beyond them
ACTIONS = np.array([[-1.5, -1.0, -0.5, 0.0, 0.5, 1.0], [1.5, -0.25, 0.25, 0.75, -0.75, 1e-9]])
COMMANDS = np.array([[0.0, 0.0, 0.25, 0.5, 0.75, 1.0], [1.0, 0.375, 0.625, 0.875, 0.125, 0.5 + 5e-10]])


def test_hand_computed_commands():
    got = actions_to_commands(ACTIONS)
    assert got.dtype == np.float64 and got.shape == (2, 6)
    np.testing.assert_array_equal(got, COMMANDS)
    assert actions.MAPPING.startswith("clip((a + 1) / 2, 0, 1)")
    assert (actions.OFFSET, actions.SCALE, actions.COMMAND_RANGE, actions.ACTION_RANGE) == (1.0, 0.5, (0.0, 1.0),
                                                                                            (-1.0, 1.0))


def test_dtype_is_kept_for_floats_and_float64_otherwise():
    a32 = ACTIONS.astype(np.float32)
    got = actions_to_commands(a32)
    assert got.dtype == np.float32
    np.testing.assert_array_equal(got, ((a32 + np.float32(1)) / np.float32(2)).clip(0, 1))
    ints = actions_to_commands(np.array([-2, -1, 0, 1, 2]))
    assert ints.dtype == np.float64 and ints.tolist() == [0.0, 0.0, 0.5, 1.0, 1.0]
    assert actions_to_commands(0.0) == 0.5


def linear_policy(bias: np.ndarray):
    """MlpWeights whose action is `bias` for any observation (one layer of zero weights)."""
    from hexsitl.exporters.onnx_export import MlpWeights

    n = bias.shape[0]
    return MlpWeights([(np.zeros((n, 16)), bias)], np.zeros(16), np.ones(16), 10.0, 0.0)


BIAS = np.array([-1.5, -1.0, -0.3, 0.0, 0.3, 0.999, 1.0, 2.0])


def test_numpy_forward_of_the_export_maps_with_the_function():
    got = linear_policy(BIAS).forward(np.zeros((3, 16)))
    np.testing.assert_array_equal(got, np.tile(actions_to_commands(BIAS), (3, 1)))


@pytest.mark.skipif(find_spec("onnx") is None or find_spec("onnxruntime") is None, reason="needs onnx and onnxruntime")
def test_onnx_graph_maps_as_the_function():
    import onnxruntime as ort

    from hexsitl.exporters.onnx_export import build_graph

    model = build_graph(linear_policy(BIAS))
    sess = ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"])
    got = sess.run(["motor_commands"], {"obs": np.zeros((2, 16), np.float32)})[0]
    np.testing.assert_array_equal(got, np.tile(actions_to_commands(BIAS.astype(np.float32)), (2, 1)))


@pytest.mark.skipif(shutil.which("gcc") is None and shutil.which("cc") is None, reason="needs a C compiler")
def test_c_header_maps_as_the_function():
    from hexsitl import cbuild
    from hexsitl.exporters.c_header import header_text

    if cbuild.find_compiler() is None:
        pytest.skip("no C compiler for hexsitl.cbuild")
    source = header_text(linear_policy(BIAS)) + (
        "\n__attribute__((visibility(\"default\"))) void test_policy(const float* obs, float* u) "
        "{ hexsitl_policy(obs, u); }\n")
    lib = cbuild.load_library(cbuild.build_library(source, "test-policy-mapping"))
    obs, out = np.zeros(16, np.float32), np.zeros(BIAS.size, np.float32)
    lib.test_policy(ctypes.c_void_p(obs.ctypes.data), ctypes.c_void_p(out.ctypes.data))
    np.testing.assert_array_equal(out, actions_to_commands(BIAS.astype(np.float32)))


@pytest.mark.parametrize("backend", BACKENDS)
def test_env_core_commands_are_the_functions(backend):
    """One step of each core equals the simulator stepped with actions_to_commands(actions)."""
    from hexsitl.env.config import EnvConfig, StartConfig
    from hexsitl.env.factory import make_core

    config = EnvConfig(physics="realistic", start=StartConfig(enabled=False))
    core = make_core("hexacopter", "circle", config, n_envs=2, seed=0, backend=backend)
    assert type(core).__name__ == {"numpy": "NumpyRaceCore", "compiled": "CompiledRaceCore"}[backend]
    before = np.array(core.states)
    out = core.step(ACTIONS)
    assert out.done_idx.size == 0  # no auto-reset: the states are the step's
    expect = core.sim.step(before, actions_to_commands(ACTIONS))
    np.testing.assert_array_equal(core.states, expect)
    # and the mapping matters: another one would have moved the rotors elsewhere
    other = core.sim.step(before, np.clip(ACTIONS, 0.0, 1.0))
    assert np.abs(other[:, 13:] - expect[:, 13:]).max() > 1.0


def test_commands_to_actions_inverts_the_mapping_on_the_command_range():
    from hexsitl.actions import commands_to_actions

    u = np.linspace(0.0, 1.0, 11).reshape(1, 11)
    a = commands_to_actions(u)
    assert a[0, 0] == -1.0 and a[0, -1] == 1.0 and a[0, 5] == 0.0
    np.testing.assert_allclose(actions_to_commands(a), u, rtol=0, atol=1e-15)
