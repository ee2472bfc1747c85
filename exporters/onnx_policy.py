"""Run an exported ONNX controller with onnxruntime, reading its hexsitl.* metadata."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from hexsitl.errors import FileFormatError, require
from hexsitl.observation import OBS_SIZE

RATE_KEY = "hexsitl.control_rate_hz"


class OnnxPolicy:
    """A commands callable over an ONNX file: obs (N, 16) raw -> motor commands (N, n) in [0, 1].

    Attributes: metadata (dict of hexsitl.* strings), airframe, track, physics, n_act.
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
            raise FileFormatError(self.path, None, f"not a loadable ONNX model ({str(exc).splitlines()[0][:200]})") from None
        inputs = {i.name: i for i in self.session.get_inputs()}
        outputs = {o.name: o for o in self.session.get_outputs()}
        if "obs" not in inputs or "motor_commands" not in outputs:
            raise FileFormatError(self.path, None, "not a hexsitl controller: needs input 'obs' and output 'motor_commands'")
        obs = inputs["obs"].shape
        if len(obs) != 2 or obs[1] != OBS_SIZE:
            raise FileFormatError(self.path, "inputs", f"expected input 'obs' of shape [batch, {OBS_SIZE}], "
                                                       f"got {obs}")
        self.metadata = dict(self.session.get_modelmeta().custom_metadata_map)
        shape = outputs["motor_commands"].shape
        self.n_act = shape[1] if len(shape) == 2 and isinstance(shape[1], int) else None

    @property
    def control_rate_hz(self) -> float:
        """How often the policy acts (metadata hexsitl.control_rate_hz, default 100 Hz)."""
        text = self.metadata.get(RATE_KEY, "100")
        try:
            rate = float(text)
        except ValueError:
            rate = math.nan
        if not (math.isfinite(rate) and 1.0 <= rate <= 2000.0):
            raise FileFormatError(self.path, f"metadata {RATE_KEY}", f"expected a rate in [1, 2000] Hz, got {text!r}")
        return rate

    def _meta_json(self, key):
        if key not in self.metadata:
            raise FileFormatError(self.path, key, "metadata entry missing (not exported by hexsitl?)")
        try:
            return json.loads(self.metadata[key])
        except json.JSONDecodeError:
            raise FileFormatError(self.path, key, "metadata entry is not valid JSON") from None

    @property
    def airframe(self):
        from hexsitl.models.airframe import Airframe

        d = self._meta_json("hexsitl.airframe")
        if not isinstance(d, dict) or "genome" not in d:
            raise FileFormatError(self.path, "hexsitl.airframe", "expected a JSON object with a 'genome'")
        try:
            genome = np.array(d["genome"], dtype=float)
        except (TypeError, ValueError) as exc:
            raise FileFormatError(self.path, "hexsitl.airframe", f"bad genome ({exc})") from None
        return Airframe.from_genome(genome, d.get("propeller", "5in"), name=str(d.get("name", "custom")))

    @property
    def track(self):
        from hexsitl.tracks import Track

        return Track.from_dict(self._meta_json("hexsitl.track"), source=f"{self.path}:hexsitl.track")

    @property
    def physics(self) -> str:
        return self.metadata.get("hexsitl.physics", "realistic")

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = np.ascontiguousarray(np.atleast_2d(obs), dtype=np.float32)
        return self.session.run(["motor_commands"], {"obs": x})[0].astype(np.float64)
