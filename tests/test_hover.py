"""Tests of the static hover test (hexsitl.models.hover): closed forms, exactness, modes, solver reuse and the CLI."""

from __future__ import annotations

import json
import math
import re

import casadi as ca
import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from hexsitl.cli.main import cli
from hexsitl.errors import ConfigError, HoverError
from hexsitl.models import hover as hover_module
from hexsitl.models.airframe import GRAVITY, Airframe
from hexsitl.models.dynamics import euler_to_rotation, quat_to_rotation
from hexsitl.models.genome import random_genome, standard_genome
from hexsitl.models.hover import (
    FORCE_TOL,
    MOMENT_TOL,
    REFERENCE_IDLE,
    HoverMode,
    attitude_from_force,
    hover,
    hover_feasible,
    hover_pass_rate,
)
from hexsitl.models.hover_vertices import moment_margins, polytope_vertices
from hexsitl.models.propellers import get_propeller

P5 = get_propeller("5in")
T_MAX = P5.k_f * P5.omega_max**2  # N per motor at full command


def rotation(quat) -> np.ndarray:
    """Body-to-world matrix of a quaternion, through the project's own CasADi helper."""
    return np.array(ca.DM(quat_to_rotation(ca.DM(quat))))


def body(theta_m=0.0, psi_m=0.0, spins=None) -> Airframe:
    """The standard hexacopter with every motor axis tilted by theta_m towards azimuth psi_m."""
    g = standard_genome(6)
    g[:, 3], g[:, 4] = psi_m, theta_m
    if spins is not None:
        g[:, 5] = spins
    return Airframe.from_genome(g)


def random_feasible(seed: int, mode="free") -> Airframe | None:
    a = Airframe.from_genome(random_genome(np.random.default_rng(seed)))
    return a if hover_feasible(a, mode) else None


# -- closed forms --------------------------------------------------------------------------
def test_standard_hexacopter_equal_commands_closed_form():
    a = Airframe.load("hexacopter")
    r = hover(a)
    m = 0.25 + 6 * (0.0196 + 0.075 * 0.24)
    assert a.mass == pytest.approx(m, rel=1e-12)
    u_star = m * GRAVITY / (6 * P5.k_f * P5.omega_max**2)
    assert r.feasible and r.mode is HoverMode.FREE
    np.testing.assert_allclose(r.u, u_star, rtol=1e-6)
    assert r.thrust_to_weight == pytest.approx(6 * T_MAX / (m * GRAVITY), rel=1e-9)
    assert r.max_force == pytest.approx(6 * T_MAX, rel=1e-9)
    assert r.input_cost == pytest.approx(6 * u_star**2, rel=1e-6)
    np.testing.assert_allclose(r.attitude, [1, 0, 0, 0], atol=1e-9)
    np.testing.assert_allclose(r.euler, 0, atol=1e-9)
    np.testing.assert_allclose(r.force_direction, [0, 0, -1], atol=1e-9)


def test_standard_hexacopter_margins_closed_form():
    # force held at (0, 0, -m g): roll <= max|r_y| m g reached by arms 4 and 5 alone; pitch by
    # arms 0, 1, 5 with yaw balanced (3/4 l m g); yaw by the three ccw arms (k_m / k_f m g)
    a = Airframe.load("hexacopter")
    r = hover(a)
    w = a.weight
    assert r.margin["roll"] == pytest.approx(math.sqrt(3) / 2 * 0.24 * w, rel=1e-9)
    assert r.margin["pitch"] == pytest.approx(0.75 * 0.24 * w, rel=1e-9)
    assert r.margin["yaw"] == pytest.approx(P5.k_m / P5.k_f * w, rel=1e-9)


def test_level_mode_standard_hexacopter_and_quadcopter():
    for name, n in (("hexacopter", 6), ("quadcopter", 4)):
        a = Airframe.load(name)
        r = hover(a, "level")
        assert r.feasible and r.mode is HoverMode.LEVEL
        np.testing.assert_allclose(r.u, a.weight / (n * T_MAX), rtol=1e-6)
        assert r.thrust_to_weight == pytest.approx(n * T_MAX / a.weight, rel=1e-9)


def test_reference_mode_uses_the_simpler_mass_model():
    a = Airframe.load("hexacopter")
    r = hover(a, HoverMode.REFERENCE)
    m_ref = 0.25 + 0.05 * 6 + 0.01 * 6 * 0.24
    assert r.mass == pytest.approx(m_ref, rel=1e-12)
    np.testing.assert_allclose(r.u, m_ref * GRAVITY / (6 * T_MAX), rtol=1e-6)
    assert r.thrust_to_weight == pytest.approx(6 * T_MAX / (m_ref * GRAVITY), rel=1e-9)
    assert np.all(r.u >= REFERENCE_IDLE)


