"""The one cache of solved optima (hexsitl.optimal.cache): its key, its records and arrays, its failure modes.

No solve here (the SITL optimal-pilot and report tests cache real solves): the key must change with
every input a solve depends on and with SOLVER_VERSION, and must not change with anything else;
records and arrays round-trip; an unreadable entry is a miss; an unwritable folder goes uncached.
"""

from __future__ import annotations

import dataclasses
import json
import os

import numpy as np
import pytest

from hexsitl.models.airframe import Airframe
from hexsitl.models.dynamics import Physics, PhysicsConfig
from hexsitl.optimal import OptimalConfig, cache
from hexsitl.tracks import load_track


@pytest.fixture
def root(tmp_path, monkeypatch):
    monkeypatch.setenv("HEXSITL_CACHE_DIR", str(tmp_path))
    return tmp_path / "optimal"


def test_the_key_names_every_input_of_a_solve(monkeypatch):
    body, track = Airframe.load("hexacopter"), load_track("circle")
    base = cache.body_key(body, track, "paper")
    assert base == cache.body_key(body, track, PhysicsConfig(Physics.PAPER), OptimalConfig())  # same inputs
    assert base == cache.optimum_key(body.genome.copy(), "5in", load_track("circle"), "paper")  # by value
    assert base == cache.body_key(dataclasses.replace(body, name="renamed"), track, "paper")  # a name is no input
    genome = np.array(body.genome, dtype=float)
    genome[0, 0] = np.nextafter(genome[0, 0], 1.0)  # one ulp
    moved_gate = dataclasses.replace(track, gates=(dataclasses.replace(track.gates[0], size=1.9), *track.gates[1:]))
    others = {
        "genome": cache.optimum_key(genome, "5in", track, "paper"),
        "propeller": cache.optimum_key(body.genome, "7in", track, "paper"),
        "track": cache.body_key(body, moved_gate, "paper"),
        "physics": cache.body_key(body, track, "realistic"),
        "dt": cache.body_key(body, track, PhysicsConfig(Physics.PAPER, dt=0.02)),
        "settings": cache.body_key(body, track, "paper", OptimalConfig(laps=2)),
        "start": cache.body_key(body, track, "paper", start=(0.0, 0.0, -2.0)),
        "extra": cache.body_key(body, track, "paper", extra={"w_position": 1.0}),
    }
    assert base not in others.values() and len(set(others.values())) == len(others)
    monkeypatch.setattr(cache, "SOLVER_VERSION", cache.SOLVER_VERSION + 1)
    assert cache.body_key(body, track, "paper") != base  # a new formulation never reads an old entry
    monkeypatch.setattr(cache, "SOLVER_VERSION", cache.SOLVER_VERSION - 1)
    assert cache.body_key(body, track, "paper") == base
    stack = {**cache.solver_stack(), "casadi": "0.0.1"}
    monkeypatch.setattr(cache, "solver_stack", lambda: stack)
    assert cache.body_key(body, track, "paper") != base  # another CasADi build is another optimum


def test_a_result_names_the_stack_it_was_solved_on(monkeypatch):
    import platform

    import casadi

    from hexsitl.optimal import stack as st

    here = st.solver_stack()
    assert here == {"casadi": casadi.__version__, "casadi_revision": casadi.CasadiMeta.git_revision(),
                    "numpy": np.__version__, "machine": platform.machine()}
    here["casadi"] = "changed by a caller"
    assert st.solver_stack()["casadi"] == casadi.__version__  # a copy each call, not the cached dict
    from hexsitl.optimal import OptimalConfig as Config
    from hexsitl.optimal import solve_optimal

    r = solve_optimal(Airframe.load("hexacopter"), load_track("circle"), "paper", Config(grid=False, laps=1))
    assert r.stack == st.solver_stack()
    monkeypatch.setattr(st, "_stack", lambda: (("casadi", "0.0.1"),))
    assert r.to_dict()["stack"]["casadi"] == casadi.__version__  # optimal.json: the stack of the solve, not of now
    # a record from before a key was kept compares on the keys it has; one from before stacks matches
    assert st.same_stack({"casadi": casadi.__version__, "numpy": np.__version__}, r.stack)
    assert not st.same_stack({"casadi": "3.0.0"}, r.stack) and st.same_stack(None, r.stack)


