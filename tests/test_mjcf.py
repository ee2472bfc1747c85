"""MuJoCo (MJCF) export: every bundled airframe and 20 random hover-feasible bodies loaded by
mujoco.MjModel and checked against hexsitl (mass, CG, inertia, actuator wrenches, hover, trajectories),
the fixture policy flown in MuJoCo by examples/mujoco_fly.py against `hexsitl evaluate`, bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from hexsitl.cli.main import main  # noqa: E402
from hexsitl.errors import ConfigError, MissingExtraError  # noqa: E402
from hexsitl.exporters import mjcf_frames as frames  # noqa: E402
from hexsitl.exporters.mjcf import (  # noqa: E402
    MjcfConfig,
    export_mjcf,
    get_state,
    hover_state,
    load_model,
    mjcf_text,
    read_body,
    reference_rotor_speed_sum,
    set_state,
    start_state,
)
from hexsitl.models.airframe import Airframe  # noqa: E402
from hexsitl.models.dynamics import PhysicsConfig, body_inertia  # noqa: E402
from hexsitl.models.genome import random_genome  # noqa: E402
from hexsitl.models.hover import hover, hover_feasible  # noqa: E402
from hexsitl.simulator import Simulator  # noqa: E402
from hexsitl.tracks import Track  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
POLICY = ROOT / "tests" / "fixtures" / "sitl_policy.onnx"
PHYSICS = ("paper", "realistic")
#: trajectory agreement with hexsitl's Simulator over 1 s (100 control steps) of random commands
#: u_hover + U(-0.05, 0.05), each held 0.1 s, from hover: worst over the 23 bodies of the max over
#: time of |position error| m, |velocity error| m/s and the attitude error angle rad. Measured
#: (mujoco 4.1.0): paper 0.185 m, 0.387 m/s, 0.209 rad, all of it hexsitl's explicit Euler
#: against MuJoCo's RK4; realistic 0.650 m, 2.33 m/s, 1.63 rad, from the thrust filter standing in
#: for the rotor-speed lag (largest for rotors idling at hover, which random bodies have).
TOLERANCE = {"paper": (0.3, 0.6, 0.35), "realistic": (1.0, 3.5, 2.5)}
#: MuJoCo against RK4 of the equations the file documents (paper: hexsitl's own right-hand side;
#: realistic: hexsitl's with the thrust filter and the frozen drag), same commands, all 23 bodies:
#: position m, velocity m/s, attitude rad, body rates rad/s. Measured: paper 1.1e-5, 9.5e-5,
#: 2.4e-4, 2.3e-13; realistic 4.2e-6, 2.8e-5, 2.2e-5, 1.9e-13. The rates (their equations do not
#: involve the attitude) agree to round-off; the rest is MuJoCo's RK4 moving the quaternion along
#: one exponential map of the stage-averaged body rate.
REFERENCE_TOLERANCE = (1e-4, 5e-4, 1e-3, 1e-10)


# ---- bodies ------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def bodies():
    """[(airframe, hover result)]: hexacopter, quadcopter, tilted and 20 random hover-feasible bodies."""
    out = [Airframe.load(name) for name in ("hexacopter", "quadcopter", "tilted")]
    rng = np.random.default_rng(13)
    while len(out) < 23:
        body = Airframe.from_genome(random_genome(rng), name=f"random{len(out) - 3}")
        if hover_feasible(body):
            out.append(body)
    return [(body, hover(body)) for body in out]


def compiled(airframe, physics, hover_result, track=None):
    return load_model(mjcf_text(airframe, MjcfConfig(physics=physics, track=track), hover_result))


def inertia_of(model, body: int) -> np.ndarray:
    """The full inertia tensor MuJoCo compiled (principal moments turned by body_iquat)."""
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, model.body_iquat[body])
    rot = rot.reshape(3, 3)
    return rot @ np.diag(model.body_inertia[body]) @ rot.T


def all_cw_body() -> Airframe:
    genome = np.array(Airframe.load("hexacopter").genome)
    genome[:, 5] = 1.0  # every rotor clockwise: the yaw moment cannot be balanced
    return Airframe.from_genome(genome, name="allcw")


# ---- the model against hexsitl's numbers ------------------------------------------------------
@pytest.mark.parametrize("physics", PHYSICS)
def test_mass_cg_inertia_exact(bodies, physics):
    config = PhysicsConfig(physics=physics)
    for airframe, result in bodies:
        model = compiled(airframe, physics, result)
        b = model.body("drone").id
        assert abs(model.body_mass[b] - airframe.mass) < 1e-9
        # the body frame origin is the CG; the core centre (hexsitl's geometry origin) sits at -cg
        np.testing.assert_allclose(model.body_ipos[b], 0.0, atol=1e-12)
        np.testing.assert_allclose(-frames.vector(model.site("core").pos), airframe.cg, atol=1e-9)
        expected = frames.tensor(body_inertia(airframe, config))  # paper: public inertia model, 0.01 clamp
        np.testing.assert_allclose(inertia_of(model, b), expected, atol=1e-9)
        for i in range(airframe.n_rotors):
            site = model.site(f"rotor{i}")
            np.testing.assert_allclose(frames.vector(site.pos), airframe.motor_positions[i] - airframe.cg, atol=1e-12)


@pytest.mark.parametrize("physics", PHYSICS)
def test_actuator_wrench_per_unit_command_is_the_allocation(bodies, physics):
    """Rotor i at full thrust, level and at rest: MuJoCo's generalised force on the free joint
    (world force, body-frame torque about the CG) is hexsitl's allocation column i."""
    for airframe, result in bodies:
        model = compiled(airframe, physics, result)
        data = mujoco.MjData(model)
        alloc = np.asarray(airframe.allocation)
        for i in range(airframe.n_rotors):
            mujoco.mj_resetData(model, data)
            data.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)  # level (qpos0 is the hover attitude)
            command = np.zeros(airframe.n_rotors)
            command[i] = 1.0
            data.ctrl[:airframe.n_rotors] = command
            if physics == "realistic":
                data.act[:] = command  # rotor i spun up
            mujoco.mj_forward(model, data)
            wrench = np.concatenate([frames.vector(data.qfrc_actuator[0:3]), frames.vector(data.qfrc_actuator[3:6])])
            np.testing.assert_allclose(wrench, alloc[:, i], rtol=0, atol=1e-12 * np.abs(alloc).max())


