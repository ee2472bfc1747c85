"""The ONNX policy pilot: racing observation -> onnxruntime -> motor commands, and the policy's metadata.

The file's contract (input and output names and shapes, metadata keys, physics, control rate,
rotor count, observation layout) is hexsitl.policy_contract's, shared with the exporter and
OnnxPolicy; this module turns it into the SITL's PolicyInfo.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hexsitl.models.airframe import Airframe
from hexsitl.models.dynamics import PhysicsConfig
from hexsitl.observation import OBS_SIZE, observe
from hexsitl.policy_contract import INPUT_NAME, OUTPUT_NAME, open_session, read_session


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


def read_policy_info(path, session=None) -> PolicyInfo:
    """Read and check the metadata and input/output signature of the ONNX policy at `path`."""
    path = Path(path)
    sess = session if session is not None else open_session(path, "sitl")
    _, meta = read_session(path, sess)
    return PolicyInfo(path=path, airframe=meta.airframe, config=meta.physics, control_rate_hz=meta.control_rate_hz,
                      track=meta.track, version=meta.version, n_outputs=meta.n_rotors)


class OnnxPilot:
    """Flies a track with an ONNX policy: `act(state, track, target) -> (n,)` motor commands."""

    def __init__(self, path):
        self.path = Path(path)
        self.session = open_session(self.path, "sitl")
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
