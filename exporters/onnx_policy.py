"""Run an exported ONNX controller with onnxruntime, reading its metadata through the policy contract."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hexsitl.errors import FileFormatError, require
from hexsitl.policy_contract import INPUT_NAME, KEY_AIRFRAME, KEY_TRACK, OUTPUT_NAME, PolicyMetadata, check_signature


class OnnxPolicy:
    """A commands callable over an ONNX file: obs (N, 16) raw -> motor commands (N, n) in [0, 1].

    Opening the file checks its signature and metadata (hexsitl.policy_contract): the input
    layout, the rotor count of the output against the airframe and action entries, the physics
    and the control rate. Attributes: metadata (dict of hexsitl.* strings), contract
    (PolicyMetadata), airframe, track, physics (name), physics_config, control_rate_hz, n_act.
    """

    def __init__(self, path):
        ort = require("onnxruntime", "export")
        self.path = Path(path)
        if not self.path.is_file():
            raise FileFormatError(self.path, None, "no such ONNX file")
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1
        opts.inter_op_num_threads = 1
        try:
            self.session = ort.InferenceSession(str(self.path), opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception types
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
            raise FileFormatError(self.path, None, f"not a loadable ONNX model ({first})") from None
        self.n_act = check_signature(self.path, [(i.name, i.shape) for i in self.session.get_inputs()],
                                     [(o.name, o.shape) for o in self.session.get_outputs()])
        self.metadata = dict(self.session.get_modelmeta().custom_metadata_map)
        self.contract = PolicyMetadata.from_props(self.metadata, self.n_act, self.path)

    @property
    def control_rate_hz(self) -> float:
        """How often the policy acts (Hz; 1 / the physics' dt)."""
        return self.contract.control_rate_hz

    @property
    def airframe(self):
        if self.contract.airframe is None:
            raise FileFormatError(self.path, KEY_AIRFRAME, "metadata entry missing (not exported by hexsitl?)")
        return self.contract.airframe

    @property
    def track(self):
        if self.contract.track is None:
            raise FileFormatError(self.path, KEY_TRACK, "metadata entry missing (not exported by hexsitl?)")
        return self.contract.track

    @property
    def physics(self) -> str:
        """The physics name ("paper" | "realistic"); physics_config has all its settings."""
        return self.contract.physics.physics.value

    @property
    def physics_config(self):
        """The full PhysicsConfig the policy was trained with (dt = 1 / control_rate_hz)."""
        return self.contract.physics

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = np.ascontiguousarray(np.atleast_2d(obs), dtype=np.float32)
        return self.session.run([OUTPUT_NAME], {INPUT_NAME: x})[0].astype(np.float64)
