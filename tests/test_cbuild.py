"""The one build path of hexsitl's C libraries (hexsitl.cbuild): cache, lock, leftovers, CLI.

Compiles are counted, never timed: by the build counters of each process and by a compiler
wrapper that writes one line per compile into the cache folder.
"""

from __future__ import annotations

import ctypes
import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from hexsitl import cbuild
from hexsitl.cbuild import cache as build_cache
from hexsitl.errors import ExportError, SimulationError

GCC = shutil.which("gcc") or shutil.which("cc")
if GCC is None:  # pragma: no cover
    pytest.skip("needs a C compiler", allow_module_level=True)

SOURCE = '__attribute__((visibility("default"))) int hexsitl_test_answer(void) { return 42; }\n'

# one line in $HX_TEST_LOG per compile into the cache; HX_TEST_SLEEP widens the window in which
# concurrent builders would all compile without the lock; HX_TEST_KILL kills the builder (the
# compiler's parent) in the middle of its compile, as a crash or Ctrl-C would
WRAPPER = """#!/bin/sh
case "$*" in
  *"$HX_TEST_CACHE"*)
    echo "$$" >> "$HX_TEST_LOG"
    sleep "${{HX_TEST_SLEEP:-0}}"
    if [ -n "$HX_TEST_KILL" ]; then
      for a in "$@"; do [ "$prev" = "-o" ] && echo partial > "$a"; prev="$a"; done
      kill -9 "$PPID"; sleep 1; exit 1
    fi;;
esac
exec {gcc} "$@"
"""

CHILD = textwrap.dedent("""
    import json, sys, time
    from pathlib import Path
    from hexsitl import cbuild
    ready, go = Path(sys.argv[1]), Path(sys.argv[2])
    assert cbuild.find_compiler() is not None   # probe the compiler before the race
    ready.touch()
    while not go.exists():
        time.sleep(0.005)
    lib = cbuild.load_library(cbuild.build_library(sys.argv[3], "locktest"))
    s = cbuild.STATS
    print(json.dumps({"compiled": s.compiled, "disk_hits": s.disk_hits, "waited": s.waited,
                      "answer": lib.hexsitl_test_answer()}))
""")


@pytest.fixture
def counted(tmp_path, monkeypatch):
    """A cache in tmp_path and CC = a wrapper that counts the compiles into it (in HX_TEST_LOG)."""
    cache, log = tmp_path / "cache", tmp_path / "compiles.log"
    wrapper = tmp_path / "cc-wrapper"
    wrapper.write_text(WRAPPER.format(gcc=GCC))
    wrapper.chmod(0o755)
    for name, value in (("HEXSITL_CACHE_DIR", cache), ("CC", wrapper), ("HX_TEST_CACHE", cache),
                        ("HX_TEST_LOG", log)):
        monkeypatch.setenv(name, str(value))
    monkeypatch.delenv("HEXSITL_NO_COMPILER", raising=False)
    cbuild.STATS.reset()
    cbuild.forget_loaded()
    return log


def compiles(log: Path) -> int:
    return len(log.read_text().splitlines()) if log.exists() else 0


