"""Run an exported ONNX controller with onnxruntime, reading its metadata through the policy contract."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hexsitl.errors import FileFormatError
from hexsitl.policy_contract import INPUT_NAME, KEY_AIRFRAME, KEY_TRACK, OUTPUT_NAME, open_session, read_session


class OnnxPolicy:
    """A commands callable over an ONNX file: obs (N, 16) raw -> motor commands (N, n) in [0, 1].

    Opening the file checks its signature and metadata (hexsitl.policy_contract): the input
    layout, the rotor count of the output against the airframe and action entries, the physics
    and the control rate. Attributes: metadata (dict of hexsitl.* strings), contract
    (PolicyMetadata), airframe, track, physics (name), physics_config, control_rate_hz, n_act.
    """

    def __init__(self, path):
        self.path = Path(path)
        self.session = open_session(self.path, "export")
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
        x = np.ascontiguousarray(np.atleast_2d(obs), dtype=np.float32)
        return self.session.run([OUTPUT_NAME], {INPUT_NAME: x})[0].astype(np.float64)
