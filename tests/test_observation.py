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
    from hexsitl.env.factory import make_core
    from hexsitl.env.gym_env import GateRaceEnv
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


# -- the exported C observation builder (exporters/c/hexsitl_observation.h) ------------------------
_C_HARNESS = r"""
/* test harness: states (n, nx) of paper (Euler) or realistic (quaternion) physics -> obs (n, 16) */
__attribute__((visibility("default")))
void test_observe(const double* states, long n, long nx, int quaternion, const double* gate, double gate_yaw,
                  const double* next, double next_yaw, int has_next, float* obs) {
    for (long i = 0; i < n; ++i) {
        const double* s = states + i * nx;
        double euler[3];
        if (quaternion) hexsitl_quat_to_euler(s + 6, euler);
        else for (int k = 0; k < 3; ++k) euler[k] = s[6 + k];
        hexsitl_observation(s, s + 3, euler, s + (quaternion ? 10 : 9), gate, gate_yaw, next, next_yaw,
                            has_next, obs + 16 * i);
    }
}
"""
ANGLES = [6, 7, 8, 15]


def c_observe(states, quaternion: bool, gates, yaws, has_next: bool = True):
    """Observations (N, 16) float32 of the C builder for target gate 0, next gate 1."""
    import ctypes
    from importlib import resources

    from hexsitl import cbuild

    if cbuild.find_compiler() is None:
        pytest.skip("needs a C compiler")
    header = (resources.files("hexsitl.exporters") / "c" / "hexsitl_observation.h").read_text()
    # contraction off: the test compares the formulas, not a compiler's fused multiply-adds
    lib = cbuild.load_library(cbuild.build_library(header + _C_HARNESS, "test-c-observation",
                                                   extra_flags=("-ffp-contract=off",)))
    s = np.ascontiguousarray(states, dtype=np.float64)
    g = np.ascontiguousarray(gates, dtype=np.float64)
    out = np.zeros((s.shape[0], OBS_SIZE), np.float32)
    P, D, L = ctypes.c_void_p, ctypes.c_double, ctypes.c_long
    lib.test_observe.argtypes = [P, L, L, ctypes.c_int, P, D, P, D, ctypes.c_int, P]
    lib.test_observe(s.ctypes.data, s.shape[0], s.shape[1], int(quaternion), g[0].ctypes.data, float(yaws[0]),
                     g[1].ctypes.data, float(yaws[1]), int(has_next), out.ctypes.data)
    return out


def assert_obs_close(got, expect):
    """float32 C observations against float64 numpy; angles compared modulo 2 pi (a wrap at +-pi)."""
    other = [i for i in range(OBS_SIZE) if i not in ANGLES]
    np.testing.assert_allclose(got[:, other], expect[:, other], rtol=1e-6, atol=1e-5)
    np.testing.assert_allclose(wrap_pi(got[:, ANGLES] - expect[:, ANGLES]), 0.0, atol=2e-6)


def flown_realistic_states(n_envs=48, steps=120, seed=5):
    """States of the realistic hexacopter flown from hover with random commands: tumbling
    attitudes, quaternions as the simulator leaves them, spinning rotors."""
    from hexsitl.models.airframe import Airframe
    from hexsitl.models.dynamics import PhysicsConfig
    from hexsitl.models.hover import hover
    from hexsitl.simulator import Simulator

    body = Airframe.load("hexacopter")
    sim = Simulator([body] * n_envs, PhysicsConfig("realistic"))
    u_hover = np.clip(hover(body).u, 0, 1)
    x = sim.initial_state(u_hover)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(steps):
        x = sim.step(x, np.clip(u_hover + rng.normal(0.0, 0.35, (n_envs, 6)), 0.0, 1.0))
        out.append(x.copy())
    states = np.concatenate(out)
    return states[np.all(np.isfinite(states), axis=1) & np.all(np.abs(states) < 1e4, axis=1)]


def test_c_quaternion_path_equals_numpy_on_flown_realistic_states():
    states = flown_realistic_states()
    euler = quat_to_euler(states[:, 6:10])
    # the flight covers the cases: large attitudes of every sign, fast rates
    assert states.shape[0] > 4000 and states.shape[1] == 19
    assert np.abs(euler[:, 0]).max() > 2.5 and np.abs(euler[:, 1]).max() > 1.2 and np.ptp(euler[:, 2]) > 5.0
    assert np.abs(states[:, 10:13]).max() > 10.0
    rng = np.random.default_rng(6)
    gates, yaws = rng.normal(0, 3, (2, 3)), np.array([2.9, -2.2])
    target = np.zeros(len(states), int)
    assert_obs_close(c_observe(states, True, gates, yaws), observe(states, "realistic", gates, yaws, target))
    # a one-gate track that does not loop: no gate after the target
    alone = observe(states, "realistic", gates[:1], yaws[:1], target, loop=False)
    assert np.all(alone[:, 12:16] == 0.0)
    assert_obs_close(c_observe(states, True, gates, yaws, has_next=False), alone)


def test_c_quaternion_path_near_gimbal_lock_and_with_negated_quaternions():
    """Pitch within 1e-3 rad of +-90 deg, yaw across +-pi, and -q (the same rotation)."""
    rows = []
    for pitch in (PI / 2 - 1e-3, -PI / 2 + 1e-3, 1.2, -1.2):
        for yaw in (PI - 1e-4, -PI + 1e-4, 0.3):
            for roll in (-3.0, 0.7, 3.1):
                rows.append(realistic_state(euler=np.array([roll, pitch, yaw])))
    states = np.array(rows)
    negated = states.copy()
    negated[:, 6:10] *= -1.0
    states = np.concatenate([states, negated])
    gates, yaws = GATES[:2], YAWS[:2]
    expect = observe(states, "realistic", gates, yaws, np.zeros(len(states), int))
    assert_obs_close(c_observe(states, True, gates, yaws), expect)
    # the observation of -q is that of q
    half = len(rows)
    np.testing.assert_allclose(wrap_pi(expect[half:, ANGLES] - expect[:half, ANGLES]), 0.0, atol=1e-9)


def test_c_euler_path_equals_numpy_on_paper_states():
    rng = np.random.default_rng(1)
    states = np.concatenate([rng.normal(0, 2, (300, 6)), rng.uniform(-4, 4, (300, 3)), rng.normal(0, 2, (300, 3))], 1)
    expect = observe(states, "paper", GATES, YAWS, np.zeros(300, int))
    assert_obs_close(c_observe(states, False, GATES, YAWS), expect)
