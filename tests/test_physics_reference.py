"""The CasADi model and the compiled simulator against an independent numpy reading of docs/conventions.md.

Everything below the banner "independent implementation" is written from the equations in
docs/conventions.md ("Genome", "Mass model", "Allocation", "Paper and realistic physics") and
docs/physics.md ("Two inertia models"), not from models/dynamics.py, so a mistake in either
shows up as a mismatch.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexsitl.models.airframe import Airframe
from hexsitl.models.dynamics import Physics, PhysicsConfig, continuous_dynamics
from hexsitl.models.genome import random_genome
from hexsitl.simulator import Simulator

# ---- independent implementation ------------------------------------------------------------
G = 9.81
K_F, K_M, W_MAX, MOTOR_MASS = 1.08e-6, 1.22e-8, 3142.0, 0.0196  # 5-inch propeller
CORE_MASS, BEAM_PER_M, CORE_BOX = 0.25, 0.075, (0.105, 0.036, 0.035)
TAU, KX, KY = 0.04, 4.85e-5, 7.28e-5


def geometry(genome):
    """Motor positions r (n, 3), thrust axes d (n, 3) and spin s (n,) from the genome."""
    l, psa, tha, psm, thm, direction = genome.T
    r = l[:, None] * np.column_stack([np.cos(tha) * np.cos(psa), np.cos(tha) * np.sin(psa), np.sin(tha)])
    d = np.column_stack([np.sin(thm) * np.cos(psm), np.sin(thm) * np.sin(psm), -np.cos(thm)])
    return r, d, np.where(direction > 0.5, 1.0, -1.0)


def point_inertia(mass, offset):
    return mass * (offset @ offset * np.eye(3) - np.outer(offset, offset))


def mass_model(genome, paper=False):
    """(m, cg, inertia about the CG): core box at the origin, rod arms, point motors at the tips.

    paper: the public code's inertia model: a rod's own (centroidal) tensor contributes its
    diagonal only."""
    r, _, _ = geometry(genome)
    lengths = genome[:, 0]
    beams = BEAM_PER_M * lengths
    m = CORE_MASS + np.sum(MOTOR_MASS + beams)
    cg = (MOTOR_MASS * r.sum(0) + (beams[:, None] * r / 2).sum(0)) / m
    a, b, c = CORE_BOX
    inertia = np.diag([b * b + c * c, a * a + c * c, a * a + b * b]) * CORE_MASS / 12 + point_inertia(CORE_MASS, -cg)
    for ri, mb, li in zip(r, beams, lengths):
        e = ri / li
        own = mb * li * li / 12 * (np.eye(3) - np.outer(e, e))
        if paper:
            own = np.diag(np.diag(own))
        inertia = inertia + point_inertia(MOTOR_MASS, ri - cg)
        inertia = inertia + own + point_inertia(mb, ri / 2 - cg)
    return m, cg, inertia


def allocation(genome, cg):
    """Bf (3, n) and Bm (3, n) per unit of normalised thrust U, moments about the CG."""
    r, d, s = geometry(genome)
    bf = K_F * W_MAX**2 * d
    bm = np.cross(r - cg, bf) + K_M * W_MAX**2 * s[:, None] * d
    return bf.T, bm.T


def rot_zyx(phi, theta, psi):
    cx, sx, cy, sy, cz, sz = (math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta),
                              math.cos(psi), math.sin(psi))
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def paper_step(x, u, m, inertia, bf, bm, dt=0.01):
    """One explicit Euler step of the public code's 12-state model."""
    U = np.clip(u, 0, 1)
    phi, theta, psi = x[6:9]
    w = x[9:12]
    acc = (rot_zyx(phi, theta, psi) @ (bf @ U) + np.array([0, 0, m * G])) / m
    euler_rates = np.array([[1, math.sin(phi) * math.tan(theta), math.cos(phi) * math.tan(theta)],
                            [0, math.cos(phi), -math.sin(phi)],
                            [0, math.sin(phi) / math.cos(theta), math.cos(phi) / math.cos(theta)]]) @ w
    w_dot = np.linalg.solve(inertia, bm @ U - np.cross(w, inertia @ w))
    return x + dt * np.concatenate([x[3:6], acc, euler_rates, w_dot])


def quat_matrix(q):
    w, x, y, z = q
    # the unit-quaternion form 1 - 2 (y^2 + z^2), ...; RK4 stages see slightly non-unit q, where
    # forms that are equal on unit quaternions differ, so this one is part of the definition
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def realistic_rhs(x, u, m, inertia, bf, bm):
    """xdot of hexsitl's realistic physics (docs/conventions.md, "Paper and realistic physics", table)."""
    n = bf.shape[1]
    v, q, w, omega = x[3:6], x[6:10], x[10:13], x[13:13 + n]
    U = np.clip(u, 0, 1)
    thrust = (omega / W_MAX) ** 2
    R = quat_matrix(q)
    vb = R.T @ v
    drag = np.array([-KX * vb[0] * omega.sum(), -KY * vb[1] * omega.sum(), 0.0])
    acc = R @ (bf @ thrust / m + drag) + np.array([0, 0, G])
    qw, qv = q[0], q[1:]
    q_dot = 0.5 * np.concatenate([[-qv @ w], qw * w + np.cross(qv, w)])  # q (x) (0, w) / 2
    w_dot = np.linalg.solve(inertia, bm @ thrust - np.cross(w, inertia @ w))
    omega_dot = (W_MAX * np.sqrt(U) - omega) / TAU
    return np.concatenate([v, acc, q_dot, w_dot, omega_dot])


