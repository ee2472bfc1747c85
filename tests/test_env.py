"""Tests of the batched racing core and its SB3 VecEnv: gates, reward, termination, auto-reset, starts.

States are placed directly in `core.states` (in place) to script flights. In paper physics the
step is explicit Euler, so a body placed at p with velocity v is at exactly p + 0.01 v next step.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexsitl.env.config import CrashReason, EnvConfig, StartConfig
from hexsitl.env.factory import make_core
from hexsitl.env.vec_env import RaceVecEnv
from hexsitl.models.airframe import GRAVITY, Airframe
from hexsitl.models.dynamics import PhysicsConfig
from hexsitl.observation import observe
from hexsitl.tracks import Gate, Track

PI = math.pi
DT = 0.01
PAPER = EnvConfig(physics="paper")  # fixed starts by default
CIRCLE_START_OBS = [-1.5, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1.5, 1.5, 0, PI / 2]  # at (-1.5, -1.5), gate 0 at (0, -1.5)


from env_backends import BACKENDS  # noqa: E402


@pytest.fixture(scope="module")
def hexa():
    return Airframe.load("hexacopter")


def hover_action(airframe: Airframe, n_envs: int = 1) -> np.ndarray:
    """Actions (N, 6) of equal thrusts carrying the weight: U = m g / (6 k_f omega_max^2)."""
    p = airframe.propeller
    u = airframe.mass * GRAVITY / (6 * p.k_f * p.omega_max ** 2)
    return np.full((n_envs, 6), 2 * u - 1)


def place(core, i, pos, vel):
    core.states[i, 0:3] = pos
    core.states[i, 3:6] = vel


def line_track() -> Track:
    """Two gates on the x axis, facing north, not looping."""
    return Track("line", (Gate((1.0, 0.0, -1.5), 0.0), Gate((3.0, 0.0, -1.5), 0.0)),
                 bounds_min=(-1.0, -2.0, -2.5), bounds_max=(5.0, 2.0, -0.5),
                 start_position=(0.0, 0.0, -1.5), start_yaw=0.0, loop=False)


# -- gate passing -----------------------------------------------------------------------------------
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("physics", ["paper", "realistic"])
def test_gate_counts_only_forward_through_the_square(hexa, physics, backend):
    config = EnvConfig(physics=physics, start=StartConfig(enabled=False))
    core = make_core(hexa, "circle", config, n_envs=6, backend=backend)
    # circle gate 0 at (0, -1.5, -1.5) faces north; gate 1 at (1.5, 0, -1.5) faces east
    place(core, 0, (-0.05, -1.5, -1.5), (10, 0, 0))   # straight through the centre
    place(core, 1, (-0.05, -0.45, -1.5), (10, 0, 0))  # 1.05 m east of the centre: around the gate
    place(core, 2, (-0.05, -2.45, -1.5), (10, 0, 0))  # 0.95 m west: inside the 2 m square
    place(core, 3, (0.05, -1.5, -1.5), (-10, 0, 0))   # backwards through the centre
    place(core, 4, (1.5, -0.05, -1.5), (0, 10, 0))    # through gate 1 while gate 0 is the target
    place(core, 5, (-0.5, -1.5, -1.5), (10, 0, 0))    # towards gate 0, not reaching it
    out = core.step(hover_action(hexa, 6))
    np.testing.assert_array_equal(core.gates, [1, 0, 1, 0, 0, 0])
    np.testing.assert_array_equal(core.target, [1, 0, 1, 0, 0, 0])
    assert not out.terminated.any() and not out.truncated.any() and out.done_idx.size == 0
    if physics == "paper":  # explicit Euler: env 0 is now at exactly (0.05, -1.5, -1.5)
        # relative to gate 1 (yaw pi/2): (0.05 - 1.5, -1.5 - 0, 0) -> (y, -x) = (-1.5, 1.45, 0)
        np.testing.assert_allclose(out.obs[0, 0:3], [-1.5, 1.45, 0.0], atol=1e-12)
    # the next gate now counts for env 0, and a flight backwards after it does not undo anything
    place(core, 0, (1.5, -0.05, -1.5), (0, 10, 0))
    place(core, 3, (-0.05, -1.5, -1.5), (10, 0, 0))  # now forwards through gate 0
    core.step(hover_action(hexa, 6))
    np.testing.assert_array_equal(core.gates[[0, 3]], [2, 1])
    np.testing.assert_array_equal(core.target[[0, 3]], [2, 1])


@pytest.mark.parametrize("backend", BACKENDS)
def test_open_track_finishes_after_last_gate(hexa, backend):
    core = make_core(hexa, line_track(), PAPER, n_envs=1, backend=backend)
    obs = core.observe()
    np.testing.assert_allclose(obs[0, 12:16], [2.0, 0.0, 0.0, 0.0], atol=1e-15)  # G1 - G0
    place(core, 0, (0.95, 0.0, -1.5), (10, 0, 0))
    out = core.step(hover_action(hexa))
    assert core.target[0] == 1 and not out.terminated[0]
    np.testing.assert_allclose(out.obs[0, 0:3], [1.05 - 3.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_array_equal(out.obs[0, 12:16], np.zeros(4))  # last gate: no gate after it
    place(core, 0, (2.95, 0.0, -1.5), (10, 0, 0))
    out = core.step(hover_action(hexa))
    assert out.terminated[0] and not out.truncated[0]
    np.testing.assert_array_equal(out.done_idx, [0])
    assert out.ep_crash[0] == CrashReason.FINISHED and out.ep_gates[0] == 2
    assert out.ep_laps[0] == 1 and out.ep_lap_time[0] == pytest.approx(2 * DT)
    assert out.ep_length[0] == 2
    # reward: d_prev = |(1.05, 0) - G1| = 1.95, d = |(3.05, 0) - G1| = 0.05, no crash penalty
    rates = out.terminal_obs[0, 9:12]
    assert out.reward[0] == pytest.approx(1.95 - 0.05 - 0.001 * np.linalg.norm(rates), abs=1e-9)
    # auto-reset into the start of the next episode
    assert core.episode[0] == 1 and core.target[0] == 0
    np.testing.assert_array_equal(core.states[0, 0:3], [0.0, 0.0, -1.5])


# -- reward -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("physics", ["paper", "realistic"])
def test_reward_is_progress_minus_rate_penalty(hexa, physics, backend):
    config = EnvConfig(physics=physics, start=StartConfig(enabled=False))
    core = make_core(hexa, "circle", config, n_envs=1, backend=backend)
    gate0 = np.array([0.0, -1.5, -1.5])
    action = np.array([[0.6, -0.9, 0.2, -0.3, 0.9, -1.0]])
    rate_slice = slice(9, 12) if physics == "paper" else slice(10, 13)
    out1 = core.step(action)
    x1 = core.states[0].copy()
    omega1 = np.linalg.norm(x1[rate_slice])
    assert omega1 > 1e-3  # unequal thrusts spin the body
    assert out1.reward[0] == pytest.approx(1.5 - np.linalg.norm(x1[:3] - gate0) - 0.001 * omega1, abs=1e-12)
    if physics == "paper":
        # explicit Euler from rest: position unchanged, omega_1 = dt I^-1 Bm U (clamped inertia)
        np.testing.assert_array_equal(x1[:3], [-1.5, -1.5, -1.5])
        u = (action[0] + 1) / 2
        w1 = DT * np.linalg.solve(hexa.inertia_for(True), hexa.allocation[3:] @ u)
        np.testing.assert_allclose(x1[9:12], w1, rtol=1e-9, atol=1e-15)
        assert out1.reward[0] == pytest.approx(-0.001 * np.linalg.norm(w1), rel=1e-9)
    out2 = core.step(action)
    x2 = core.states[0]
    expect = (np.linalg.norm(x1[:3] - gate0) - np.linalg.norm(x2[:3] - gate0)
              - 0.001 * np.linalg.norm(x2[rate_slice]))
    assert out2.reward[0] == pytest.approx(expect, abs=1e-12)


# -- termination ------------------------------------------------------------------------------------
@pytest.mark.parametrize("backend", BACKENDS)
def test_out_of_bounds_on_every_face(hexa, backend):
    core = make_core(hexa, "circle", PAPER, n_envs=7, backend=backend)  # bounds x, y in [-3, 3], z in [-2.5, -0.5]
    place(core, 0, (2.95, 0, -1.5), (10, 0, 0))
    place(core, 1, (-2.95, 0, -1.5), (-10, 0, 0))
    place(core, 2, (0, 2.95, -1.5), (0, 10, 0))
    place(core, 3, (0, -2.95, -1.5), (0, -10, 0))
    place(core, 4, (0, 0, -2.45), (0, 0, -10))
    place(core, 5, (0, 0, -0.55), (0, 0, 10))
    place(core, 6, (2.85, 0, -1.5), (10, 0, 0))  # stays inside (2.95)
    out = core.step(hover_action(hexa, 7))
    np.testing.assert_array_equal(out.reward[:6], np.full(6, -10.0))
    np.testing.assert_array_equal(out.terminated, [True] * 6 + [False])
    assert not out.truncated.any()
    np.testing.assert_array_equal(out.done_idx, np.arange(6))
    np.testing.assert_array_equal(out.ep_crash, np.full(6, CrashReason.OUT_OF_BOUNDS))
    np.testing.assert_array_equal(out.ep_return, np.full(6, -10.0))
    np.testing.assert_allclose(out.terminal_obs[0, 0:3], [3.05, 1.5, 0.0], atol=1e-12)  # rel. gate 0
    np.testing.assert_allclose(out.obs[:6], np.tile(CIRCLE_START_OBS, (6, 1)), atol=1e-15)
    np.testing.assert_array_equal(core.episode, [1] * 6 + [0])


@pytest.mark.parametrize("backend", BACKENDS)
def test_crash_keeps_gates_passed_so_far(hexa, backend):
    core = make_core(hexa, "circle", PAPER, n_envs=1, backend=backend)
    place(core, 0, (-0.05, -1.5, -1.5), (10, 0, 0))
    core.step(hover_action(hexa))
    place(core, 0, (2.95, 0, -1.5), (10, 0, 0))
    out = core.step(hover_action(hexa))
    assert out.ep_crash[0] == CrashReason.OUT_OF_BOUNDS and out.ep_gates[0] == 1 and out.ep_laps[0] == 0
    assert math.isnan(out.ep_lap_time[0])


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("physics", ["paper", "realistic"])
def test_non_finite_action_or_state_ends_the_episode(hexa, physics, backend):
    config = EnvConfig(physics=physics, start=StartConfig(enabled=False))
    core = make_core(hexa, "circle", config, n_envs=4, backend=backend)
    start = core.states.copy()
    actions = hover_action(hexa, 4)
    actions[0, 2] = np.nan
    core.states[1, 4] = np.nan
    core.states[2, 0] = np.inf
    out = core.step(actions)
    np.testing.assert_array_equal(out.terminated, [True, True, True, False])
    np.testing.assert_array_equal(out.reward[:3], [-10.0] * 3)
    np.testing.assert_array_equal(out.ep_crash, [CrashReason.NONFINITE] * 3)
    assert np.isfinite(out.obs).all() and np.isfinite(out.terminal_obs).all()
    np.testing.assert_array_equal(core.states[:3], start[:3])  # back at the start
    assert np.isfinite(core.states).all()
    np.testing.assert_array_equal(core.episode, [1, 1, 1, 0])


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_diverging_but_finite_state_ends_the_episode(hexa, backend):
    """|state| beyond 1e6 (an explicit-Euler body spinning up without bound) is a crash too."""
    config = EnvConfig(physics="paper", start=StartConfig(enabled=False))
    core = make_core(hexa, "circle", config, n_envs=3, backend=backend)
    core.states[0, 9] = 2e6   # roll rate, rad/s
    core.states[1, 8] = 5e5   # yaw wound up, still below the limit
    out = core.step(hover_action(hexa, 3))
    np.testing.assert_array_equal(out.terminated, [True, False, False])
    assert out.reward[0] == -10.0 and out.ep_crash[0] == CrashReason.NONFINITE
    assert np.abs(out.terminal_obs).max() < 1e7


# -- VecEnv: SB3 infos, truncation, auto-reset --------------------------------------------------------
@pytest.mark.parametrize("backend", BACKENDS)
def test_vec_env_truncation_and_terminal_observation(hexa, backend):
    from hexsitl.simulator import Simulator

    config = PAPER.replace(episode_steps=5)
    venv = RaceVecEnv(make_core(hexa, "circle", config, n_envs=2, backend=backend))
    obs = venv.reset()
    np.testing.assert_allclose(obs, np.tile(CIRCLE_START_OBS, (2, 1)), atol=1e-7)
    sim = Simulator(hexa, PhysicsConfig("paper"))
    actions = hover_action(hexa, 2).astype(np.float32)
    u = np.clip((actions.astype(np.float64) + 1) / 2, 0, 1)
    rewards = []
    for k in range(5):
        before = venv.core.states.copy()
        obs, rew, dones, infos = venv.step(actions)
        rewards.append(rew)
        if k < 4:
            assert not dones.any() and infos == [{}, {}]
    assert dones.tolist() == [True, True]
    final = sim.step(before[:1], u[:1])
    expect_terminal = observe(final, "paper", venv.core.track.gate_positions, venv.core.track.gate_yaws,
                              np.array([0]))[0]
    for info in infos:
        assert info["TimeLimit.truncated"] is True
        assert info["crash"] == "timeout" and info["gates"] == 0
        assert info["episode"]["l"] == 5
        assert info["episode"]["r"] == pytest.approx(float(np.sum(rewards, axis=0)[0]), abs=1e-5)
        np.testing.assert_allclose(info["terminal_observation"], expect_terminal, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(obs, np.tile(CIRCLE_START_OBS, (2, 1)), atol=1e-7)  # auto-reset
    np.testing.assert_array_equal(venv.core.episode, [1, 1])
    assert [e["step"] for e in venv.episodes] == [10, 10]  # total env steps when each ended
    assert venv.episodes[0] == {"step": 10, "return": pytest.approx(info["episode"]["r"]), "length": 5,
                                "gates": 0, "laps": 0, "lap_time": None, "crash": "timeout"}
    for _ in range(5):
        *_, dones, infos = venv.step(actions)
    assert dones.all() and venv.core.episode.tolist() == [2, 2]


@pytest.mark.parametrize("backend", BACKENDS)
def test_vec_env_out_of_bounds_and_nonfinite_infos(hexa, backend):
    venv = RaceVecEnv(make_core(hexa, "circle", PAPER, n_envs=3, backend=backend))
    venv.reset()
    place(venv.core, 0, (2.95, 0, -1.5), (10, 0, 0))
    actions = hover_action(hexa, 3).astype(np.float32)
    actions[1, 0] = np.nan
    obs, rew, dones, infos = venv.step(actions)
    assert dones.tolist() == [True, True, False]
    np.testing.assert_array_equal(rew[:2], [-10.0, -10.0])
    assert infos[0]["crash"] == "out_of_bounds" and infos[1]["crash"] == "nonfinite" and infos[2] == {}
    assert infos[0]["TimeLimit.truncated"] is False and infos[1]["TimeLimit.truncated"] is False
    assert infos[0]["episode"] == {"r": -10.0, "l": 1, "t": infos[0]["episode"]["t"]}
    np.testing.assert_allclose(infos[0]["terminal_observation"][0:3], [3.05, 1.5, 0.0], atol=1e-6)
    np.testing.assert_allclose(obs[:2], np.tile(CIRCLE_START_OBS, (2, 1)), atol=1e-7)


# -- starts -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("backend", BACKENDS)
def test_fixed_start_is_the_track_start(hexa, backend):
    track = Track.load("figure8")
    paper = make_core(hexa, track, PAPER, n_envs=2, backend=backend)
    expect = np.zeros(12)
    expect[0:3] = track.start_position
    expect[8] = track.start_yaw
    np.testing.assert_array_equal(paper.states, np.tile(expect, (2, 1)))
    np.testing.assert_array_equal(paper.target, [0, 0])
    # realistic: level (the standard hexacopter hovers level) with rotors at hover speed,
    # omega = sqrt(m g / (6 k_f)) so that 6 k_f omega^2 = m g
    real = make_core(hexa, track, EnvConfig(physics="realistic", start=StartConfig(enabled=False)),
                     n_envs=1, backend=backend)
    x = real.states[0]
    np.testing.assert_array_equal(x[0:6], expect[0:6])
    yaw = track.start_yaw
    np.testing.assert_allclose(x[6:10], [math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)], atol=1e-12)
    np.testing.assert_array_equal(x[10:13], np.zeros(3))
    omega = math.sqrt(hexa.mass * GRAVITY / (6 * hexa.propeller.k_f))
    np.testing.assert_allclose(x[13:], np.full(6, omega), rtol=1e-6)


def _episode_starts(core, n_episodes: int):
    """Start states (E, N, nx) and targets (E, N) of episodes 0..E-1 of every env (NaN actions end them)."""
    core.reset()
    states, targets = [core.states.copy()], [core.target.copy()]
    bad = np.full((core.n_envs, core.n_act), np.nan)
    for _ in range(n_episodes - 1):
        out = core.step(bad)
        assert out.terminated.all()
        states.append(core.states.copy())
        targets.append(core.target.copy())
    return np.array(states), np.array(targets)


@pytest.mark.parametrize("backend", BACKENDS)
def test_random_starts_differ_are_in_range_and_reproducible(hexa, backend):
    config = EnvConfig(physics="realistic")  # randomised by default
    assert config.randomise and not PAPER.randomise
    track = Track.load("circle")
    core = make_core(hexa, track, config, n_envs=8, seed=11, backend=backend)
    states, targets = _episode_starts(core, 3)
    np.testing.assert_array_equal(core.episode, [2] * 8)
    flat = states.reshape(-1, states.shape[-1])
    assert len({tuple(p) for p in flat[:, 0:3].round(12)}) == flat.shape[0]  # all 24 starts differ
    s = StartConfig()
    gates = track.gate_positions
    for x, tgt in zip(flat, targets.reshape(-1)):
        before = gates[tgt] - s.gate_offset * track.gate_normals[tgt]  # 1 m before the target gate
        centres = [before] + ([track.start_position] if tgt == 0 else [])
        assert any(np.all(np.abs(x[0:3] - c) <= s.position) for c in centres)
        assert np.all(np.abs(x[3:6]) <= s.velocity) and np.all(np.abs(x[10:13]) <= s.rates)
        assert np.linalg.norm(x[6:10]) == pytest.approx(1.0, abs=1e-12)
    # same seed: the same starts; another seed: other starts
    again, again_t = _episode_starts(make_core(hexa, track, config, n_envs=8, seed=11, backend=backend), 3)
    np.testing.assert_array_equal(again, states)
    np.testing.assert_array_equal(again_t, targets)
    other, _ = _episode_starts(make_core(hexa, track, config, n_envs=8, seed=12, backend=backend), 3)
    assert np.all(np.abs(other[:, :, 0:3] - states[:, :, 0:3]).sum(axis=-1) > 0)
    # a draw depends on (seed, env, episode) only: env 0 of a batch of one starts alike
    solo, _ = _episode_starts(make_core(hexa, track, config, n_envs=1, seed=11, backend=backend), 3)
    np.testing.assert_array_equal(solo[:, 0], states[:, 0])
    # reset(seed) restarts the episode count: episode 0's starts again
    core.reset(11)
    np.testing.assert_array_equal(core.states, states[0])
    np.testing.assert_array_equal(core.episode, np.zeros(8))


@pytest.mark.parametrize("backend", BACKENDS)
def test_random_start_at_every_gate_when_forced(hexa, backend):
    """random_gate = 1: every start sits 1 m before some gate k (within the position range), aimed at k."""
    config = EnvConfig(physics="paper", start=StartConfig(enabled=True, random_gate=1.0))
    track = Track.load("circle")
    states, targets = _episode_starts(make_core(hexa, track, config, n_envs=16, seed=5, backend=backend), 2)
    for x, tgt in zip(states.reshape(-1, 12), targets.reshape(-1)):
        k = tgt
        before = track.gate_positions[k] - track.gate_normals[k]
        assert np.all(np.abs(x[0:3] - before) <= StartConfig().position)
        yaw_offset = (x[8] - track.gate_yaws[k] + PI) % (2 * PI) - PI
        assert abs(yaw_offset) <= StartConfig().attitude[2]
        assert np.all(np.abs(x[6:8]) <= StartConfig().attitude[0])
    assert len(set(targets.reshape(-1).tolist())) > 1
