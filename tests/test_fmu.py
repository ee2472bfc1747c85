"""FMU export: fmpy validates it, its Co-Simulation and Model Exchange results match hexsitl's own
model, and bad inputs get an error status and a logged message without harming the host."""

from __future__ import annotations

import ctypes
import dataclasses
import json
import shutil
import subprocess
import sys
import textwrap
import zipfile

import casadi as ca
import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy import read_model_description, simulate_fmu  # noqa: E402
from fmpy.fmi2 import FMU2Model  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from hexsitl.cli.main import main  # noqa: E402
from hexsitl.errors import ConfigError  # noqa: E402
from hexsitl.exporters.fmu import FmuConfig, export_fmu  # noqa: E402
from hexsitl.models.airframe import Airframe  # noqa: E402
from hexsitl.models.dynamics import (  # noqa: E402
    ParamLayout,
    PhysicsConfig,
    continuous_dynamics,
    discrete_step,
    euler_to_rotation,
    initial_state,
    param_vector,
    quat_to_rotation,
    state_names,
)

if shutil.which("gcc") is None and shutil.which("cc") is None:  # pragma: no cover
    pytest.skip("the FMU export compiles with gcc", allow_module_level=True)

DT, N_STEPS = 0.01, 500  # 5 s


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """Both physics of the tilted hexacopter, each with Co-Simulation and Model Exchange."""
    folder = tmp_path_factory.mktemp("fmu")
    body = Airframe.load("tilted")
    out = {}
    for physics in ("realistic", "paper"):
        config = FmuConfig(kind="both", physics=PhysicsConfig(physics=physics))
        out[physics] = (export_fmu(body, folder / f"tilted_{physics}.fmu", config), body, config.physics)
    return out


def step_signal(commands: np.ndarray, names, dt: float = DT) -> np.ndarray:
    """Piecewise-constant input: command k held over [k dt, (k+1) dt) (a step at every k dt)."""
    rows = []
    for k, u in enumerate(commands):
        if k > 0:
            rows.append((k * dt, *commands[k - 1]))
        rows.append((k * dt, *u))
    rows.append((len(commands) * dt, *commands[-1]))
    return np.array(rows, dtype=[("time", float)] + [(nm, float) for nm in names])


