"""Tests of the hover linearisation (closed forms) and the LQR position controller in closed loop."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from hexsitl.errors import ConfigError, HoverError
from hexsitl.models.airframe import GRAVITY, Airframe
from hexsitl.models.control import ControllerWeights, PositionController
from hexsitl.models.dynamics import PhysicsConfig, discrete_step, param_vector
from hexsitl.models.genome import random_genome
from hexsitl.models.hover import hover

REALISTIC = PhysicsConfig(physics="realistic")
PAPER = PhysicsConfig(physics="paper")
DT = 0.01


def _stepper(airframe: Airframe, config: PhysicsConfig, n_envs: int):
    """step(states (N, nx), commands (N, n)) -> (N, nx): the Simulator if it exists, else CasADi."""
    try:
        from hexsitl.simulator import Simulator
    except ImportError:
        Simulator = None
    if Simulator is not None:
        sim = Simulator([airframe] * n_envs, config)
        return lambda x, u: np.array(sim.step(np.ascontiguousarray(x), np.ascontiguousarray(u)))
    F = discrete_step(config, airframe.n_rotors).map(n_envs)
    P = np.tile(param_vector(airframe, config)[:, None], (1, n_envs))
    return lambda x, u: np.array(F(x.T, u.T, P)).T


def _rollout(ctrl: PositionController, x0, setpoints, seconds: float, yaw=None):
    """Closed-loop trajectory: (states (T + 1, N, nx), commands (T, N, n))."""
    x = np.atleast_2d(np.array(x0, dtype=float))
    setpoints = np.broadcast_to(np.asarray(setpoints, dtype=float), (x.shape[0], 3))
    step = _stepper(ctrl.airframe, ctrl.config, x.shape[0])
    xs, us = [x], []
    for _ in range(int(round(seconds / DT))):
        u = ctrl.command_batch(x, setpoints, yaw)
        x = step(x, u)
        xs.append(x)
        us.append(u)
    return np.array(xs), np.array(us)


def _tilt(ctrl: PositionController, states) -> np.ndarray:
    """Tilt from the (yawed) hover attitude (..., ) rad, to first order (world rotation, horizontal)."""
    flat = states.reshape(-1, states.shape[-1])
    z = ctrl.error_state(flat, np.zeros(3), ctrl.body_yaw(flat))
    return np.linalg.norm(z @ ctrl.linearisation.world_rotation[0:2].T, axis=1).reshape(states.shape[:-1])


def _first_feasible_genome(start: int = 0) -> tuple[int, Airframe]:
    for seed in range(start, start + 200):
        body = Airframe.from_genome(random_genome(np.random.default_rng(seed)), name=f"random{seed}")
        if hover(body, "free").feasible:
            return seed, body
    raise AssertionError("no hover-feasible random genome in 200 seeds")


@pytest.fixture(scope="module")
def hexacopter():
    return Airframe.load("hexacopter")


@pytest.fixture(scope="module")
def tilted():
    return Airframe.load("tilted")


# ---- linearisation against closed forms --------------------------------------------------------
def test_paper_linearisation_closed_form(hexacopter):
    ctrl = PositionController(hexacopter, PAPER)
    lin = ctrl.linearisation
    A, B = lin.A, lin.B
    np.testing.assert_allclose(A[0:3, 3:6], np.eye(3), atol=1e-12)
    # small pitch tilts thrust forward (-x in NED is backward): dvx/dtheta = -g, dvy/dphi = +g
    assert A[3, 7] == pytest.approx(-GRAVITY, rel=1e-9)
    assert A[4, 6] == pytest.approx(GRAVITY, rel=1e-9)
    np.testing.assert_allclose(A[6:9, 9:12], np.eye(3), atol=1e-12)
    assert np.count_nonzero(np.abs(A) > 1e-9) == 3 + 2 + 3
    # input s = sqrt(U): B = allocation / (m, I) * dU/ds = 2 sqrt(U*)
    s_star = np.sqrt(hover(hexacopter).u)
    np.testing.assert_allclose(lin.v_star, s_star)
    alloc = hexacopter.allocation
    np.testing.assert_allclose(B[3:6], alloc[0:3] / hexacopter.mass * 2 * s_star, atol=1e-9)
    inertia = hexacopter.inertia_for(True)  # paper physics clamps the inertia
    np.testing.assert_allclose(B[9:12], np.linalg.solve(inertia, alloc[3:6]) * 2 * s_star, rtol=1e-9, atol=1e-9)
    # explicit Euler: the discrete model is exactly I + dt A, dt B
    np.testing.assert_allclose(lin.Ad, np.eye(12) + DT * A, atol=1e-12)
    np.testing.assert_allclose(lin.Bd, DT * B, atol=1e-12)


def test_realistic_linearisation_closed_form(hexacopter):
    ctrl = PositionController(hexacopter, REALISTIC)
    lin = ctrl.linearisation
    n, A, B = 6, lin.A, lin.B
    prop = hexacopter.propeller
    u_star = hover(hexacopter).u
    omega_star = prop.omega_max * np.sqrt(u_star)
    np.testing.assert_allclose(lin.x_star[13:], omega_star)
    assert A[3, 7] == pytest.approx(-GRAVITY, rel=1e-9)  # delta is the body rotation vector
    assert A[4, 6] == pytest.approx(GRAVITY, rel=1e-9)
    np.testing.assert_allclose(A[6:9, 9:12], np.eye(3), atol=1e-12)
    # rotor drag at hover: dv/dv = -k sum(omega*) in body x, y; nothing along z
    assert A[3, 3] == pytest.approx(-REALISTIC.drag[0] * omega_star.sum(), rel=1e-9)
    assert A[4, 4] == pytest.approx(-REALISTIC.drag[1] * omega_star.sum(), rel=1e-9)
    assert A[5, 5] == 0.0
    # thrust k_f omega^2 along -z: dvz/domega_i = -2 k_f omega_i* / m
    np.testing.assert_allclose(A[5, 12:], -2 * prop.k_f * omega_star / hexacopter.mass, rtol=1e-9)
    np.testing.assert_allclose(A[12:, 12:], -np.eye(n) / REALISTIC.motor_tau, atol=1e-9)
    # the input s = omega_c / omega_max enters the motors linearly: B = omega_max / tau
    np.testing.assert_allclose(B[12:], np.eye(n) * prop.omega_max / REALISTIC.motor_tau, rtol=1e-9)
    assert np.abs(B[:12]).max() < 1e-9


def test_discrete_rk4_model_is_rk4_of_the_continuous_model(tilted):
    """Linearised RK4 with the command held over the step is the 4th-order Taylor polynomial of
    exp([[A, B], [0, 0]] dt), which agrees with the exact discretisation to O(dt^5)."""
    lin = PositionController(tilted, REALISTIC).linearisation
    nz, n = lin.B.shape
    block = np.zeros((nz + n, nz + n))
    block[:nz, :nz], block[:nz, nz:] = lin.A, lin.B
    M = block * DT
    taylor = sum(np.linalg.matrix_power(M, k) / math.factorial(k) for k in range(5))
    scale = np.abs(taylor).max(axis=0)
    np.testing.assert_allclose(lin.Ad / scale[:nz], taylor[:nz, :nz] / scale[:nz], atol=1e-12)
    np.testing.assert_allclose(lin.Bd / scale[nz:], taylor[:nz, nz:] / scale[nz:], atol=1e-12)
    exact = scipy.linalg.expm(M)  # motors: exp(-dt / tau) = 0.7788008 vs RK4 0.7788086
    np.testing.assert_allclose(lin.Ad, exact[:nz, :nz], atol=1e-5)


@pytest.mark.parametrize("config", [REALISTIC, PAPER], ids=["realistic", "paper"])
def test_error_maps_agree_with_the_nonlinear_step(config):
    """z(F(x(z0), U*)) = Ad z0 + O(|z0|^2) for the tilted-hover random body: the 4 -> 3 attitude
    reduction in Ad and the error state the controller computes are the same map."""
    _, body = _first_feasible_genome()
    ctrl = PositionController(body, config)
    lin = ctrl.linearisation
    F = discrete_step(config, body.n_rotors)
    p = param_vector(body, config)
    eps = 1e-6
    for j in range(lin.nz):
        z0 = np.zeros(lin.nz)
        z0[j] = eps
        x0 = lin.x_star + lin.from_error @ z0
        x1 = np.array(F(x0, lin.u_star, p)).ravel()
        z1 = ctrl.error_state(x1[None], np.zeros(3), 0.0)[0]
        np.testing.assert_allclose(z1, lin.Ad @ z0, atol=1e-3 * eps * max(1.0, np.abs(lin.Ad[:, j]).max()))


# ---- the controller at and around hover ------------------------------------------------------
@pytest.mark.parametrize("config", [REALISTIC, PAPER], ids=["realistic", "paper"])
def test_command_at_the_setpoint_is_the_hover_command_for_any_yaw(tilted, config):
    ctrl = PositionController(tilted, config)
    for yaw in (0.0, 1.0, -2.0, math.pi):
        x = ctrl.hover_state((1.0, -2.0, -1.5), yaw)
        assert np.abs(ctrl.error_state(x[None], [1.0, -2.0, -1.5], yaw)).max() < 1e-12
        np.testing.assert_allclose(ctrl.command(x, [1.0, -2.0, -1.5], yaw), hover(tilted).u, atol=1e-12)
        assert ctrl.body_yaw(x[None])[0] == pytest.approx(math.remainder(yaw, 2 * math.pi), abs=1e-12)


def test_batch_equals_single_commands(hexacopter):
    ctrl = PositionController(hexacopter, REALISTIC)
    rng = np.random.default_rng(1)
    states = np.tile(ctrl.hover_state(), (5, 1))
    states[:, 0:6] += rng.normal(0, 0.5, (5, 6))
    q = states[:, 6:10] + rng.normal(0, 0.2, (5, 4))
    states[:, 6:10] = q / np.linalg.norm(q, axis=1, keepdims=True)
    setpoints, yaws = rng.normal(0, 2, (5, 3)), rng.uniform(-3, 3, 5)
    batch = ctrl.command_batch(states, setpoints, yaws)
    assert batch.shape == (5, 6) and batch.min() >= 0 and batch.max() <= 1
    for i in range(5):
        np.testing.assert_allclose(batch[i], ctrl.command(states[i], setpoints[i], yaws[i]), rtol=1e-12, atol=1e-15)


# ---- the acceptance: 1 m steps settle within 5 cm ------------------------------------
@pytest.mark.parametrize("name,config", [("hexacopter", REALISTIC), ("tilted", REALISTIC), ("hexacopter", PAPER)],
                         ids=["hexa-realistic", "tilted-realistic", "hexa-paper"])
def test_one_metre_steps_settle_within_5cm(name, config):
    body = Airframe.load(name)
    ctrl = PositionController(body, config)
    setpoints = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])  # x, down, up
    x0 = np.tile(ctrl.hover_state(), (3, 1))
    xs, us = _rollout(ctrl, x0, setpoints, seconds=7.0)
    err = np.linalg.norm(xs[:, :, 0:3] - setpoints, axis=2)  # (T + 1, 3)
    t = np.arange(xs.shape[0]) * DT
    assert err[t >= 3.0].max() < 0.05  # measured: within 5 cm after 1.6-1.9 s, and it stays
    assert err[-1].max() < 1e-3
    assert _tilt(ctrl, xs).max() < 0.4  # measured peak 0.32 rad (hexacopter x step)
    assert np.all((us >= 0) & (us <= 1))


def test_random_tilted_hover_body_holds_and_moves():
    seed, body = _first_feasible_genome()
    ctrl = PositionController(body, REALISTIC)
    assert np.abs(ctrl.linearisation.euler_hover[0:2]).max() > 0.3  # it only hovers tilted
    start = ctrl.hover_state()
    perturbed = start.copy()
    perturbed[0:6] = [0.3, -0.2, 0.1, 0.5, 0.0, -0.3]
    x0 = np.stack([start, perturbed, start, start])
    setpoints = np.array([[0, 0, 0], [0, 0, 0], [1.0, 0, 0], [0, 0, 1.0]])
    xs, _ = _rollout(ctrl, x0, setpoints, seconds=6.0)
    err = np.linalg.norm(xs[:, :, 0:3] - setpoints, axis=2)
    assert err[:, 0].max() < 1e-6  # started at its (tilted) equilibrium: stays there
    assert err[300:].max() < 0.05
    assert err[-1].max() < 1e-3
    assert _tilt(ctrl, xs).max() < 0.6


def test_random_body_in_paper_physics():
    _, body = _first_feasible_genome()
    ctrl = PositionController(body, PAPER)
    setpoints = np.array([[1.0, 0, 0], [0, 0, 1.0]])
    xs, _ = _rollout(ctrl, np.tile(ctrl.hover_state(), (2, 1)), setpoints, seconds=6.0)
    err = np.linalg.norm(xs[:, :, 0:3] - setpoints, axis=2)
    assert err[300:].max() < 0.05 and err[-1].max() < 1e-3


@pytest.mark.parametrize("config", [REALISTIC, PAPER], ids=["realistic", "paper"])
def test_yaw_setpoint_is_reached_with_position_held(tilted, config):
    ctrl = PositionController(tilted, config)
    yaws = np.array([math.pi / 2, math.pi, -2.5])
    x0 = np.tile(ctrl.hover_state(), (3, 1))
    xs, _ = _rollout(ctrl, x0, [1.0, -1.0, -0.5], seconds=6.0, yaw=yaws)
    final = xs[-1]
    np.testing.assert_allclose(final[:, 0:3], np.tile([1.0, -1.0, -0.5], (3, 1)), atol=1e-3)
    dyaw = np.remainder(ctrl.body_yaw(final) - yaws + math.pi, 2 * math.pi) - math.pi
    assert np.abs(dyaw).max() < 1e-3


def test_speed_and_tilt_limits_hold_on_a_long_move(hexacopter):
    weights = ControllerWeights(max_speed=0.5, max_tilt=0.2)
    ctrl = PositionController(hexacopter, REALISTIC, weights=weights)
    expected = min(1.0, 0.5 / ctrl.peak_speed_per_m, 0.2 / ctrl.peak_tilt_per_m)
    assert ctrl.error_radius == pytest.approx(expected) and ctrl.error_radius < 1.0
    setpoints = np.array([[8.0, 0, 0], [0, 0, -4.0]])
    xs, _ = _rollout(ctrl, np.tile(ctrl.hover_state(), (2, 1)), setpoints, seconds=30.0)
    speed = np.linalg.norm(xs[:, :, 3:6], axis=2)
    # the limit is a worst-case bound over directions: it is tight for climbs (0.5 m/s measured)
    # and conservative for horizontal moves (0.36 m/s)
    assert speed.max() < 0.5 * 1.01 and _tilt(ctrl, xs).max() < 0.2
    assert speed[300:2000, 0].min() > 0.3 and speed[300:700, 1].min() > 0.45  # cruising while saturated
    assert np.linalg.norm(xs[-1, :, 0:3] - setpoints, axis=1).max() < 0.01


# ---- errors --------------------------------------------------------------------------------------
def test_infeasible_body_raises_hover_error():
    body = Airframe.from_genome(random_genome(np.random.default_rng(0)))
    assert not hover(body).feasible
    with pytest.raises(HoverError, match="cannot hover"):
        PositionController(body, REALISTIC)


def test_hover_result_of_another_mass_model_is_refused(hexacopter):
    reference = hover(hexacopter, "reference")  # the paper's simpler mass model: not this body's
    with pytest.raises(HoverError, match="does not balance"):
        PositionController(hexacopter, REALISTIC, reference)


def test_bad_weights_and_shapes_raise_config_error(hexacopter):
    with pytest.raises(ConfigError, match="max_speed"):
        ControllerWeights(max_speed=0.0)
    with pytest.raises(ConfigError, match="position_scale"):
        ControllerWeights(position_scale=float("nan"))
    ctrl = PositionController(hexacopter, PAPER)
    with pytest.raises(ConfigError, match=r"shape \(12,\)"):
        ctrl.command(np.zeros(19), np.zeros(3))
    with pytest.raises(ConfigError, match="setpoints"):
        ctrl.command_batch(np.zeros((2, 12)), np.zeros((3, 3)))
