"""Export a policy as one C header: weights, a float32 forward pass and the observation builder.

For microcontroller flight stacks: no allocation, no dependencies beyond math.h.
`hexsitl_policy(const float obs[16], float commands[N])` gives the same motor commands as
the ONNX export (float32 arithmetic; agreement with onnxruntime to ~1e-5).
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

from hexsitl import actions
from hexsitl.exporters.onnx_export import MlpWeights, weights_from_run
from hexsitl.observation import OBS_SIZE


def _float(v: float) -> str:
    """A C float literal of v (exact for the mapping's constants)."""
    return f"{float(v):.9e}f"


def _array(name: str, a: np.ndarray) -> str:
    flat = ", ".join(f"{float(v):.9e}f" for v in np.asarray(a, dtype=np.float32).ravel())
    return f"static const float {name}[{a.size}] = {{{flat}}};\n"


def header_text(weights: MlpWeights) -> str:
    """C source of the policy header for `weights`."""
    obs_h = (resources.files("hexsitl.exporters") / "c" / "hexsitl_observation.h").read_text()
    out = [obs_h, "\n#ifndef HEXSITL_POLICY_H\n#define HEXSITL_POLICY_H\n",
           f"#define HEXSITL_N_OBS {OBS_SIZE}\n#define HEXSITL_N_ACT {weights.n_act}\n"]
    widths = [OBS_SIZE] + [W.shape[0] for W, _ in weights.layers]
    out.append(f"#define HEXSITL_MAX_WIDTH {max(widths)}\n")
    out.append(_array("hexsitl_obs_mean", weights.mean))
    out.append(_array("hexsitl_obs_inv_std", 1.0 / np.sqrt(weights.var + weights.eps)))
    out.append(f"static const float hexsitl_obs_clip = {min(weights.clip, 3e38):.9e}f;\n")
    for i, (W, b) in enumerate(weights.layers):
        out.append(_array(f"hexsitl_W{i}", W))
        out.append(_array(f"hexsitl_b{i}", b))
    out.append("\nstatic void hexsitl_dense(const float* W, const float* b, const float* in, int n_in,\n"
               "                          float* o, int n_out, int relu) {\n"
               "    for (int r = 0; r < n_out; ++r) {\n"
               "        float acc = b[r];\n"
               "        for (int c = 0; c < n_in; ++c) acc += W[r * n_in + c] * in[c];\n"
               "        o[r] = (relu && acc < 0.0f) ? 0.0f : acc;\n"
               "    }\n}\n\n")
    out.append("/* Raw observation (HEXSITL_N_OBS) -> motor commands in [0, 1] (HEXSITL_N_ACT). */\n"
               "static void hexsitl_policy(const float obs[HEXSITL_N_OBS], float commands[HEXSITL_N_ACT]) {\n"
               "    float a[HEXSITL_MAX_WIDTH], b[HEXSITL_MAX_WIDTH];\n"
               "    for (int i = 0; i < HEXSITL_N_OBS; ++i) {\n"
               "        float z = (obs[i] - hexsitl_obs_mean[i]) * hexsitl_obs_inv_std[i];\n"
               "        a[i] = z > hexsitl_obs_clip ? hexsitl_obs_clip"
               " : (z < -hexsitl_obs_clip ? -hexsitl_obs_clip : z);\n"
               "    }\n")
    src, dst = "a", "b"
    for i, (W, _) in enumerate(weights.layers):
        last = i == len(weights.layers) - 1
        out.append(f"    hexsitl_dense(hexsitl_W{i}, hexsitl_b{i}, {src}, {W.shape[1]}, {dst}, {W.shape[0]}, "
                   f"{0 if last else 1});\n")
        src, dst = dst, src
    lo, hi = (_float(v) for v in actions.COMMAND_RANGE)
    out.append(f"    /* the action mapping of hexsitl.actions: {actions.MAPPING} */\n"
               f"    for (int i = 0; i < HEXSITL_N_ACT; ++i) {{\n"
               f"        float u = ({src}[i] + {_float(actions.OFFSET)}) * {_float(actions.SCALE)};\n"
               f"        commands[i] = u < {lo} ? {lo} : (u > {hi} ? {hi} : u);\n    }}\n}}\n#endif\n")
    return "".join(out)


def export_c_header(run_dir, out_path) -> Path:
    """Write the C header of training folder `run_dir`; returns its path."""
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(header_text(weights_from_run(run_dir)))
    return out_path
