"""`paper` physics against an independent statement of the paper's public simulator (issue #12 §6).

The functions below the banner restate, in plain numpy and from the facts of the public code
(github JedMuff/airevolve, its drone configuration and simulator), how that code builds a body's
mass properties and flies it; nothing here calls hexsitl's mass model or dynamics. Facts used:

- mass: 0.25 kg core + per arm a point motor (0.0196 kg, 5 in) at the tip and a rod of
  0.075 kg/m from the core centre to the tip; CG from the motors at the tips and the rods'
  masses at their midpoints.
- inertia about the CG, entry by entry: the core box (105 x 36 x 35 mm) moved to the CG; each
  motor as a point mass; each rod as a point mass at its midpoint **plus only the diagonal of
  its own tensor**, I_perp (1 - e_k^2) with I_perp = m L^2 / 12 along axis k (the rod's own
  products of inertia -I_perp e_j e_k are never added); products are stored with a minus sign
  (I_xy = -sum m x y). Then entries below 1e-12 are zeroed, the tensor symmetrised, and every
  diagonal entry raised to at least 0.01 kg m^2.
- flight: 12 states, ZYX Euler angles, v' = (R Bf U + (0, 0, m g)) / m, Euler-rate kinematics,
  w' = I^-1 (Bm U - w x I w), U = clip((a + 1) / 2, 0, 1) already applied, and the training
  env's explicit Euler step x + dt f(x) with dt = 0.01 s.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexsitl.models.airframe import Airframe
from hexsitl.models.dynamics import ParamLayout, PhysicsConfig, body_inertia
from hexsitl.models.genome import random_genome
from hexsitl.models.hover import hover
from hexsitl.simulator import Simulator

# ---- independent statement of the public model ---------------------------------------------
G, DT = 9.81, 0.01
K_F, K_M, W_MAX, MOTOR = 1.08e-6, 1.22e-8, 3142.0, 0.0196
CORE, ROD_PER_M = 0.25, 0.075
BOX = (0.105, 0.036, 0.035)
FLOOR = 0.01


def arms(genome):
    """Motor positions (n, 3), thrust axes (n, 3), spin (n,): FRD, theta_m = 0 thrusts up."""
    rows = []
    for l, psa, tha, psm, thm, cw in genome:
        pos = (l * math.cos(tha) * math.cos(psa), l * math.cos(tha) * math.sin(psa), l * math.sin(tha))
        axis = (math.sin(thm) * math.cos(psm), math.sin(thm) * math.sin(psm), -math.cos(thm))
        rows.append((pos, axis, 1.0 if cw > 0.5 else -1.0))
    return (np.array([r[0] for r in rows]), np.array([r[1] for r in rows]), np.array([r[2] for r in rows]))


def public_mass_model(genome, rod_products=False):
    """(mass, cg, unclamped inertia) entry by entry as the public code sums them.

    rod_products=True adds what the public code leaves out (each rod's own products of inertia):
    the physically full tensor, for the test that shows the difference matters."""
    pos, _, _ = arms(genome)
    length = np.sqrt((pos**2).sum(1))
    rod = ROD_PER_M * length
    mass = CORE + float(np.sum(MOTOR + rod))
    cg = np.zeros(3)
    for p, mr in zip(pos, rod):
        cg += MOTOR / mass * p + mr / mass * 0.5 * p
    a, b, c = BOX
    ix = CORE / 12 * (b * b + c * c) + CORE * (cg[1] ** 2 + cg[2] ** 2)
    iy = CORE / 12 * (a * a + c * c) + CORE * (cg[0] ** 2 + cg[2] ** 2)
    iz = CORE / 12 * (a * a + b * b) + CORE * (cg[0] ** 2 + cg[1] ** 2)
    ixy, ixz, iyz = -CORE * cg[0] * cg[1], -CORE * cg[0] * cg[2], -CORE * cg[1] * cg[2]
    for p, mr, L in zip(pos, rod, length):
        for m, d in ((MOTOR, p - cg), (mr, 0.5 * p - cg)):  # point masses: motor, rod midpoint
            ix += m * (d[1] ** 2 + d[2] ** 2)
            iy += m * (d[0] ** 2 + d[2] ** 2)
            iz += m * (d[0] ** 2 + d[1] ** 2)
            ixy -= m * d[0] * d[1]
            ixz -= m * d[0] * d[2]
            iyz -= m * d[1] * d[2]
        e, own = p / L, mr * L * L / 12
        ix += own * (e[1] ** 2 + e[2] ** 2)
        iy += own * (e[0] ** 2 + e[2] ** 2)
        iz += own * (e[0] ** 2 + e[1] ** 2)
        if rod_products:
            ixy -= own * e[0] * e[1]
            ixz -= own * e[0] * e[2]
            iyz -= own * e[1] * e[2]
    inertia = np.array([[ix, ixy, ixz], [ixy, iy, iyz], [ixz, iyz, iz]])
    inertia[np.abs(inertia) < 1e-12] = 0.0
    return mass, cg, 0.5 * (inertia + inertia.T)


def public_flight_inertia(inertia):
    """The tensor the public simulator flies with: diagonal floored at 0.01 kg m^2."""
    out = inertia.copy()
    for k in range(3):
        out[k, k] = max(out[k, k], FLOOR)
    return out


def public_allocation(genome, cg):
    pos, axis, spin = arms(genome)
    force = K_F * W_MAX**2 * axis
    moment = np.cross(pos - cg, force) + K_M * W_MAX**2 * spin[:, None] * axis
    return force.T, moment.T


def public_rhs(x, u, mass, inertia, bf, bm):
    phi, theta, psi = x[6:9]
    p, q, r = x[9:12]
    cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    rot = (np.array([[cp, -sp, 0], [sp, cp, 0], [0, 0, 1]]) @ np.array([[ct, 0, st], [0, 1, 0], [-st, 0, ct]])
           @ np.array([[1, 0, 0], [0, cf, -sf], [0, sf, cf]]))
    acc = (rot @ (bf @ u) + np.array([0.0, 0.0, G * mass])) / mass
    tt = math.tan(theta)
    euler = [p + q * sf * tt + r * cf * tt, q * cf - r * sf, q * sf / ct + r * cf / ct]
    w = x[9:12]
    iw = inertia @ w
    gyro = np.array([q * iw[2] - r * iw[1], r * iw[0] - p * iw[2], p * iw[1] - q * iw[0]])
    wdot = np.linalg.inv(inertia) @ (bm @ u - gyro)
    return np.concatenate([x[3:6], acc, euler, wdot])


def public_flight(genome, x0, commands, rod_products=False):
    """States after each command (len(commands), 12): explicit Euler at dt = 0.01 s."""
    mass, cg, inertia = public_mass_model(genome, rod_products)
    inertia = public_flight_inertia(inertia)
    bf, bm = public_allocation(genome, cg)
    x, out = np.array(x0, dtype=float), []
    for u in commands:
        x = x + DT * public_rhs(x, np.clip(u, 0.0, 1.0), mass, inertia, bf, bm)
        out.append(x)
    return np.array(out)


# ---- tests ---------------------------------------------------------------------------------
PAPER = PhysicsConfig(physics="paper")
N_BODIES, STEPS = 10, 100  # 1 s at 100 Hz


def make_cases(seed=2024):
    """10 random hover-feasible 6-arm bodies, each with a 1 s command sequence near its hover
    command, started at its hover attitude, whose attitude stays well away from pitch +-90 deg."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < N_BODIES:
        body = Airframe.from_genome(random_genome(rng), name=f"random{len(out)}")
        h = hover(body)
        if not h.feasible or abs(h.euler[1]) > 0.6:
            continue
        t = np.arange(STEPS)[:, None] * DT
        phase = rng.uniform(0, 2 * math.pi, body.n_rotors)
        commands = np.clip(h.u + 0.004 * np.sin(2 * math.pi * 1.5 * t + phase), 0, 1)
        x0 = np.zeros(12)
        x0[6:9] = h.euler
        ref = public_flight(body.genome, x0, commands)
        if np.abs(ref[:, 7]).max() > 1.0:  # 57 deg: the test stays far from the singularity
            continue
        out.append((body, x0, commands, ref))
    return out


@pytest.fixture(scope="module")
def cases():
    return make_cases()


def fly(bodies, x0s, commands):
    sim = Simulator(list(bodies), PAPER)
    x, out = np.array(x0s), []
    for k in range(commands.shape[1]):
        x = sim.step(x, commands[:, k])
        out.append(x)
    assert not sim.invalid.any()
    return np.stack(out, 1)


def test_mass_cg_allocation_and_inertia_match_the_public_model(cases):
    rng = np.random.default_rng(5)
    others = [Airframe.from_genome(random_genome(rng, n)) for n in (3, 4, 5, 7, 8) for _ in range(2)]
    bodies = [c[0] for c in cases] + others
    for body in bodies:
        mass, cg, inertia = public_mass_model(body.genome)
        assert body.mass == pytest.approx(mass, rel=1e-14)
        np.testing.assert_allclose(body.cg, cg, rtol=0, atol=1e-15)
        bf, bm = public_allocation(body.genome, cg)
        np.testing.assert_allclose(body.allocation, np.vstack([bf, bm]), rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(body.paper_inertia, inertia, rtol=0, atol=1e-12 * np.abs(inertia).max())
        np.testing.assert_allclose(body_inertia(body, PAPER), public_flight_inertia(inertia), rtol=0, atol=1e-14)
        row = Simulator(body, PAPER).params[0]
        inv = row[ParamLayout(body.n_rotors).slices()["inertia_inv"]].reshape(3, 3)
        np.testing.assert_allclose(inv, np.linalg.inv(public_flight_inertia(inertia)), rtol=1e-12, atol=0)


def test_paper_trajectories_match_the_public_model_over_one_second(cases):
    bodies = [c[0] for c in cases]
    got = fly(bodies, np.array([c[1] for c in cases]), np.array([c[2] for c in cases]))
    worst = max(np.abs(got[i] - c[3]).max() for i, c in enumerate(cases))
    assert worst < 1e-9, worst


def test_the_full_tensor_would_not_match(cases):
    """The parity above is sensitive to the term at stake: flying the same bodies with the rods'
    products of inertia added moves them measurably within the second."""
    gaps = [np.abs(public_flight(b.genome, x0, u, rod_products=True)[:, 0:3] - ref[:, 0:3]).max()
            for b, x0, u, ref in cases]
    assert max(gaps) > 1e-4, gaps


def test_realistic_keeps_the_full_tensor(cases):
    body = cases[0][0]
    realistic = PhysicsConfig(physics="realistic")
    full = body_inertia(body, realistic)
    np.testing.assert_array_equal(full, body.inertia)
    row = Simulator(body, realistic).params[0]
    np.testing.assert_array_equal(row[ParamLayout(body.n_rotors).slices()["inertia"]].reshape(3, 3), body.inertia)
    _, _, with_products = public_mass_model(body.genome, rod_products=True)
    np.testing.assert_allclose(full, with_products, rtol=0, atol=1e-12 * np.abs(full).max())
    rods = full - body.paper_inertia  # exactly the rods' own products of inertia
    np.testing.assert_array_equal(np.diag(rods), 0.0)
    assert np.abs(rods).max() > 1e-6
    # closed form of what the paper model leaves out: -sum_i m_i L_i^2 / 12 e_i e_i^T off the diagonal
    pos, _, _ = arms(body.genome)
    length = np.linalg.norm(pos, axis=1)
    left_out = -sum(ROD_PER_M * L**3 / 12 * np.outer(p / L, p / L) for p, L in zip(pos, length))
    np.testing.assert_allclose(rods, left_out - np.diag(np.diag(left_out)), rtol=1e-9, atol=1e-15)


def test_standard_hexacopter_is_the_same_in_both_models():
    """Symmetric bodies lose nothing: the rods' products cancel over the arms."""
    for name in ("hexacopter", "quadcopter"):
        body = Airframe.load(name)
        np.testing.assert_array_equal(np.diag(body.paper_inertia), np.diag(body.inertia))
        np.testing.assert_allclose(body.paper_inertia, body.inertia, rtol=0, atol=1e-17)
        _, _, public = public_mass_model(body.genome)
        np.testing.assert_allclose(body.paper_inertia, public, rtol=1e-13, atol=1e-18)
