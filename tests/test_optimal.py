"""The time-optimal flight's contract: outputs, determinism, refusals, exact replay, no policy above it."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hexsitl.errors import ConfigError, HoverError
from hexsitl.models.airframe import Airframe
from hexsitl.models.dynamics import PhysicsConfig, state_names
from hexsitl.optimal import OptimalConfig, solve_optimal
from hexsitl.optimal.io import read_trajectory
from hexsitl.optimal.tracker import track_flight
from hexsitl.optimal.validate import env_gates, replay_errors
from hexsitl.tracks import Track

PAPER = PhysicsConfig("paper")


@pytest.fixture(scope="module")
def circle():
    return Track.load("circle")


@pytest.fixture(scope="module")
def hexacopter():
    return Airframe.load("hexacopter")


@pytest.fixture(scope="module")
def paper_circle(hexacopter, circle):
    return solve_optimal(hexacopter, circle, PAPER)


def run_cli(args):
    """(exit status, stdout, stderr) of `python -m hexsitl ARGS` (one-line errors and exit 2 as installed)."""
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "hexsitl", *args], capture_output=True, text=True)
    return proc.returncode, proc.stdout, proc.stderr


def test_converges_and_reports(paper_circle, circle):
    r = paper_circle
    assert r.converged and r.status == "Solve_Succeeded" and r.reason is None
    assert [s.succeeded for s in r.stages] == [True] * len(r.stages)
    assert r.steady and r.dt == PAPER.dt and r.steady_start is not None
    # the steady lap is periodic: its last state is its first
    np.testing.assert_allclose(r.states[-1], r.states[r.steady_start], atol=1e-6)
    # lap times add up, and the start-up lap (from rest) is the slower one
    assert sum(r.lap_times) == pytest.approx(r.total_time, abs=1e-9)
    assert r.lap_times[0] > r.steady_lap_time > 0
    # the 12 s fitness: the start-up lap's 4 gates, then 4 per steady lap that ends within 12 s (at least)
    full = math.floor((12.0 - r.lap_times[0]) / r.steady_lap_time + 1e-9)
    assert 4 + 4 * full <= r.fitness <= 4 + 4 * (full + 1)
    assert 0 < r.peak_speed < 100 and r.peak_acceleration > 9.81 and 0 < r.peak_tilt < math.pi
    # commands within [0, 1] and states inside the track's bounds at every sample
    assert r.commands.min() >= 0.0 and r.commands.max() <= 1.0
    assert np.all(r.states[:, 0:3] >= np.array(circle.bounds_min)) and np.all(r.states[:, 0:3] <= circle.bounds_max)


def test_replays_exactly_in_the_simulator_and_the_env(paper_circle, hexacopter, circle):
    pos, att = replay_errors(paper_circle, hexacopter, PAPER)
    # the grid stage steps with the simulator's own step: what is left is IPOPT's constraint residual
    assert pos < 1e-6 and att < 1e-6
    env, own = env_gates(paper_circle, hexacopter, circle, PAPER)
    # the solved flight (start-up lap + steady lap) flown open loop in the racing env: the env counts
    # the gates the solver's crossings promise (one per segment)
    assert env == own == len(paper_circle.crossings) == 8


def test_deterministic_and_the_nlp_is_built_once(paper_circle, hexacopter, circle):
    again = solve_optimal(hexacopter, circle, PAPER)
    assert again.fitness == paper_circle.fitness and again.lap_times == paper_circle.lap_times
    np.testing.assert_array_equal(again.states, paper_circle.states)
    np.testing.assert_array_equal(again.commands, paper_circle.commands)
    assert again.stages[0].iterations == paper_circle.stages[0].iterations


def test_mumps_working_space_moves_memory_not_the_solution(paper_circle, hexacopter, circle, monkeypatch):
    """hexsitl's MUMPS working space (MUMPS_MEM_PERCENT) against IPOPT's default: the same flight, bit for bit."""
    import hexsitl.optimal.problem as problem

    assert problem.ipopt_options(OptimalConfig())["ipopt"]["mumps_mem_percent"] == problem.MUMPS_MEM_PERCENT
    monkeypatch.setattr(problem, "MUMPS_MEM_PERCENT", 1000)  # IPOPT's default
    problem.free_time_problem.cache_clear()
    try:
        default = solve_optimal(hexacopter, circle, PAPER)
    finally:
        problem.free_time_problem.cache_clear()  # the other tests' NLPs are built with hexsitl's setting
    np.testing.assert_array_equal(default.states, paper_circle.states)
    np.testing.assert_array_equal(default.commands, paper_circle.commands)
    assert [s.iterations for s in default.stages] == [s.iterations for s in paper_circle.stages]


def test_a_large_nlp_is_solved_without_expanding_its_graph(paper_circle, hexacopter, circle, monkeypatch):
    """Past EXPAND_MAX_VARS the free-time NLP keeps its mapped interval function (MX) instead of one
    expanded SX graph (the memory realistic slalom ran out of); it solves the same problem."""
    import hexsitl.optimal.problem as problem
    import hexsitl.optimal.solve as solve

    built = []

    def recorded(*args):
        built.append(problem.free_time_problem(*args))
        return built[-1]

    problem.free_time_problem.cache_clear()
    monkeypatch.setattr(problem, "EXPAND_MAX_VARS", 0)
    monkeypatch.setattr(solve, "free_time_problem", recorded)
    try:
        r = solve_optimal(hexacopter, circle, PAPER)
    finally:
        problem.free_time_problem.cache_clear()  # no unexpanded NLP left for later tests
    assert built and not any(p.expanded for p in built)
    assert r.converged and abs(r.fitness - paper_circle.fitness) <= 2  # IPOPT's path differs a little
    assert r.total_time == pytest.approx(paper_circle.total_time, rel=0.03)
    pos, att = replay_errors(r, hexacopter, PAPER)
    assert pos < 1e-6 and att < 1e-6


def test_warm_start_from_a_parent(paper_circle, hexacopter, circle):
    genome = hexacopter.genome.copy()
    genome[0, 0] *= 1.1  # a one-gene mutant: arm 0 10 % longer
    child = Airframe.from_genome(genome)
    r = solve_optimal(child, circle, PAPER, warm=paper_circle)
    assert r.converged and r.stages[0].name == "minimum time"  # stage 1 skipped
    cold = solve_optimal(child, circle, PAPER)
    assert cold.converged
    assert r.total_time == pytest.approx(cold.total_time, rel=0.05)


def test_unconverged_solve_has_no_fitness(hexacopter, circle):
    r = solve_optimal(hexacopter, circle, PAPER, OptimalConfig(max_iter=3))
    assert not r.converged and r.fitness is None and r.states is None
    assert r.status == "Maximum_Iterations_Exceeded" and "Maximum_Iterations_Exceeded" in r.reason


def test_refuses_a_body_that_cannot_hover(circle):
    with pytest.raises(HoverError, match="cannot hover"):
        solve_optimal(Airframe.standard(3), circle, PAPER)


def test_config_refuses_nonsense():
    for bad in ({"laps": 0}, {"laps": 1000}, {"laps": 1.5}, {"nodes_per_gate": 0}, {"max_tilt": 2.0},
                {"gate_margin": -1.0}):
        with pytest.raises(ConfigError):
            OptimalConfig(**bad)


def test_cli_out_folder_format(tmp_path, paper_circle):
    from click.testing import CliRunner

    from hexsitl.cli.optimal_cmd import optimal

    out = tmp_path / "opt"
    # in-process (the NLP built for paper_circle is reused); the refusal below runs as installed
    done = CliRunner().invoke(optimal, ["hexacopter", "--track", "circle", "--out", str(out), "--json"])
    assert done.exit_code == 0, done.output
    data = json.loads(done.stdout)
    assert data["fitness"] == paper_circle.fitness
    summary = json.loads((out / "optimal.json").read_text())
    for key in ("fitness", "total_time", "lap_times", "steady_lap_time", "peak_speed", "peak_acceleration",
                "peak_tilt_deg", "status", "solve_seconds", "build_seconds", "converged"):
        assert key in summary and summary[key] == data[key]
    header, rows = read_trajectory(out / "trajectory.csv")
    assert header == ["t", *state_names("paper", 6), *(f"u{i}" for i in range(1, 7))]
    assert rows.shape == (data["samples"], 1 + 12 + 6)
    np.testing.assert_allclose(np.diff(rows[:, 0]), 0.01, atol=1e-12)
    assert (out / "optimal.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    code, _, stderr = run_cli(["optimal", "hexacopter", "--track", "circle", "--out", str(out)])
    assert code == 2 and len(stderr.strip().splitlines()) == 1  # refuses to replace without --force


@pytest.mark.parametrize("args", [
    ["optimal", "no-such-body", "--track", "circle"],
    ["optimal", "hexacopter", "--track", "no-such-track"],
    ["optimal", "hexacopter"],
    ["optimal", "hexacopter", "--track", "circle", "--laps", "0"],
    ["optimal", "hexacopter", "--track", "circle", "--laps", "many"],
])
def test_cli_refuses_bad_input(args):
    code, _, stderr = run_cli(args)
    assert code == 2 and stderr.strip()


def test_cli_refuses_a_body_that_cannot_hover(tmp_path):
    path = Airframe.standard(3).save(tmp_path / "tri.toml")
    code, _, stderr = run_cli(["optimal", str(path), "--track", "circle"])
    assert code == 2 and "cannot hover" in stderr and len(stderr.strip().splitlines()) == 1


@pytest.fixture(scope="module")
def policy_and_optimum():
    """The committed test policy (its body, track and physics from its metadata) and that body's optimum."""
    from hexsitl.policy.onnx import OnnxPolicy

    pol = OnnxPolicy("tests/fixtures/sitl_policy.onnx")
    return pol, solve_optimal(pol.airframe, pol.track, pol.physics_config)