def test_bundled_tilted_feasible_with_closed_form_command():
    a = Airframe.load("tilted")  # 0.35 rad tangential tilts, alternating: lateral forces cancel
    for mode in ("free", "level"):
        r = hover(a, mode)
        assert r.feasible
        np.testing.assert_allclose(r.u, a.weight / (6 * T_MAX * math.cos(0.35)), rtol=1e-6)
        np.testing.assert_allclose(r.euler, 0, atol=1e-7)
    assert hover(a).margin["yaw"] > 5 * hover(Airframe.load("hexacopter")).margin["yaw"]


def test_body_that_only_hovers_tilted():
    tilt = math.radians(30)
    a = body(theta_m=tilt)  # every thrust axis (sin 30, 0, -cos 30): forward and up
    assert not hover(a, "level").feasible
    assert hover(a, "level").thrust_to_weight < 1
    r = hover(a)
    assert r.feasible
    np.testing.assert_allclose(r.u, a.weight / (6 * T_MAX), rtol=1e-6)  # all forces parallel
    np.testing.assert_allclose(r.force_direction, [math.sin(tilt), 0, -math.cos(tilt)], atol=1e-9)
    np.testing.assert_allclose(r.euler, [0, tilt, 0], atol=1e-9)  # pitched up 30 deg, yaw 0
    np.testing.assert_allclose(rotation(r.attitude) @ r.force_direction, [0, 0, -1], atol=1e-9)
    q = r.attitude
    np.testing.assert_allclose(q, [math.cos(tilt / 2), 0, math.sin(tilt / 2), 0], atol=1e-9)


def test_sideways_motors_with_one_spin_direction_cannot_hover():
    # thrust along body x gives no x moment, and the reaction torques all add along +x
    a = body(theta_m=math.pi / 2, spins=np.ones(6))
    for mode in HoverMode:
        r = hover(a, mode)
        assert not r.feasible
        assert r.thrust_to_weight == pytest.approx(0, abs=1e-9)
        np.testing.assert_array_equal(r.u, 0)
        assert r.input_cost == 0 and set(r.margin.values()) == {0.0}
    with pytest.raises(HoverError, match="cannot hover"):
        hover(a).require()


def test_sideways_motors_with_alternating_spins_hover_nose_up():
    # the same body with alternating spins is a hexacopter turned on its side: it hovers
    # statically at 90 deg pitch, but nothing about body y can be produced (pitch margin 0)
    a = body(theta_m=math.pi / 2)
    assert not hover(a, "level").feasible
    r = hover(a)
    assert r.feasible
    np.testing.assert_allclose(r.euler[1], math.pi / 2, atol=1e-6)
    np.testing.assert_allclose(rotation(r.attitude) @ r.force_direction, [0, 0, -1], atol=1e-9)
    assert r.margin["pitch"] == pytest.approx(0, abs=1e-9)
    assert r.margin["roll"] > 0 and r.margin["yaw"] > 0


def test_standard_tricopter_cannot_hover():
    r = hover(Airframe.standard(3))  # three fixed rotors: the yaw torque never balances
    assert not r.feasible and r.max_force == pytest.approx(0, abs=1e-9)


def test_octocopter():
    a = Airframe.standard(8)
    np.testing.assert_allclose(hover(a).u, a.weight / (8 * T_MAX), rtol=1e-6)


# -- exactness on random bodies ------------------------------------------------------------
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(seed=st.integers(0, 2**32 - 1), mode=st.sampled_from(["free", "reference"]))
def test_random_feasible_bodies_meet_the_tolerances(seed, mode):
    a = random_feasible(seed, mode)
    assume(a is not None)
    r = hover(a, mode)
    assert r.feasible
    if mode == "reference":
        mass, alloc = a.reference_hover_model()
        lo = REFERENCE_IDLE
    else:
        mass, alloc, lo = a.mass, a.allocation, 0.0
    assert np.all(r.u >= lo) and np.all(r.u <= 1)
    assert np.max(np.abs(alloc[3:] @ r.u)) < MOMENT_TOL
    assert abs(np.linalg.norm(alloc[:3] @ r.u) / (mass * GRAVITY) - 1) < FORCE_TOL
    assert r.input_cost == pytest.approx(float(r.u @ r.u))
    np.testing.assert_allclose(rotation(r.attitude) @ r.force_direction, [0, 0, -1], atol=1e-9)
    assert r.thrust_to_weight >= 1 and r.euler[2] == 0
    assert all(v >= 0 for v in r.margin.values())


