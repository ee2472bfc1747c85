"""Run an exported hexsitl controller with onnxruntime alone (no hexsitl, SB3 or torch needed).

    python examples/run_onnx_policy.py policy.onnx

Prints the metadata the file carries and the motor commands for one hover-like observation.
"""

import json
import sys

import numpy as np
import onnxruntime as ort

path = sys.argv[1] if len(sys.argv) > 1 else "policy.onnx"
session = ort.InferenceSession(path, providers=["CPUExecutionProvider"])
meta = session.get_modelmeta().custom_metadata_map
airframe = json.loads(meta["hexsitl.airframe"])
layout = json.loads(meta["hexsitl.observation"])
print(f"airframe {airframe['name']}: {len(airframe['genome'])} rotors, physics {meta['hexsitl.physics']}, "
      f"{meta['hexsitl.control_rate_hz']} Hz")
print("observation:", ", ".join(layout["names"]))

obs = np.zeros((1, 16), dtype=np.float32)
obs[0, 0] = -1.0  # 1 m before the target gate, level, at rest
commands = session.run(["motor_commands"], {"obs": obs})[0]
print("motor commands in [0, 1]:", np.round(commands[0], 4).tolist())