# ---- tests ---------------------------------------------------------------------------------
def bodies(seed=1, count=5):
    rng = np.random.default_rng(seed)
    return [Airframe.standard(), Airframe.load("tilted")] + [
        Airframe.from_genome(random_genome(rng)) for _ in range(count - 2)]


def test_mass_model_matches_reference_numbers():
    m, cg, inertia = mass_model(Airframe.standard().genome)
    assert m == pytest.approx(0.476, abs=5e-4)
    assert np.allclose(cg, 0, atol=1e-15)
    assert np.allclose(np.diag(inertia), [0.0045, 0.0047, 0.0091], atol=1e-4)
    for body in bodies():
        m, cg, inertia = mass_model(body.genome)
        assert body.mass == pytest.approx(m, rel=1e-14)
        np.testing.assert_allclose(body.cg, cg, rtol=0, atol=1e-15)
        np.testing.assert_allclose(body.inertia, inertia, rtol=1e-12, atol=1e-16)
        np.testing.assert_allclose(body.paper_inertia, mass_model(body.genome, paper=True)[2], rtol=1e-12, atol=1e-16)
        bf, bm = allocation(body.genome, cg)
        np.testing.assert_allclose(body.allocation, np.vstack([bf, bm]), rtol=1e-12, atol=1e-14)


def random_paper_states(rng, count):
    x = np.empty((count, 12))
    x[:, 0:3] = rng.uniform(-5, 5, (count, 3))
    x[:, 3:6] = rng.uniform(-4, 4, (count, 3))
    x[:, 6] = rng.uniform(-math.pi, math.pi, count)
    x[:, 7] = rng.uniform(-1.3, 1.3, count)
    x[:, 8] = rng.uniform(-math.pi, math.pi, count)
    x[:, 9:12] = rng.uniform(-8, 8, (count, 3))
    return x


@pytest.mark.parametrize("clamp", [None, False])
def test_paper_step_equals_reference_equations(clamp):
    rng = np.random.default_rng(7)
    afs = bodies(count=6) * 4
    config = PhysicsConfig(physics="paper", inertia_clamp=clamp)
    sim = Simulator(afs, config)
    x = random_paper_states(rng, sim.n)
    u = rng.uniform(-0.2, 1.2, (sim.n, 6))  # outside [0, 1] too: the model clips
    got = sim.step(x, u)
    for i, body in enumerate(afs):
        m, cg, inertia = mass_model(body.genome, paper=True)  # paper physics: the public inertia model
        if clamp is None:  # paper default: the public code's 0.01 kg m^2 diagonal floor
            inertia[np.diag_indices(3)] = np.maximum(np.diag(inertia), 0.01)
        bf, bm = allocation(body.genome, cg)
        want = paper_step(x[i], u[i], m, inertia, bf, bm)
        np.testing.assert_allclose(got[i], want, rtol=1e-12, atol=1e-12)
    assert not sim.invalid.any()


def test_realistic_rhs_equals_reference_equations():
    rng = np.random.default_rng(8)
    f = continuous_dynamics(Physics.REALISTIC, 6)
    sim = Simulator(bodies(count=6), PhysicsConfig())
    for i, body in enumerate(sim.airframes):
        q = rng.normal(size=4)
        x = np.concatenate([rng.uniform(-3, 3, 6), q / np.linalg.norm(q), rng.uniform(-6, 6, 3),
                            rng.uniform(0, W_MAX, 6)])
        u = rng.uniform(-0.1, 1.1, 6)
        m, cg, inertia = mass_model(body.genome)
        bf, bm = allocation(body.genome, cg)
        want = realistic_rhs(x, u, m, inertia, bf, bm)
        got = np.array(f(x, u, sim.params[i])).ravel()
        np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-9)


def test_realistic_step_is_rk4_of_reference_with_renormalised_quaternion():
    rng = np.random.default_rng(9)
    sim = Simulator(bodies(count=4), PhysicsConfig(substeps=2))
    x = sim.initial_state()
    x[:, 3:6] = rng.uniform(-2, 2, (sim.n, 3))
    x[:, 10:13] = rng.uniform(-3, 3, (sim.n, 3))
    x[:, 13:] = rng.uniform(500, 3000, (sim.n, 6))
    u = rng.uniform(0, 1, (sim.n, 6))
    got = sim.step(x, u)
    h = 0.005
    for i, body in enumerate(sim.airframes):
        m, cg, inertia = mass_model(body.genome)
        bf, bm = allocation(body.genome, cg)

        def f(s, ui=u[i]):
            return realistic_rhs(s, ui, m, inertia, bf, bm)  # noqa: B023 (called within the iteration)

        s = x[i]
        for _ in range(2):
            k1 = f(s)
            k2 = f(s + h / 2 * k1)
            k3 = f(s + h / 2 * k2)
            k4 = f(s + h * k3)
            s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            s[6:10] /= np.linalg.norm(s[6:10])
        np.testing.assert_allclose(got[i], s, rtol=1e-11, atol=1e-10)
