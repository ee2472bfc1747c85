"""Tests of the compiled racing-env core: it must reproduce the numpy reference core exactly.

Both cores step the same physics library (generated C from the CasADi model), the C env code
repeats the reference's operation order and is compiled without contraction into fused
multiply-adds, so states, rewards, flags and episode results are bit-identical. The only
allowed difference is in the last bits of the realistic observation's Euler angles (the C core's
vectorised atan2/asin, within 2 ulp, vs numpy's SIMD ones), which never feed back into the state.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hexsitl import cbuild
from hexsitl.env.config import CrashReason, EnvConfig, StartConfig
from hexsitl.env.core import NumpyRaceCore
from hexsitl.errors import ConfigError, SimulationError
from hexsitl.models.airframe import Airframe
from hexsitl.models.genome import random_genome
from hexsitl.models.hover import hover
from hexsitl.tracks import Track

if cbuild.find_compiler() is None:  # the compiled core is built at import
    pytest.skip(f"the compiled env core needs a C compiler ({cbuild.no_compiler_reason()})", allow_module_level=True)

from hexsitl.env import ccore  # noqa: E402

CompiledRaceCore = ccore.CompiledRaceCore

EULER_ATOL = 1e-14  # realistic obs columns 6-8 (rad): a few ulp of pi, asin/atan2 implementations


def feasible_random_body(n_arms: int = 6) -> Airframe:
    """A uniformly random genome that passes the hover test (first one from seed 0 on)."""
    for seed in range(200):
        af = Airframe.from_genome(random_genome(np.random.default_rng(seed), n_arms), name=f"random{seed}")
        if hover(af).feasible:
            return af
    raise AssertionError("no hover-feasible random body in 200 draws")


@pytest.fixture(scope="module")
def bodies():
    return [Airframe.load("hexacopter"), Airframe.load("tilted"), feasible_random_body()]


def teleport(cores, rng, idx):
    """Put envs idx of every core 5 cm before their target gate, flying through it at 8 m/s.

    A lateral offset up to 1.3 m makes some of them miss the 2 m gate.
    """
    a = cores[0]
    g = a.track.gate_positions[a.target[idx]]
    n = a.track.gate_normals[a.target[idx]]
    side = np.stack([-n[:, 1], n[:, 0], np.zeros(len(idx))], 1)
    offset = rng.uniform(-1.3, 1.3, (len(idx), 1)) * side
    for core in cores:
        core.states[idx, 0:3] = g - 0.05 * n + offset
        core.states[idx, 3:6] = 8.0 * n


def assert_same_out(oa, ob, realistic: bool, where: str):
    assert np.array_equal(oa.done_idx, ob.done_idx), where
    for field in ("reward", "terminated", "truncated", "ep_return", "ep_length", "ep_gates",
                  "ep_laps", "ep_crash"):
        x, y = getattr(oa, field), getattr(ob, field)
        assert x.dtype == y.dtype and np.array_equal(x, y), f"{where}: {field} {x} != {y}"
    assert np.array_equal(oa.ep_lap_time, ob.ep_lap_time, equal_nan=True), where
    for name in ("obs", "terminal_obs"):
        x, y = getattr(oa, name), getattr(ob, name)
        assert x.shape == y.shape, where
        if realistic:
            np.testing.assert_allclose(y[:, 6:9], x[:, 6:9], rtol=0, atol=EULER_ATOL, err_msg=where)
            x, y = np.delete(x, [6, 7, 8], 1), np.delete(y, [6, 7, 8], 1)
        assert np.array_equal(x, y), f"{where}: {name}"


def run_pair(airframes, track, config, n_envs, steps=300, seed=7, teleport_every=3, threads=1):
    """Step both cores with the same random actions; returns the numpy core and totals."""
    a = NumpyRaceCore(airframes, track, config, n_envs=n_envs, seed=seed)
    b = CompiledRaceCore(airframes, track, config, n_envs=n_envs, seed=seed, threads=threads)
    realistic = config.physics.physics.value == "realistic"
    assert np.array_equal(a.states, b.states) and np.array_equal(a.target, b.target)
    rng = np.random.default_rng(seed)
    totals = {"done": 0, "passed": 0, "laps": 0, "reasons": set()}
    for t in range(steps):
        if teleport_every and t % teleport_every == 0:
            teleport((a, b), rng, np.flatnonzero(rng.random(n_envs) < 0.7))
        act = np.clip(rng.normal(0.2, 0.4, (n_envs, a.n_act)), -1, 1)
        oa, ob = a.step(act), b.step(act)
        assert_same_out(oa, ob, realistic, f"step {t}")
        assert np.array_equal(a.states, b.states), f"step {t}: states differ"
        for name in ("target", "episode", "t", "gates", "laps", "lap_start"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), f"step {t}: {name}"
        for name in ("ep_return", "lap_time_sum", "d_prev"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), f"step {t}: {name}"
        totals["done"] += oa.done_idx.size
        totals["passed"] += int(oa.ep_gates.sum())
        totals["laps"] += int(oa.ep_laps.sum())
        totals["reasons"] |= set(oa.ep_crash.tolist())
    return a, totals


@pytest.mark.parametrize("physics", ["paper", "realistic"])
@pytest.mark.parametrize("randomise", [False, True])
def test_compiled_equals_numpy(bodies, physics, randomise):
    n = 12
    airframes = [bodies[i % len(bodies)] for i in range(n)]
    config = EnvConfig(physics=physics, start=StartConfig(enabled=randomise), episode_steps=90)
    _, totals = run_pair(airframes, Track.load("circle"), config, n)
    # the run exercised resets, gate passes, laps, crashes and timeouts
    assert totals["done"] > n and totals["passed"] > 50 and totals["laps"] > 5
    assert {int(CrashReason.OUT_OF_BOUNDS), int(CrashReason.TIMEOUT)} <= totals["reasons"]


def test_compiled_equals_numpy_open_track_and_threads(bodies):
    track = dataclasses.replace(Track.load("figure8"), loop=False)
    config = EnvConfig(physics="realistic", episode_steps=200)
    _, totals = run_pair([bodies[0]] * 100 + [bodies[2]] * 77, track, config, 177, threads=2)
    assert int(CrashReason.FINISHED) in totals["reasons"]


def test_threads_do_not_change_results(bodies):
    config = EnvConfig(physics="realistic")
    n = 300  # more than one block of 128 envs per thread, and a partial physics chunk at the end
    cores = [CompiledRaceCore(bodies[1], Track.load("slalom"), config, n_envs=n, seed=3, threads=k)
             for k in (1, 2)]
    rng = np.random.default_rng(0)
    for _ in range(60):
        act = rng.uniform(-1, 1, (n, 6))
        o1, o2 = (c.step(act) for c in cores)
        assert np.array_equal(o1.obs, o2.obs) and np.array_equal(o1.reward, o2.reward)
    assert np.array_equal(cores[0].states, cores[1].states)


@pytest.mark.parametrize("physics", ["paper", "realistic"])
def test_nonfinite_actions_and_divergence_are_crashes(bodies, physics):
    config = EnvConfig(physics=physics)
    track = Track.load("circle")
    a = NumpyRaceCore(bodies[0], track, config, n_envs=5, seed=1)
    b = CompiledRaceCore(bodies[0], track, config, n_envs=5, seed=1)
    act = np.zeros((5, 6))
    act[0, 2] = np.nan          # NaN command: the physics refuses the step
    act[1, :] = np.inf          # +inf maps to full throttle: not a crash
    act[2, 4] = -np.inf         # -inf maps to zero throttle: not a crash
    rates = 9 if physics == "paper" else 10
    for core in (a, b):
        core.states[3, rates:rates + 3] = 1e200  # body rates whose gyroscopic term overflows
        core.states[4, rates] = np.inf  # a non-finite state
    with np.errstate(all="ignore"):  # the numpy reference overflows in |rates|
        oa = a.step(act)
    ob = b.step(act)
    assert_same_out(oa, ob, physics == "realistic", "nonfinite")
    assert ob.done_idx.tolist() == [0, 3, 4]
    assert ob.ep_crash.tolist() == [int(CrashReason.NONFINITE)] * 3
    assert ob.reward[[0, 3, 4]].tolist() == [config.crash_reward] * 3
    assert np.isfinite(ob.obs).all() and np.isfinite(ob.terminal_obs).all()
    assert np.isfinite(b.states).all() and np.array_equal(a.states, b.states)
    ob = b.step(np.zeros((5, 6)))  # the reset envs fly on
    assert not ob.terminated.any() and np.isfinite(b.states).all()


def test_start_states_and_observe_match_reference(bodies):
    config = EnvConfig(physics="realistic")
    track = Track.load("figure8")
    a = NumpyRaceCore(bodies, track, config, n_envs=3, seed=11)
    b = CompiledRaceCore(bodies, track, config, n_envs=3, seed=11)
    assert np.array_equal(a.states, b.states) and np.array_equal(a.target, b.target)
    np.testing.assert_allclose(b.observe(), a.observe(), rtol=0, atol=EULER_ATOL)
    np.testing.assert_allclose(b.observe([2, 0]), a.observe(np.array([2, 0])), rtol=0, atol=EULER_ATOL)
    assert np.array_equal(a.hover_quat, b.hover_quat) and np.array_equal(a.hover_omega, b.hover_omega)
    # hover start: rotors at the hover command's speed
    assert np.array_equal(b.states[:, 13:], b.hover_omega) and (b.hover_omega[0] > 0).all()
    assert b.params.shape == (3, 6 * 6 + 24) and np.array_equal(b.params, a.sim.params)
    # reset with a new seed gives new randomised starts, the old seed the old ones
    first = b.states.copy()
    obs = b.reset(12)
    assert not np.array_equal(first, b.states) and obs.shape == (3, 16)
    b.reset(11)
    assert np.array_equal(first, b.states) and (b.episode == 0).all()


def test_interface_and_errors(bodies):
    from hexsitl.env.factory import make_core

    core = make_core("hexacopter", "circle", EnvConfig(physics="paper"), n_envs=4, backend="compiled")
    assert isinstance(core, CompiledRaceCore)
    assert (core.n_envs, core.n_act, core.obs_size, core.nx) == (4, 6, 16, 12)
    out = core.step(np.zeros((4, 6)))
    assert out.obs.shape == (4, 16) and out.obs.dtype == np.float64
    assert out.terminated.dtype == np.bool_ and out.done_idx.dtype == np.int64
    assert out.terminal_obs.shape == (0, 16)
    with pytest.raises(SimulationError, match="actions must have shape"):
        core.step(np.zeros((3, 6)))
    with pytest.raises(ConfigError, match="airframes for"):
        CompiledRaceCore([bodies[0]] * 2, Track.load("circle"), n_envs=3)
    with pytest.raises(ConfigError, match="start.rates needs 3"):
        CompiledRaceCore(bodies[0], Track.load("circle"),
                         EnvConfig(start=StartConfig(rates=(0.1, 0.1))), n_envs=2)
    with pytest.raises(AttributeError):
        core.states = np.zeros((4, 12))  # state arrays are shared with C: write into them


def test_benchmark_script_runs(tmp_path):
    import json
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_env.py"
    res = subprocess.run([sys.executable, str(script), "--envs", "32", "--threads", "1",
                          "--physics", "paper", "--seconds", "0.05", "--no-peers", "--json"],
                         capture_output=True, text=True, timeout=240)
    assert res.returncode == 0, res.stderr
    row = json.loads(res.stdout)["rows"][0]
    assert row["compiled"]["best"] > 0 and row["numpy"]["best"] > 0


def test_vec_env_over_compiled_core_matches_numpy():
    from hexsitl.env.vec_env import RaceVecEnv

    config = EnvConfig(physics="paper", episode_steps=50)
    envs = [RaceVecEnv(make(Airframe.load("hexacopter"), Track.load("circle"), config, n_envs=6, seed=2))
            for make in (NumpyRaceCore, CompiledRaceCore)]
    obs = [e.reset() for e in envs]
    assert np.array_equal(obs[0], obs[1])
    rng = np.random.default_rng(5)
    for _ in range(120):
        act = rng.uniform(-1, 1, (6, 6)).astype(np.float32)
        (o1, r1, d1, i1), (o2, r2, d2, i2) = (e.step(act) for e in envs)
        assert np.array_equal(o1, o2) and np.array_equal(r1, r2) and np.array_equal(d1, d2)
        assert [sorted(x) for x in i1] == [sorted(x) for x in i2]
    assert envs[0].episodes == envs[1].episodes and len(envs[0].episodes) >= 6


def test_euler_angles_within_a_few_ulp():
    from hexsitl.observation import quat_to_euler

    rng = np.random.default_rng(0)
    q = rng.normal(size=(20000, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    # special attitudes: identity, gimbal lock (pitch +-90 deg), yaw pi, half turns, signed zeros
    h = np.sqrt(0.5)
    special = np.array([[1, 0, 0, 0], [h, 0, h, 0], [h, 0, -h, 0], [0, 0, 0, 1], [0, 1, 0, 0],
                        [0, 0, 1, 0], [-1, 0, 0, 0], [1, -0.0, -0.0, -0.0], [h, h, 0, 0]])
    q = np.concatenate([q, special])
    got, ref = ccore.quat_to_euler(q), quat_to_euler(q)
    ulp = np.abs(got - ref) / np.spacing(np.maximum(np.abs(ref), 1e-300))
    assert np.all((ulp <= 4) | (np.abs(got - ref) < 1e-15))
    assert np.array_equal(got[-9:], ref[-9:])  # exact where the angle is exactly representable
    assert np.array_equal(np.signbit(got[-2]), np.signbit(ref[-2]))


def test_core_steps_with_the_simulators_kernel_and_parameters(bodies):
    """No second build or load of the physics library: the core takes the Simulator's kernel
    and its packed parameters, so a body replaced in the simulator is replaced in the core."""
    from hexsitl import cbuild
    from hexsitl.simulator import Simulator

    config = EnvConfig(physics="paper")
    sim = Simulator([bodies[0]] * 9, config.physics)
    ccore._library()  # the env library itself, loaded once per process
    cbuild.STATS.reset()
    core = CompiledRaceCore([bodies[0]] * 9, Track.load("circle"), config, n_envs=9, simulator=sim)
    assert (cbuild.STATS.compiled, cbuild.STATS.disk_hits, cbuild.STATS.loaded) == (0, 0, 0)
    assert core._packed is sim.kernel.packed and core._env.physics == sim.kernel.address
    same = CompiledRaceCore([bodies[0]] * 8 + [bodies[1]], Track.load("circle"), config, n_envs=9)
    sim.set_airframe(8, bodies[1])
    rng = np.random.default_rng(4)
    for _ in range(30):
        act = rng.uniform(-1, 1, (9, 6))
        a, b = core.step(act), same.step(act)
        assert np.array_equal(a.obs, b.obs) and np.array_equal(a.reward, b.reward)