def test_no_policy_above_its_optimum(policy_and_optimum):
    """The committed test policy, flown by the fitness evaluation, passes at most its body's optimum."""
    from hexsitl.learning.evaluate import evaluation_config, rollout

    pol, best = policy_and_optimum
    out, _, _ = rollout(pol, pol.airframe, pol.track, evaluation_config(pol.physics_config))
    policy_gates = int(out.ep_gates[0])
    assert best.converged, best.reason
    assert best.physics == "realistic" and policy_gates <= best.fitness


def test_the_tracker_flies_the_realistic_optimum(policy_and_optimum):
    pol, best = policy_and_optimum
    gates, end = track_flight(best, pol.airframe, pol.track, pol.physics_config)
    assert gates >= 0.95 * best.fitness and end == "timeout"


def test_the_tracker_flies_the_optimum_in_the_env(paper_circle, hexacopter, circle):
    """Time-varying LQR along the solved flight, in the racing env from the fitness start, closed loop
    for 12 s: at least 95 % of the optimal fitness's gates by the env's own count."""
    gates, end = track_flight(paper_circle, hexacopter, circle, PAPER)
    assert gates >= 0.95 * paper_circle.fitness and end == "timeout"


def test_evaluate_shows_the_policy_beside_its_bodys_optimum(tmp_path, paper_circle, hexacopter, circle, monkeypatch):
    """`hexsitl evaluate` reports the body's optimal fitness (solved once, then read from the cache
    of optima) and the policy's gates as a share of it; --no-optimum leaves it out."""
    import shutil

    monkeypatch.setenv("HEXSITL_CACHE_DIR", str(tmp_path / "cache"))  # an empty cache of optima

    from click.testing import CliRunner

    from hexsitl.cli.evaluate_cmd import evaluate
    from hexsitl.policy.onnx import OnnxPolicy

    policy = tmp_path / "policy.onnx"
    shutil.copy("tests/fixtures/sitl_policy_paper.onnx", policy)
    pol = OnnxPolicy(policy)
    assert pol.airframe == hexacopter and pol.track.name == circle.name and pol.physics_config.physics.value == "paper"
    runner = CliRunner()
    first = runner.invoke(evaluate, [str(policy), "--json"])
    assert first.exit_code == 0, first.output
    data = json.loads(first.stdout)
    opt = data["optimum"]
    assert opt["fitness"] == paper_circle.fitness and opt["source"] == "solved" and opt["converged"]
    assert opt["ratio"] == pytest.approx(data["gates"] / paper_circle.fitness, abs=1e-4)
    assert data["gates"] <= opt["fitness"]  # no policy above its optimum
    again = runner.invoke(evaluate, [str(policy)])
    assert again.exit_code == 0, again.output
    assert f"of this body's optimum ({paper_circle.fitness}, paper physics, cache)" in again.output
    skipped = runner.invoke(evaluate, [str(policy), "--json", "--no-optimum"])
    assert skipped.exit_code == 0 and "optimum" not in json.loads(skipped.stdout)
