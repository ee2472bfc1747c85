"""A policy: what an exported or trained hexsitl controller is, how it is stored and how it is opened.

One home for the concept, below learning, the exporters and the SITL (which import from it):

- contract: the ONNX policy contract (input/output names and shapes, the hexsitl.* metadata
  keys) and `PolicyMetadata`, the one metadata type every writer and reader uses;
- onnx: the ONNX reader (`OnnxPolicy`, `read_metadata`; onnxruntime loaded when a file opens);
- sb3: the SB3 loader (`load_model`, `SB3Policy`; stable-baselines3 and torch loaded when a model loads).

A policy is a plain callable: raw observations (N, 16) -> motor commands (N, n) in [0, 1].
The package imports only hexsitl's core (observation, actions, errors, models, tracks); the
training folder that holds an SB3 policy is hexsitl.learning's (`hexsitl.learning.evaluate.load_policy`).
"""

from __future__ import annotations

from hexsitl.policy.contract import PolicyMetadata
from hexsitl.policy.onnx import OnnxPolicy, read_metadata
from hexsitl.policy.sb3 import SB3Policy, load_model

__all__ = ["OnnxPolicy", "PolicyMetadata", "SB3Policy", "load_model", "read_metadata"]