@pytest.mark.parametrize("physics", PHYSICS)
def test_hover_keyframe_has_zero_acceleration(bodies, physics):
    config = PhysicsConfig(physics=physics)
    for airframe, result in bodies:
        model = compiled(airframe, physics, result)
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, model.key("hover").id)
        mujoco.mj_forward(model, data)
        assert np.abs(data.qacc).max() < 1e-6, airframe.name
        if physics == "realistic":
            assert np.abs(data.act_dot).max() < 1e-12  # rotors at their steady state
        np.testing.assert_allclose(data.ctrl[:airframe.n_rotors], result.u, atol=1e-15)
        np.testing.assert_allclose(get_state(model, data), hover_state(airframe, config, result), atol=1e-12)


def _random_commands(result, n, seed):
    rng = np.random.default_rng(seed)
    return np.repeat(np.clip(result.u + rng.uniform(-0.05, 0.05, (10, n)), 0.0, 1.0), 10, axis=0)


def _attitude_error(physics, a, b) -> float:
    qa, qb = (frames.euler_to_quat(a[6:9]), frames.euler_to_quat(b[6:9])) if physics == "paper" else (a[6:10], b[6:10])
    return 2 * np.arccos(min(1.0, abs(float(qa @ qb))))


def fly_mujoco(model, state, commands):
    """MuJoCo states (T, nx) in hexsitl's frames after each of the T control steps."""
    data = mujoco.MjData(model)
    body = read_body(model)
    set_state(model, data, state, body)
    out = []
    for u in commands:
        data.ctrl[:u.size] = u
        mujoco.mj_step(model, data)
        out.append(get_state(model, data, body))
    return np.array(out)


