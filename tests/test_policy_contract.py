"""The ONNX policy contract (hexsitl.policy.contract): round trip, old files, and what readers refuse.

The readers' half runs on the SITL fixture policy (tests/fixtures/sitl_policy.onnx, written
before the contract: physics by name, no observation or action entry) and on copies of it
with one metadata entry changed, through both readers: OnnxPolicy and the SITL pilot.
"""

from __future__ import annotations

import json
from importlib.util import find_spec
from pathlib import Path

import pytest

from hexsitl.errors import FileFormatError
from hexsitl.models.airframe import Airframe
from hexsitl.models.dynamics import PhysicsConfig
from hexsitl.observation import OBS_NAMES
from hexsitl.policy import contract as pc
from hexsitl.policy.contract import PolicyMetadata
from hexsitl.tracks import load_track

FIXTURE = Path(__file__).parent / "fixtures" / "sitl_policy.onnx"
# what the exporter wrote as hexsitl.observation before layouts had a name
OLD_LAYOUT = {"size": 16, "names": list(OBS_NAMES), "frames": "NED world; ...",
              "units": ["m"] * 3 + ["m/s"] * 3 + ["rad"] * 3 + ["rad/s"] * 3 + ["m"] * 3 + ["rad"]}


def hexacopter_meta(physics=None, **kw) -> PolicyMetadata:
    return PolicyMetadata(n_rotors=6, physics=physics or PhysicsConfig("realistic"),
                          airframe=Airframe.load("hexacopter"), track=load_track("circle"), version="9.9", **kw)


def one_line_error(props, n_outputs=6) -> str:
    with pytest.raises(FileFormatError) as err:
        PolicyMetadata.from_props(props, n_outputs, "p.onnx")
    text = str(err.value)
    assert text.startswith("p.onnx: metadata hexsitl.") and "\n" not in text, text
    return text


# ---- writing and reading back ------------------------------------------------------------------
def test_round_trip_carries_the_full_physics_and_its_rate():
    physics = PhysicsConfig("realistic", dt=0.005, substeps=3, inertia_clamp=True, motor_tau=0.07, drag=(1e-4, 2e-4))
    meta = hexacopter_meta(physics, training={"seed": 4})
    props = meta.to_props()
    assert list(props) == list(pc.KEYS)
    assert json.loads(props["hexsitl.physics"]) == {"physics": "realistic", "dt": 0.005, "substeps": 3,
                                                    "inertia_clamp": True, "motor_tau": 0.07, "drag": [1e-4, 2e-4]}
    assert props["hexsitl.control_rate_hz"] == "200"
    back = PolicyMetadata.from_props(props, 6, "p.onnx")
    assert back == meta and back.physics == physics and back.control_rate_hz == 200.0
    assert back.training == {"seed": 4} and back.version == "9.9"


def test_a_rate_that_is_not_whole_is_written_exactly():
    meta = hexacopter_meta(PhysicsConfig("paper", dt=0.003))
    props = meta.to_props()
    assert props["hexsitl.control_rate_hz"] == repr(1 / 0.003)
    assert PolicyMetadata.from_props(props, 6).physics.dt == 0.003


def test_observation_and_action_entries_describe_this_version():
    props = hexacopter_meta().to_props()
    layout, action = json.loads(props["hexsitl.observation"]), json.loads(props["hexsitl.action"])
    assert (layout["layout"], layout["size"], layout["names"]) == ("hexsitl-gate-race-16/1", 16, list(OBS_NAMES))
    assert (action["name"], action["size"], action["range"]) == ("motor_commands", 6, [0.0, 1.0])
    assert action["mapping"] == "clip((a + 1) / 2, 0, 1) of the deterministic policy action a"


