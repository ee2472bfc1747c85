"""Tests of hexsitl.tracks: bundled geometry, TOML round trip, validation messages, plotting and the CLI."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from hexsitl.cli.main import cli
from hexsitl.errors import HexsitlError, TrackError, TrackFileError
from hexsitl.tracks import Gate, Track, list_tracks, load_track, save_track_png

Q = math.pi / 2

# The paper's tracks (docs/conventions.md, "Tracks"): gates (x, y), yaw in units of pi/2, x/y bounds, start (x, y).
PAPER = {
    "circle": ([(0, -1.5), (1.5, 0), (0, 1.5), (-1.5, 0)], [0, 1, 2, 3], (-3, 3), (-3, 3), (-1.5, -1.5)),
    "figure8": ([(-1.5, 1.5), (0, 0), (1.5, -1.5), (3, 0), (1.5, 1.5), (0, 0), (-1.5, -1.5), (-3, 0)],
                [0, -1, 0, 1, 2, -1, 2, 1], (-4, 4), (-2.5, 2.5), (-2, 1.5)),
    "shuttlerun": ([(2, 0), (8, 0), (8, 0), (2, 0)], [0, 0, 2, 2], (-1, 11), (-1, 1), (0, 0)),
    "slalom": ([(2 * i, (0, 1, 0, -1)[i % 4]) for i in range(41)], [(1, 0, -1, 0)[i % 4] for i in range(41)],
               (-2, 83), (-3, 3), (0, -1)),
}

GOOD = """\
schema_version = 1
name = "tiny"
loop = false

[start]
position = [0.0, 0.0, -1.0]
yaw = 0.0

[bounds]
min = [-2.0, -2.0, -2.0]
max = [2.0, 2.0, 0.0]

[[gates]]
position = [1.0, 0.0, -1.0]
yaw = 0.0
size = 1.5