@pytest.mark.parametrize("physics", PHYSICS)
def test_trajectories_agree_with_the_simulator(bodies, physics):
    config = PhysicsConfig(physics=physics)
    worst = np.zeros(3)
    for n in sorted({a.n_rotors for a, _ in bodies}):
        group = [(k, a, r) for k, (a, r) in enumerate(bodies) if a.n_rotors == n]
        sim = Simulator([a for _, a, _ in group], config)
        x0 = np.array([hover_state(a, config, r) for _, a, r in group])
        commands = np.stack([_random_commands(r, n, 100 + k) for k, _, r in group], axis=1)
        ours = sim.rollout(x0, commands)[1:]
        for j, (_, airframe, result) in enumerate(group):
            theirs = fly_mujoco(compiled(airframe, physics, result), x0[j], commands[:, j])
            for t in range(commands.shape[0]):
                a, b = theirs[t], ours[t, j]
                err = (np.linalg.norm(a[0:3] - b[0:3]), np.linalg.norm(a[3:6] - b[3:6]),
                       _attitude_error(physics, a, b))
                worst = np.maximum(worst, err)
    assert np.all(worst < TOLERANCE[physics]), worst


# ---- the model against the equations it documents -------------------------------------------
def _documented_rhs(x, u, airframe, config, drag_sum):
    """hexsitl's realistic equations with the MJCF's two substitutions: the filter acts on the
    normalised thrust T (state x[13:]) and the drag uses the frozen rotor-speed sum (NED/FRD)."""
    w, xx, y, z = x[6:10]
    rot = np.array([[1 - 2 * (y * y + z * z), 2 * (xx * y - w * z), 2 * (xx * z + w * y)],
                    [2 * (xx * y + w * z), 1 - 2 * (xx * xx + z * z), 2 * (y * z - w * xx)],
                    [2 * (xx * z - w * y), 2 * (y * z + w * xx), 1 - 2 * (xx * xx + y * y)]])
    rates, thrust = x[10:13], x[13:]
    wrench = np.asarray(airframe.allocation) @ thrust
    v_body = rot.T @ x[3:6]
    drag = -np.array([config.drag[0] * v_body[0], config.drag[1] * v_body[1], 0.0]) * drag_sum
    acc = rot @ (wrench[0:3] / airframe.mass + drag) + np.array([0.0, 0.0, 9.81])
    p, q, r = rates
    q_dot = 0.5 * np.array([-xx * p - y * q - z * r, w * p + y * r - z * q,
                            w * q - xx * r + z * p, w * r + xx * q - y * p])
    inertia = airframe.inertia
    rates_dot = np.linalg.solve(inertia, wrench[3:6] - np.cross(rates, inertia @ rates))
    return np.concatenate([x[3:6], acc, q_dot, rates_dot, (np.clip(u, 0, 1) - thrust) / config.motor_tau])


