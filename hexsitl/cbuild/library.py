"""One build path for every C library hexsitl compiles: the simulator, the env core and FMUs.

`build(name, files, flags)` compiles a set of source files into one shared library, caches it
on disk by content and returns its path; `load_library` loads a cached library once per process.

A library's file name carries a hash of everything that changes the binary: the source files
(names and text), the compiler's path and version, the flags and, for builds with
`-march=native`, the processor (model name and feature flags). The cache folder, its layout and
the per-key lock that makes concurrent cold builders compile once are `hexsitl.cbuild.cache`;
the compiler and its flags are `hexsitl.cbuild.compiler`.

Compiles run with absolute paths (no change of working directory). HEXSITL_NO_COMPILER=1 makes
`find_compiler` report no compiler and `build` refuse, for every library: the simulator then
falls back to CasADi's evaluator, the compiled env core does not import (numpy is used) and FMU
export fails with an ExportError.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache
from pathlib import Path

from hexsitl.cbuild.cache import (
    LIBRARY_SUFFIX,
    SOURCES_SUFFIX,
    WORK_MARK,
    cache_dir,
    key_lock,
    leftovers,
    remove,
)
from hexsitl.cbuild.cache import clear_cache as clear_cache_files
from hexsitl.cbuild.compiler import Compiler, compiler_disabled, find_compiler, no_compiler_reason, run_command
from hexsitl.errors import SimulationError


@dataclass
class BuildStats:
    """Counters of this process's builds (for tests and benchmarks)."""

    compiled: int = 0     # libraries compiled
    disk_hits: int = 0    # libraries found in the disk cache
    loaded: int = 0       # libraries loaded with ctypes
    waited: int = 0       # disk hits found after waiting for another process's compile
    cleaned: int = 0      # leftovers of killed compiles removed

    def reset(self):
        self.compiled = self.disk_hits = self.loaded = self.waited = self.cleaned = 0


STATS = BuildStats()


# ---- cache keys -----------------------------------------------------------------------------
@cache
def machine_id() -> str:
    """Processor identity for the cache key: architecture, model name and feature flags (read
    once per process)."""
    parts = [platform.machine(), platform.system()]
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        text = ""
    for key in ("model name", "flags", "Features", "CPU part"):
        line = next((ln for ln in text.splitlines() if ln.startswith(key)), "")
        parts.append(line.split(":", 1)[-1].strip())
    return "|".join(parts)


def build_key(files: Mapping[str, str] | str, compiler: Compiler, flags: tuple[str, ...]) -> str:
    """Hex digest of everything that determines the library built from `files` (name -> text;
    a plain string is one anonymous source)."""
    h = hashlib.sha256()
    items = [("", files)] if isinstance(files, str) else sorted(files.items())
    parts = [p for item in items for p in item]
    native = any(f.startswith("-march=native") for f in flags)
    parts += [compiler.path, compiler.version, " ".join(flags), machine_id() if native else ""]
    for part in parts:
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()


def _check_name(name: str):
    if not name or not all(c.isalnum() or c in "_-" for c in name):
        raise SimulationError(f"library name must be letters, digits, '_' or '-', got {name!r}")


# ---- building -------------------------------------------------------------------------------
def require_compiler(compiler: Compiler | None = None) -> Compiler:
    """`compiler`, else `find_compiler()`.

    Raises:
        SimulationError: compiling is disabled (HEXSITL_NO_COMPILER, even with a `compiler`
            given) or there is no compiler; the message is `no_compiler_reason()`.
    """
    if compiler_disabled():
        raise SimulationError(no_compiler_reason())
    compiler = compiler or find_compiler()
    if compiler is None:
        raise SimulationError(no_compiler_reason())
    return compiler


