"""The compiled batched simulator: closed-form physics, agreement with CasADi, flags, cache, fallback."""

from __future__ import annotations

import ctypes
import math

import casadi as ca
import numpy as np
import pytest

from hexsitl import cbuild, simulator
from hexsitl.cbuild import codegen
from hexsitl.errors import ConfigError, SimulationError
from hexsitl.models.airframe import GRAVITY, Airframe
from hexsitl.models.dynamics import PhysicsConfig, continuous_dynamics, discrete_step
from hexsitl.models.genome import random_genome
from hexsitl.simulator import Simulator

PAPER = PhysicsConfig(physics="paper")
REALISTIC = PhysicsConfig()


def mixed_bodies(count, seed=0):
    """Standard, tilted and random-genome hexacopters, cycled to `count` bodies."""
    rng = np.random.default_rng(seed)
    base = [Airframe.standard(), Airframe.load("tilted")] + [
        Airframe.from_genome(random_genome(rng)) for _ in range(5)]
    return [base[i % len(base)] for i in range(count)]


def random_states(sim, rng):
    x = sim.initial_state()
    x[:, 0:6] = rng.uniform(-3, 3, (sim.n, 6))
    if sim.config.physics.value == "paper":
        x[:, 6:9] = rng.uniform(-1.2, 1.2, (sim.n, 3))
        x[:, 9:12] = rng.uniform(-6, 6, (sim.n, 3))
    else:
        q = rng.normal(size=(sim.n, 4))
        x[:, 6:10] = q / np.linalg.norm(q, axis=1, keepdims=True)
        x[:, 10:13] = rng.uniform(-6, 6, (sim.n, 3))
        x[:, 13:] = rng.uniform(0, 3142, (sim.n, sim.nu))
    return x


def casadi_step(sim, x, u):
    fn = discrete_step(sim.config, sim.nu)
    return np.array(fn.map(sim.n)(x.T, u.T, sim.params.T)).T


def hover_command(body):
    """u_i = m g / (n k_f w_max^2): equal thrusts carrying the weight of a standard body."""
    prop = body.propeller
    return body.mass * GRAVITY / (body.n_rotors * prop.k_f * prop.omega_max**2)