def _rk4(f, x, h):
    k1 = f(x)
    k2 = f(x + h / 2 * k1)
    k3 = f(x + h / 2 * k2)
    k4 = f(x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _reference_errors(physics, theirs, ours) -> np.ndarray:
    """(position, velocity, attitude, rates) errors of two states, to compare with REFERENCE_TOLERANCE."""
    rr = slice(9, 12) if physics == "paper" else slice(10, 13)
    return np.array([np.abs(theirs[0:3] - ours[0:3]).max(), np.abs(theirs[3:6] - ours[3:6]).max(),
                     _attitude_error(physics, theirs, ours), np.abs(theirs[rr] - ours[rr]).max()])


def test_paper_model_is_hexsitls_equations(bodies):
    """Paper physics differs from hexsitl only in the integrator: against RK4 of hexsitl's own
    paper right-hand side (models.dynamics.continuous_dynamics) MuJoCo agrees (REFERENCE_TOLERANCE)."""
    from hexsitl.models.dynamics import continuous_dynamics, param_vector

    config = PhysicsConfig(physics="paper")
    worst = np.zeros(4)
    for k, (airframe, result) in enumerate(bodies):
        rhs, params = continuous_dynamics("paper", airframe.n_rotors), param_vector(airframe, config)
        x = hover_state(airframe, config, result)
        commands = _random_commands(result, airframe.n_rotors, 100 + k)
        theirs = fly_mujoco(compiled(airframe, "paper", result), x, commands)
        for t, u in enumerate(commands):
            x = _rk4(lambda s: np.asarray(rhs(s, u, params)).ravel(), x, config.dt)  # noqa: B023
            worst = np.maximum(worst, _reference_errors("paper", theirs[t], x))
    assert np.all(worst < REFERENCE_TOLERANCE), worst


def test_realistic_model_is_the_documented_one(bodies):
    config = PhysicsConfig(physics="realistic")
    h, worst, thrust = config.dt, np.zeros(4), 0.0
    for k, (airframe, result) in enumerate(bodies):
        x = hover_state(airframe, config, result)
        x[13:] = (x[13:] / airframe.propeller.omega_max) ** 2
        drag_sum = reference_rotor_speed_sum(airframe, result)
        commands = _random_commands(result, airframe.n_rotors, 100 + k)
        theirs = fly_mujoco(compiled(airframe, "realistic", result), hover_state(airframe, config, result), commands)
        for t, u in enumerate(commands):
            x = _rk4(lambda s: _documented_rhs(s, u, airframe, config, drag_sum), x, h)  # noqa: B023
            x[6:10] /= np.linalg.norm(x[6:10])
            worst = np.maximum(worst, _reference_errors("realistic", theirs[t], x))
            thrust = max(thrust, np.abs((theirs[t, 13:] / airframe.propeller.omega_max) ** 2 - x[13:]).max())
    assert np.all(worst < REFERENCE_TOLERANCE) and thrust < 1e-12, (worst, thrust)


# ---- frames, custom data, track ----------------------------------------------------------------
def test_state_round_trip_and_custom_data(bodies):
    airframe, result = bodies[5]
    for physics in PHYSICS:
        model = compiled(airframe, physics, result)
        body, config = read_body(model)
        assert body.same_body(airframe) and config.physics.value == physics
        rng = np.random.default_rng(1)
        state = hover_state(airframe, config, result)
        state = state + rng.normal(0, 0.1, state.size)
        if physics == "realistic":
            state[6:10] /= np.linalg.norm(state[6:10])
            state[13:] = np.abs(state[13:]) * 1000  # rotor speeds (rad/s)
        data = mujoco.MjData(model)
        set_state(model, data, state)
        np.testing.assert_allclose(get_state(model, data), state, atol=1e-12)
        # NED z down is MuJoCo's z up; FRD body z (down) is FLU -z
        assert data.qpos[2] == pytest.approx(-state[2])


def test_track_gates_floor_and_start_keyframe(tmp_path, bodies):
    airframe, result = bodies[0]
    track = Track.load("circle")
    for physics in PHYSICS:
        config = PhysicsConfig(physics=physics)
        model = compiled(airframe, physics, result, track="circle")
        for k in range(track.n_gates):
            np.testing.assert_allclose(frames.vector(model.body(f"gate{k}").pos), track.gate_positions[k], atol=1e-12)
            geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == model.body(f"gate{k}").id]
            assert len(geoms) == 4 and all(model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0 for g in geoms)
        assert model.geom("floor").type == mujoco.mjtGeom.mjGEOM_PLANE
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, model.key("start").id)
        np.testing.assert_allclose(get_state(model, data), start_state(airframe, config, track, result), atol=1e-12)
        np.testing.assert_allclose(data.qpos[0:3], frames.vector(track.start_position), atol=1e-12)
    bare = compiled(airframe, "paper", result)
    assert "floor" not in [bare.geom(g).name for g in range(bare.ngeom)] and bare.nbody == 2


def test_frames_are_one_proper_rotation():
    assert np.linalg.det(frames.FRAME) == pytest.approx(1.0)
    rng = np.random.default_rng(0)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    from hexsitl.models.dynamics import quat_to_rotation

    rot = np.array(quat_to_rotation(q))
    np.testing.assert_allclose(np.array(quat_to_rotation(frames.quaternion(q))), frames.FRAME @ rot @ frames.FRAME,
                               atol=1e-15)
    for axis in (np.array([0.0, 0, 1]), np.array([0.0, 0, -1]), np.array([1e-9, 0, 1]), rng.normal(size=3)):
        axis /= np.linalg.norm(axis)
        np.testing.assert_allclose(np.array(quat_to_rotation(frames.z_to_axis_quat(axis)))[:, 2], axis, atol=1e-15)