def test_maximum_force_matches_an_independent_lp():
    # max of c.(Bf u) over the zero-moment polytope, by HiGHS and by the vertices
    rng = np.random.default_rng(3)
    for _ in range(40):
        a = Airframe.from_genome(random_genome(rng))
        Bf, Bm = a.allocation[:3], a.allocation[3:]
        V = polytope_vertices(Bm / T_MAX, np.zeros(3), 0.0, 1.0)
        c = rng.normal(size=3)
        lp = linprog(-(c @ Bf), A_eq=Bm, b_eq=np.zeros(3), bounds=[(0, 1)] * 6, method="highs")
        assert (V @ Bf.T @ c).max() == pytest.approx(-lp.fun, abs=1e-7)
        assert hover(a).max_force >= np.linalg.norm(Bf @ lp.x) - 1e-7


def test_margins_match_an_independent_lp():
    checked = 0
    for seed in range(60):
        a = random_feasible(seed)
        if a is None:
            continue
        checked += 1
        r = hover(a)
        Bf, Bm = a.allocation[:3], a.allocation[3:]
        for k, name in enumerate(("roll", "pitch", "yaw")):
            others = [j for j in range(3) if j != k]
            A = np.vstack([Bf, Bm[others]])
            b = np.concatenate([Bf @ r.u, [0, 0]])
            best = [-linprog(-s * Bm[k], A_eq=A, b_eq=b, bounds=[(0, 1)] * 6, method="highs").fun
                    for s in (1, -1)]
            assert r.margin[name] == pytest.approx(max(0.0, min(best)), abs=1e-7)
    assert checked >= 20, f"only {checked} of 60 random bodies hover: too few to check the margins on"


def test_level_feasibility_matches_an_independent_lp():
    rng = np.random.default_rng(11)
    for _ in range(300):
        g = random_genome(rng)
        g[:, 4] *= 0.2  # nearly vertical axes, so that some bodies can hover level
        a = Airframe.from_genome(g)
        B = a.allocation
        lp = linprog(B[2], A_eq=np.vstack([B[3:], B[:2]]), b_eq=np.zeros(5), bounds=[(0, 1)] * 6,
                     method="highs")
        assert hover_feasible(a, "level") == (-lp.fun >= a.weight)


def test_polytope_vertices_closed_form():
    # {u in [0,1]^3 : u1 + u2 + u3 = 1.5}: the 6 permutations of (1, 0.5, 0)
    V = np.unique(np.round(polytope_vertices([[1.0, 1.0, 1.0]], [1.5], 0, 1), 12), axis=0)
    assert len(V) == 6 and all(sorted(v) == [0, 0.5, 1] for v in V.tolist())
    # a repeated row does not change the polytope; an inconsistent one empties it
    V2 = np.unique(np.round(polytope_vertices([[1.0, 1, 1], [2, 2, 2]], [1.5, 3.0], 0, 1), 12), axis=0)
    np.testing.assert_array_equal(V, V2)
    assert polytope_vertices([[1.0, 1, 1], [2, 2, 2]], [1.5, 1.0], 0, 1).shape == (0, 3)
    assert polytope_vertices([[1.0, 1, 1]], [3.5], 0, 1).shape == (0, 3)


def test_moment_margins_of_a_point_polytope_are_zero():
    a = Airframe.load("hexacopter")
    Bf, Bm = a.allocation[:3], a.allocation[3:]
    margins = moment_margins(Bf, Bm, Bf @ np.ones(6), 0, 1, T_MAX)  # full thrust: the only command
    assert margins == pytest.approx({"roll": 0.0, "pitch": 0.0, "yaw": 0.0}, abs=1e-12)


def test_attitude_from_force_turns_any_direction_up_with_zero_yaw():
    rng = np.random.default_rng(0)
    for d in rng.normal(size=(50, 3)):
        q, e = attitude_from_force(d)
        assert np.linalg.norm(q) == pytest.approx(1)
        R = rotation(q)
        np.testing.assert_allclose(R @ (d / np.linalg.norm(d)), [0, 0, -1], atol=1e-12)
        np.testing.assert_allclose(R, np.array(ca.DM(euler_to_rotation(*e))), atol=1e-12)
        assert e[2] == 0


# -- pass rates, determinism, solver reuse ----------------------------------------------------
def test_reference_pass_rate_on_random_genomes():
    # The exact test passes a body iff its zero-moment cone is nontrivial and strong enough;
    # by Wendel's theorem 6 symmetric random moment columns in R^3 leave 0 outside their hull
    # half of the time, so the exact rate sits just under 50 % (20 000 genomes: 49.5 %). The
    # paper's stochastic SLSQP test found 41-43 %. A fixed seed keeps this deterministic.
    stats = hover_pass_rate(400, seed=0, mode="reference")
    assert stats["n"] == 400 and stats["passed"] == round(400 * stats["pass_fraction"])
    assert 0.35 <= stats["pass_fraction"] <= 0.50
    assert isinstance(stats["seconds"], float) and stats["mode"] == "reference"  # wall time: reported, not judged


