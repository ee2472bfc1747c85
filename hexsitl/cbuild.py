"""Compile C sources into shared libraries once, cache them on disk by content, and load them.

The cache lives in `platformdirs.user_cache_dir("hexsitl")/clib` (override with the environment
variable HEXSITL_CACHE_DIR). A library's file name carries a hash of everything that changes
the binary: the source text, the compiler's path and version, the flags and, because the flags
include `-march=native`, the processor (model name and feature flags). A compile writes to a
temporary name and moves the result into place with `os.replace`, so processes building the
same library at the same time never load a half-written file. HEXSITL_NO_COMPILER=1 makes
`find_compiler` report no compiler (to exercise the fallback paths).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from hexsitl.errors import SimulationError

#: flags for every build: optimise, keep IEEE semantics except errno and trapping (which would
#: stop vectorisation of sqrt and selects), honour `#pragma omp simd` (no OpenMP runtime: the
#: batch loop has its own threads), export only symbols marked visible
BASE_FLAGS = ("-O3", "-std=gnu11", "-fPIC", "-shared", "-fvisibility=hidden",
              "-fno-math-errno", "-fno-trapping-math", "-fopenmp-simd", "-pthread")
#: tried in order: the first that compiles a test program is used. Full-width AVX-512 (where
#: the processor has it) is about 15 % faster than gcc's default 256-bit preference here.
ARCH_FLAGS = (("-march=native", "-mprefer-vector-width=512"), ("-march=native",), ())
#: OpenMP for sources that use its runtime (`#pragma omp parallel`, guarded by `_OPENMP`);
#: added by default when the compiler supports it. The simulator's batch loop does not need
#: it (hexsitl/csrc/pool.c has its own threads).
OPENMP_FLAGS = ("-fopenmp",)


@dataclass
class BuildStats:
    """Counters of this process's builds (for tests and benchmarks)."""

    compiled: int = 0     # libraries compiled
    disk_hits: int = 0    # libraries found in the disk cache
    loaded: int = 0       # libraries loaded with ctypes

    def reset(self):
        self.compiled = self.disk_hits = self.loaded = 0


STATS = BuildStats()


@dataclass(frozen=True)
class Compiler:
    """A C compiler: path, version banner and the flags that work on this machine."""

    path: str
    version: str
    arch_flags: tuple[str, ...]
    openmp: bool

    def flags(self, extra: tuple[str, ...] = (), openmp: bool = True) -> tuple[str, ...]:
        omp = OPENMP_FLAGS if (openmp and self.openmp) else ()
        return BASE_FLAGS + self.arch_flags + omp + tuple(extra)


def cache_dir() -> Path:
    """Folder of compiled libraries (created on demand)."""
    root = os.environ.get("HEXSITL_CACHE_DIR")
    if not root:
        import platformdirs

        root = platformdirs.user_cache_dir("hexsitl")
    path = Path(root) / "clib"
    path.mkdir(parents=True, exist_ok=True)
    return path


def compiler_disabled() -> bool:
    return os.environ.get("HEXSITL_NO_COMPILER", "").strip() not in ("", "0")


def find_compiler() -> Compiler | None:
    """The C compiler to use ($CC, gcc or cc), or None when there is none or it is disabled."""
    if compiler_disabled():
        return None
    return _probe_compiler(os.environ.get("CC", ""))


@lru_cache(maxsize=None)
def _probe_compiler(cc_env: str) -> Compiler | None:
    candidates = [cc_env] if cc_env else ["gcc", "cc"]
    for name in candidates:
        path = shutil.which(name)
        if path is None:
            continue
        version = _run([path, "--version"]).stdout.splitlines()[:1]
        arch = next((a for a in ARCH_FLAGS if _compiles(path, a)), None)
        if arch is None:
            continue
        return Compiler(path, version[0] if version else "", arch, _compiles(path, arch + OPENMP_FLAGS))
    return None


_PROBE = "#include <math.h>\nint probe(double x) { return (int)sqrt(x); }\n"


def _compiles(path: str, flags: tuple[str, ...]) -> bool:
    with tempfile.TemporaryDirectory(prefix="hexsitl-probe-") as tmp:
        src = Path(tmp) / "probe.c"
        src.write_text(_PROBE)
        res = _run([path, *BASE_FLAGS, *flags, "-o", str(Path(tmp) / "probe.so"), str(src)])
        return res.returncode == 0


def _run(cmd):
    try:
        return subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return subprocess.CompletedProcess(cmd, 1, "", str(exc))


def machine_id() -> str:
    """Processor identity for the cache key: architecture, model name and feature flags."""
    parts = [platform.machine(), platform.system()]
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        text = ""
    for key in ("model name", "flags", "Features", "CPU part"):
        line = next((ln for ln in text.splitlines() if ln.startswith(key)), "")
        parts.append(line.split(":", 1)[-1].strip())
    return "|".join(parts)


def build_key(source: str, compiler: Compiler, flags: tuple[str, ...]) -> str:
    """Hex digest of everything that determines the library built from `source`."""
    h = hashlib.sha256()
    for part in (source, compiler.path, compiler.version, " ".join(flags), machine_id()):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()


def build_library(source: str, name: str, *, extra_flags: tuple[str, ...] = (),
                  openmp: bool = True, compiler: Compiler | None = None) -> Path:
    """Path of the shared library built from `source`, compiling it only if not cached.

    Args:
        source: the C translation unit.
        name: a file-name stem (letters, digits, '_', '-').
        extra_flags: added after the standard flags (they enter the cache key).
        openmp: add -fopenmp when the compiler supports it (sources check `_OPENMP`).
    Raises:
        SimulationError: no compiler, or the compile failed (the message has the compiler's
            first error lines; the source is kept next to the cache for inspection).
    """
    compiler = compiler or find_compiler()
    if compiler is None:
        raise SimulationError("no C compiler found (install gcc, or set CC)")
    flags = compiler.flags(tuple(extra_flags), openmp)
    key = build_key(source, compiler, flags)[:20]
    folder = cache_dir()
    target = folder / f"{name}-{key}.so"
    if target.is_file():
        STATS.disk_hits += 1
        return target
    src = folder / f"{name}-{key}.c"
    fd, tmp = tempfile.mkstemp(prefix=f".{name}-{key}-", suffix=".so", dir=folder)
    os.close(fd)
    try:
        _write_atomic(src, source)
        res = _run([compiler.path, *flags, "-o", tmp, str(src), "-lm"])
        if res.returncode != 0:
            first = "\n".join((res.stderr or res.stdout).strip().splitlines()[:8])
            raise SimulationError(f"compiling {src} failed with {compiler.path}:\n{first}")
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    STATS.compiled += 1
    return target


def _write_atomic(path: Path, text: str):
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}-", dir=path.parent)
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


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
