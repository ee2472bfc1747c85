"""The env struct shared by C (hexsitl/csrc/env_core.c) and ctypes (hexsitl/env/ccore.py).

Both sides come from hexsitl/csrc/env_fields.h; the library reports its compiled layout (name,
offset, size, C type of every field) and ccore checks it against the ctypes mirror on load.
These tests fail when either side drifts: a field reordered, a type changed, a constant copied.
"""

from __future__ import annotations

import ctypes
import re

import numpy as np
import pytest

from hexsitl import cbuild
from hexsitl.env import core as numpy_core
from hexsitl.env import cstruct
from hexsitl.env.config import CrashReason, EnvConfig
from hexsitl.errors import SimulationError
from hexsitl.models.airframe import Airframe
from hexsitl.tracks import Track

if cbuild.find_compiler() is None:  # the compiled core is built at import
    pytest.skip(f"the compiled env core needs a C compiler ({cbuild.no_compiler_reason()})", allow_module_level=True)

from hexsitl.env import ccore  # noqa: E402


@pytest.fixture(scope="module")
def compiled():
    """(fields, constants) of hxe_env as the env library compiled it."""
    ccore._library()
    files, prefix = ccore.library_files()
    from hexsitl import cbuild

    compiler = cbuild.find_compiler()
    lib = cbuild.load_library(cbuild.build("env-core", files, compiler.flags(ccore._FLAGS),
                                           units=("env_core.c",)))
    return cstruct.compiled_layout(lib, prefix)


def test_ctypes_mirror_matches_the_compiled_struct_field_by_field(compiled):
    fields, constants = compiled
    mirrored = cstruct.mirror_layout(ccore._Env, ccore._ENTRIES)
    assert [f.name for f in fields] == [f.name for f in mirrored] == [n for _, n, _ in ccore._ENTRIES]
    for c_field, py_field in zip(fields, mirrored):
        assert c_field == py_field  # name, C type, offset, size, count
    assert constants["size"] == ctypes.sizeof(ccore._Env)
    assert cstruct.layout_mismatches(fields, mirrored, constants["size"], ctypes.sizeof(ccore._Env)) == []


def test_a_reordered_mirror_is_detected(compiled):
    fields, constants = compiled
    entries = list(ccore._ENTRIES)
    a, b = [i for i, (_, name, _) in enumerate(entries) if name in ("seed", "dt")]
    entries[a], entries[b] = entries[b], entries[a]
    swapped = cstruct.mirror(entries)
    problems = cstruct.layout_mismatches(fields, cstruct.mirror_layout(swapped, entries), constants["size"],
                                       ctypes.sizeof(swapped))
    assert any("seed" in p for p in problems) and any("dt" in p for p in problems)


def test_a_changed_type_or_missing_field_is_detected(compiled):
    fields, constants = compiled
    retyped = [("I64", n, c) if n == "crash_reward" else (k, n, c) for k, n, c in ccore._ENTRIES]
    mirror = cstruct.mirror(retyped)  # same size and offsets, another C type
    problems = cstruct.layout_mismatches(fields, cstruct.mirror_layout(mirror, retyped), constants["size"],
                                       ctypes.sizeof(mirror))
    assert len(problems) == 1 and "crash_reward" in problems[0]
    shorter = ccore._ENTRIES[:-1]
    mirror = cstruct.mirror(shorter)
    problems = cstruct.layout_mismatches(fields, cstruct.mirror_layout(mirror, shorter), constants["size"],
                                       ctypes.sizeof(mirror))
    assert any("fields" in p for p in problems) and any("sizeof" in p for p in problems)


def test_loading_refuses_a_library_whose_struct_differs(monkeypatch):
    entries = list(ccore._ENTRIES)
    entries[0], entries[1] = entries[1], entries[0]
    monkeypatch.setattr(ccore, "_ENTRIES", entries)
    monkeypatch.setattr(ccore, "_Env", cstruct.mirror(entries))
    ccore._library.cache_clear()
    try:
        with pytest.raises(SimulationError, match="does not match its ctypes mirror.*n_envs"):
            ccore._library()
    finally:
        ccore._library.cache_clear()


def test_the_description_is_read_strictly():
    assert cstruct.parse_fields("HXE_FIELD(I64, a)\nHXE_ARRAY(F64, b, 3)\n/* HXE_FIELD(x) */\n") == [
        ("I64", "a", 1), ("F64", "b", 3)]
    for bad in ("HXE_FIELD(I32, a)", "HXE_ARRAY(F64, b)", "HXE_FIELD(F64, a, 3)", "HXE_FIELD(F64 a)"):
        with pytest.raises(SimulationError, match="env_fields.h line 1"):
            cstruct.parse_fields(bad)


def test_the_c_code_declares_the_struct_only_through_the_description():
    text = cstruct.read_csrc("env_core.c")
    body = text[text.index("typedef struct {\n#define HXE_FIELD"):text.index("} hxe_env;")]
    assert re.sub(r"#.*\n", "", body).strip() == "typedef struct {"  # no field written by hand
    code = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    assert "1e6" not in code and "DIVERGED" not in code  # the limit comes through the struct


def test_the_divergence_limit_travels_through_the_struct(monkeypatch):
    """Lowering hexsitl.env.core.DIVERGED changes both cores the same way."""
    body, track = Airframe.standard(4), Track.load("circle")
    config = EnvConfig(physics="paper")
    first = ccore.CompiledRaceCore(body, track, config, n_envs=3, seed=1).step(np.zeros((3, 4)))
    assert first.done_idx.size == 0  # with the real limit nobody diverges in one step
    monkeypatch.setattr(numpy_core, "DIVERGED", 1e-9)  # every flying state is beyond it
    results = []
    for make in (numpy_core.NumpyRaceCore, ccore.CompiledRaceCore):
        env = make(body, track, config, n_envs=3, seed=1)
        out = env.step(np.zeros((3, 4)))
        results.append(out.ep_crash.tolist())
    assert results[0] == results[1] == [CrashReason.NONFINITE] * 3