# ---- closed forms --------------------------------------------------------------------------
def test_free_fall_paper_matches_discrete_euler_closed_form():
    sim = Simulator([Airframe.standard()] * 3, PAPER)
    u = np.zeros((3, 6))
    traj = sim.rollout(sim.initial_state(), np.broadcast_to(u, (100, 3, 6)))
    k = np.arange(101)
    dt = PAPER.dt
    np.testing.assert_allclose(traj[:, 0, 2], GRAVITY * dt**2 * k * (k - 1) / 2, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(traj[:, 0, 5], GRAVITY * dt * k, rtol=1e-12)
    assert np.all(traj[:, :, [0, 1, 3, 4, 6, 7, 8, 9, 10, 11]] == 0)


def test_free_fall_realistic_rk4_is_exact_for_constant_gravity():
    sim = Simulator(Airframe.standard(), REALISTIC)
    traj = sim.rollout(sim.initial_state(), np.zeros((100, 1, 6)))
    t = np.arange(101) * REALISTIC.dt
    np.testing.assert_allclose(traj[:, 0, 2], GRAVITY * t**2 / 2, rtol=0, atol=1e-9)
    np.testing.assert_allclose(traj[:, 0, 5], GRAVITY * t, rtol=0, atol=1e-9)
    assert np.all(traj[:, 0, [0, 1, 3, 4, 7, 8, 9]] == 0) and np.all(traj[:, 0, 6] == 1)


@pytest.mark.parametrize("config", [PAPER, REALISTIC], ids=["paper", "realistic"])
def test_hover_command_holds_the_standard_hexacopter_still(config):
    body = Airframe.standard()
    sim = Simulator(body, config)
    u_hover = hover_command(body)
    x0 = sim.initial_state(rotor_commands=u_hover)
    if config.physics.value == "realistic":
        np.testing.assert_allclose(x0[0, 13:], body.propeller.omega_max * math.sqrt(u_hover), rtol=1e-15)
    traj = sim.rollout(x0, np.full((100, 1, 6), u_hover))
    assert np.abs(traj[:, 0, :3] - x0[0, :3]).max() < 1e-3
    assert np.abs(traj[-1, 0, 3:6]).max() < 1e-6


def rotation_of(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def test_torque_free_spin_conserves_world_angular_momentum_and_energy():
    body = Airframe.from_genome(random_genome(np.random.default_rng(3)))
    inertia = body.inertia
    assert abs(inertia[0, 1]) > 1e-4  # a full, asymmetric tensor
    sim = Simulator(body, REALISTIC)
    x0 = sim.initial_state()
    x0[0, 10:13] = [3.0, -2.0, 1.0]
    traj = sim.rollout(x0, np.zeros((100, 1, 6)))

    def momentum(x):
        return rotation_of(x[6:10]) @ inertia @ x[10:13]

    def energy(x):
        return 0.5 * x[10:13] @ inertia @ x[10:13]

    L0, E0 = momentum(traj[0, 0]), energy(traj[0, 0])
    assert np.abs(traj[:, 0, 10:13] - traj[0, 0, 10:13]).max() > 0.1  # it does tumble
    for x in traj[1:, 0]:
        assert np.linalg.norm(momentum(x) - L0) < 1e-8 * np.linalg.norm(L0)
        assert abs(energy(x) - E0) < 1e-10 * E0


def test_rk4_error_shrinks_sixteenfold_when_the_step_halves():
    rng = np.random.default_rng(4)
    body = Airframe.from_genome(random_genome(rng))
    x0 = Simulator(body).initial_state()
    x0[0, 3:6] = [2.0, -1.0, 0.5]
    x0[0, 10:13] = [1.0, -1.0, 0.5]
    x0[0, 13:] = 2000.0
    commands = rng.uniform(0.2, 0.8, (50, 1, 6))

    def final(substeps):
        return Simulator(body, PhysicsConfig(substeps=substeps)).rollout(x0, commands)[-1, 0]

    ref = final(64)
    errors = [np.abs(final(s) - ref).max() for s in (1, 2, 4)]
    assert 12 <= errors[0] / errors[1] <= 20
    assert 12 <= errors[1] / errors[2] <= 20


def test_realistic_matches_cvodes_over_two_seconds_of_random_commands():
    rng = np.random.default_rng(5)
    config = PhysicsConfig(substeps=10)  # h = 1 ms
    sim = Simulator(Airframe.load("tilted"), config)
    commands = rng.uniform(0.3, 0.7, (200, 1, 6))
    x0 = sim.initial_state()
    x0[0, 13:] = 3142 * math.sqrt(0.5)
    traj = sim.rollout(x0, commands)

    f = continuous_dynamics("realistic", 6)
    x, u, p = ca.SX.sym("x", 19), ca.SX.sym("u", 6), ca.SX.sym("p", sim.params.shape[1])
    dae = {"x": x, "p": ca.vertcat(u, p), "ode": f(x, u, p)}
    cvodes = ca.integrator("cvodes_ref", "cvodes", dae, 0, config.dt, {"reltol": 1e-12, "abstol": 1e-12})
    state = x0[0]
    for k in range(200):  # commands held constant over each 10 ms (no renormalisation here)
        state = np.array(cvodes(x0=state, p=np.concatenate([commands[k, 0], sim.params[0]]))["xf"]).ravel()
        np.testing.assert_array_less(np.abs(traj[k + 1, 0] - state), 1e-6 * np.maximum(1, np.abs(state)))
    assert np.abs(traj[-1, 0, :3]).max() > 1  # it went somewhere


# ---- agreement with the CasADi evaluator ---------------------------------------------------
@pytest.mark.parametrize("config", [PAPER, REALISTIC], ids=["paper", "realistic"])
@pytest.mark.parametrize("n", [1, 13, 64])
def test_compiled_equals_casadi_evaluator(config, n):
    rng = np.random.default_rng(n)
    sim = Simulator(mixed_bodies(n), config)
    x = random_states(sim, rng)
    u = rng.uniform(-0.2, 1.2, (n, 6))
    np.testing.assert_allclose(sim.step(x, u), casadi_step(sim, x, u), rtol=1e-12, atol=1e-12)
    assert not sim.invalid.any()


@pytest.mark.parametrize("config", [PAPER, REALISTIC, PhysicsConfig(substeps=3)],
                         ids=["paper", "realistic", "realistic-3-substeps"])
def test_exact_build_is_bit_identical_to_casadi(config):
    rng = np.random.default_rng(11)
    sim = Simulator(mixed_bodies(40), config, exact=True)
    x, u = random_states(sim, rng), rng.uniform(0, 1, (40, 6))
    assert np.array_equal(sim.step(x, u), casadi_step(sim, x, u))


def test_threads_in_place_and_rollout_agree_with_plain_steps():
    rng = np.random.default_rng(12)
    bodies = mixed_bodies(300)
    one, two = Simulator(bodies, threads=1), Simulator(bodies, threads=2)
    x, u = random_states(one, rng), rng.uniform(0, 1, (300, 6))
    ref = one.step(x, u)
    assert np.array_equal(two.step(x, u), ref)
    y = x.copy()
    assert two.step(y, u, out=y) is y and np.array_equal(y, ref)
    traj = one.rollout(x, np.stack([u, u]))
    assert traj.shape == (3, 300, 19)
    assert np.array_equal(traj[1], ref) and np.array_equal(traj[2], one.step(ref, u))
    assert np.array_equal(one.step(x.astype(np.float32), u), one.step(x.astype(np.float32).astype(float), u))


def test_set_airframe_swaps_one_parameter_row():
    sim = Simulator([Airframe.standard()] * 3)
    tilted = Airframe.load("tilted")
    before = sim.params.copy()
    sim.set_airframe(1, tilted)
    assert np.array_equal(sim.params[[0, 2]], before[[0, 2]])
    assert not np.array_equal(sim.params[1], before[1])
    x, u = sim.initial_state(), np.full((3, 6), 0.6)
    x[:, 13:] = 2000
    out = sim.step(x, u)
    assert np.array_equal(out[0], out[2]) and not np.array_equal(out[0], out[1])
    assert np.array_equal(out[1], Simulator(tilted).step(x[1:2], u[1:2])[0])
    with pytest.raises(ConfigError):
        sim.set_airframe(0, Airframe.standard(4))
    many = Simulator(mixed_bodies(21))  # several chunks: the packed copy follows the rows
    many.set_airframe(17, tilted)
    many.set_airframe(-1, tilted)
    expect = Simulator([tilted if i in (17, 20) else b for i, b in enumerate(mixed_bodies(21))])
    xs, us = random_states(many, np.random.default_rng(2)), np.full((21, 6), 0.4)
    assert np.array_equal(many.step(xs, us), expect.step(xs, us))


# ---- invalid bodies and input checking -----------------------------------------------------
@pytest.mark.parametrize("config", [PAPER, REALISTIC], ids=["paper", "realistic"])
def test_non_finite_bodies_are_flagged_and_leave_others_alone(config):
    rng = np.random.default_rng(13)
    sim = Simulator(mixed_bodies(20), config)
    x, u = random_states(sim, rng), rng.uniform(0, 1, (20, 6))
    clean = sim.step(x, u)
    x[3, 2], x[7, 4], u[11, 0] = np.nan, np.inf, np.nan
    x[15, sim.state_names.index("p")] = 1e200  # finite input whose next state overflows (w x I w)
    out = sim.step(x, u)
    bad = [3, 7, 11, 15]
    assert np.flatnonzero(sim.invalid).tolist() == bad
    np.testing.assert_array_equal(out[bad], x[bad])
    good = np.setdiff1d(np.arange(20), bad)
    assert np.array_equal(out[good], clean[good])
    traj = sim.rollout(x, np.stack([u, u]))
    assert np.flatnonzero(sim.invalid).tolist() == bad and np.isfinite(traj[:, good]).all()


def test_wrong_inputs_raise_clear_errors():
    sim = Simulator([Airframe.standard()] * 2)
    x, u = sim.initial_state(), np.zeros((2, 6))
    with pytest.raises(SimulationError, match="shape"):
        sim.step(x[:, :5], u)
    with pytest.raises(SimulationError, match="shape"):
        sim.step(x, u[:1])
    with pytest.raises(SimulationError, match="dtype"):
        sim.step(x.astype(complex), u)
    with pytest.raises(SimulationError, match="out"):
        sim.step(x, u, out=np.empty((2, 19), dtype=np.float32))
    with pytest.raises(ConfigError, match="rotor count"):
        Simulator([Airframe.standard(), Airframe.standard(4)])
    with pytest.raises(ConfigError):
        Simulator([], REALISTIC)
    with pytest.raises(ConfigError):
        Simulator(Airframe.standard(), threads=0)


def test_properties_describe_the_batch():
    sim = Simulator([Airframe.standard(4)] * 5, PAPER)
    assert (sim.n, sim.nx, sim.nu, sim.params.shape) == (5, 12, 4, (5, 48))
    assert sim.state_names[6:9] == ("phi", "theta", "psi") and sim.backend == "compiled"
    assert sim.params.flags.c_contiguous and not sim.params.flags.writeable
    real = Simulator(Airframe.standard())
    assert real.nx == 19 and real.state_names[-1] == "omega6" and real.config == PhysicsConfig()
    assert np.array_equal(real.initial_state()[0], np.eye(1, 19, 6)[0])


# ---- code generation, cache, fallback ------------------------------------------------------
def test_symbols_are_prefixed_and_only_the_entry_points_exported():
    gen = codegen.step_source(REALISTIC, 6)
    other = codegen.step_source(PAPER, 6)
    assert gen.prefix.startswith("hexsitl_") and gen.prefix != other.prefix
    lib = cbuild.load_library(cbuild.build_library(gen.source, "step-realistic6"))
    assert all(hasattr(lib, s) for s in (gen.batch_symbol, gen.packed_symbol, gen.sizes_symbol))
    for hidden in (gen.step_symbol, gen.prefix + "eval", gen.prefix + "chunk", "batch", "step"):
        with pytest.raises(AttributeError):
            getattr(lib, hidden)
    sizes = (ctypes.c_long * 5)()
    getattr(lib, gen.sizes_symbol)(sizes)
    assert tuple(sizes) == (19, 6, 60, gen.chunk, 1)


def test_row_parameter_entry_point_equals_packed_one():
    rng = np.random.default_rng(15)
    sim = Simulator(mixed_bodies(21))
    gen = codegen.step_source(REALISTIC, 6)
    lib = cbuild.load_library(cbuild.build_library(gen.source, "step-realistic6"))
    rows = getattr(lib, gen.batch_symbol)
    rows.argtypes = [ctypes.c_void_p] * 5 + [ctypes.c_long, ctypes.c_int]
    x, u = random_states(sim, rng), rng.uniform(0, 1, (21, 6))
    x[5, 0] = np.inf
    out, invalid = np.empty_like(x), np.zeros(21, dtype=np.uint8)
    params = np.ascontiguousarray(sim.params)
    rows(x.ctypes.data, u.ctypes.data, params.ctypes.data, out.ctypes.data, invalid.ctypes.data, 21, 1)
    assert np.array_equal(out, sim.step(x, u)) and np.array_equal(invalid.astype(bool), sim.invalid)


def test_pack_params_layout():
    params = np.arange(5 * 3, dtype=float).reshape(5, 3)
    packed = simulator.pack_params(params, 4)
    assert packed.shape == (2, 3, 4) and packed.ctypes.data % 64 == 0
    assert packed[1, 2, 0] == params[4, 2] and packed[0, 1, 3] == params[3, 1]
    assert np.array_equal(packed[1, :, 1:], np.repeat(params[4][:, None], 3, axis=1))


def test_second_construction_uses_the_disk_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HEXSITL_CACHE_DIR", str(tmp_path))
    config = PhysicsConfig(physics="paper", dt=0.005)  # a library no other test builds
    body = Airframe.standard(4)
    simulator._build.cache_clear()
    cbuild.STATS.reset()
    Simulator(body, config)
    libraries = list((tmp_path / "clib").glob("*.so"))
    assert cbuild.STATS.compiled == 1 and cbuild.STATS.disk_hits == 0 and len(libraries) == 1
    built = libraries[0].stat()
    simulator._build.cache_clear()
    cbuild.forget_loaded()
    Simulator(body, config)
    # the second construction loads the cached library: no compile, the same file untouched
    assert cbuild.STATS.compiled == 1 and cbuild.STATS.disk_hits == 1
    assert list((tmp_path / "clib").glob("*.so")) == libraries
    after = libraries[0].stat()
    assert (after.st_ino, after.st_mtime_ns, after.st_size) == (built.st_ino, built.st_mtime_ns, built.st_size)
    simulator._build.cache_clear()


def test_without_compiler_casadi_fallback_warns_and_agrees(monkeypatch):
    rng = np.random.default_rng(14)
    bodies = mixed_bodies(9)
    compiled = Simulator(bodies, threads=2)
    monkeypatch.setenv("HEXSITL_NO_COMPILER", "1")
    with pytest.warns(RuntimeWarning, match="compiler"):
        fallback = Simulator(bodies, threads=2)
    assert fallback.backend == "casadi" and compiled.backend == "compiled"
    x, u = random_states(compiled, rng), rng.uniform(0, 1, (9, 6))
    x[4, 0] = np.nan
    np.testing.assert_allclose(fallback.step(x, u), compiled.step(x, u), rtol=1e-12, atol=1e-12)
    assert np.array_equal(fallback.invalid, compiled.invalid) and fallback.invalid[4]


def test_generated_operations_match_casadi_semantics():
    """Every operation kind the generator knows, against CasADi's evaluator (ties, zeros too)."""
    x, u, p = ca.SX.sym("x", 4), ca.SX.sym("u", 2), ca.SX.sym("p", 2)
    a, b = x[0], x[1]
    exprs = [ca.sign(a), ca.sign(x[2] - x[2]), ca.if_else(a < b, a, b), ca.fmin(a, b), ca.fmax(a, 0.5),
             ca.fmin(0.25, b), ca.atan2(a, b), ca.fabs(a), ca.floor(a * 3), ca.ceil(b * 3), ca.fmod(a * 7, 0.3),
             ca.exp(a), ca.log(1 + b * b), ca.power(1 + b * b, p[0]), ca.sqrt(1 + a * a), 1 / (2 + b),
             ca.tanh(a), ca.erf(b), ca.logic_and(a > 0, b < 0), ca.logic_or(a > 0, b < 0), ca.logic_not(a > 0),
             a == b, a != b, a <= b, ca.asin(a / 4), ca.acos(b / 4), ca.atan(a), ca.sinh(a), ca.cosh(b),
             ca.copysign(a, b), ca.constpow(a, 3), (a / p[1]) + (b / p[1]) + u[0] * u[1] + x[3]]
    n = len(exprs)  # the generator wants a state as long as the output: pad x to n entries
    xs = ca.SX.sym("x", n)
    fn = ca.Function("ops", [xs, u, p], [ca.substitute(ca.vertcat(*exprs), x, xs[:4])])
    gen = codegen.generate(fn, chunk=4)
    lib = cbuild.load_library(cbuild.build_library(gen.source, "ops-test"))
    batch = getattr(lib, gen.batch_symbol)
    batch.argtypes = [ctypes.c_void_p] * 5 + [ctypes.c_long, ctypes.c_int]
    rng = np.random.default_rng(16)
    m = 37
    X = np.zeros((m, n))
    X[:, :4] = rng.uniform(-3.9, 3.9, (m, 4))
    X[::5, 1] = X[::5, 0]  # ties for ==, <=, if_else, fmin
    X[1::7, 0] = 0.0       # sign(0)
    U, P = rng.uniform(0, 1, (m, 2)), rng.uniform(0.5, 2, (m, 2))
    out, invalid = np.empty_like(X), np.zeros(m, dtype=np.uint8)
    batch(X.ctypes.data, U.ctypes.data, P.ctypes.data, out.ctypes.data, invalid.ctypes.data, m, 1)
    assert not invalid.any()
    np.testing.assert_allclose(out, np.array(fn.map(m)(X.T, U.T, P.T)).T, rtol=1e-14, atol=1e-15)


def test_worker_threads_survive_fork_and_busy_cores():
    """A forked child (SubprocVecEnv-style) starts its own workers; results stay exact."""
    import multiprocessing as mp

    rng = np.random.default_rng(17)
    sim = Simulator(mixed_bodies(1024), threads=2)
    x, u = random_states(sim, rng), rng.uniform(0, 1, (1024, 6))
    ref = Simulator(mixed_bodies(1024)).step(x, u)
    assert np.array_equal(sim.step(x, u), ref)  # the parent's workers exist now
    ctx = mp.get_context("fork")
    with ctx.Pool(1) as pool:
        child = pool.apply_async(_step_in_child, (x, u)).get(timeout=60)
    assert np.array_equal(child, ref)
    for _ in range(50):  # many short jobs: late workers must never run a stale job
        assert np.array_equal(sim.step(x, u), ref)


def _step_in_child(x, u):
    return Simulator(mixed_bodies(1024), threads=2).step(x, u)


def test_bench_sim_cli_quick_json():
    import json

    from click.testing import CliRunner

    from hexsitl.bench.throughput import format_table
    from hexsitl.cli.bench_cmd import bench

    result = CliRunner().invoke(bench, ["sim", "--quick", "--no-peers", "--json"])
    assert result.exit_code == 0, result.output
    report = json.loads(result.output)
    rows = report["results"]
    assert {(r["variant"], r["threads"], r["batch"]) for r in rows} == {
        (p, t, b) for p in ("realistic", "paper") for t in (1, 2) for b in (1, 256, 4096)}
    assert all(r["sim"] == "hexsitl" and r["steps_per_s"] > 0 for r in rows)  # measured, not judged
    assert "| hexsitl | realistic | 1 | 4096 |" in format_table(report)


def test_compile_errors_and_missing_compilers_are_reported(tmp_path, monkeypatch):
    monkeypatch.setenv("HEXSITL_CACHE_DIR", str(tmp_path))
    with pytest.raises(SimulationError, match="failed"):
        cbuild.build_library("this is not C;\n", "broken")
    assert not list((tmp_path / "clib").glob("*.so"))
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    assert cbuild.find_compiler() is None
    with pytest.raises(SimulationError, match="no C compiler"):
        cbuild.build_library("int x;\n", "nothing")