# ---- files from before the contract ------------------------------------------------------------
@pytest.mark.parametrize("physics, rate, expect", [
    ("paper", "100", PhysicsConfig("paper", dt=0.01)),
    ("realistic", "50", PhysicsConfig("realistic", dt=0.02)),
    ("paper", None, PhysicsConfig("paper", dt=0.01)),            # no rate entry: the old 100 Hz
    (None, "100", PhysicsConfig("realistic", dt=0.01)),          # no physics entry: realistic
    ('{"physics": "realistic", "motor_tau": 0.05}', "100",      # a settings dict without dt
     PhysicsConfig("realistic", dt=0.01, motor_tau=0.05)),
])
def test_a_physics_name_means_its_defaults_at_the_files_rate(physics, rate, expect):
    props = {k: v for k, v in (("hexsitl.physics", physics), ("hexsitl.control_rate_hz", rate)) if v is not None}
    meta = PolicyMetadata.from_props(props, 6)
    assert meta.physics == expect
    assert (meta.airframe, meta.track, meta.version) == (None, None, "unknown")


@pytest.mark.parametrize("observation", [None, json.dumps(OLD_LAYOUT)])
def test_old_observation_entries_are_this_layout(observation):
    props = {"hexsitl.physics": "paper"} | ({} if observation is None else {"hexsitl.observation": observation})
    assert PolicyMetadata.from_props(props, 6).physics.physics.value == "paper"


# ---- what a reader refuses ---------------------------------------------------------------------
def test_refuses_another_observation_layout():
    props = hexacopter_meta().to_props()
    layout = json.loads(props["hexsitl.observation"])
    for change, words in (({"layout": "hexsitl-gate-race-20/2", "size": 20}, "layout 'hexsitl-gate-race-20/2' of 20"),
                          ({"size": 12}, "of 12 values"),
                          ({"names": list(OBS_NAMES[::-1])}, "of 16 values")):
        text = one_line_error(props | {"hexsitl.observation": json.dumps(layout | change)})
        assert "hexsitl.observation" in text and words in text
        assert "is not the observation this hexsitl builds ('hexsitl-gate-race-16/1' of 16 values)" in text
    text = one_line_error({"hexsitl.observation": json.dumps(OLD_LAYOUT | {"names": list(OBS_NAMES[:15]) + ["x"]})})
    assert "an unnamed layout of 16 values is not the observation" in text


def test_refuses_a_body_whose_rotor_count_is_not_the_outputs():
    props = hexacopter_meta().to_props()
    props["hexsitl.airframe"] = json.dumps(Airframe.load("quadcopter").to_dict())
    props.pop("hexsitl.action")
    text = one_line_error(props)
    assert text == ("p.onnx: metadata hexsitl.airframe: the body has 4 rotors but output 'motor_commands' "
                    "has 6 motor commands")


def test_refuses_an_action_entry_of_another_size():
    props = hexacopter_meta().to_props()
    assert "says 6 motor commands but output 'motor_commands' has 4" in one_line_error(props, n_outputs=4)


@pytest.mark.parametrize("change, words", [
    ({"hexsitl.control_rate_hz": "250"}, "hexsitl.control_rate_hz: 250 Hz disagrees with the physics' dt = 0.01 s"),
    ({"hexsitl.control_rate_hz": "0"}, "hexsitl.control_rate_hz: expected a rate in [1, 2000] Hz, got '0'"),
    ({"hexsitl.control_rate_hz": "fast"}, "expected a rate in [1, 2000] Hz, got 'fast'"),
    ({"hexsitl.physics": '{"physics": "paper", "warp": 2}'}, "unknown physics settings ['warp']"),
    ({"hexsitl.physics": "quantum"}, "hexsitl.physics: "),
    ({"hexsitl.physics": '{"physics": "paper", "substeps": 0}'}, "substeps must be a positive integer"),
    ({"hexsitl.physics": "{not json"}, "hexsitl.physics: not valid JSON"),
    ({"hexsitl.airframe": '{"name": "x"}'}, "expected a JSON object with a 'genome'"),
    ({"hexsitl.observation": "[16]"}, "expected a JSON object describing the observation layout"),
])
def test_bad_entries_are_one_line_errors(change, words):
    assert words in one_line_error(hexacopter_meta().to_props() | change)


