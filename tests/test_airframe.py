"""Tests of hexsitl.models.airframe and airframe files: geometry, mass model, allocation, validation, collisions.

Expected values are computed by hand here from docs/conventions.md ("Genome", "Propeller and
motor", "Mass model"), independently of hexsitl.models.massmodel.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hexsitl.errors import AirframeError, AirframeFileError, HexsitlError
from hexsitl.models.airframe import GRAVITY, Airframe
from hexsitl.models.airframe_io import bundled_airframes
from hexsitl.models.genome import random_genome, standard_genome

PI = math.pi
KF, KM, WMAX, MOTOR, H = 1.08e-6, 1.22e-8, 3142.0, 0.0196, 5 * 0.0254  # 5-inch table
T_MAX, Q_MAX = KF * WMAX**2, KM * WMAX**2  # thrust (N) and reaction torque (N m) at U = 1
CORE, BOX, RHO = 0.25, (0.105, 0.036, 0.035), 0.075  # kg, m, kg/m


def arm(l=0.2, psi_a=0.0, theta_a=0.0, psi_m=0.0, theta_m=0.0, cw=1.0):
    return [l, psi_a, theta_a, psi_m, theta_m, cw]


def spread(n=3, l=0.2):
    """n arms of length l evenly spaced in yaw (no collisions for l >= 0.2)."""
    return [arm(l, 2 * PI * k / n, cw=k % 2) for k in range(n)]


# -- attributes, shapes and geometry convention -------------------------------------------------
@pytest.mark.parametrize("n", [3, 4, 6, 8])
def test_from_genome_attributes_and_shapes(n):
    body = Airframe.from_genome(random_genome(np.random.default_rng(n), n), name="r")
    assert body.n_rotors == n and body.name == "r" and body.propeller.name == "5in"
    assert body.genome.shape == (n, 6) and body.motor_positions.shape == (n, 3)
    assert body.motor_axes.shape == (n, 3) and body.spin.shape == (n,)
    assert body.cg.shape == (3,) and body.inertia.shape == (3, 3) and body.allocation.shape == (6, n)
    np.testing.assert_allclose(np.linalg.norm(body.motor_axes, axis=1), 1.0, rtol=1e-12)
    assert set(body.spin.tolist()) <= {1.0, -1.0}
    np.testing.assert_array_equal(body.spin, np.where(body.genome[:, 5] == 1.0, 1.0, -1.0))
    np.testing.assert_allclose(body.inertia, body.inertia.T, atol=1e-18)
    assert np.all(np.linalg.eigvalsh(body.inertia) > 0)
    assert body.weight == pytest.approx(body.mass * 9.81, rel=1e-15) and GRAVITY == 9.81
    for name in ("genome", "motor_positions", "motor_axes", "spin", "cg", "inertia", "allocation"):
        with pytest.raises(ValueError):
            getattr(body, name)[0] = 1.0  # read-only arrays
    with pytest.raises(dataclasses.FrozenInstanceError):
        body.mass = 1.0


def test_geometry_convention_hand_picked_genes():
    """r = l (cos th_a cos psi_a, cos th_a sin psi_a, sin th_a),
    d = (sin th_m cos psi_m, sin th_m sin psi_m, -cos th_m)."""
    genome = [arm(0.3, PI / 2, PI / 6, PI, PI / 2, cw=0),   # right, 30 deg below; thrust backwards
              arm(0.2, 0.0, 0.0, 0.0, 0.0, cw=1),           # forward, level; thrust up (-z)
              arm(0.1, -PI / 2, -PI / 2, PI / 2, PI / 4, cw=0.7)]  # straight up; thrust 45 deg right-up
    body = Airframe.from_genome(genome)
    c30, s45 = math.cos(PI / 6), math.sqrt(0.5)
    np.testing.assert_allclose(body.motor_positions, [[0, 0.3 * c30, 0.15], [0.2, 0, 0], [0, 0, -0.1]], atol=1e-15)
    np.testing.assert_allclose(body.motor_axes, [[-1, 0, 0], [0, 0, -1], [0, s45, -s45]], atol=1e-15)
    np.testing.assert_array_equal(body.spin, [-1.0, 1.0, 1.0])  # dir > 0.5 means clockwise
    np.testing.assert_array_equal(body.genome[:, 5], [0.0, 1.0, 1.0])


# -- mass, CG, inertia --------------------------------------------------------------------------
def test_standard_hexacopter_mass_and_raw_inertia_by_hand():
    body = Airframe.standard()
    l, mb = 0.24, RHO * 0.24
    assert body.mass == pytest.approx(0.25 + 6 * (0.0196 + 0.075 * 0.24), rel=1e-14)
    assert body.mass == pytest.approx(0.4756, rel=1e-12)
    np.testing.assert_allclose(body.cg, 0.0, atol=1e-16)
    sx, sy, sz = BOX
    box = CORE / 12 * np.array([sy**2 + sz**2, sx**2 + sz**2, sx**2 + sy**2])
    psi = np.arange(6) * PI / 3
    # point motors: sum m (y^2 + z^2) etc.; rods from the centre: (1/3) m L^2 times sin^2 of the angle to the axis
    motors = MOTOR * l**2 * np.array([np.sum(np.sin(psi) ** 2), np.sum(np.cos(psi) ** 2), 6.0])
    rods = mb * l**2 / 3 * np.array([np.sum(np.sin(psi) ** 2), np.sum(np.cos(psi) ** 2), 6.0])
    expected = box + motors + rods
    np.testing.assert_allclose(np.diag(body.inertia), expected, rtol=1e-12)
    np.testing.assert_allclose(np.diag(body.inertia), (0.0045, 0.0047, 0.0091), atol=6e-5)
    np.testing.assert_allclose(body.inertia - np.diag(np.diag(body.inertia)), 0.0, atol=1e-17)


def test_cg_of_an_asymmetric_genome_by_hand():
    genome = [arm(0.4), arm(0.1, PI / 2), arm(0.2, 0.0, PI / 2), arm(0.3, PI)]
    body = Airframe.from_genome(genome)
    mass = 0.25 + 4 * 0.0196 + 0.075 * (0.4 + 0.1 + 0.2 + 0.3)
    assert body.mass == pytest.approx(mass, rel=1e-14) and mass == pytest.approx(0.4034)
    # motors at the tips, beams at their midpoints, core at the origin
    cg = np.array([0.0196 * (0.4 - 0.3) + 0.075 * (0.4 * 0.2 - 0.3 * 0.15),
                   0.0196 * 0.1 + 0.075 * 0.1 * 0.05,
                   0.0196 * 0.2 + 0.075 * 0.2 * 0.1]) / mass
    np.testing.assert_allclose(body.cg, cg, rtol=1e-12, atol=1e-17)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_inertia_about_cg_matches_a_discretised_body(seed):
    """Full tensor (off-diagonals too) against rods cut into many point masses plus the box."""
    body = Airframe.from_genome(random_genome(np.random.default_rng(seed), 5))
    masses, points = [np.full(5, MOTOR)], [body.motor_positions]
    s = (np.arange(4000) + 0.5) / 4000  # midpoints along each rod
    for r in body.motor_positions:
        length = np.linalg.norm(r)
        masses.append(np.full(s.size, RHO * length / s.size))
        points.append(s[:, None] * r)
    m, p = np.concatenate(masses), np.concatenate(points) - body.cg
    tensor = np.einsum("i,ij->", m, p**2) * np.eye(3) - np.einsum("i,ij,ik->jk", m, p, p)
    sx, sy, sz = BOX
    tensor += CORE / 12 * np.diag([sy**2 + sz**2, sx**2 + sz**2, sx**2 + sy**2])
    tensor += CORE * (body.cg @ body.cg * np.eye(3) - np.outer(body.cg, body.cg))
    np.testing.assert_allclose(body.inertia, tensor, rtol=1e-6, atol=1e-10)


def test_inertia_clamp_helper():
    hexa = Airframe.standard()
    clamped = hexa.inertia_for(clamp=True)
    np.testing.assert_allclose(np.diag(clamped), 0.01)  # every raw term is below the 0.01 floor
    np.testing.assert_array_equal(clamped - np.diag(np.diag(clamped)), hexa.inertia - np.diag(np.diag(hexa.inertia)))
    np.testing.assert_array_equal(hexa.inertia_for(clamp=False), hexa.inertia)
    assert hexa.inertia[0, 0] < 0.005  # the stored tensor is never clamped
    long_arms = Airframe.from_genome(standard_genome(4, length=0.35))
    raw = np.diag(long_arms.inertia)
    assert raw[0] < 0.01 < raw[2]
    np.testing.assert_array_equal(np.diag(long_arms.inertia_for(True)), [0.01, 0.01, raw[2]])  # Izz kept


def test_reference_hover_model():
    mass, alloc = Airframe.standard().reference_hover_model()
    assert mass == pytest.approx(0.25 + 0.05 * 6 + 0.01 * 6 * 0.24, rel=1e-14)
    np.testing.assert_allclose(alloc, Airframe.standard().allocation, atol=1e-15)  # CG at the origin here


# -- allocation ---------------------------------------------------------------------------------
def test_allocation_columns_standard_hexacopter_by_hand():
    body = Airframe.standard()
    rx, ry = 0.24 * math.cos(PI / 3), 0.24 * math.sin(PI / 3)  # arm 1: front right, counter-clockwise
    # thrust up (-z) at (rx, ry, 0): roll moment -ry T (right side up), pitch +rx T (nose up);
    # a ccw rotor's reaction torque k_m w^2 s d = -Q (0, 0, -1) = +Q about z
    np.testing.assert_allclose(body.allocation[:, 1], [0, 0, -T_MAX, -ry * T_MAX, rx * T_MAX, Q_MAX], atol=1e-12)
    np.testing.assert_allclose(body.allocation[:, 0], [0, 0, -T_MAX, 0, 0.24 * T_MAX, -Q_MAX], atol=1e-12)
    assert T_MAX == pytest.approx(10.6620, rel=1e-5)
    np.testing.assert_allclose(body.allocation @ np.ones(6), [0, 0, -6 * T_MAX, 0, 0, 0], atol=1e-12)


def test_allocation_columns_tilted_asymmetric_body():
    genome = [arm(0.4, 0.3, 0.2, 1.0, 0.5, 1), arm(0.1, PI / 2, 0.0, -2.0, -0.4, 0),
              arm(0.25, -2.0, -0.6, 0.0, 1.2, 1)]
    body = Airframe.from_genome(genome)
    assert np.linalg.norm(body.cg) > 0.01
    for i, (l, pa, ta, pm, tm, cw) in enumerate(genome):
        r = l * np.array([math.cos(ta) * math.cos(pa), math.cos(ta) * math.sin(pa), math.sin(ta)])
        d = np.array([math.sin(tm) * math.cos(pm), math.sin(tm) * math.sin(pm), -math.cos(tm)])
        s = 1.0 if cw else -1.0
        f = T_MAX * d
        a = r - body.cg
        moment = np.array([a[1] * f[2] - a[2] * f[1], a[2] * f[0] - a[0] * f[2], a[0] * f[1] - a[1] * f[0]])
        moment += Q_MAX * s * d
        np.testing.assert_allclose(body.allocation[:3, i], f, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(body.allocation[3:, i], moment, rtol=1e-12, atol=1e-14)


# -- wrapping and validation --------------------------------------------------------------------
def test_angle_wrapping():
    body = Airframe.from_genome([arm(0.2, 3 * PI / 2), arm(0.2, 0.0, 0.0, -3 * PI / 2, 2 * PI), arm(0.2, PI)])
    assert body.genome[0, 1] == pytest.approx(-PI / 2, abs=1e-15)
    assert body.genome[1, 3] == pytest.approx(PI / 2, abs=1e-15) and body.genome[1, 4] == pytest.approx(0, abs=1e-15)
    assert body.genome[2, 1] == -PI  # pi wraps to -pi: the range is [-pi, pi)
    np.testing.assert_allclose(body.motor_positions[0], [0, -0.2, 0], atol=1e-15)
    assert np.all((body.genome[:, 1:5] >= -PI) & (body.genome[:, 1:5] < PI))
    inside = random_genome(np.random.default_rng(7))
    np.testing.assert_array_equal(Airframe.from_genome(inside).genome, inside)  # bit-exact inside the range


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(3, 8))
def test_zero_to_two_pi_genomes_give_the_same_body(seed, n):
    """The paper's [0, 2pi] ranges and the public code's [-pi, pi] describe the same bodies."""
    g = random_genome(np.random.default_rng(seed), n)
    shifted = g.copy()
    shifted[:, [1, 3]] = np.where(g[:, [1, 3]] < 0, g[:, [1, 3]] + 2 * PI, g[:, [1, 3]])
    a, b = Airframe.from_genome(g), Airframe.from_genome(shifted)
    np.testing.assert_allclose(b.genome, a.genome, atol=1e-14)
    for name in ("motor_positions", "motor_axes", "cg", "inertia", "allocation"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), atol=1e-13)
    np.testing.assert_array_equal(b.spin, a.spin)


@pytest.mark.parametrize("genome, words", [
    (np.array(spread(3))[:, :5], "shape"),
    (np.zeros(6), "shape"),
    (np.zeros((3, 6, 1)), "shape"),
    (spread(2), "3..8"),
    (spread(9, 0.4), "3..8"),
    ([arm(math.nan)] + spread(2), "not finite"),
    ([arm(0.2, math.inf)] + spread(2), "not finite"),
    ([arm(0.2, 0, 0, 0, -math.inf)] + spread(2), "not finite"),
    ([arm(0.2, 0, 0, 0, 0, math.nan)] + spread(2), "not finite"),
    ([arm(0.41)] + spread(2), "[0.09, 0.4]"),
    ([arm(0.05)] + spread(2), "[0.09, 0.4]"),
    ([arm(-0.2)] + spread(2), "[0.09, 0.4]"),
])
def test_from_genome_raises_airframe_error(genome, words):
    with pytest.raises(AirframeError) as info:
        Airframe.from_genome(genome)
    assert words in str(info.value)
    assert not isinstance(info.value, AirframeFileError)


@pytest.mark.parametrize("genome", [[arm(), arm(), [0.2, 1.0]], "abc", [["l"] * 6] * 3])
def test_ragged_or_non_numeric_genome_is_airframe_error(genome):
    with pytest.raises(AirframeError, match="genome"):
        Airframe.from_genome(genome)


def test_wrap_angle_never_returns_pi():
    from hexsitl.models.genome import wrap_angle

    below = np.nextafter(-PI, -10.0) - np.arange(40) * 4.4e-16
    wrapped = wrap_angle(np.concatenate([below, 3 * PI - np.arange(40) * 4.4e-16]))
    assert np.all((wrapped >= -PI) & (wrapped < PI))


def test_from_genome_accepts_everything_else():
    colliding = [arm(0.2), arm(0.2, 0.01), arm(0.3, PI)]
    body = Airframe.from_genome(colliding)  # collisions are reported, not refused
    assert body.collisions == ((0, 1),)
    Airframe.from_genome([arm(0.09, 10.0, -7.0, 100.0, -50.0, 0.3), arm(0.4, PI), arm(0.25, -PI / 2)])
    Airframe.from_genome(spread(8, 0.4))
    for prop in ("4in", "6in"):
        assert Airframe.from_genome(spread(3), prop).propeller.name == prop


# -- bundled airframes and round trip -----------------------------------------------------------
def test_bundled_airframes_load():
    assert {"hexacopter", "quadcopter", "tilted"} <= set(bundled_airframes())
    hexa = Airframe.load("hexacopter")
    assert hexa.name == "hexacopter" and hexa.collisions == ()
    np.testing.assert_allclose(hexa.genome, standard_genome(6), atol=1e-15)
    assert hexa.mass == pytest.approx(0.4756)
    quad = Airframe.load("quadcopter")
    assert quad.n_rotors == 4
    np.testing.assert_allclose(np.abs(quad.motor_positions[:, :2]), 0.2 * math.sqrt(0.5), atol=1e-15)
    np.testing.assert_array_equal(quad.spin, [1, -1, 1, -1])
    tilted = Airframe.load("tilted")
    assert tilted.n_rotors == 6 and np.allclose(np.abs(tilted.genome[:, 4]), 0.35)
    np.testing.assert_allclose(tilted.motor_axes[:, 2], -math.cos(0.35), rtol=1e-14)
    with pytest.raises(AirframeError, match="unknown airframe"):
        Airframe.load("no-such-body")


@pytest.mark.parametrize("seed", range(12))
def test_exact_save_load_round_trip(tmp_path, seed):
    rng = np.random.default_rng(seed)
    genome = standard_genome(6) if seed == 0 else random_genome(rng, int(rng.integers(3, 9)))
    body = Airframe.from_genome(genome, ("4in", "5in", "6in")[seed % 3], name=f"body-{seed} \"q\"")
    path = body.save(tmp_path / "sub" / "body.toml")
    back = Airframe.load(path)  # colliding bodies are saved with allow_collisions = true
    assert back == body and back.name == body.name and back.propeller == body.propeller
    np.testing.assert_array_equal(back.genome, body.genome)
    np.testing.assert_array_equal(back.allocation, body.allocation)
    assert back.inertia.tobytes() == body.inertia.tobytes()
    assert back.collisions == body.collisions
    assert Airframe.load(back.save(tmp_path / "again.toml")) == body


def test_round_trip_of_a_name_with_control_characters(tmp_path):
    body = Airframe.from_genome(standard_genome(), name="two\nlines\tand a tab")
    assert Airframe.load(body.save(tmp_path / "name.toml")).name == body.name


# -- malformed files ----------------------------------------------------------------------------
def arm_text(l="0.2", psi_a="0.0", theta_a="0.0", psi_m="0.0", theta_m="0.0", spin='"cw"', extra=""):
    return (f"\n[[arms]]\nl = {l}\npsi_a = {psi_a}\ntheta_a = {theta_a}\npsi_m = {psi_m}\n"
            f"theta_m = {theta_m}\nspin = {spin}\n{extra}")


HEAD = 'schema_version = 1\nname = "test"\npropeller = "5in"\n'
ARMS = [arm_text(psi_a=repr(2 * PI * k / 3 - (2 * PI if k == 2 else 0))) for k in range(3)]


def good_text(head=HEAD, arms=None):
    return head + "".join(ARMS if arms is None else arms)


def with_arm(k, **fields):
    arms = list(ARMS)
    psi = repr(2 * PI * k / 3 - (2 * PI if k == 2 else 0))
    arms[k] = arm_text(**{"psi_a": psi, **fields})
    return good_text(arms=arms)


def test_good_text_loads(tmp_path):
    path = tmp_path / "good.toml"
    path.write_text(good_text())
    body = Airframe.load(path)
    assert body.n_rotors == 3 and body.name == "test"


MALFORMED = {
    "too few arms": (good_text(arms=ARMS[:2]), "arms", "3..8"),
    "too many arms": (good_text(arms=[arm_text(l="0.4", psi_a=repr(0.7 * k - 3)) for k in range(9)]), "arms", "3..8"),
    "no arms table": (HEAD + "arms = 3\n", "arms", "array of tables"),
    "nan": (with_arm(0, l="nan"), "arms[0].l", "finite"),
    "inf": (with_arm(1, psi_m="inf"), "arms[1].psi_m", "finite"),
    "-inf": (with_arm(2, theta_m="-inf"), "arms[2].theta_m", "finite"),
    "long arm": (with_arm(0, l="0.5"), "arms[0].l", "[0.09, 0.4] m"),
    "short arm": (with_arm(1, l="0.01"), "arms[1].l", "[0.09, 0.4] m"),
    "angle out of range": (with_arm(2, theta_a="4.0"), "arms[2].theta_a", "[-3.14159, 3.14159] rad"),
    "unknown top key": (good_text(head=HEAD + 'colour = "red"\n'), "colour", "unknown key"),
    "unknown arm key": (with_arm(2, extra="mass = 0.1\n"), "arms[2].mass", "unknown key"),
    "missing name": (good_text(head='schema_version = 1\n'), "name", "missing"),
    "missing version": (good_text(head='name = "x"\n'), "schema_version", "missing"),
    "missing arms": (HEAD, "arms", "missing"),
    "missing arm key": (good_text(arms=ARMS[:2] + ["\n[[arms]]\nl = 0.2\npsi_a = 2.0\ntheta_a = 0.0\n"
                                                   'psi_m = 0.0\nspin = "cw"\n']), "arms[2].theta_m", "missing"),
    "string number": (with_arm(0, l='"0.2"'), "arms[0].l", "must be a number, got str"),
    "bool number": (with_arm(1, theta_a="true"), "arms[1].theta_a", "must be a number, got bool"),
    "name not a string": (good_text(head="schema_version = 1\nname = 3\n"), "name", "non-empty string"),
    "bad propeller": (good_text(head=HEAD.replace("5in", "7in")), "propeller", "must be one of"),
    "bad allow_collisions": (good_text(head=HEAD + 'allow_collisions = "yes"\n'), "allow_collisions", "true or false"),
    "bad spin": (with_arm(0, spin='"left"'), "arms[0].spin", '"cw" or "ccw"'),
    "numeric spin": (with_arm(1, spin="1"), "arms[1].spin", '"cw" or "ccw"'),
    "schema version 2": (good_text(head=HEAD.replace("= 1", "= 2")), "schema_version", "integer 1"),
    "schema version string": (good_text(head=HEAD.replace("= 1", '= "1"')), "schema_version", "integer 1"),
    "schema version float": (good_text(head=HEAD.replace("= 1", "= 1.0")), "schema_version", "integer 1"),
    "toml syntax": (good_text() + "l = = 3\n", None, "not valid TOML"),
    "duplicate key": (with_arm(0, extra="l = 0.3\n"), None, "not valid TOML"),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_file_names_file_and_field(tmp_path, case):
    text, field, words = MALFORMED[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(AirframeFileError) as info:
        Airframe.load(path)
    err = info.value
    assert isinstance(err, HexsitlError) and isinstance(err, AirframeError)
    assert err.path == str(path) and err.field == field
    assert str(path) in str(err) and words in str(err)
    if field is not None:
        assert f": {field}: " in str(err)


UNHASHABLE = {
    "list spin": (with_arm(0, spin="[1]"), "arms[0].spin"),
    "table propeller": (good_text(head=HEAD.replace('"5in"', "{ size = 5 }")), "propeller"),
}


@pytest.mark.parametrize("case", sorted(UNHASHABLE))
def test_unhashable_values_are_file_errors(tmp_path, case):
    text, field = UNHASHABLE[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(AirframeFileError) as info:
        Airframe.load(path)
    assert info.value.field == field


def test_missing_file(tmp_path):
    with pytest.raises(AirframeFileError, match="no such airframe file"):
        Airframe.load(tmp_path / "absent.toml")


# -- collisions ---------------------------------------------------------------------------------
def test_collision_detection():
    assert Airframe.standard().collisions == ()
    assert Airframe.load("quadcopter").collisions == ()
    near = Airframe.from_genome([arm(0.3), arm(0.3, 1e-3), arm(0.3, PI / 2), arm(0.3, -PI / 2)])
    assert near.collisions == ((0, 1),)
    # boxes are H x H x 2H: 0.2 m apart vertically collide (< 2H = 0.254 m), horizontally they do not (> H)
    stacked = Airframe.from_genome([arm(0.1, 0.0, PI / 2), arm(0.1, 0.0, -PI / 2), arm(0.3, PI)])
    assert stacked.collisions == ((0, 1),)
    side = Airframe.from_genome([arm(0.1, PI / 2), arm(0.1, -PI / 2), arm(0.3, PI)])
    assert side.collisions == ()
    assert H == pytest.approx(0.127) and 0.2 < 2 * H and 0.2 > H


def test_colliding_file_needs_allow_collisions(tmp_path):
    body = Airframe.from_genome([arm(0.3), arm(0.3, 1e-3), arm(0.3, PI / 2), arm(0.3, -PI / 2)], name="clash")
    assert body.collisions == ((0, 1),)
    text = body.save(tmp_path / "clash.toml").read_text()
    assert "allow_collisions = true" in text
    assert Airframe.load(tmp_path / "clash.toml") == body
    refused = tmp_path / "refused.toml"
    refused.write_text(text.replace("allow_collisions = true\n", ""))
    with pytest.raises(AirframeFileError) as info:
        Airframe.load(refused)
    assert info.value.field == "arms" and "0-1" in str(info.value) and "allow_collisions" in str(info.value)
    assert Airframe.load(refused, allow_collisions=True) == body
    with pytest.raises(AirframeFileError):
        Airframe.load(tmp_path / "clash.toml", allow_collisions=False)  # the argument overrides the file


def test_to_dict_is_json_ready():
    import json

    body = Airframe.load("tilted")
    data = json.loads(body.to_json())
    assert data["mass"] == body.mass and data["name"] == "tilted" and data["propeller"] == "5in"
    np.testing.assert_array_equal(data["allocation"], body.allocation)
    assert data["collisions"] == []