def test_records_round_trip_and_misses(root):
    key = "a" * 64
    assert cache.load_record(key) is None and not root.exists()
    path = cache.store_record(key, {"converged": True, "fitness": np.int64(105), "total_time": 1.05, "reason": None,
                                    "ignored": 1}, body="hexacopter", track="circle", physics="paper")
    assert path == root / f"{key}.json"
    assert cache.load_record(key) == {"converged": True, "fitness": 105, "total_time": 1.05, "reason": None,
                                      "body": "hexacopter", "track": "circle", "physics": "paper"}
    cache.store_record(key, {"converged": False, "fitness": None, "total_time": float("nan"), "reason": "no hover"})
    assert cache.load_record(key)["total_time"] is None and json.loads(path.read_text())["reason"] == "no hover"
    path.write_text("{not json")
    assert cache.load_record(key) is None  # unreadable: a miss, solved again
    path.write_text(json.dumps({"fitness": 3}))
    assert cache.load_record(key) is None  # not a record
    assert [p.name for p in root.iterdir()] == [path.name]  # no temporary file left behind


def test_arrays_round_trip_and_misses(root):
    key = "b" * 64
    arrays = {"x_ref": np.arange(12.0).reshape(3, 4), "fitness": np.int64(7)}
    assert cache.store_arrays(key, arrays) == root / f"{key}.npz"
    back = cache.load_arrays(key, ("x_ref", "fitness"))
    np.testing.assert_array_equal(back["x_ref"], arrays["x_ref"])
    assert int(back["fitness"]) == 7
    assert cache.load_arrays(key, ("x_ref", "K")) is None  # a field it lacks (an older layout)
    (root / f"{key}.npz").write_bytes(b"truncated")
    assert cache.load_arrays(key, ("x_ref",)) is None


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="needs a folder this user cannot write")
def test_an_unwritable_folder_goes_uncached(tmp_path, monkeypatch):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        monkeypatch.setenv("HEXSITL_CACHE_DIR", str(locked))
        record = {"converged": True, "fitness": 1, "total_time": 1.0, "reason": None}
        assert cache.store_record("c" * 64, record) is None
        assert cache.store_arrays("c" * 64, {"x": np.zeros(2)}) is None and cache.load_record("c" * 64) is None
    finally:
        locked.chmod(0o700)


def test_the_default_folder_is_the_user_cache(monkeypatch):
    import platformdirs

    monkeypatch.delenv("HEXSITL_CACHE_DIR", raising=False)
    assert cache.cache_root() == cache.Path(platformdirs.user_cache_dir("hexsitl")) / "optimal"


def test_a_solve_stopped_by_the_cpu_limit_is_never_cached(root):
    """Where IPOPT stops at max_cpu_time depends on the machine's speed and load, not on the stack."""
    from hexsitl.optimal.result import CPU_LIMIT, OptimalResult, Stage

    def result(status):
        stages = (Stage("minimum time", status, 3000, 300.0, 300.0),
                  Stage("minimum time (bound halved)", "Solve_Succeeded", 40, 5.0, 5.0))
        return OptimalResult(body="b", track="circle", physics="paper", laps=1, steady=True, converged=True,
                             status="Solve_Succeeded", reason=None, stages=stages, build_seconds=0.0,
                             solve_seconds=305.0, total_time=1.5, fitness=80)

    limited, clean = result(CPU_LIMIT), result("Maximum_Iterations_Exceeded")
    assert limited.cpu_limited and not clean.cpu_limited and limited.to_dict()["cpu_limited"] is True
    assert cache.store_record("k1", cache.record_of(limited), body="b") is None and cache.load_record("k1") is None
    assert cache.store_record("k2", cache.record_of(clean), body="b") is not None
    assert cache.load_record("k2")["fitness"] == 80