def random_commands(n: int, steps: int = N_STEPS, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(0.0, 1.0, size=(steps, n))


def casadi_rollout(config, body, commands, x0=None, p=None) -> np.ndarray:
    """(steps + 1, nx) states of `discrete_step` evaluated by CasADi in Python."""
    F = discrete_step(config, body.n_rotors)
    p = param_vector(body, config) if p is None else p
    x = initial_state(config.physics, body.n_rotors) if x0 is None else np.asarray(x0, float)
    out = [x]
    for u in commands:
        x = np.array(F(x, u, p)).ravel()
        out.append(x)
    return np.array(out)


def simulate_cs(result, config, body, commands, **kwargs) -> np.ndarray:
    n = body.n_rotors
    inputs = [f"u{i + 1}" for i in range(n)]
    cmds = commands
    if "wind_n" in result.variables:  # give every input, so fmpy has nothing to warn about
        wind = kwargs.pop("wind", (0.0, 0.0, 0.0))
        inputs += ["wind_n", "wind_e", "wind_d"]
        cmds = np.hstack([commands, np.tile(wind, (len(commands), 1))])
    names = state_names(config.physics, n)
    hold = kwargs.pop("hold", 1)  # steps of DT each command is held
    res = simulate_fmu(str(result.path), fmi_type="CoSimulation", stop_time=len(commands) * hold * DT,
                       output_interval=kwargs.pop("output_interval", DT),
                       input=step_signal(cmds, inputs, hold * DT),
                       output=list(names) + kwargs.pop("extra", []), **kwargs)
    return np.stack([res[nm] for nm in names], axis=1), res


# ---- the FMU file ------------------------------------------------------------------------
@pytest.mark.parametrize("physics", ["realistic", "paper"])
def test_fmpy_validates_with_zero_problems(fmus, physics):
    assert validate_fmu(str(fmus[physics][0].path)) == []


def test_fmpy_validates_cs_only_and_me_only(tmp_path):
    body = Airframe.load("quadcopter")
    for kind in ("cs", "me"):
        result = export_fmu(body, tmp_path / f"q_{kind}.fmu", FmuConfig(kind=kind))
        assert validate_fmu(str(result.path)) == []
        md = read_model_description(str(result.path))
        assert (md.coSimulation is not None, md.modelExchange is not None) == (kind == "cs", kind == "me")


def test_zip_contents(fmus):
    result = fmus["realistic"][0]
    names = zipfile.ZipFile(result.path).namelist()
    assert "modelDescription.xml" in names
    assert f"binaries/linux64/{result.model_identifier}.so" in names
    sources = [n for n in names if n.startswith("sources/")]
    assert {"sources/hexsitl_fmi2.h", "sources/hexsitl_fmi2.c", "sources/hexsitl_fmi2_steps.c",
            "sources/hexsitl_model.h"} <= set(sources)
    assert any(n.endswith("_dynamics.c") for n in sources) and any(n.endswith("_dynamics.h") for n in sources)
    assert {"resources/airframe.toml", "resources/fmu.toml"} <= set(names)
    md = read_model_description(str(result.path))
    assert md.coSimulation.modelIdentifier == md.modelExchange.modelIdentifier == result.model_identifier
    listed = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
    assert set(f.split("/")[-1] for f in sources if f.endswith(".c")) == set(listed)


def test_variables_and_start_values(fmus):
    result, body, config = fmus["realistic"]
    md = read_model_description(str(result.path))
    var = {v.name: v for v in md.modelVariables}
    n = body.n_rotors
    outputs = ["x", "y", "z", "vx", "vy", "vz", "qw", "qx", "qy", "qz", "phi", "theta", "psi",
               "p", "q", "r"] + [f"omega{i + 1}" for i in range(n)]
    assert {v.name for v in md.modelVariables if v.causality == "output"} == set(outputs)
    inputs = [f"u{i + 1}" for i in range(n)] + ["wind_n", "wind_e", "wind_d"]
    assert [v.name for v in md.modelVariables if v.causality == "input"] == inputs
    for k, name in enumerate(state_names(config.physics, n)):  # start = the simulator's initial state
        assert float(var[name].start) == initial_state(config.physics, n)[k]
    p0 = param_vector(body, config)
    sl = ParamLayout(n).slices()
    assert float(var["mass"].start) == p0[sl["mass"]][0] == body.mass
    assert float(var["Ixy"].start) == body.inertia[0, 1]
    assert float(var["alloc_mz_2"].start) == body.allocation[5, 1]
    assert float(var["tau"].start) == 0.04 and float(var["omega_max"].start) == 3142.0
    assert all(v.variability == "fixed" for v in md.modelVariables if v.causality == "parameter")
    paper = {v.name: v for v in read_model_description(str(fmus["paper"][0].path)).modelVariables}
    assert "wind_n" not in paper and "tau" not in paper  # paper physics: no drag, no motors
    assert paper["omega1"].variability == "constant" and float(paper["omega1"].start) == 0.0
    assert float(paper["Ixx"].start) == max(body.inertia[0, 0], 0.01)  # the public code's clamp


def test_only_fmi2_symbols_are_exported(fmus, tmp_path):
    result = fmus["paper"][0]
    with zipfile.ZipFile(result.path) as zf:
        so = tmp_path / "lib.so"
        so.write_bytes(zf.read(f"binaries/linux64/{result.model_identifier}.so"))
        prefix = next(n for n in zf.namelist() if n.endswith("_dynamics.h")).split("/")[1][:-len("dynamics.h")]
    lib = ctypes.CDLL(str(so))
    assert hasattr(lib, "fmi2Instantiate") and hasattr(lib, "fmi2DoStep") and hasattr(lib, "fmi2GetDerivatives")
    assert prefix.startswith("hexsitl_") and not hasattr(lib, f"{prefix}step")


# ---- Co-Simulation against hexsitl's own model ---------------------------------------------
@pytest.mark.parametrize("physics", ["realistic", "paper"])
def test_cs_matches_casadi_model_over_5s(fmus, physics):
    result, body, config = fmus[physics]
    commands = random_commands(body.n_rotors)
    got, res = simulate_cs(result, config, body, commands)
    ref = casadi_rollout(config, body, commands)
    np.testing.assert_allclose(res["time"], np.arange(N_STEPS + 1) * DT, atol=1e-9)
    np.testing.assert_allclose(got, ref, rtol=1e-6, atol=1e-6)
    assert np.abs(ref).max() > 10  # the body really moved


@pytest.mark.parametrize("physics", ["realistic", "paper"])
def test_cs_matches_simulator_over_5s(fmus, physics):
    """Commands random around hover: uniformly random ones tumble the paper body through pitch
    +-90 deg, where its Euler-angle kinematics amplify 1e-16 differences in rounding (the compiled
    simulator's C is not the CasADi virtual machine's) beyond 1e-6."""
    from hexsitl import simulator
    from hexsitl.models.hover import hover

    result, body, config = fmus[physics]
    noise = np.random.default_rng(1).uniform(-0.05, 0.05, size=(N_STEPS, body.n_rotors))
    commands = np.clip(hover(body).u + noise, 0.0, 1.0)
    got, _ = simulate_cs(result, config, body, commands)
    sim = simulator.Simulator(body, config)
    x = sim.initial_state()
    np.testing.assert_array_equal(got[0], x[0])
    for k, u in enumerate(commands):
        x = sim.step(x, u[None, :].astype(np.float64))
        np.testing.assert_allclose(got[k + 1], x[0], rtol=1e-6, atol=1e-6)


def test_cs_with_its_own_dt_and_substeps(tmp_path):
    body = Airframe.load("quadcopter")
    config = PhysicsConfig(physics="paper", dt=0.005, substeps=2, inertia_clamp=False)
    result = export_fmu(body, tmp_path / "q.fmu", FmuConfig(physics=config))
    commands = random_commands(body.n_rotors, steps=100, seed=8)
    names = state_names(config.physics, body.n_rotors)
    res = simulate_fmu(str(result.path), stop_time=100 * DT, output_interval=DT, output=list(names),
                       input=step_signal(commands, [f"u{i + 1}" for i in range(body.n_rotors)]))
    got = np.stack([res[nm] for nm in names], axis=1)
    # each 0.01 s communication step is two 0.005 s steps of two Euler substeps each
    ref = casadi_rollout(config, body, np.repeat(commands, 2, axis=0))[::2]
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-9)
    md = read_model_description(str(result.path))
    assert float(md.defaultExperiment.stepSize) == 0.005


