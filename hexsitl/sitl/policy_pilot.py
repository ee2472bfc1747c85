"""The policy pilot: flies a mission leg with an ONNX policy (racing observation -> motor commands).

It opens the file through hexsitl.policy.onnx (`OnnxPolicy`: signature and metadata checked by
the policy contract) and adds what the vehicle needs per control step: the observation of one
state towards a target gate, and commands of exactly the policy's rotor count.
"""

from __future__ import annotations

import numpy as np

from hexsitl.observation import OBS_SIZE, observe
from hexsitl.policy.contract import INPUT_NAME, OUTPUT_NAME
from hexsitl.policy.onnx import OnnxPolicy


class OnnxPilot:
    """Flies a track with an ONNX policy: `act(state, track, target) -> (n,)` motor commands.

    Attributes: path, policy (OnnxPolicy), contract (its PolicyMetadata: airframe, physics,
    track, control rate, rotor count n).
    """

    def __init__(self, path):
        self.policy = OnnxPolicy(path, "sitl")
        self.path, self.contract = self.policy.path, self.policy.contract
        self.n = self.contract.n_rotors
        self._obs = np.zeros((1, OBS_SIZE), dtype=np.float32)

    def observation(self, state, track, target: int) -> np.ndarray:
        """(16,) observation of the state (nx,) flying towards gate `target` of `track`."""
        return observe(np.asarray(state)[None], self.contract.physics.physics, track.gate_positions,
                       track.gate_yaws, np.array([target]), track.loop)[0]

    def act(self, state, track, target: int) -> np.ndarray:
        """Motor commands (n,) float64 clipped to [0, 1]; NaN entries stay NaN (caller checks)."""
        self._obs[0] = self.observation(state, track, target)
        out = self.policy.session.run([OUTPUT_NAME], {INPUT_NAME: self._obs})[0]
        u = np.asarray(out, dtype=float).reshape(-1)
        if u.shape != (self.n,):
            return np.full(self.n, np.nan)
        return np.clip(u, 0.0, 1.0)