def test_signature_names_and_shapes():
    assert pc.check_signature("p.onnx", [("obs", ["batch", 16])], [("motor_commands", ["batch", 6])]) == 6
    for inputs, outputs, words in (([("obs", ["batch", 12])], [("motor_commands", ["batch", 6])], "[batch, 16]"),
                                   ([("x", ["batch", 16])], [("motor_commands", ["batch", 6])], "input 'obs'"),
                                   ([("obs", ["batch", 16])], [("u", ["batch", 6])], "output 'motor_commands'"),
                                   ([("obs", ["batch", 16])], [("motor_commands", ["batch", "n"])], "[batch, n]")):
        with pytest.raises(FileFormatError, match="p.onnx") as err:
            pc.check_signature("p.onnx", inputs, outputs)
        assert words in str(err.value) and "\n" not in str(err.value)


# ---- both readers, on files ----------------------------------------------------------------------
needs_onnx = pytest.mark.skipif(find_spec("onnx") is None or find_spec("onnxruntime") is None,
                                reason="needs onnx and onnxruntime")


READERS = ["OnnxPolicy", "read_metadata", "OnnxPilot"]


def readers():
    from hexsitl.policy.onnx import OnnxPolicy, read_metadata  # lazy: the module needs onnx to be useful
    from hexsitl.sitl.policy_pilot import OnnxPilot

    return {"OnnxPolicy": OnnxPolicy, "read_metadata": read_metadata, "OnnxPilot": OnnxPilot}


def with_meta(tmp_path, **entries) -> Path:
    """A copy of the fixture policy with metadata entries set (key with '_' for '.')."""
    import onnx

    model = onnx.load(str(FIXTURE))
    props = {p.key: p.value for p in model.metadata_props} | {k.replace("_", ".", 1): v for k, v in entries.items()}
    del model.metadata_props[:]
    for key, value in props.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    out = tmp_path / "policy.onnx"
    onnx.save(model, str(out))
    return out


@needs_onnx
@pytest.mark.parametrize("reader", READERS)
def test_every_reader_loads_the_old_fixture(reader):
    got = readers()[reader](FIXTURE)
    meta = got if reader == "read_metadata" else got.contract
    assert meta.physics == PhysicsConfig("realistic", dt=0.01)
    assert meta.airframe.same_body(Airframe.load("hexacopter")) and meta.track.name == "circle"


@needs_onnx
@pytest.mark.parametrize("reader", READERS)
@pytest.mark.parametrize("entries, words", [
    ({"hexsitl_airframe": json.dumps(Airframe.load("quadcopter").to_dict())},
     "metadata hexsitl.airframe: the body has 4 rotors but output 'motor_commands' has 6 motor commands"),
    ({"hexsitl_observation": json.dumps(pc.observation_layout() | {"layout": "hexsitl-gate-race-20/2", "size": 20})},
     "metadata hexsitl.observation: layout 'hexsitl-gate-race-20/2' of 20 values is not the observation"),
    ({"hexsitl_physics": json.dumps(PhysicsConfig("realistic", dt=0.02).to_dict())},
     "metadata hexsitl.control_rate_hz: 100 Hz disagrees with the physics' dt = 0.02 s"),
])
def test_every_reader_refuses_with_one_line(tmp_path, reader, entries, words):
    path = with_meta(tmp_path, **entries)
    with pytest.raises(FileFormatError) as err:
        readers()[reader](path)
    assert str(err.value).startswith(f"{path}: ") and words in str(err.value) and "\n" not in str(err.value)


@needs_onnx
@pytest.mark.parametrize("reader", READERS)
def test_every_reader_takes_the_full_physics(tmp_path, reader):
    physics = PhysicsConfig("realistic", dt=0.005, motor_tau=0.06)
    path = with_meta(tmp_path, hexsitl_physics=json.dumps(physics.to_dict()), hexsitl_control_rate_hz="200")
    got = readers()[reader](path)
    meta = got if reader == "read_metadata" else got.contract
    assert meta.physics == physics
    assert meta.control_rate_hz == 200.0