def test_communication_step_multiple_of_dt(fmus):
    result, body, config = fmus["realistic"]
    commands = random_commands(body.n_rotors, steps=20, seed=2)  # each held 0.05 s
    fine, _ = simulate_cs(result, config, body, np.repeat(commands, 5, axis=0))
    coarse, res = simulate_cs(result, config, body, commands, hold=5, output_interval=5 * DT)
    assert len(res["time"]) == 21
    np.testing.assert_array_equal(coarse, fine[::5])


@pytest.mark.parametrize("physics", ["realistic", "paper"])
def test_derived_outputs_are_the_same_attitude(fmus, physics):
    """Roll/pitch/yaw and the quaternion outputs describe the same rotation (ZYX convention)."""
    result, body, config = fmus[physics]
    commands = random_commands(body.n_rotors, steps=100, seed=3)
    extra = ["phi", "theta", "psi", "qw", "qx", "qy", "qz", "omega1"]
    _, res = simulate_cs(result, config, body, commands, extra=extra)
    e, q = ca.SX.sym("e", 3), ca.SX.sym("q", 4)
    R_e = ca.Function("Re", [e], [euler_to_rotation(e[0], e[1], e[2])])
    R_q = ca.Function("Rq", [q], [quat_to_rotation(q)])
    for row in res[::5]:
        angles = [row["phi"], row["theta"], row["psi"]]
        quat = [row["qw"], row["qx"], row["qy"], row["qz"]]
        np.testing.assert_allclose(np.array(R_e(angles)), np.array(R_q(quat)), atol=1e-12)
    assert np.abs(res["phi"]).max() > 0.1  # the attitude really changed
    if physics == "paper":
        assert np.all(res["omega1"] == 0.0)  # no rotor state in paper physics