# ---- the policy flies its track in MuJoCo --------------------------------------------------------
@pytest.mark.parametrize("physics", PHYSICS)
def test_policy_flies_its_track_in_mujoco(tmp_path, capsys, physics):
    """examples/mujoco_fly.py passes as many gates as `hexsitl evaluate` (documented margin: 1)
    with the lap time within 0.2 s (measured: 6 and 6 gates, 7.46 / 7.47 s realistic, 7.11 /
    7.13 s paper)."""
    from hexsitl.learning.evaluate import evaluate

    body = tmp_path / "body.xml"
    with pytest.raises(SystemExit) as exit_info:
        main(["export", "mjcf", str(POLICY), "--out", str(body), "--track", "circle", "--physics", physics])
    assert exit_info.value.code == 0 and f"{physics} physics" in capsys.readouterr().out
    proc = subprocess.run([sys.executable, "examples/mujoco_fly.py", str(body), str(POLICY), "--json"],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    flown = json.loads(proc.stdout.strip().splitlines()[-1])
    reference = evaluate(POLICY, physics=physics)
    assert reference.gates >= 4  # the fixture policy laps the circle track
    assert abs(flown["gates"] - reference.gates) <= 1, (flown, reference.to_dict())
    assert flown["crash"] == "timeout" and flown["steps"] == 1200
    assert abs(flown["lap_time"] - reference.lap_time) < 0.2


# ---- bad input and the CLI ---------------------------------------------------------------------
def _run_cli(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    out = capsys.readouterr()
    return exit_info.value.code, out.out, out.err


def test_infeasible_body_exports_with_a_warning(tmp_path, capsys):
    body = all_cw_body()
    result = export_mjcf(body, tmp_path / "allcw.xml", MjcfConfig(physics="realistic"))
    assert not result.feasible and "cannot hover" in result.warnings[0]
    model = load_model(result.path)
    assert model.nkey == 0 and model.nu == body.n_rotors + 2
    assert "NOT FEASIBLE" in result.xml.split("-->")[0]
    toml = body.save(tmp_path / "allcw.toml")
    code, out, err = _run_cli(["export", "mjcf", str(toml), "--out", str(tmp_path / "cli.xml"), "--physics", "paper"],
                              capsys)
    assert code == 0 and err.startswith("warning: ") and "cannot hover" in err and "wrote" in out
    assert load_model(tmp_path / "cli.xml").nu == body.n_rotors


@pytest.mark.parametrize("args, words", [
    (["hexacopter", "--physics", "quantum"], "unknown physics 'quantum'"),
    (["no_such_body"], "unknown airframe"),
    (["hexacopter", "--track", "no_such_track"], "track"),
    (["hexacopter", "--substeps", "0"], "--substeps"),
])
def test_cli_bad_input_is_one_line_exit_2(tmp_path, capsys, args, words):
    code, _, err = _run_cli(["export", "mjcf", *args, "--out", str(tmp_path / "x.xml")], capsys)
    assert code == 2 and err.count("\n") == 1 and err.startswith("error: ") and words in err
    assert not (tmp_path / "x.xml").exists()


def test_cli_from_a_training_folder_uses_its_physics(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    Airframe.load("tilted").save(run / "airframe.toml")
    (run / "config.toml").write_text('physics = "paper"\n')
    code, out, _ = _run_cli(["export", "mjcf", str(run), "--out", str(tmp_path / "t.xml"), "--substeps", "4"], capsys)
    assert code == 0 and "paper physics" in out
    model = load_model(tmp_path / "t.xml")
    assert model.opt.timestep == pytest.approx(0.0025) and model.na == 0
    assert read_body(model)[0].same_body(Airframe.load("tilted"))


def test_config_is_checked_and_mujoco_is_optional(monkeypatch):
    with pytest.raises(ConfigError, match="unknown physics"):
        MjcfConfig(physics="quantum")
    with pytest.raises(ConfigError):
        MjcfConfig(physics=3)
    monkeypatch.setitem(sys.modules, "mujoco", None)  # as if it were not installed
    with pytest.raises(MissingExtraError, match=r"hexsitl\[export\]"):
        load_model("<mujoco/>")
