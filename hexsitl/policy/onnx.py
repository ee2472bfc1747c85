"""The ONNX policy reader: open an exported controller with onnxruntime and read its metadata.

Every reader of a policy file goes through here: `OnnxPolicy` (a commands callable, used by
evaluation, the exporters and the SITL's policy pilot) and `read_metadata` (the metadata alone,
for the MJCF exporter and the ground station). The file's contract is hexsitl.policy.contract's.
onnxruntime (the "export" or "sitl" extra) is imported only when a file is opened.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hexsitl.errors import FileFormatError, require
from hexsitl.policy.contract import INPUT_NAME, KEY_AIRFRAME, KEY_TRACK, OUTPUT_NAME, PolicyMetadata, check_signature


def open_session(path, extra: str = "export"):
    """An onnxruntime session of the policy file at `path` (one thread, CPU, warnings off).

    extra: the pip extra that brings onnxruntime, named when it is missing ("sitl", "export").
    Raises FileFormatError (one line) for a missing or unloadable file.
    """
    ort = require("onnxruntime", extra)
    path = Path(path)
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


def read_session(path, session) -> tuple[dict, PolicyMetadata]:
    """(metadata props, checked PolicyMetadata) of an open session: signature, then metadata."""
    n_out = check_signature(path, [(i.name, i.shape) for i in session.get_inputs()],
                            [(o.name, o.shape) for o in session.get_outputs()])
    props = dict(session.get_modelmeta().custom_metadata_map)
    return props, PolicyMetadata.from_props(props, n_out, path)


def read_metadata(path, extra: str = "export") -> PolicyMetadata:
    """The checked metadata (and signature) of the ONNX policy at `path`."""
    return OnnxPolicy(path, extra).contract


class OnnxPolicy:
    """A commands callable over an ONNX file: obs (N, 16) raw -> motor commands (N, n) in [0, 1].

    Opening the file checks its signature and metadata (hexsitl.policy.contract): the input
    layout, the rotor count of the output against the airframe and action entries, the physics
    and the control rate. Attributes: path, session, metadata (dict of hexsitl.* strings),
    contract (PolicyMetadata), airframe, track, physics (name), physics_config, control_rate_hz,
    n_act. extra: the pip extra named when onnxruntime is missing.
    """

    def __init__(self, path, extra: str = "export"):
        self.path = Path(path)
        self.session = open_session(self.path, extra)
        self.metadata, self.contract = read_session(self.path, self.session)
        self.n_act = self.contract.n_rotors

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
        """Raw observations (N, 16) -> motor commands (N, n) float64 (the graph clips to [0, 1])."""
        x = np.ascontiguousarray(np.atleast_2d(obs), dtype=np.float32)
        return self.session.run([OUTPUT_NAME], {INPUT_NAME: x})[0].astype(np.float64)