def test_free_and_level_pass_rates_on_random_genomes():
    free = hover_pass_rate(400, seed=1, mode="free")["pass_fraction"]
    level = hover_pass_rate(400, seed=1, mode="level")["pass_fraction"]
    assert 0.40 <= free <= 0.58 and level < 0.03


def test_deterministic():
    a = random_feasible(4) or Airframe.load("tilted")
    r1, r2 = hover(a), hover(a)
    np.testing.assert_array_equal(r1.u, r2.u)
    assert r1.to_dict() == r2.to_dict()
    s1, s2 = hover_pass_rate(60, 7, "free"), hover_pass_rate(60, 7, "free")
    s1.pop("seconds"), s2.pop("seconds")
    assert s1 == s2


def test_the_solver_is_built_once_per_rotor_count_and_reused():
    # What the former 10 ms check also guarded, without a clock: one CasADi solver per rotor
    # count, built on first use and reused for every body after it (speed: benchmarks/bench_hover.py).
    hexa_bodies = [Airframe.load("hexacopter"), Airframe.load("tilted")]
    hexa_bodies += [a for a in (random_feasible(s) for s in range(40)) if a is not None][:3]
    assert len(hexa_bodies) == 5  # three random feasible bodies among the 40 seeds
    quad = Airframe.load("quadcopter")
    first = {id(a): hover(a) for a in hexa_bodies + [quad]}
    hover_module._solver.cache_clear()
    for _ in range(3):
        for a in hexa_bodies + [quad]:
            again = hover(a)
            np.testing.assert_array_equal(again.u, first[id(a)].u)  # a rebuilt solver answers the same
    info = hover_module._solver.cache_info()
    assert info.misses == 2 and info.currsize == 2 and info.hits > 0  # n = 6 and n = 4: built once each


def test_modes_parse_and_errors():
    assert HoverMode.parse("level") is HoverMode.LEVEL and HoverMode.default is HoverMode.FREE
    with pytest.raises(ConfigError, match="unknown hover mode"):
        hover(Airframe.load("hexacopter"), "upside-down")
    with pytest.raises(ConfigError):
        hover("hexacopter")
    with pytest.raises(ConfigError):
        hover_pass_rate(0)


def test_to_dict_is_json():
    d = json.loads(json.dumps(hover(body(theta_m=math.radians(30))).to_dict()))
    assert d["mode"] == "free" and d["feasible"] is True and len(d["u"]) == 6
    assert d["attitude"]["euler_deg"] == pytest.approx([0, 30, 0], abs=1e-7)
    assert set(d["margin"]) == {"roll", "pitch", "yaw"} and "input_cost" in d
    json.dumps(hover(Airframe.standard(3)).to_dict())


# -- CLI -----------------------------------------------------------------------------------
def test_cli_model_json():
    res = CliRunner().invoke(cli, ["hover", "hexacopter", "--json"])
    assert res.exit_code == 0, res.output
    d = json.loads(res.output)
    assert d["feasible"] is True and d["airframe"] == "hexacopter" and d["mode"] == "free"
    np.testing.assert_allclose(d["u"], Airframe.load("hexacopter").weight / (6 * T_MAX), rtol=1e-6)
    assert d["thrust_to_weight"] == pytest.approx(hover(Airframe.load("hexacopter")).thrust_to_weight)
    assert d["attitude"]["quaternion"] == pytest.approx([1, 0, 0, 0], abs=1e-9)


def test_cli_model_text_and_toml_path(tmp_path):
    path = body(theta_m=math.radians(30)).save(tmp_path / "leaning.toml")
    res = CliRunner().invoke(cli, ["hover", str(path), "--mode", "level"])
    assert res.exit_code == 0 and re.search(r"^feasible +no$", res.output, re.M)
    res = CliRunner().invoke(cli, ["hover", str(path)])
    assert res.exit_code == 0 and "pitch +30.00 deg" in res.output


def test_cli_random_json_and_text():
    res = CliRunner().invoke(cli, ["hover", "--random", "40", "--seed", "3", "--reference", "--json"])
    assert res.exit_code == 0, res.output
    d = json.loads(res.output)
    assert d["passed"] == hover_pass_rate(40, 3, "reference")["passed"]
    assert {"n", "passed", "pass_fraction", "seconds"} <= set(d) and d["n"] == 40
    res = CliRunner().invoke(cli, ["hover", "--random", "20"])
    assert res.exit_code == 0 and "/20 random 6-arm genomes pass the free hover test" in res.output


def test_cli_usage_errors():
    runner = CliRunner()
    assert runner.invoke(cli, ["hover"]).exit_code == 2
    assert runner.invoke(cli, ["hover", "hexacopter", "--random", "5"]).exit_code == 2
    assert runner.invoke(cli, ["hover", "--random", "5", "--reference", "--mode", "level"]).exit_code == 2
