"""The ONNX policy pilot: racing observation -> onnxruntime -> motor commands, and the policy's metadata.

The file's contract (input and output names and shapes, metadata keys, physics, control rate,
rotor count, observation layout) is hexsitl.policy_contract's, shared with the exporter and
OnnxPolicy; this module turns it into the SITL's PolicyInfo.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hexsitl import policy_contract as contract
from hexsitl.errors import FileFormatError, require
from hexsitl.models.airframe import Airframe
from hexsitl.models.dynamics import PhysicsConfig
from hexsitl.observation import OBS_SIZE, observe
from hexsitl.policy_contract import PolicyMetadata, check_signature

#: the contract's names, kept here for the SITL modules that import them from this module
INPUT_NAME, OUTPUT_NAME = contract.INPUT_NAME, contract.OUTPUT_NAME
KEY_AIRFRAME, KEY_PHYSICS, KEY_RATE = contract.KEY_AIRFRAME, contract.KEY_PHYSICS, contract.KEY_RATE
KEY_TRACK, KEY_VERSION = contract.KEY_TRACK, contract.KEY_VERSION


@dataclass(frozen=True)
class PolicyInfo:
    """What an exported policy says about itself.

    airframe: the body it was trained for (None when the metadata does not carry one).
    config: the physics it was trained with; config.dt = 1 / control_rate_hz.
    control_rate_hz: how often it acts (Hz). track: its training track, or None. version: hexsitl
    version that exported it. n_outputs: motor count of the output.
    """

    path: Path
    airframe: Airframe | None
    config: PhysicsConfig
    control_rate_hz: float
    track: object | None
    version: str
    n_outputs: int


def _session(path: Path):
    ort = require("onnxruntime", "sitl")
    if not path.is_file():
        raise FileFormatError(path, None, "no such ONNX file")
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    opts.log_severity_level = 3
    try:
        return ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own exception types for unreadable models
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
        raise FileFormatError(path, None, f"not a loadable ONNX model: {first}") from None


def read_policy_info(path, session=None) -> PolicyInfo:
    """Read and check the metadata and input/output signature of the ONNX policy at `path`."""
    path = Path(path)
    sess = session if session is not None else _session(path)
    n_out = check_signature(path, [(i.name, i.shape) for i in sess.get_inputs()],
                            [(o.name, o.shape) for o in sess.get_outputs()])
    meta = PolicyMetadata.from_props(dict(sess.get_modelmeta().custom_metadata_map), n_out, path)
    return PolicyInfo(path=path, airframe=meta.airframe, config=meta.physics, control_rate_hz=meta.control_rate_hz,
                      track=meta.track, version=meta.version, n_outputs=n_out)


class OnnxPilot:
    """Flies a track with an ONNX policy: `act(state, track, target) -> (n,)` motor commands."""

    def __init__(self, path):
        self.path = Path(path)
        self.session = _session(self.path)
        self.info = read_policy_info(self.path, self.session)
        self.n = self.info.n_outputs
        self._obs = np.zeros((1, OBS_SIZE), dtype=np.float32)

    def observation(self, state, track, target: int) -> np.ndarray:
        """(16,) observation of the state (nx,) flying towards gate `target` of `track`."""
        return observe(np.asarray(state)[None], self.info.config.physics, track.gate_positions,
                       track.gate_yaws, np.array([target]), track.loop)[0]

    def act(self, state, track, target: int) -> np.ndarray:
        """Motor commands (n,) float64 clipped to [0, 1]; NaN entries stay NaN (caller checks)."""
        self._obs[0] = self.observation(state, track, target)
        out = self.session.run([OUTPUT_NAME], {INPUT_NAME: self._obs})[0]
        u = np.asarray(out, dtype=float).reshape(-1)
        if u.shape != (self.n,):
            return np.full(self.n, np.nan)
        return np.clip(u, 0.0, 1.0)
