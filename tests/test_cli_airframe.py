"""Tests of `hexsitl airframe show` and of the airframe drawings (hexsitl.models.plot)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from hexsitl.cli.main import cli
from hexsitl.models.airframe import Airframe
from hexsitl.models.genome import random_genome
from hexsitl.models.plot import ISO_VIEW, TOP_VIEW, describe, draw_airframe, save_airframe_png

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
T_MAX = 1.08e-6 * 3142.0**2  # N, one 5-inch rotor at full command


def run_cli(*args):
    result = CliRunner().invoke(cli, list(args), catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return result.output


def test_show_json_hexacopter_values():
    data = json.loads(run_cli("airframe", "show", "hexacopter", "--json"))
    for key in ("mass", "cg", "inertia", "hover", "thrust_to_weight", "genome", "motor_positions",
                "motor_axes", "spin", "collisions"):
        assert key in data
    mass = 0.25 + 6 * (0.0196 + 0.075 * 0.24)
    assert data["mass"] == pytest.approx(0.4756, rel=1e-12) and data["mass"] == pytest.approx(mass, rel=1e-14)
    np.testing.assert_allclose(data["cg"], 0.0, atol=1e-15)
    np.testing.assert_allclose(np.diag(data["inertia"]), (0.0045, 0.0047, 0.0091), atol=6e-5)
    assert np.array(data["genome"]).shape == (6, 6) and np.array(data["motor_positions"]).shape == (6, 3)
    assert data["spin"] == [1.0, -1.0, 1.0, -1.0, 1.0, -1.0] and data["collisions"] == []
    hover = data["hover"]
    assert hover["feasible"] is True and hover["mode"] == "free"
    # equal commands carry the weight: 6 U T_max = m g; all motors at full command give zero moment
    np.testing.assert_allclose(hover["u"], mass * 9.81 / (6 * T_MAX), rtol=1e-5)
    assert data["thrust_to_weight"] == pytest.approx(6 * T_MAX / (mass * 9.81), rel=1e-6)
    assert data["thrust_to_weight"] == hover["thrust_to_weight"]
    np.testing.assert_allclose(hover["attitude"]["euler_deg"], 0.0, atol=1e-6)
    assert data["png"] is None


def test_show_text_summary():
    out = run_cli("airframe", "show", "quadcopter")
    assert "quadcopter: 4 rotors, 5in propellers" in out
    mass = 0.25 + 4 * (0.0196 + 0.075 * 0.2)
    assert f"mass        {mass:.4f} kg" in out
    u = mass * 9.81 / (4 * T_MAX)
    assert "hover U*    [" + ", ".join([f"{u:.4f}"] * 4) + "]" in out
    assert "feasible (free attitude)" in out and "collisions  none" in out
    assert out.count(" cw\n") == 2 and out.count(" ccw\n") == 2


def test_show_png_writes_a_png(tmp_path):
    png = tmp_path / "views" / "tilted.png"
    out = run_cli("airframe", "show", "tilted", "--png", str(png))
    assert f"wrote {png}" in out
    data = png.read_bytes()
    assert data.startswith(PNG_MAGIC) and len(data) > 20_000
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    assert width > 1.5 * height  # two views side by side
    info = json.loads(run_cli("airframe", "show", "tilted", "--json", "--png", str(tmp_path / "b.png")))
    assert info["png"] == str(tmp_path / "b.png") and (tmp_path / "b.png").stat().st_size > 20_000


def test_show_colliding_file_needs_the_flag(tmp_path):
    genome = [[0.3, 0.0, 0, 0, 0, 1], [0.3, 1e-3, 0, 0, 0, 0], [0.3, math.pi / 2, 0, 0, 0, 1],
              [0.3, -math.pi / 2, 0, 0, 0, 0]]
    path = tmp_path / "clash.toml"
    path.write_text(Airframe.from_genome(genome, name="clash").save(path).read_text()
                    .replace("allow_collisions = true\n", ""))
    result = CliRunner().invoke(cli, ["airframe", "show", str(path)])
    assert result.exit_code != 0 and "allow_collisions" in str(result.exception)
    data = json.loads(run_cli("airframe", "show", str(path), "--json", "--allow-collisions"))
    assert data["collisions"] == [[0, 1]]


BAD_FILES = {
    "two arms": 'schema_version = 1\nname = "bad"\n' + '[[arms]]\nl = 0.2\npsi_a = 0.0\ntheta_a = 0.0\n'
                'psi_m = 0.0\ntheta_m = 0.0\nspin = "cw"\n' * 2,
    "syntax": "schema_version = = 1\n",
    "nan": 'schema_version = 1\nname = "bad"\n' + '[[arms]]\nl = nan\npsi_a = 0.0\ntheta_a = 0.0\n'
           'psi_m = 0.0\ntheta_m = 0.0\nspin = "cw"\n' * 3,
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_malformed_file_exits_2_with_one_line(tmp_path, case):
    bad = tmp_path / "bad.toml"
    bad.write_text(BAD_FILES[case])
    proc = subprocess.run([sys.executable, "-m", "hexsitl", "airframe", "show", str(bad)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: ") and str(bad) in lines[0]
    assert "Traceback" not in proc.stderr


def test_unknown_model_exits_2(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "hexsitl", "airframe", "show", "no-such-body"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and len(proc.stderr.splitlines()) == 1
    assert "unknown airframe" in proc.stderr and "hexacopter" in proc.stderr


# -- views --------------------------------------------------------------------------------------
def test_view_bases_are_orthonormal_and_follow_frd():
    for right, up, towards in (TOP_VIEW, ISO_VIEW):
        basis = np.stack([right, up, towards])
        np.testing.assert_allclose(basis @ basis.T, np.eye(3), atol=1e-15)
        np.testing.assert_allclose(np.cross(right, up), towards, atol=1e-15)  # right-handed screen
    right, up, towards = TOP_VIEW  # from above: y to the right, x up, -z (up) towards the viewer
    np.testing.assert_array_equal(right, [0, 1, 0])
    np.testing.assert_array_equal(up, [1, 0, 0])
    right, up, towards = ISO_VIEW  # from behind, left, above: equal foreshortening of x, y, z
    np.testing.assert_allclose(np.abs(towards), 1 / math.sqrt(3), rtol=1e-15)
    assert towards[0] < 0 and towards[1] < 0 and towards[2] < 0
    np.testing.assert_allclose(np.hypot(right, up), math.sqrt(2 / 3), rtol=1e-14)
    assert up[2] < 0  # body z (down) points down on screen


def test_draw_airframe_returns_two_views_and_accepts_axes():
    from matplotlib.figure import Figure

    body = Airframe.from_genome(random_genome(np.random.default_rng(4)), name="r4")
    top, iso = draw_airframe(body)
    assert top.figure is iso.figure
    assert top.get_xlabel() == "body y, right [m]" and top.get_ylabel() == "body x, forward [m]"
    assert "top view" in top.get_title() and "isometric" in iso.get_title()
    # every motor position lies inside the top view limits
    (x0, x1), (y0, y1) = top.get_xlim(), top.get_ylim()
    assert np.all((body.motor_positions[:, 1] > x0) & (body.motor_positions[:, 1] < x1))
    assert np.all((body.motor_positions[:, 0] > y0) & (body.motor_positions[:, 0] < y1))
    texts = [t.get_text() for t in top.texts]
    for i, s in enumerate(body.spin):
        assert f"{i} {'cw' if s > 0 else 'ccw'}" in texts
    assert {"x forward", "y right"} <= set(texts) and any(t.startswith("z down") for t in texts)
    fig = Figure()
    single = fig.add_subplot()
    assert draw_airframe(body, axes=single) is single


def _spin_arcs(ax):
    """The spin arcs (38-point lines, one per motor, in motor order) as (n, 38, 2) screen points."""
    return np.array([np.column_stack(line.get_data()) for line in ax.lines if len(line.get_xdata()) == 38])


def test_spin_arrows_turn_the_right_way_seen_from_above():
    """cw means clockwise seen from the thrust side: from above for up-thrust, from below for down-thrust."""
    up_and_down = [[0.2, 0.0, 0, 0, 0, 1], [0.2, 2.0, 0, 0, 0, 0], [0.2, -2.0, 0, 0, math.pi - 1e-9, 1],
                   [0.3, math.pi, 0, 0, math.pi - 1e-9, 0]]
    body = Airframe.from_genome(up_and_down)
    top, _ = draw_airframe(body)
    arcs = _spin_arcs(top)
    assert arcs.shape == (4, 38, 2)
    centres = body.motor_positions[:, [1, 0]]  # screen (right, up) = body (y, x)
    rel = arcs - centres[:, None, :]
    turning = np.sum(rel[:, :-1, 0] * rel[:, 1:, 1] - rel[:, :-1, 1] * rel[:, 1:, 0], axis=1)
    # negative = clockwise on the screen (seen from above)
    np.testing.assert_array_equal(np.sign(turning), [-1, 1, 1, -1])


def test_save_airframe_png(tmp_path):
    body = Airframe.load("hexacopter")
    path = save_airframe_png(body, tmp_path / "deep" / "hexa.png", title="custom title")
    assert path.read_bytes().startswith(PNG_MAGIC) and path.stat().st_size > 20_000
    assert describe(body).startswith("hexacopter: 6 rotors, 5in propellers, mass 0.4756 kg")