[[gates]]
position = [1, 1, -1]
yaw = 1.5707963267948966
"""


def write(tmp_path, text, name="track.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# -- bundled tracks ---------------------------------------------------------------------------
def test_list_tracks():
    assert list_tracks() == ["circle", "figure8", "shuttlerun", "slalom"]


@pytest.mark.parametrize("name", sorted(PAPER))
def test_bundled_track_matches_paper_lifted(name):
    xy, yaw_units, xb, yb, start = PAPER[name]
    track = load_track(name)
    assert track.name == name
    assert track.loop is True
    assert track.n_gates == len(xy) == {"circle": 4, "figure8": 8, "shuttlerun": 4, "slalom": 41}[name]
    expected = np.array([(x, y, -1.5) for x, y in xy], dtype=float)
    np.testing.assert_array_equal(track.gate_positions, expected)
    np.testing.assert_allclose(track.gate_yaws, np.array(yaw_units) * Q, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(track.gate_sizes, np.full(len(xy), 2.0))
    assert track.bounds_min == (xb[0], yb[0], -2.5)
    assert track.bounds_max == (xb[1], yb[1], -0.5)
    assert track.start_position == (start[0], start[1], -1.5)
    assert track.start_yaw == 0.0


def test_array_views_shapes_and_normals():
    track = load_track("circle")
    assert track.gate_positions.shape == (4, 3) and track.gate_positions.dtype == np.float64
    assert track.gate_yaws.shape == (4,) and track.gate_sizes.shape == (4,)
    # yaw 0, pi/2, pi, 3pi/2 -> north, east, south, west
    np.testing.assert_allclose(track.gate_normals, [[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], atol=1e-15)
    np.testing.assert_array_equal(track.bounds, [[-3, -3, -2.5], [3, 3, -0.5]])
    np.testing.assert_allclose(track.gates[1].normal, [0, 1, 0], atol=1e-15)
    with pytest.raises(ValueError):
        track.gate_positions[0, 0] = 5.0  # read-only views


def test_length():
    circle = load_track("circle")
    assert circle.length == pytest.approx(4 * 1.5 * math.sqrt(2))
    shuttle = load_track("shuttlerun")
    assert shuttle.length == pytest.approx(6 + 0 + 6 + 0)  # 2->8, 8->8, 8->2, 2->2 closing the loop
    open_track = Track.from_dict({**circle.to_dict(), "loop": False})
    assert open_track.length == pytest.approx(3 * 1.5 * math.sqrt(2))


def test_lift_moves_everything_up():
    track = load_track("circle").lift(2.0)
    assert track.gate_positions[:, 2].tolist() == [-3.5] * 4
    assert track.bounds_min[2] == -4.5 and track.bounds_max[2] == -2.5
    assert track.start_position == (-1.5, -1.5, -3.5)
    assert track.lift(-2.0) == load_track("circle")


def test_load_accepts_path_and_classmethod(tmp_path):
    path = write(tmp_path, GOOD)
    for ref in (path, str(path)):
        track = Track.load(ref)
        assert track.name == "tiny" and track.loop is False
    assert track.gates[1] == Gate((1.0, 1.0, -1.0), Q, 2.0)  # integers accepted, size defaults to 2
    assert track.gates[0].size == 1.5


# -- round trip -------------------------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(PAPER))
def test_save_load_round_trip_is_exact(tmp_path, name):
    track = load_track(name)
    assert Track.from_dict(track.to_dict()) == track
    path = track.save(tmp_path / "sub" / f"{name}.toml")
    again = load_track(path)
    assert again == track
    np.testing.assert_array_equal(again.gate_yaws, track.gate_yaws)


def test_round_trip_of_awkward_floats(tmp_path):
    gates = (Gate((0.1, 1 / 3, -1e-7), 2.0 / 3.0, 0.7), Gate((1e-300, -0.0, -1.23456789012345), -3.0, 2.5))
    track = Track("odd \"name\" \\ é", gates, (-1.0, -1.0, -2.0), (1.0, 1.0, 0.0), (0.0, 0.0, -1e-9), 1e-17, False)
    assert load_track(track.save(tmp_path / "odd.toml")) == track


# -- validation -------------------------------------------------------------------------------
def _replace(old, new, count=1):
    assert old in GOOD
    return GOOD.replace(old, new, count)


MALFORMED = {
    "one gate": (GOOD[: GOOD.rindex("[[gates]]")], "gates"),
    "gate outside": (_replace("[1, 1, -1]", "[1, 3, -1]"), "gates[1].position"),
    "start outside": (_replace("position = [0.0, 0.0, -1.0]", "position = [0.0, 0.0, 1.0]"), "start.position"),
    "nan": (_replace("yaw = 1.5707963267948966", "yaw = nan"), "gates[1].yaw"),
    "inf": (_replace("[1.0, 0.0, -1.0]", "[inf, 0.0, -1.0]"), "gates[0].position[0]"),
    "unknown top key": (_replace("loop = false", "loop = false\ncolour = 'red'"), "colour"),
    "unknown gate key": (_replace("size = 1.5", "size = 1.5\nwidth = 2.0"), "gates[0].width"),
    "unknown start key": (_replace("yaw = 0.0", "yaw = 0.0\nspeed = 1.0"), "start.speed"),
    "missing name": (_replace('name = "tiny"\n', ""), "name"),
    "missing gate yaw": (_replace("yaw = 1.5707963267948966\n", ""), "gates[1].yaw"),
    "missing bounds": (_replace("[bounds]\nmin = [-2.0, -2.0, -2.0]\nmax = [2.0, 2.0, 0.0]\n", ""), "bounds"),
    "missing max": (_replace("max = [2.0, 2.0, 0.0]\n", ""), "bounds.max"),
    "string number": (_replace("size = 1.5", "size = '1.5'"), "gates[0].size"),
    "bool number": (_replace("yaw = 1.5707963267948966", "yaw = true"), "gates[1].yaw"),
    "short vector": (_replace("[1, 1, -1]", "[1, 1]"), "gates[1].position"),
    "loop not bool": (_replace("loop = false", "loop = 1"), "loop"),
    "gates not array": (GOOD[: GOOD.index("[[gates]]")].replace("loop = false", "loop = false\ngates = 3"), "gates"),
    "start not table": (_replace("[start]\nposition = [0.0, 0.0, -1.0]\nyaw = 0.0\n", "").replace(
        "loop = false", "loop = false\nstart = 1"), "start"),
    "schema version": (_replace("schema_version = 1", "schema_version = 2"), "schema_version"),
    "no schema version": (_replace("schema_version = 1\n", ""), "schema_version"),
    "bounds reversed": (_replace("max = [2.0, 2.0, 0.0]", "max = [2.0, 2.0, -3.0]"), "bounds"),
    "zero size": (_replace("size = 1.5", "size = 0.0"), "gates[0].size"),
    "negative size": (_replace("size = 1.5", "size = -1"), "gates[0].size"),
    "empty name": (_replace('name = "tiny"', 'name = ""'), "name"),
    "name with newline": (_replace('name = "tiny"', 'name = "ti\\nny"'), "name"),
    "float schema version": (_replace("schema_version = 1", "schema_version = 1.0"), "schema_version"),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_file_names_file_and_field(tmp_path, case):
    text, field = MALFORMED[case]
    path = write(tmp_path, text)
    with pytest.raises(TrackFileError) as info:
        load_track(path)
    assert info.value.field.startswith(field)  # e.g. gates[0].position[0] for one bad element
    assert str(info.value).startswith(f"{path}: {field}")


def test_toml_syntax_error(tmp_path):
    path = write(tmp_path, _replace('name = "tiny"', 'name = "tiny'))
    with pytest.raises(TrackFileError, match="not valid TOML.*line 2") as info:
        load_track(path)
    assert str(path) in str(info.value)


def test_missing_file_and_unknown_name(tmp_path):
    with pytest.raises(TrackFileError, match="no such file.*circle"):
        load_track(tmp_path / "nope.toml")
    with pytest.raises(TrackFileError, match="no such file"):
        load_track("not_a_track")
    with pytest.raises(TrackFileError, match="not a file"):
        load_track(tmp_path)


def test_not_utf8(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_bytes(b"name = '\xff'\n")
    with pytest.raises(TrackFileError, match="UTF-8"):
        load_track(path)


def test_constructing_invalid_tracks_raises_track_error():
    gates = (Gate((0.0, 0.0, 0.0), 0.0), Gate((1.0, 0.0, 0.0), 0.0))
    box = dict(bounds_min=(-2.0, -2.0, -1.0), bounds_max=(2.0, 2.0, 1.0), start_position=(0.0, 0.0, 0.0))
    assert Track("ok", gates, **box).gates == gates
    assert Track("ok", list(gates), **box) == Track("ok", gates, **box)  # lists become tuples
    with pytest.raises(TrackError, match="gates"):
        Track("one", gates[:1], **box)
    with pytest.raises(TrackError, match=r"gates\[1\].position"):
        Track("far", (gates[0], Gate((5.0, 0.0, 0.0), 0.0)), **box)
    with pytest.raises(TrackError, match="size"):
        Gate((0.0, 0.0, 0.0), 0.0, size=0.0)
    with pytest.raises(TrackError, match="position"):
        Gate((0.0, float("nan"), 0.0), 0.0)
    with pytest.raises(TrackError, match=r"gates\[0\]"):
        Track("bad", ((0.0, 0.0, 0.0), gates[1]), **box)


# -- plotting ---------------------------------------------------------------------------------
def test_png_written(tmp_path):
    path = save_track_png(load_track("figure8"), tmp_path / "figs" / "f8.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 5000


def test_png_with_trajectory_and_speeds(tmp_path):
    s = np.linspace(0.0, 2 * np.pi, 50)
    trajectory = np.stack([1.5 * np.sin(s), -1.5 * np.cos(s), np.full_like(s, -1.5)], axis=1)
    path = save_track_png(load_track("circle"), tmp_path / "c.png", trajectory=trajectory, speeds=1 + s)
    assert path.stat().st_size > 5000
    with pytest.raises(ValueError, match="speeds"):
        save_track_png(load_track("circle"), tmp_path / "x.png", trajectory=trajectory, speeds=s[:-1])
    with pytest.raises(ValueError, match="trajectory"):
        save_track_png(load_track("circle"), tmp_path / "x.png", trajectory=trajectory[:, :2])


# -- CLI --------------------------------------------------------------------------------------
def test_cli_show_json():
    result = CliRunner().invoke(cli, ["track", "show", "circle", "--json"])
    assert result.exit_code == 0, result.output
    info = json.loads(result.output)
    assert info["name"] == "circle" and info["n_gates"] == 4 and info["loop"] is True
    assert info["length"] == pytest.approx(6 * math.sqrt(2))
    assert info["gates"][1]["position"] == [1.5, 0.0, -1.5]
    assert Track.from_dict({k: info[k] for k in load_track("circle").to_dict()}) == load_track("circle")


def test_cli_show_text_and_png(tmp_path):
    png = tmp_path / "slalom.png"
    result = CliRunner().invoke(cli, ["track", "show", "slalom", "--png", str(png)])
    assert result.exit_code == 0, result.output
    assert "slalom" in result.output and "41" in result.output and "gate 40" in result.output
    assert png.stat().st_size > 0


def test_cli_list():
    result = CliRunner().invoke(cli, ["track", "list"])
    assert result.exit_code == 0 and result.output.split() == list_tracks()


def test_cli_malformed_file_exits_2_with_one_line(tmp_path):
    path = write(tmp_path, MALFORMED["gate outside"][0])
    proc = subprocess.run([sys.executable, "-m", "hexsitl", "track", "show", str(path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "gates[1].position" in lines[0] and str(path) in lines[0]
    assert proc.stdout == ""


def test_errors_are_hexsitl_errors(tmp_path):
    with pytest.raises(HexsitlError):
        load_track(write(tmp_path, "schema_version = 1\n"))
