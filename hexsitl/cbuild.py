"""One build path for every C library hexsitl compiles: the simulator, the env core and FMUs.

`build(name, files, flags)` compiles a set of source files into one shared library, caches it
on disk by content and returns its path; `load_library` loads a cached library once per process.

The cache lives in `platformdirs.user_cache_dir("hexsitl")/clib` (override with the environment
variable HEXSITL_CACHE_DIR). A library's file name carries a hash of everything that changes the
binary: the source files (names and text), the compiler's path and version, the flags and, for
builds with `-march=native`, the processor (model name and feature flags). For each key:

- `<name>-<key>.so` the library, moved into place with `os.replace` (never half-written);
- `<name>-<key>.src/` its sources, kept for inspection (also after a failed compile);
- `<name>-<key>.lock` a lock file: the process holding its `flock` is the only one compiling
  that key, so N processes that start cold at once compile it once (the others wait, then
  load the file the first one wrote);
- `.<name>-<key>.tmp-*` the work folder of a compile in progress. A compile that was killed
  leaves one behind; the next build of that key removes it (it holds the lock, so nobody else
  is using it), and `hexsitl cache clear` removes every unlocked one.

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
import shutil
import subprocess
import tempfile
from collections.abc import Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from functools import cache
from pathlib import Path

from hexsitl.errors import SimulationError

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: os.replace alone keeps loads safe
    _HAVE_FCNTL = False
else:
    _HAVE_FCNTL = True

#: flags for every native build: optimise, keep IEEE semantics except errno and trapping (which
#: would stop vectorisation of sqrt and selects), honour `#pragma omp simd` (no OpenMP runtime:
#: the C side's threads are hexsitl/csrc/pool.c), export only symbols marked visible
BASE_FLAGS = ("-O3", "-std=gnu11", "-fPIC", "-shared", "-fvisibility=hidden",
              "-fno-math-errno", "-fno-trapping-math", "-fopenmp-simd", "-pthread")
#: tried in order: the first that compiles a test program is used. Full-width AVX-512 (where
#: the processor has it) is about 15 % faster than gcc's default 256-bit preference here.
ARCH_FLAGS = (("-march=native", "-mprefer-vector-width=512"), ("-march=native",), ())
LIBRARY_SUFFIX = ".so"
SOURCES_SUFFIX = ".src"
LOCK_SUFFIX = ".lock"
WORK_MARK = ".tmp-"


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


@dataclass(frozen=True)
class Compiler:
    """A C compiler: path, version banner and the processor flags that work on this machine."""

    path: str
    version: str
    arch_flags: tuple[str, ...]

    def flags(self, extra: tuple[str, ...] = ()) -> tuple[str, ...]:
        """Flags of a native build (BASE_FLAGS, processor flags, then `extra`)."""
        return BASE_FLAGS + self.arch_flags + tuple(extra)


# ---- compiler -------------------------------------------------------------------------------
def compiler_disabled() -> bool:
    """Whether HEXSITL_NO_COMPILER asks hexsitl to compile nothing."""
    return os.environ.get("HEXSITL_NO_COMPILER", "").strip() not in ("", "0")


def find_compiler() -> Compiler | None:
    """The C compiler to use ($CC, gcc or cc), or None when there is none or it is disabled."""
    if compiler_disabled():
        return None
    return _probe_compiler(os.environ.get("CC", ""))


def no_compiler_reason() -> str:
    """Why `find_compiler` found nothing, for error messages."""
    if compiler_disabled():
        return "C compilation is disabled (HEXSITL_NO_COMPILER is set)"
    return "no C compiler found (install gcc, or set CC)"


@cache
def _probe_compiler(cc_env: str) -> Compiler | None:
    candidates = [cc_env] if cc_env else ["gcc", "cc"]
    for name in candidates:
        path = shutil.which(name)
        if path is None:
            continue
        version = _run([path, "--version"]).stdout.splitlines()[:1]
        arch = next((a for a in ARCH_FLAGS if _compiles(path, a)), None)
        if arch is not None:
            return Compiler(path, version[0] if version else "", arch)
    return None


_PROBE = "#include <math.h>\nint probe(double x) { return (int)sqrt(x); }\n"


def _compiles(path: str, flags: tuple[str, ...]) -> bool:
    with tempfile.TemporaryDirectory(prefix="hexsitl-probe-") as tmp:
        src = Path(tmp) / "probe.c"
        src.write_text(_PROBE)
        res = _run([path, *BASE_FLAGS, *flags, "-o", str(Path(tmp) / "probe.so"), str(src)])
        return res.returncode == 0


def _run(cmd, timeout: float = 300.0):
    try:
        return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return subprocess.CompletedProcess(cmd, 1, "", f"timed out after {timeout:.0f} s")
    except OSError as exc:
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


# ---- cache keys -----------------------------------------------------------------------------
def cache_dir() -> Path:
    """Folder of compiled libraries (created on demand)."""
    root = os.environ.get("HEXSITL_CACHE_DIR")
    if not root:
        import platformdirs

        root = platformdirs.user_cache_dir("hexsitl")
    path = Path(root) / "clib"
    path.mkdir(parents=True, exist_ok=True)
    return path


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


# ---- locking and leftovers ------------------------------------------------------------------
@contextmanager
def key_lock(folder: Path, stem: str, blocking: bool = True):
    """Hold the lock of one cache key; yields False (without holding it) when `blocking` is
    False and another process holds it. A lock file that `clear_cache` removed while this
    process waited is noticed (its inode changed) and the new one taken instead."""
    if not _HAVE_FCNTL:  # pragma: no cover
        yield True
        return
    path = folder / f"{stem}{LOCK_SUFFIX}"
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
        except BlockingIOError:
            os.close(fd)
            yield False
            return
        try:
            current = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            current = False
        if current:
            break
        os.close(fd)
    try:
        yield True
    finally:
        os.close(fd)


def _leftovers(folder: Path, stem: str) -> list[Path]:
    return sorted(folder.glob(f".{stem}{WORK_MARK}*"))


def _remove(path: Path):
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


# ---- building -------------------------------------------------------------------------------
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
    if compiler_disabled():
        raise SimulationError(no_compiler_reason())
    compiler = compiler or find_compiler()
    if compiler is None:
        raise SimulationError(no_compiler_reason())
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
        for old in _leftovers(folder, stem):  # a killed compile of this key
            _remove(old)
            STATS.cleaned += 1
        _compile(compiler, flags, files, c_files, folder, stem, timeout)
    STATS.compiled += 1
    return target


def _compile(compiler: Compiler, flags, files, c_files, folder: Path, stem: str, timeout: float):
    work = Path(tempfile.mkdtemp(prefix=f".{stem}{WORK_MARK}", dir=folder))
    kept = folder / f"{stem}{SOURCES_SUFFIX}"
    try:
        for fname, text in files.items():
            (work / fname).write_text(text)
        out = work / f"{stem}{LIBRARY_SUFFIX}"
        res = _run([compiler.path, *flags, f"-I{work}", "-o", str(out),
                    *(str(work / f) for f in c_files), "-lm"], timeout)
        if res.returncode != 0:
            _keep_sources(work, kept, files)
            first = "\n".join((res.stderr or res.stdout).strip().splitlines()[:8])
            raise SimulationError(f"compiling {kept / c_files[0]} failed with {compiler.path}:\n{first}")
        os.replace(out, folder / f"{stem}{LIBRARY_SUFFIX}")
        _keep_sources(work, kept, files)
    finally:
        _remove(work)


def _keep_sources(work: Path, kept: Path, files):
    _remove(kept)
    kept.mkdir(exist_ok=True)
    for fname in files:
        os.replace(work / fname, kept / fname)


def build_library(source: str, name: str, *, extra_flags: tuple[str, ...] = (),
                  compiler: Compiler | None = None) -> Path:
    """`build` of one C translation unit with the native flags plus `extra_flags`."""
    if compiler_disabled():
        raise SimulationError(no_compiler_reason())
    compiler = compiler or find_compiler()
    if compiler is None:
        raise SimulationError(no_compiler_reason())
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


# ---- seeing and clearing the cache ----------------------------------------------------------
@dataclass(frozen=True)
class CacheEntry:
    """One compiled library of the cache."""

    name: str       # the stem's name part, e.g. "step-realistic6"
    path: Path
    size: int       # bytes of the library and its kept sources
    modified: float


@dataclass(frozen=True)
class CacheInfo:
    """What the cache holds: libraries, leftovers of killed compiles and the bytes in all."""

    folder: Path
    entries: tuple[CacheEntry, ...]
    leftovers: tuple[Path, ...]
    total_bytes: int


def _size(path: Path) -> int:
    if path.is_dir():
        return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
    return path.stat().st_size if path.exists() else 0


def _stem_of(path: Path) -> str | None:
    """The cache key stem a file belongs to, or None for a file of another layout."""
    name = path.name
    if name.startswith("."):
        return name[1:name.index(WORK_MARK)] if WORK_MARK in name else None
    for suffix in (LIBRARY_SUFFIX, SOURCES_SUFFIX, LOCK_SUFFIX):
        if name.endswith(suffix):
            return name[:-len(suffix)]
    return None


@contextmanager
def _unlocked(folder: Path, stem: str | None):
    """True while no process compiles `stem` (holding its lock); None stems are always free."""
    if stem is None:
        yield True
        return
    with key_lock(folder, stem, blocking=False) as free:
        yield free


def cache_info() -> CacheInfo:
    """The libraries in the cache and the leftovers of compiles no process is running."""
    folder = cache_dir()
    entries, leftovers, total = [], [], 0
    for path in sorted(folder.iterdir()):
        size = _size(path)
        total += size
        if path.name.endswith(LIBRARY_SUFFIX) and not path.name.startswith("."):
            stem = _stem_of(path)
            assert stem is not None  # a library's name always holds its stem
            size += _size(folder / f"{stem}{SOURCES_SUFFIX}")
            entries.append(CacheEntry(stem.rsplit("-", 1)[0], path, size, path.stat().st_mtime))
        elif path.name.startswith("."):
            with _unlocked(folder, _stem_of(path)) as free:
                if free:
                    leftovers.append(path)
    return CacheInfo(folder, tuple(entries), tuple(leftovers), total)


def clear_cache() -> int:
    """Remove every library, kept source, leftover and lock whose key no process is compiling
    now; returns how many files or folders were removed. Libraries loaded by running processes
    stay usable (their mapping outlives the file)."""
    folder = cache_dir()
    removed = 0
    by_stem: dict[str | None, list[Path]] = {}
    for path in folder.iterdir():
        by_stem.setdefault(_stem_of(path), []).append(path)
    for stem, paths in by_stem.items():
        lock = None if stem is None else f"{stem}{LOCK_SUFFIX}"
        with _unlocked(folder, stem) as free:
            if not free:
                continue  # a compile of this key is running
            for path in paths:
                if path.name != lock:
                    _remove(path)
                    removed += 1
            if lock is not None:
                (folder / lock).unlink(missing_ok=True)  # while still held
    forget_loaded()
    return removed