def test_concurrent_cold_builders_compile_once(counted, tmp_path, monkeypatch):
    monkeypatch.setenv("HX_TEST_SLEEP", "0.5")
    n = 4
    children = []
    for i in range(n):
        args = [tmp_path / f"ready{i}", tmp_path / "go", SOURCE]
        children.append(subprocess.Popen([sys.executable, "-c", CHILD, *map(str, args)],
                                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
    while not all((tmp_path / f"ready{i}").exists() for i in range(n)):
        assert all(c.poll() is None for c in children), [c.communicate() for c in children]
    (tmp_path / "go").touch()
    finished = [child.communicate(timeout=120) for child in children]
    assert compiles(counted) == 1  # one compiler call into the cache, whatever else happened
    assert all(child.returncode == 0 for child in children), [err for _, err in finished]
    results = [json.loads(out.strip().splitlines()[-1]) for out, _ in finished]
    assert sum(r["compiled"] for r in results) == 1
    assert sum(r["disk_hits"] for r in results) == n - 1
    assert all(r["answer"] == 42 for r in results)
    assert len(list((tmp_path / "cache" / "clib").glob("locktest-*.so"))) == 1


def test_a_killed_compile_leaves_nothing_the_next_build_keeps(counted, tmp_path):
    env = dict(os.environ, HX_TEST_KILL="1")
    killed = subprocess.run([sys.executable, "-c",
                             "import sys; from hexsitl import cbuild; cbuild.build_library(sys.argv[1], 'locktest')",
                             SOURCE], env=env, capture_output=True, text=True, timeout=120)
    assert killed.returncode == -9, killed.stderr
    folder = tmp_path / "cache" / "clib"
    leftovers = list(folder.glob(".locktest-*.tmp-*"))
    assert len(leftovers) == 1 and not list(folder.glob("*.so"))
    assert [p.name for p in cbuild.cache_info().leftovers] == [leftovers[0].name]

    lib = cbuild.load_library(cbuild.build_library(SOURCE, "locktest"))
    assert lib.hexsitl_test_answer() == 42
    assert cbuild.STATS.cleaned == 1 and cbuild.STATS.compiled == 1 and compiles(counted) == 2
    assert not list(folder.glob(".*")) and cbuild.cache_info().leftovers == ()


def test_failed_compile_keeps_sources_and_no_library(counted, tmp_path):
    with pytest.raises(SimulationError, match="failed") as info:
        cbuild.build_library("this is not C;\n", "broken")
    folder = tmp_path / "cache" / "clib"
    kept = list(folder.glob("broken-*.src"))
    assert len(kept) == 1 and (kept[0] / "broken.c").read_text() == "this is not C;\n"
    assert str(kept[0]) in str(info.value)
    assert not list(folder.glob("*.so")) and not list(folder.glob(".*"))


def test_several_files_and_chosen_units(counted):
    files = {"main.c": '#include "answer.h"\n' + SOURCE.replace("42", "ANSWER"),
             "answer.h": "#define ANSWER 43\n", "helper.c": "#error not a unit\n"}
    compiler = cbuild.find_compiler()
    path = cbuild.build("multi", files, compiler.flags(), units=("main.c",))
    assert cbuild.load_library(path).hexsitl_test_answer() == 43
    assert cbuild.build("multi", files, compiler.flags(), units=("main.c",)) == path
    assert cbuild.STATS.compiled == 1 and cbuild.STATS.disk_hits == 1
    with pytest.raises(SimulationError, match="failed"):  # by default every .c is a unit
        cbuild.build("multi", files, compiler.flags())
    with pytest.raises(SimulationError, match="unit"):
        cbuild.build("multi", {"a.h": ""}, compiler.flags())
    with pytest.raises(SimulationError, match="name"):
        cbuild.build("../escape", files, compiler.flags())


def test_clear_skips_a_key_being_compiled(counted, tmp_path):
    path = cbuild.build_library(SOURCE, "locktest")
    other = cbuild.build_library(SOURCE.replace("42", "7"), "locktest")
    stem = path.name[:-len(build_cache.LIBRARY_SUFFIX)]
    with build_cache.key_lock(path.parent, stem):  # as if a process compiled this key now
        assert cbuild.clear_cache() >= 2
        assert path.exists() and not other.exists()
    assert cbuild.clear_cache() >= 2 and not path.exists()
    assert list(path.parent.iterdir()) == []


def test_cache_cli_info_and_clear(counted, tmp_path):
    from hexsitl.cli.main import COMMANDS

    def run(*argv):
        res = subprocess.run([sys.executable, "-m", "hexsitl", "cache", *argv], capture_output=True,
                             text=True, timeout=120, env=dict(os.environ))
        assert res.returncode == 0, res.stderr
        return res.stdout

    assert COMMANDS["cache"] == "hexsitl.cli.cache_cmd:cache"
    empty = json.loads(run("info", "--json"))
    assert empty["libraries"] == [] and empty["folder"] == str(tmp_path / "cache" / "clib")
    cbuild.build_library(SOURCE, "locktest")
    info = json.loads(run("info", "--json"))
    assert [lib["name"] for lib in info["libraries"]] == ["locktest"] and info["total_bytes"] > 0
    text = run("info")
    assert "locktest" in text and str(tmp_path / "cache" / "clib") in text
    assert "removed" in run("clear")
    assert json.loads(run("info", "--json"))["libraries"] == []


# ---- HEXSITL_NO_COMPILER, for every library --------------------------------------------------
def test_no_compiler_is_honoured_by_the_build_path(counted, monkeypatch):
    compiler = cbuild.find_compiler()
    monkeypatch.setenv("HEXSITL_NO_COMPILER", "1")
    assert cbuild.find_compiler() is None
    for attempt in (lambda: cbuild.build_library(SOURCE, "locktest"),
                    lambda: cbuild.build("locktest", {"a.c": SOURCE}, compiler.flags(), compiler=compiler)):
        with pytest.raises(SimulationError, match="HEXSITL_NO_COMPILER"):
            attempt()
    assert compiles(counted) == 0


def test_no_compiler_simulator_falls_back(monkeypatch):
    from hexsitl.models.airframe import Airframe
    from hexsitl.simulator import Simulator

    monkeypatch.setenv("HEXSITL_NO_COMPILER", "1")
    with pytest.warns(RuntimeWarning, match="HEXSITL_NO_COMPILER"):
        sim = Simulator(Airframe.standard(4))
    assert sim.backend == "casadi" and sim.kernel is None


def test_no_compiler_env_core_is_not_imported_and_numpy_is_used():
    code = textwrap.dedent("""
        from hexsitl.env.factory import make_core
        from hexsitl.models.airframe import Airframe
        from hexsitl.tracks import Track
        try:
            import hexsitl.env.ccore
        except ImportError as exc:
            print("import:", exc)
        core = make_core(Airframe.standard(4), Track.load("circle"), n_envs=2)
        print("core:", type(core).__name__)
    """)
    res = subprocess.run([sys.executable, "-W", "ignore", "-c", code], capture_output=True, text=True,
                         timeout=120, env=dict(os.environ, HEXSITL_NO_COMPILER="1"))
    assert res.returncode == 0, res.stderr
    assert "import: " in res.stdout and "HEXSITL_NO_COMPILER" in res.stdout
    assert "core: NumpyRaceCore" in res.stdout


def test_no_compiler_fmu_export_fails_clearly(monkeypatch, tmp_path):
    pytest.importorskip("fmpy")
    from hexsitl.exporters import fmu_build

    monkeypatch.setenv("HEXSITL_NO_COMPILER", "1")
    with pytest.raises(ExportError, match="HEXSITL_NO_COMPILER"):
        fmu_build.find_compiler()
    sources = fmu_build.FmuSources({"x.c": SOURCE}, "hexsitl_000000000000_")
    with pytest.raises(ExportError, match="HEXSITL_NO_COMPILER"):
        fmu_build.compile_binary(sources, tmp_path / "x.so")
    assert not (tmp_path / "x.so").exists()


def test_fmu_binary_goes_through_the_cache(counted, tmp_path):
    pytest.importorskip("fmpy")
    from hexsitl.exporters import fmu_build

    sources = fmu_build.FmuSources({"x.c": SOURCE, "x.h": "/* header */\n"}, "hexsitl_000000000000_")
    for out in (tmp_path / "a.so", tmp_path / "b.so"):
        fmu_build.compile_binary(sources, out)
        assert ctypes.CDLL(str(out)).hexsitl_test_answer() == 42
    assert compiles(counted) == 1 and cbuild.STATS.compiled == 1 and cbuild.STATS.disk_hits == 1
    assert not any("march" in flag for flag in fmu_build.CFLAGS)  # portable: runs elsewhere
    with pytest.raises(ExportError, match="failed"):
        fmu_build.compile_binary(fmu_build.FmuSources({"y.c": "not C;\n"}, "p_"), tmp_path / "c.so")
