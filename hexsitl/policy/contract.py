"""The ONNX policy contract: what an exported hexsitl controller holds, in one place.

The exporter (hexsitl.exporters.onnx_export) writes it and every reader (hexsitl.policy.onnx:
OnnxPolicy, read_metadata; the SITL's policy pilot builds on OnnxPolicy) reads it through this
module:

- one input INPUT_NAME, float32 [batch, OBS_SIZE]: the raw racing observation of layout
  OBS_LAYOUT (hexsitl.observation);
- one output OUTPUT_NAME, float32 [batch, n]: motor commands U in [0, 1], one per rotor;
- metadata_props, all strings, under the keys KEY_*: see `PolicyMetadata`.

Files written before this contract still load: a physics *name* ("paper" | "realistic") means
that physics with PhysicsConfig's defaults at the file's control rate (the old exporter always
wrote 100 Hz, LEGACY_RATE_HZ, which is also assumed when the rate is missing); a missing
physics entry means LEGACY_PHYSICS; an observation entry without a layout name is accepted
when its size and names are this layout's, and a missing one is accepted on the input shape.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass

from hexsitl import __version__
from hexsitl.actions import COMMAND_RANGE, MAPPING
from hexsitl.errors import FileFormatError, HexsitlError
from hexsitl.models.airframe import Airframe
from hexsitl.models.dynamics import PhysicsConfig
from hexsitl.observation import OBS_FRAMES, OBS_LAYOUT, OBS_NAMES, OBS_SIZE, OBS_UNITS
from hexsitl.tracks import Track, list_tracks, load_track

INPUT_NAME = "obs"
OUTPUT_NAME = "motor_commands"

KEY_VERSION = "hexsitl.version"
KEY_AIRFRAME = "hexsitl.airframe"
KEY_OBSERVATION = "hexsitl.observation"
KEY_ACTION = "hexsitl.action"
KEY_RATE = "hexsitl.control_rate_hz"
KEY_PHYSICS = "hexsitl.physics"
KEY_TRACK = "hexsitl.track"
KEY_TRAINING = "hexsitl.training"
#: every key the exporter writes (airframe, track and training only when known)
KEYS = (KEY_VERSION, KEY_AIRFRAME, KEY_OBSERVATION, KEY_ACTION, KEY_RATE, KEY_PHYSICS, KEY_TRACK,
        KEY_TRAINING)

#: control rates (Hz) a reader accepts
RATE_LIMITS_HZ = (1.0, 2000.0)
#: what files written before this contract mean when they lack an entry
LEGACY_RATE_HZ = 100.0
LEGACY_PHYSICS = "realistic"
#: how closely hexsitl.control_rate_hz and the physics' dt must agree (relative)
RATE_TOLERANCE = 1e-9

_PHYSICS_FIELDS = tuple(f.name for f in dataclasses.fields(PhysicsConfig))


def observation_layout() -> dict:
    """The hexsitl.observation descriptor of the observation this version builds."""
    return {"layout": OBS_LAYOUT, "size": OBS_SIZE, "names": list(OBS_NAMES), "units": list(OBS_UNITS),
            "frames": OBS_FRAMES,
            "definition": "hexsitl.observation.observe (numpy) / exporters/c/hexsitl_observation.h (C)"}


def action_descriptor(n_rotors: int) -> dict:
    """The hexsitl.action descriptor of a policy commanding n_rotors motors."""
    return {"name": OUTPUT_NAME, "size": int(n_rotors), "range": list(COMMAND_RANGE),
            "meaning": "normalised thrust U_i = (omega_i/omega_max)^2 per rotor, in arm order",
            "mapping": MAPPING}


def check_signature(path, inputs, outputs) -> int:
    """Check the graph's inputs and outputs, each a list of (name, shape); returns the rotor count.

    Shapes are as onnxruntime reports them (a named batch dimension is a string).
    """
    inputs, outputs = [(n, list(s)) for n, s in inputs], [(n, list(s)) for n, s in outputs]
    if len(inputs) != 1 or inputs[0][0] != INPUT_NAME or len(inputs[0][1]) != 2 or inputs[0][1][1] != OBS_SIZE:
        raise FileFormatError(path, "inputs", f"expected one input '{INPUT_NAME}' of shape [batch, {OBS_SIZE}], "
                                              f"got {inputs}")
    shape = dict(outputs).get(OUTPUT_NAME)
    if shape is None or len(shape) != 2 or not isinstance(shape[1], int) or shape[1] < 1:
        raise FileFormatError(path, "outputs", f"expected an output '{OUTPUT_NAME}' of shape [batch, n] "
                                               f"with n the rotor count, got {outputs}")
    return int(shape[1])


def format_rate(rate_hz: float) -> str:
    """The hexsitl.control_rate_hz text of a rate: '100' for whole numbers, else exact digits."""
    rate_hz = float(rate_hz)
    return str(int(rate_hz)) if rate_hz.is_integer() else repr(rate_hz)


@dataclass(frozen=True)
class PolicyMetadata:
    """What an exported policy says about itself (its hexsitl.* metadata_props).

    Attributes:
        n_rotors: motors commanded (the width of OUTPUT_NAME; hexsitl.action "size").
        physics: the full physics the policy was trained with (hexsitl.physics, JSON);
            physics.dt is the control step, 1 / control_rate_hz (hexsitl.control_rate_hz).
        airframe: the body it was trained for, or None (hexsitl.airframe: Airframe.to_dict()).
        track: its training track, or None (hexsitl.track: Track.to_dict(), or a bundled name).
        version: the hexsitl version that exported it (hexsitl.version).
        training: steps, seed and config of the training, or None (hexsitl.training).
    The observation layout (hexsitl.observation) and the action descriptor (hexsitl.action) are
    not fields: a file always carries this version's, and `from_props` refuses any other.
    """

    n_rotors: int
    physics: PhysicsConfig
    airframe: Airframe | None = None
    track: Track | None = None
    version: str = __version__
    training: dict | None = dataclasses.field(default=None, compare=False)

    @property
    def control_rate_hz(self) -> float:
        return 1.0 / self.physics.dt

    def to_props(self) -> dict[str, str]:
        """The metadata_props entries (key -> string) of this policy."""
        props = {KEY_VERSION: str(self.version),
                 KEY_OBSERVATION: json.dumps(observation_layout()),
                 KEY_ACTION: json.dumps(action_descriptor(self.n_rotors)),
                 KEY_RATE: format_rate(self.control_rate_hz),
                 KEY_PHYSICS: json.dumps(self.physics.to_dict())}
        if self.airframe is not None:
            props[KEY_AIRFRAME] = json.dumps(self.airframe.to_dict())
        if self.track is not None:
            props[KEY_TRACK] = json.dumps(self.track.to_dict())
        if self.training is not None:
            props[KEY_TRAINING] = json.dumps(self.training)
        return {k: props[k] for k in KEYS if k in props}

    @classmethod
    def from_props(cls, props: dict, n_outputs: int, path=None) -> PolicyMetadata:
        """Read and check the metadata of a file whose output has n_outputs commands.

        Raises FileFormatError (one line, naming the file and the entry) for an entry that does
        not parse, an observation layout other than this version's, a rotor count (airframe or
        action) other than n_outputs, or a control rate that disagrees with the physics' dt.
        """
        props = dict(props)
        _check_observation(path, props.get(KEY_OBSERVATION))
        _check_action(path, props.get(KEY_ACTION), n_outputs)
        airframe = _airframe(path, props.get(KEY_AIRFRAME), n_outputs)
        physics = _physics(path, props.get(KEY_PHYSICS), props.get(KEY_RATE))
        training = _json(path, KEY_TRAINING, props[KEY_TRAINING]) if props.get(KEY_TRAINING) else None
        return cls(n_rotors=int(n_outputs), physics=physics, airframe=airframe,
                   track=_track(path, props.get(KEY_TRACK)), version=str(props.get(KEY_VERSION, "unknown")),
                   training=training)


# ---- reading the entries -----------------------------------------------------------------------
def _fail(path, key: str, problem: str):
    return FileFormatError(path, f"metadata {key}", problem)


def _json(path, key: str, text: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise _fail(path, key, f"not valid JSON ({exc})") from None


def _object(path, key: str, text: str, what: str) -> dict:
    data = _json(path, key, text)
    if not isinstance(data, dict):
        raise _fail(path, key, f"expected a JSON object {what}")
    return data


def _check_observation(path, text: str | None) -> None:
    if text is None:  # files from before the contract: the input shape alone was checked
        return
    d = _object(path, KEY_OBSERVATION, text, "describing the observation layout")
    size, names, layout = d.get("size"), d.get("names"), d.get("layout")
    names_ok = names is None or names == list(OBS_NAMES)
    if layout is None:  # written before layouts were named: the racing layout, recognised by its names
        ok, got = size == OBS_SIZE and names is not None and names_ok, f"an unnamed layout of {size} values"
    else:
        ok, got = layout == OBS_LAYOUT and size == OBS_SIZE and names_ok, f"layout {layout!r} of {size} values"
    if not ok:
        raise _fail(path, KEY_OBSERVATION, f"{got} is not the observation this hexsitl builds "
                                           f"({OBS_LAYOUT!r} of {OBS_SIZE} values)")


def _check_action(path, text: str | None, n_outputs: int) -> None:
    if text is None:
        return
    size = _object(path, KEY_ACTION, text, "describing the action").get("size")
    if size != n_outputs:
        raise _fail(path, KEY_ACTION, f"says {size} motor commands but output '{OUTPUT_NAME}' has {n_outputs}")


def _airframe(path, text: str | None, n_outputs: int) -> Airframe | None:
    if text is None:
        return None
    d = _object(path, KEY_AIRFRAME, text, "with a 'genome'")
    if "genome" not in d:
        raise _fail(path, KEY_AIRFRAME, "expected a JSON object with a 'genome'")
    try:
        airframe = Airframe.from_genome(d["genome"], d.get("propeller", "5in"), name=str(d.get("name", "policy")))
    except (HexsitlError, ValueError, TypeError, KeyError) as exc:
        raise _fail(path, KEY_AIRFRAME, f"bad body ({exc})") from None
    if airframe.n_rotors != n_outputs:
        raise _fail(path, KEY_AIRFRAME, f"the body has {airframe.n_rotors} rotors but output '{OUTPUT_NAME}' "
                                        f"has {n_outputs} motor commands")
    return airframe


def _rate(path, text: str | None) -> float | None:
    if text is None:
        return None
    try:
        rate = float(text)
    except ValueError:
        rate = math.nan
    lo, hi = RATE_LIMITS_HZ
    if not (math.isfinite(rate) and lo <= rate <= hi):
        raise _fail(path, KEY_RATE, f"expected a rate in [{lo:g}, {hi:g}] Hz, got {text!r}")
    return rate


def _physics(path, text: str | None, rate_text: str | None) -> PhysicsConfig:
    rate = _rate(path, rate_text)
    text = LEGACY_PHYSICS if text is None else text.strip()
    if text.startswith("{"):
        data = _object(path, KEY_PHYSICS, text, "of physics settings")
        unknown = sorted(set(data) - set(_PHYSICS_FIELDS))
        if unknown:
            raise _fail(path, KEY_PHYSICS, f"unknown physics settings {unknown} (known: {list(_PHYSICS_FIELDS)})")
    else:  # a physics name: PhysicsConfig's defaults for it
        data = {"physics": text}
    if "dt" not in data:
        data["dt"] = 1.0 / (LEGACY_RATE_HZ if rate is None else rate)
    try:
        config = PhysicsConfig(**data)
    except (HexsitlError, ValueError, TypeError) as exc:
        raise _fail(path, KEY_PHYSICS, str(exc)) from None
    if rate is not None and abs(rate * config.dt - 1.0) > RATE_TOLERANCE:
        raise _fail(path, KEY_RATE, f"{rate_text} Hz disagrees with the physics' dt = {config.dt!r} s "
                                    f"({KEY_PHYSICS})")
    return config


def _track(path, text: str | None) -> Track | None:
    if not text:
        return None
    if text in list_tracks():
        return load_track(text)
    return Track.from_dict(_json(path, KEY_TRACK, text), f"{path}: metadata {KEY_TRACK}")
