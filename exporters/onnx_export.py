"""Export a trained policy as a self-describing ONNX controller: raw observations in, motor commands out.

The graph folds in the observation normalisation and the action mapping (hexsitl.actions):
  z = clip((obs - mean) / sqrt(var + eps), -clip, clip) (float64); h = relu(W h + b) per hidden layer;
  a = W_out h + b_out; motor_commands = clip((a + OFFSET) * SCALE, 0, 1) = clip((a + 1) / 2, 0, 1).
Names, shapes and metadata follow hexsitl.policy.contract.
Built with onnx.helper from the SB3 weights, so exporting needs neither torch.onnx nor onnxscript.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hexsitl import __version__, actions
from hexsitl.errors import ExportError, require
from hexsitl.learning import artifacts as art
from hexsitl.learning.config import TrainConfig
from hexsitl.learning.evaluate import trained_policy
from hexsitl.learning.train import env_config_for
from hexsitl.models.airframe import Airframe
from hexsitl.observation import OBS_SIZE
from hexsitl.policy.contract import INPUT_NAME, OUTPUT_NAME, PolicyMetadata
from hexsitl.tracks import Track

DEFAULT_OPSET = 17


@dataclass(frozen=True)
class MlpWeights:
    """The policy network as arrays: layers [(W (out, in), b (out,))], last one linear."""

    layers: list
    mean: np.ndarray
    var: np.ndarray
    clip: float
    eps: float

    @property
    def n_act(self) -> int:
        return int(self.layers[-1][0].shape[0])

    def forward(self, obs: np.ndarray) -> np.ndarray:
        """Reference numpy forward pass: obs (N, 16) -> motor commands (N, n)."""
        h = np.clip((obs - self.mean) / np.sqrt(self.var + self.eps), -self.clip, self.clip)
        for W, b in self.layers[:-1]:
            h = np.maximum(h @ W.T + b, 0.0)
        W, b = self.layers[-1]
        return actions.actions_to_commands(h @ W.T + b)


def weights_from_run(run_dir) -> MlpWeights:
    """Read the deterministic policy MLP and normalisation of a training folder."""
    pol = trained_policy(run_dir)
    sd = {k: v.detach().cpu().numpy().astype(np.float64) for k, v in pol.model.policy.state_dict().items()}
    hidden = sorted({int(k.split(".")[2]) for k in sd
                     if k.startswith("mlp_extractor.policy_net.") and k.endswith(".weight")})
    layers = [(sd[f"mlp_extractor.policy_net.{i}.weight"], sd[f"mlp_extractor.policy_net.{i}.bias"]) for i in hidden]
    layers.append((sd["action_net.weight"], sd["action_net.bias"]))
    n = pol.norm
    return MlpWeights(layers, n.mean.astype(np.float64), n.var.astype(np.float64), float(n.clip), float(n.eps))


def build_graph(weights: MlpWeights, opset: int = DEFAULT_OPSET):
    """The ONNX ModelProto of `weights` (float32, dynamic batch)."""
    onnx = require("onnx", "export")
    from onnx import TensorProto, helper, numpy_helper

    f32 = lambda a: np.asarray(a, dtype=np.float32)  # noqa: E731
    f64 = lambda a: np.asarray(a, dtype=np.float64)  # noqa: E731
    # the normalisation runs in float64 as SB3's VecNormalize does, the MLP in float32
    inits = [numpy_helper.from_array(f64(weights.mean), "obs_mean"),
             numpy_helper.from_array(f64(np.sqrt(weights.var + weights.eps)), "obs_std"),
             numpy_helper.from_array(f64(-min(weights.clip, 3e38)), "clip_lo"),
             numpy_helper.from_array(f64(min(weights.clip, 3e38)), "clip_hi"),
             numpy_helper.from_array(f32(actions.OFFSET), "action_offset"),
             numpy_helper.from_array(f32(actions.SCALE), "action_scale"),
             numpy_helper.from_array(f32(actions.COMMAND_RANGE[0]), "command_lo"),
             numpy_helper.from_array(f32(actions.COMMAND_RANGE[1]), "command_hi")]
    nodes = [helper.make_node("Cast", [INPUT_NAME], ["obs64"], to=TensorProto.DOUBLE),
             helper.make_node("Sub", ["obs64", "obs_mean"], ["centred"]),
             helper.make_node("Div", ["centred", "obs_std"], ["scaled"]),
             helper.make_node("Clip", ["scaled", "clip_lo", "clip_hi"], ["clipped"]),
             helper.make_node("Cast", ["clipped"], ["h0"], to=TensorProto.FLOAT)]
    for i, (W, b) in enumerate(weights.layers):
        inits += [numpy_helper.from_array(f32(W), f"W{i}"), numpy_helper.from_array(f32(b), f"b{i}")]
        last = i == len(weights.layers) - 1
        out = "action_mean" if last else f"z{i + 1}"
        nodes.append(helper.make_node("Gemm", [f"h{i}", f"W{i}", f"b{i}"], [out], transB=1))
        if not last:
            nodes.append(helper.make_node("Relu", [out], [f"h{i + 1}"]))
    # the action mapping of hexsitl.actions: clip((a + OFFSET) * SCALE, lo, hi), in float32
    nodes += [helper.make_node("Add", ["action_mean", "action_offset"], ["shifted"]),
              helper.make_node("Mul", ["shifted", "action_scale"], ["unclipped"]),
              helper.make_node("Clip", ["unclipped", "command_lo", "command_hi"], [OUTPUT_NAME])]
    graph = helper.make_graph(
        nodes, "hexsitl_policy",
        [helper.make_tensor_value_info(INPUT_NAME, TensorProto.FLOAT, ["batch", OBS_SIZE])],
        [helper.make_tensor_value_info(OUTPUT_NAME, TensorProto.FLOAT, ["batch", weights.n_act])],
        inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", opset)],
                              producer_name="hexsitl", producer_version=__version__)
    model.ir_version = min(model.ir_version, 8)
    onnx.checker.check_model(model)
    return model


def policy_metadata(run_dir) -> PolicyMetadata:
    """The contract metadata of a training folder: its body, track, training and full physics."""
    run_dir = Path(run_dir)
    config = TrainConfig.load(run_dir / art.CONFIG)
    airframe = Airframe.load(run_dir / art.AIRFRAME, allow_collisions=True)
    track = Track.load(str(run_dir / art.TRACK))
    summary = art.read_summary(run_dir)
    return PolicyMetadata(n_rotors=airframe.n_rotors, physics=env_config_for(config).physics,
                          airframe=airframe, track=track, version=__version__,
                          training={"steps": summary.get("steps", config.steps), "seed": config.seed,
                                    "config": config.to_dict()})


def export_onnx(run_dir, out_path, opset: int = DEFAULT_OPSET) -> Path:
    """Write the ONNX controller of training folder `run_dir` to `out_path`; returns the path."""
    run_dir = art.check_run_dir(run_dir)
    if opset < 13:
        raise ExportError(f"opset {opset} is too old: hexsitl needs opset >= 13 (Clip with inputs)")
    newest = require("onnx", "export").defs.onnx_opset_version()
    if opset > newest:
        raise ExportError(f"opset {opset} is unknown to the installed onnx package (newest {newest})")
    weights = weights_from_run(run_dir)
    meta = policy_metadata(run_dir)
    if weights.n_act != meta.n_rotors:
        raise ExportError(f"{run_dir}: the policy commands {weights.n_act} motors, its body has {meta.n_rotors} rotors")
    model = build_graph(weights, opset)
    for key, value in meta.to_props().items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_bytes(model.SerializeToString())
    return out_path