def test_wind_is_a_change_of_frame(fmus):
    """Body moving with the wind = still air, carried along: x = x_still + w t, v = v_still + w."""
    result, body, config = fmus["realistic"]
    n, wind = body.n_rotors, np.array([4.0, -3.0, 0.5])
    commands = np.full((100, n), 0.3)
    omega0 = np.full(n, 3142.0 * np.sqrt(0.3))
    x_still = initial_state(config.physics, n)
    x_still[13:] = omega0
    start = dict(zip(["vx", "vy", "vz"], wind)) | {f"omega{i + 1}": omega0[i] for i in range(n)}
    got, _ = simulate_cs(result, config, body, commands, wind=wind, start_values=start)
    ref = casadi_rollout(config, body, commands, x0=x_still)
    t = np.arange(101)[:, None] * DT
    np.testing.assert_allclose(got[:, 0:3], ref[:, 0:3] + wind * t, atol=1e-9)
    np.testing.assert_allclose(got[:, 3:6], ref[:, 3:6] + wind, atol=1e-9)
    np.testing.assert_allclose(got[:, 6:], ref[:, 6:], atol=1e-9)
    # a body at rest in a north wind is pushed north by rotor drag
    at_rest = dict(start)
    for key in ("vx", "vy", "vz"):
        at_rest.pop(key)
    pushed, _ = simulate_cs(result, config, body, commands, wind=(5.0, 0.0, 0.0), start_values=at_rest)
    assert pushed[-1, 3] > 0.1 and pushed[-1, 3] < 5.0


def test_parameters_are_tunable_before_initialisation(fmus):
    result, body, config = fmus["realistic"]
    n = body.n_rotors
    commands = random_commands(n, steps=100, seed=4)
    got, _ = simulate_cs(result, config, body, commands, start_values={"mass": 0.6, "Ixx": 0.02, "Ixy": 1e-4})
    p = param_vector(body, config)
    sl = ParamLayout(n).slices()
    p[sl["mass"]] = 0.6
    inertia = np.array(body.inertia)
    inertia[0, 0], inertia[0, 1], inertia[1, 0] = 0.02, 1e-4, 1e-4
    p[sl["inertia"]] = inertia.flatten()
    p[sl["inertia_inv"]] = np.linalg.inv(inertia).flatten()
    np.testing.assert_allclose(got, casadi_rollout(config, body, commands, p=p), rtol=1e-9, atol=1e-9)


# ---- Model Exchange ------------------------------------------------------------------------
def test_me_euler_equals_paper_step(fmus):
    """fmpy's fixed-step Euler over the ME derivatives is exactly paper physics' explicit Euler."""
    result, body, config = fmus["paper"]
    n = body.n_rotors
    commands = random_commands(n, steps=200, seed=5)
    names = state_names(config.physics, n)
    res = simulate_fmu(str(result.path), fmi_type="ModelExchange", solver="Euler", step_size=DT,
                       stop_time=200 * DT, output_interval=DT, output=list(names), record_events=False,
                       input=step_signal(commands, [f"u{i + 1}" for i in range(n)]))
    got = np.stack([res[nm] for nm in names], axis=1)
    np.testing.assert_allclose(got, casadi_rollout(config, body, commands), rtol=1e-6, atol=1e-6)


