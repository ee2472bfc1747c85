"""The ONNX policy pilot: racing observation -> onnxruntime -> motor commands, and the policy's metadata.

Contract (the exporter writes it): input `obs` float32 [batch, 16] (hexsitl.observation), output
`motor_commands` float32 [batch, n] in [0, 1]; metadata_props `hexsitl.airframe` (JSON with at
least "genome" (n, 6), "propeller", "name"), `hexsitl.physics` ("paper" | "realistic", or a JSON
PhysicsConfig dict), `hexsitl.control_rate_hz`, `hexsitl.track` (JSON track or a bundled name),
`hexsitl.version`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hexsitl.errors import FileFormatError, require
from hexsitl.models.airframe import Airframe
from hexsitl.models.dynamics import PhysicsConfig
from hexsitl.observation import OBS_SIZE, observe

INPUT_NAME, OUTPUT_NAME = "obs", "motor_commands"
KEY_AIRFRAME, KEY_PHYSICS, KEY_RATE = "hexsitl.airframe", "hexsitl.physics", "hexsitl.control_rate_hz"
KEY_TRACK, KEY_VERSION = "hexsitl.track", "hexsitl.version"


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
        raise FileFormatError(path, None, f"not a loadable ONNX model: {exc}") from None


def _json(path, key, text):
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise FileFormatError(path, f"metadata {key}", f"not valid JSON: {exc}") from None


def read_policy_info(path, session=None) -> PolicyInfo:
    """Read and check the metadata and input/output signature of the ONNX policy at `path`."""
    path = Path(path)
    sess = session if session is not None else _session(path)
    ins, outs = sess.get_inputs(), sess.get_outputs()
    if len(ins) != 1 or ins[0].name != INPUT_NAME or ins[0].shape[-1] != OBS_SIZE:
        raise FileFormatError(path, "inputs", f"expected one input '{INPUT_NAME}' [batch, {OBS_SIZE}], "
                              f"got {[(i.name, i.shape) for i in ins]}")
    out = [o for o in outs if o.name == OUTPUT_NAME]
    if not out or not isinstance(out[0].shape[-1], int):
        raise FileFormatError(path, "outputs", f"expected an output '{OUTPUT_NAME}' [batch, n], "
                              f"got {[(o.name, o.shape) for o in outs]}")
    n_out = int(out[0].shape[-1])
    meta = dict(sess.get_modelmeta().custom_metadata_map)
    airframe = None
    if KEY_AIRFRAME in meta:
        data = _json(path, KEY_AIRFRAME, meta[KEY_AIRFRAME])
        if not isinstance(data, dict) or "genome" not in data:
            raise FileFormatError(path, f"metadata {KEY_AIRFRAME}", "expected a JSON object with a 'genome'")
        try:
            airframe = Airframe.from_genome(np.asarray(data["genome"], dtype=float),
                                            data.get("propeller", "5in"), name=str(data.get("name", "policy")))
        except (ValueError, TypeError) as exc:
            raise FileFormatError(path, f"metadata {KEY_AIRFRAME}", f"bad genome: {exc}") from None
        if airframe.n_rotors != n_out:
            raise FileFormatError(path, "outputs", f"{n_out} motor commands for a body of {airframe.n_rotors} rotors")
    rate_text = meta.get(KEY_RATE, "100")
    try:
        rate = float(rate_text)
    except ValueError:
        rate = math.nan
    if not (math.isfinite(rate) and 1.0 <= rate <= 2000.0):
        raise FileFormatError(path, f"metadata {KEY_RATE}", f"expected a rate in [1, 2000] Hz, got {rate_text!r}")
    config = _physics(path, meta.get(KEY_PHYSICS, "realistic"), 1.0 / rate)
    track = None
    if meta.get(KEY_TRACK):
        from hexsitl.tracks import Track, list_tracks, load_track

        text = meta[KEY_TRACK]
        if text in list_tracks():
            track = load_track(text)
        else:
            track = Track.from_dict(_json(path, KEY_TRACK, text), f"{path} metadata {KEY_TRACK}")
    return PolicyInfo(path=path, airframe=airframe, config=config, control_rate_hz=rate, track=track,
                      version=str(meta.get(KEY_VERSION, "unknown")), n_outputs=n_out)


def _physics(path, text: str, dt: float) -> PhysicsConfig:
    from hexsitl.errors import ConfigError

    try:
        if text.strip().startswith("{"):
            data = _json(path, KEY_PHYSICS, text)
            data = {k: v for k, v in data.items() if k in ("physics", "substeps", "inertia_clamp", "motor_tau", "drag")}
            return PhysicsConfig(dt=dt, **data)
        return PhysicsConfig(physics=text.strip(), dt=dt)
    except (ConfigError, TypeError) as exc:
        raise FileFormatError(path, f"metadata {KEY_PHYSICS}", str(exc)) from None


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