def build(name: str, files: Mapping[str, str], flags: tuple[str, ...], *,
          units: tuple[str, ...] | None = None, compiler: Compiler | None = None,
          timeout: float = 300.0) -> Path:
    """Path of the shared library compiled from `files`, compiling only if it is not cached.

    Args:
        name: a file-name stem (letters, digits, '_', '-').
        files: file name -> text, written side by side into one folder that is on the include
            path (`-I`), so the files include each other by name.
        units: the files compiled, in this order (default every `*.c`, sorted); the others are
            only included.
        flags: the complete compiler flags (they enter the cache key); `Compiler.flags` gives
            those of a native build.
        compiler: default `find_compiler()`.
        timeout: seconds a compile may take.
    Raises:
        SimulationError: compiling disabled or no compiler, or the compile failed (the message
            has the compiler's first error lines; the sources are kept in the cache).
    """
    _check_name(name)
    compiler = require_compiler(compiler)
    c_files = sorted(f for f in files if f.endswith(".c")) if units is None else list(units)
    if not c_files or any(Path(f).name != f for f in files) or not set(c_files) <= set(files):
        raise SimulationError(f"build {name}: needs plain file names and at least one unit "
                              f"among them to compile")
    flags = tuple(flags)
    key_flags = flags + tuple(f"unit={u}" for u in c_files)  # which files are compiled, too
    stem = f"{name}-{build_key(files, compiler, key_flags)[:20]}"
    folder = cache_dir()
    target = folder / f"{stem}{LIBRARY_SUFFIX}"
    if target.is_file():
        STATS.disk_hits += 1
        return target
    with key_lock(folder, stem):
        if target.is_file():  # another process compiled it while this one waited
            STATS.disk_hits += 1
            STATS.waited += 1
            return target
        for old in leftovers(folder, stem):  # a killed compile of this key
            remove(old)
            STATS.cleaned += 1
        _compile(compiler, flags, files, c_files, folder, stem, target, timeout)
    STATS.compiled += 1
    return target


def _compile(compiler: Compiler, flags, files, c_files, folder: Path, stem: str, target: Path,
             timeout: float):
    work = Path(tempfile.mkdtemp(prefix=f".{stem}{WORK_MARK}", dir=folder))
    kept = folder / f"{stem}{SOURCES_SUFFIX}"
    try:
        for fname, text in files.items():
            (work / fname).write_text(text)
        out = work / target.name
        res = run_command([compiler.path, *flags, f"-I{work}", "-o", str(out),
                           *(str(work / f) for f in c_files), "-lm"], timeout)
        if res.returncode != 0:
            _keep_sources(work, kept, files)
            first = "\n".join((res.stderr or res.stdout).strip().splitlines()[:8])
            raise SimulationError(f"compiling {kept / c_files[0]} failed with {compiler.path}:\n{first}")
        os.replace(out, target)
        _keep_sources(work, kept, files)
    finally:
        remove(work)


def _keep_sources(work: Path, kept: Path, files):
    remove(kept)
    kept.mkdir(exist_ok=True)
    for fname in files:
        os.replace(work / fname, kept / fname)


def build_library(source: str, name: str, *, extra_flags: tuple[str, ...] = (),
                  compiler: Compiler | None = None) -> Path:
    """`build` of one C translation unit with the native flags plus `extra_flags`."""
    compiler = require_compiler(compiler)
    return build(name, {f"{name}.c": source}, compiler.flags(tuple(extra_flags)), compiler=compiler)


# ---- loading --------------------------------------------------------------------------------
_LOADED: dict[str, ctypes.CDLL] = {}


def load_library(path: Path) -> ctypes.CDLL:
    """ctypes handle of a shared library, loaded once per process (RTLD_LOCAL)."""
    key = str(Path(path).resolve())
    lib = _LOADED.get(key)
    if lib is None:
        try:
            lib = ctypes.CDLL(key, mode=getattr(os, "RTLD_LOCAL", 0))
        except OSError as exc:
            raise SimulationError(f"cannot load compiled library {key}: {exc}") from exc
        _LOADED[key] = lib
        STATS.loaded += 1
    return lib


def forget_loaded():
    """Drop this process's handles so the next load reads the disk cache (tests)."""
    _LOADED.clear()


def clear_cache() -> int:
    """`hexsitl.cbuild.cache.clear_cache` (every unlocked library, source, leftover and lock), then
    forget this process's handles so its next load reads the rebuilt file; returns how many were removed."""
    removed = clear_cache_files()
    forget_loaded()
    return removed


__all__ = ["STATS", "BuildStats", "build", "build_key", "build_library", "clear_cache", "forget_loaded",
           "load_library", "machine_id", "require_compiler"]