def test_me_derivatives_equal_continuous_dynamics(fmus):
    result, body, config = fmus["realistic"]
    n = body.n_rotors
    md = read_model_description(str(result.path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    names = state_names(config.physics, n)
    rng = np.random.default_rng(6)
    x = rng.normal(size=len(names))
    x[6:10] /= np.linalg.norm(x[6:10])
    x[13:] = rng.uniform(0, 3000, n)
    u = rng.uniform(0, 1, n)
    fmu = FMU2Model(guid=md.guid, unzipDirectory=fmpy.extract(str(result.path)),
                    modelIdentifier=md.modelExchange.modelIdentifier, instanceName="me")
    fmu.instantiate()
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.setReal([vr[nm] for nm in names], list(x))
        fmu.setReal([vr[f"u{i + 1}"] for i in range(n)], list(u))
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.newDiscreteStates()
        fmu.enterContinuousTimeMode()
        buffer = (ctypes.c_double * len(names))()
        fmu.getDerivatives(buffer, len(names))
        dx = np.array(buffer)
        der = np.array(fmu.getReal([vr[f"der({nm})"] for nm in names]))
    finally:
        fmu.terminate()
        fmu.freeInstance()
    ref = np.array(continuous_dynamics(config.physics, n)(x, u, param_vector(body, config))).ravel()
    np.testing.assert_allclose(dx, ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(der, dx)


# ---- rebuilding from sources/ --------------------------------------------------------------
@pytest.mark.skipif(shutil.which("cmake") is None, reason="fmpy builds FMU binaries with cmake")
def test_fmpy_rebuilds_the_binary_from_sources(fmus, tmp_path):
    from fmpy.build import build_platform_binary
    from fmpy.util import create_zip_archive

    result, body, config = fmus["paper"]
    unzipped = tmp_path / "unzipped"
    with zipfile.ZipFile(result.path) as zf:
        zf.extractall(unzipped)
    shutil.rmtree(unzipped / "binaries")
    (tmp_path / "build").mkdir()
    build_platform_binary(unzipped, build_dir=tmp_path / "build")  # cmake with fmpy's CMakeLists
    rebuilt = tmp_path / "rebuilt.fmu"
    create_zip_archive(rebuilt, unzipped)
    commands = random_commands(body.n_rotors, steps=50, seed=7)
    original, _ = simulate_cs(result, config, body, commands)
    again, _ = simulate_cs(dataclasses.replace(result, path=rebuilt), config, body, commands)
    np.testing.assert_allclose(again, original, rtol=1e-12, atol=1e-12)


# ---- bad input: error statuses and log messages, never a crash of the host ------------------
BAD_INPUT_SCRIPT = textwrap.dedent("""
    import json, math, sys
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import (FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE,
                           fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE)
    from fmpy import calloc, free

    path = sys.argv[1]
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    logs = []

    def logger(env, name, status, category, message):
        logs.append((status, category.decode(), message.decode()))

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    unzipped = extract(path)
    out = {}

    def attempt(key, fn, *args):
        before = len(logs)
        try:
            fn(*args)
            status = 0
        except FMICallException as exc:
            status = exc.status
        out[key] = {"status": status, "logs": logs[before:]}

    def slave(guid=md.guid):
        fmu = FMU2Slave(guid=guid, unzipDirectory=unzipped, instanceName="bad",
                        modelIdentifier=md.coSimulation.modelIdentifier)
        fmu.instantiate(callbacks=callbacks)
        return fmu

    fmu = slave()
    attempt("step_before_init", fmu.doStep, 0.0, 0.01)
    attempt("negative_mass_set", fmu.setReal, [vr["mass"]], [-1.0])
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    attempt("negative_mass_exit", fmu.exitInitializationMode)
    fmu.setReal([vr["mass"]], [0.5])
    attempt("nan_parameter", fmu.setReal, [vr["Ixx"]], [float("nan")])
    attempt("exit_init", fmu.exitInitializationMode)
    attempt("nan_command", fmu.setReal, [vr["u1"]], [float("nan")])
    attempt("inf_wind", fmu.setReal, [vr["wind_n"]], [float("inf")])
    fmu.setReal([vr["u1"]], [0.25])
    attempt("command_above_1", fmu.setReal, [vr["u1"], vr["u2"]], [0.5, 1.5])
    out["u_after_rejects"] = fmu.getReal([vr["u1"], vr["u2"]])
    attempt("parameter_after_init", fmu.setReal, [vr["mass"]], [0.7])
    attempt("set_output", fmu.setReal, [vr["phi"]], [0.1])
    attempt("unknown_vr", fmu.getReal, [10**6])
    attempt("not_a_multiple", fmu.doStep, 0.0, 0.015)
    attempt("wrong_time", fmu.doStep, 1.0, 0.01)
    attempt("zero_step", fmu.doStep, 0.0, 0.0)
    attempt("good_step", fmu.doStep, 0.0, 0.02)
    out["after_good_step"] = fmu.getReal([vr["z"], vr["u1"]])
    attempt("input_derivatives", fmu.setRealInputDerivatives, [vr["u1"]], [1], [0.0])
    state = fmu.getFMUstate()
    blob = fmu.serializeFMUstate(state)
    fmu.doStep(0.02, 0.1)
    z_later = fmu.getReal([vr["z"]])
    fmu.setFMUstate(fmu.deSerializeFMUstate(blob))
    fmu.doStep(0.02, 0.1)
    out["state_round_trip"] = [z_later, fmu.getReal([vr["z"]])]
    fmu.freeFMUstate(state)
    fmu.terminate()
    attempt("step_after_terminate", fmu.doStep, 0.12, 0.01)
    fmu.freeInstance()
    try:
        slave(guid="{00000000-0000-0000-0000-000000000000}")
        out["wrong_guid"] = "instantiated"
    except Exception:
        out["wrong_guid"] = logs[-1]
    print("RESULT " + json.dumps(out))
""")


@pytest.fixture(scope="module")
def bad_input_report(fmus):
    proc = subprocess.run([sys.executable, "-c", BAD_INPUT_SCRIPT, str(fmus["realistic"][0].path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]  # a crash would show here, not kill pytest
    line = next(ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT "))
    return json.loads(line[len("RESULT "):])


ERROR, DISCARD = 3, 2


@pytest.mark.parametrize("key, status, words", [
    ("step_before_init", ERROR, "fmi2DoStep: not allowed in instantiated"),
    ("negative_mass_exit", ERROR, "mass must be positive"),
    ("nan_parameter", ERROR, "Ixx = nan is not finite"),
    ("nan_command", ERROR, "u1 = nan is not finite"),
    ("inf_wind", ERROR, "wind_n = inf is not finite"),
    ("command_above_1", DISCARD, "u2 = 1.5 is outside [0, 1]"),
    ("parameter_after_init", ERROR, "mass cannot be set in step mode"),
    ("set_output", ERROR, "phi cannot be set"),
    ("unknown_vr", ERROR, "unknown value reference 1000000"),
    ("not_a_multiple", ERROR, "is not a multiple of the internal step 0.01"),
    ("wrong_time", ERROR, "differs from the FMU time"),
    ("zero_step", ERROR, "invalid time"),
    ("input_derivatives", ERROR, "canInterpolateInputs=false"),
    ("step_after_terminate", ERROR, "not allowed in terminated"),
])
def test_bad_input_gets_status_and_one_logged_message(bad_input_report, key, status, words):
    report = bad_input_report[key]
    assert report["status"] == status
    assert len(report["logs"]) == 1
    logged_status, category, message = report["logs"][0]
    assert logged_status == status and words in message
    assert category == ("logStatusError" if status == ERROR else "logStatusDiscard")


def test_rejected_values_change_nothing(bad_input_report):
    r = bad_input_report
    assert r["negative_mass_set"]["status"] == 0 and r["exit_init"]["status"] == 0
    assert r["u_after_rejects"] == [0.25, 0.0]  # neither u1 = 0.5 nor u2 = 1.5 was taken
    assert r["good_step"]["status"] == 0 and r["after_good_step"][1] == 0.25
    assert r["after_good_step"][0] > 0  # falling (NED z grows) on a weak command
    later, again = r["state_round_trip"]
    assert later == again  # serialised FMU state restores the exact trajectory
    assert "GUID does not match" in r["wrong_guid"][2]


# ---- infeasible bodies and the CLI --------------------------------------------------------
def all_cw_body() -> Airframe:
    genome = np.array(Airframe.load("hexacopter").genome)
    genome[:, 5] = 1.0
    return Airframe.from_genome(genome, name="allcw")


def test_infeasible_body_exports_with_a_warning(tmp_path):
    result = export_fmu(all_cw_body(), tmp_path / "allcw.fmu", FmuConfig(physics=PhysicsConfig(physics="paper")))
    assert not result.feasible and "cannot hover" in result.warnings[0]
    assert validate_fmu(str(result.path)) == []


def _run_cli(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    out = capsys.readouterr()
    return exit_info.value.code, out.out, out.err


def test_cli_exports_and_warns(tmp_path, capsys):
    model = all_cw_body().save(tmp_path / "allcw.toml")
    out_file = tmp_path / "allcw.fmu"
    code, out, err = _run_cli(["export", "fmu", str(model), "--out", str(out_file), "--physics", "paper",
                               "--kind", "me"], capsys)
    assert code == 0 and err.startswith("warning: ") and "cannot hover" in err
    assert "wrote" in out and validate_fmu(str(out_file)) == []


@pytest.mark.parametrize("args, words", [
    (["no_such_body"], "unknown airframe"),
    (["hexacopter", "--identifier", "9lives"], "not a C identifier"),
    (["hexacopter", "--dt", "-0.01"], "'--dt': -0.01 is not in the range 0<x<=0.1"),
    (["hexacopter", "--substeps", "0"], "'--substeps': 0 is not in the range 1<=x<=1000"),
])
def test_cli_bad_input_is_one_line_exit_2(tmp_path, capsys, args, words):
    code, _, err = _run_cli(["export", "fmu", *args, "--out", str(tmp_path / "x.fmu")], capsys)
    assert code == 2 and err.count("\n") == 1 and err.startswith("error: ") and words in err
    assert not (tmp_path / "x.fmu").exists()


def test_config_is_checked():
    with pytest.raises(ConfigError):
        FmuConfig(kind="hybrid")
    with pytest.raises(ConfigError):
        FmuConfig(physics="realistic")
