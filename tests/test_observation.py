"""Tests of the 16-value racing observation: hand-computed cases for both physics, the env's own obs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hexsitl.env.config import EnvConfig, StartConfig
from hexsitl.observation import OBS_SIZE, observe, quat_to_euler, wrap_pi
from hexsitl.tracks import Gate, Track

PI = math.pi


from env_backends import BACKENDS  # noqa: E402

# Three gates: G0 faces east (yaw pi/2), G1 faces south (yaw pi), G2 has yaw -3 (just past -pi/2 ... -pi).
GATES = np.array([[0.5, 1.0, -1.5], [0.5, 3.0, -1.0], [-1.0, 2.0, -1.5]])
YAWS = np.array([PI / 2, PI, -3.0])

# One vehicle: position, world velocity, roll/pitch/yaw, body rates.
POS, VEL = np.array([1.0, 2.0, -1.0]), np.array([3.0, 4.0, 5.0])
EULER, RATES = np.array([0.1, -0.2, -2.5]), np.array([0.3, -0.4, 0.5])

# Hand-computed observations (Rz(-gate_yaw) (p - gate), z a plain difference; angles wrapped).
# target G0, yaw pi/2 (cos 0, sin 1): (x, y) -> (y, -x).
EXPECT_T0 = [1.0, -0.5, 0.5,            # p - G0 = (0.5, 1.0, 0.5)
             4.0, -3.0, 5.0,            # v = (3, 4, 5)
             0.1, -0.2, 1.5 * PI - 2.5,  # -2.5 - pi/2 wraps to 3pi/2 - 2.5
             0.3, -0.4, 0.5,
             2.0, 0.0, 0.5, PI / 2]     # G1 - G0 = (0, 2, 0.5); yaw pi - pi/2
# target G1, yaw pi (cos -1, sin 0): (x, y) -> (-x, -y).
EXPECT_T1 = [-0.5, 1.0, 0.0,            # p - G1 = (0.5, -1, 0)
             -3.0, -4.0, 5.0,
             0.1, -0.2, PI - 2.5,       # -2.5 - pi wraps to pi - 2.5
             0.3, -0.4, 0.5,
             1.5, 1.0, -0.5, PI - 3.0]  # G2 - G1 = (-1.5, -1, -0.5); -3 - pi wraps to pi - 3


def paper_state(pos=POS, vel=VEL, euler=EULER, rates=RATES):
    return np.concatenate([pos, vel, euler, rates])


def realistic_state(pos=POS, vel=VEL, euler=EULER, rates=RATES, n_rotors=6):
    """Quaternion (w, x, y, z) of R = Rz(yaw) Ry(pitch) Rx(roll), built by scipy (an independent path)."""
    x, y, z, w = Rotation.from_euler("ZYX", [euler[2], euler[1], euler[0]]).as_quat()
    return np.concatenate([pos, vel, [w, x, y, z], rates, np.full(n_rotors, 1000.0)])


def test_wrap_pi_range_is_half_open_at_minus_pi():
    assert wrap_pi(PI) == pytest.approx(PI, abs=1e-15)
    assert wrap_pi(-PI) == pytest.approx(PI, abs=1e-15)
    assert wrap_pi(3 * PI) == pytest.approx(PI, abs=1e-12)
    assert wrap_pi(-PI + 1e-9) == pytest.approx(-PI + 1e-9, abs=1e-15)
    assert wrap_pi(2 * PI + 0.25) == pytest.approx(0.25, abs=1e-12)
    assert wrap_pi(-6.0) == pytest.approx(2 * PI - 6.0, abs=1e-15)


def test_quat_to_euler_inverts_scipy():
    q = realistic_state()[6:10]
    np.testing.assert_allclose(quat_to_euler(q), EULER, atol=1e-12)


@pytest.mark.parametrize("physics, make", [("paper", paper_state), ("realistic", realistic_state)])
def test_hand_computed_observation(physics, make):
    states = np.stack([make(), make()])
    obs = observe(states, physics, GATES, YAWS, np.array([0, 1]), loop=True)
    assert obs.shape == (2, OBS_SIZE) and obs.dtype == np.float64
    np.testing.assert_allclose(obs[0], EXPECT_T0, atol=1e-12)
    np.testing.assert_allclose(obs[1], EXPECT_T1, atol=1e-12)


def test_roll_and_yaw_wrap_in_paper_state():
    """Paper states carry raw Euler angles; the observation wraps them (roll 3.3 -> 3.3 - 2pi)."""
    s = paper_state(euler=np.array([3.3, 0.0, PI + 0.2]))
    obs = observe(s[None], "paper", GATES, YAWS, np.array([1]))
    assert obs[0, 6] == pytest.approx(3.3 - 2 * PI, abs=1e-12)
    assert obs[0, 8] == pytest.approx(0.2, abs=1e-12)  # (pi + 0.2) - pi


def test_last_gate_of_open_track_has_zero_next_gate():
    s = paper_state()[None]
    closed = observe(s, "paper", GATES, YAWS, np.array([2]), loop=True)
    opened = observe(s, "paper", GATES, YAWS, np.array([2]), loop=False)
    c, sn = math.cos(-3.0), math.sin(-3.0)
    nxt = GATES[0] - GATES[2]  # (1.5, -1, 0): back to G0 when the track loops
    expect_next = [c * nxt[0] + sn * nxt[1], -sn * nxt[0] + c * nxt[1], 0.0, PI / 2 + 3.0 - 2 * PI]
    np.testing.assert_allclose(closed[0, 12:16], expect_next, atol=1e-12)
    np.testing.assert_array_equal(opened[0, 12:16], np.zeros(4))
    np.testing.assert_array_equal(opened[0, :12], closed[0, :12])
    # before the last gate the open track still shows the gate after the target
    np.testing.assert_allclose(observe(s, "paper", GATES, YAWS, np.array([0]), loop=False)[0], EXPECT_T0,
                               atol=1e-12)


# -- the env's observation --------------------------------------------------------------------------
def hand_track(loop: bool) -> Track:
    """GATES/YAWS as a track, starting at POS with yaw -2.5 (so the start obs is EXPECT_T0 at rest)."""
    return Track("hand", tuple(Gate(tuple(g), float(y)) for g, y in zip(GATES, YAWS)),
                 bounds_min=(-3.0, -1.0, -3.0), bounds_max=(3.0, 5.0, 0.0),
                 start_position=tuple(POS), start_yaw=-2.5, loop=loop)


def start_expectation():
    e = np.array(EXPECT_T0)
    e[3:6] = 0.0  # at rest
    e[6:8] = 0.0  # level
    e[9:12] = 0.0
    return e


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("physics", ["paper", "realistic"])
def test_env_start_observation_is_hand_computed(physics, backend):
    from hexsitl.env.gym_env import GateRaceEnv
    from hexsitl.env.factory import make_core
    from hexsitl.env.vec_env import RaceVecEnv

    config = EnvConfig(physics=physics, start=StartConfig(enabled=False))
    env = GateRaceEnv("hexacopter", hand_track(loop=True), config, backend=backend)
    obs, info = env.reset(seed=3)
    assert obs.dtype == np.float32 and obs.shape == (16,) and info == {}
    np.testing.assert_allclose(obs, start_expectation(), atol=1e-6)

    venv = RaceVecEnv(make_core("hexacopter", hand_track(loop=True), config, n_envs=2, seed=3,
                                backend=backend))
    vobs = venv.reset()
    assert vobs.shape == (2, 16) and vobs.dtype == np.float32
    np.testing.assert_allclose(vobs, np.stack([start_expectation()] * 2), atol=1e-6)

    # after a step the env's obs is `observe` of the core's state (float32 of it)
    obs, *_ = env.step(np.zeros(6, np.float32))
    expect = observe(env.core.states, physics, GATES, YAWS, np.array([0]))[0]
    np.testing.assert_allclose(obs, expect.astype(np.float32), rtol=1e-6, atol=1e-6)
