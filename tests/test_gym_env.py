"""Tests of the gymnasium env `hexsitl/GateRace-v0`: env checker, reset semantics, VecEnv equivalence."""

from __future__ import annotations

import math
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import hexsitl.env
from hexsitl.env.config import EnvConfig, StartConfig
from hexsitl.env.factory import make_core
from hexsitl.env.gym_env import GateRaceEnv
from hexsitl.env.vec_env import RaceVecEnv

PI = math.pi
CIRCLE_START_OBS = [-1.5, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1.5, 1.5, 0, PI / 2]


from env_backends import BACKENDS  # noqa: E402


def test_registered_env_passes_the_env_checker():
    hexsitl.env.register()
    hexsitl.env.register()  # idempotent
    env = gymnasium.make("hexsitl/GateRace-v0")
    assert env.observation_space.shape == (16,) and env.observation_space.dtype == np.float32
    assert env.action_space.shape == (6,)
    np.testing.assert_array_equal(env.action_space.low, -np.ones(6))
    np.testing.assert_array_equal(env.action_space.high, np.ones(6))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    # the checker's complaints; the observation is unbounded by design (rates, velocities)
    complaints = [str(w.message) for w in caught if "gymnasium" in w.filename
                  and "Box observation space" not in str(w.message)]
    assert complaints == []
    env.close()


def test_make_forwards_keyword_arguments():
    hexsitl.env.register()
    env = gymnasium.make("hexsitl/GateRace-v0", track="shuttlerun", physics="paper")
    obs, _ = env.reset(seed=0)
    # shuttlerun: start (0, 0, -1.5), gate 0 at (2, 0, -1.5) yaw 0, gate 1 at (8, 0, -1.5) yaw 0
    np.testing.assert_allclose(obs, [-2, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 6, 0, 0, 0], atol=1e-7)
    assert env.unwrapped.core.config.physics.physics.value == "paper"


@pytest.mark.parametrize("backend", BACKENDS)
def test_reset_semantics(backend):
    config = EnvConfig(physics="paper", episode_steps=3)
    env = GateRaceEnv("hexacopter", "circle", config, backend=backend)
    obs, info = env.reset(seed=1)
    np.testing.assert_allclose(obs, CIRCLE_START_OBS, atol=1e-7)
    a = np.full(6, 0.2, np.float32)
    env.step(a)
    # a reset in mid-episode starts over
    obs, _ = env.reset()
    np.testing.assert_allclose(obs, CIRCLE_START_OBS, atol=1e-7)
    assert env.core.t[0] == 0
    for _ in range(3):
        obs, rew, terminated, truncated, info = env.step(a)
    assert truncated and not terminated
    assert info["crash"] == "timeout" and info["gates"] == 0 and info["laps"] == 0 and info["lap_time"] is None
    assert not np.allclose(obs, CIRCLE_START_OBS)  # the final observation, not the next start
    obs, _ = env.reset()
    np.testing.assert_allclose(obs, CIRCLE_START_OBS, atol=1e-7)
    assert env.core.episode[0] == 1  # the core auto-reset into episode 1


@pytest.mark.parametrize("backend", BACKENDS)
def test_crash_info(backend):
    env = GateRaceEnv("hexacopter", "circle", EnvConfig(physics="paper"), backend=backend)
    env.reset(seed=0)
    obs, rew, terminated, truncated, info = env.step(np.full(6, np.nan, np.float32))
    assert terminated and not truncated and rew == -10.0
    assert info["crash"] == "nonfinite" and info["episode_return"] == -10.0
    assert np.isfinite(obs).all()


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("physics", ["paper", "realistic"])
def test_gym_env_and_vec_env_give_identical_trajectories(physics, backend):
    """Env 0 of a 3-env RaceVecEnv and the gym env, same seed and actions, across several resets."""
    seed, n_steps = 42, 90
    # short episodes so that resets happen; realistic physics randomises the starts
    config = EnvConfig(physics=physics, episode_steps=20,
                       start=StartConfig(enabled=True if physics == "paper" else None))
    env = GateRaceEnv("hexacopter", "circle", config, backend=backend)
    venv = RaceVecEnv(make_core("hexacopter", "circle", config, n_envs=3, backend=backend))
    venv.seed(seed)
    vobs = venv.reset()
    obs, _ = env.reset(seed=seed)
    np.testing.assert_array_equal(obs, vobs[0])
    rng = np.random.default_rng(0)
    resets = 0
    for t in range(n_steps):
        actions = rng.uniform(-1, 1, (3, 6)).astype(np.float32)
        obs, rew, terminated, truncated, info = env.step(actions[0])
        vobs, vrew, vdones, vinfos = venv.step(actions)
        assert rew == vrew[0], t
        assert (terminated or truncated) == vdones[0], t
        if vdones[0]:
            resets += 1
            np.testing.assert_array_equal(obs, vinfos[0]["terminal_observation"])
            assert truncated == vinfos[0]["TimeLimit.truncated"]
            assert info["crash"] == vinfos[0]["crash"] and info["gates"] == vinfos[0]["gates"]
            assert info["episode_return"] == pytest.approx(vinfos[0]["episode"]["r"], rel=1e-6)
            obs, _ = env.reset()
        np.testing.assert_array_equal(obs, vobs[0])
    assert resets >= 3
