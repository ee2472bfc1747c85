"""The C compiler hexsitl builds with: which one, its version, the flags that work on this machine.

`find_compiler` returns $CC, else gcc, else cc (the first that compiles a test program), probed
once per process, or None when there is none. HEXSITL_NO_COMPILER=1 makes it report no compiler
for every library (`hexsitl.cbuild.build` then refuses with `no_compiler_reason`).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from functools import cache
from pathlib import Path

#: flags for every native build: optimise, keep IEEE semantics except errno and trapping (which
#: would stop vectorisation of sqrt and selects), honour `#pragma omp simd` (no OpenMP runtime:
#: the C side's threads are hexsitl/csrc/pool.c), export only symbols marked visible
BASE_FLAGS = ("-O3", "-std=gnu11", "-fPIC", "-shared", "-fvisibility=hidden",
              "-fno-math-errno", "-fno-trapping-math", "-fopenmp-simd", "-pthread")
#: tried in order: the first that compiles a test program is used. Full-width AVX-512 (where
#: the processor has it) is about 15 % faster than gcc's default 256-bit preference here.
ARCH_FLAGS = (("-march=native", "-mprefer-vector-width=512"), ("-march=native",), ())


@dataclass(frozen=True)
class Compiler:
    """A C compiler: path, version banner and the processor flags that work on this machine."""

    path: str
    version: str
    arch_flags: tuple[str, ...]

    def flags(self, extra: tuple[str, ...] = ()) -> tuple[str, ...]:
        """Flags of a native build (BASE_FLAGS, processor flags, then `extra`)."""
        return BASE_FLAGS + self.arch_flags + tuple(extra)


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
        version = run_command([path, "--version"]).stdout.splitlines()[:1]
        arch = next((a for a in ARCH_FLAGS if _compiles(path, a)), None)
        if arch is not None:
            return Compiler(path, version[0] if version else "", arch)
    return None


_PROBE = "#include <math.h>\nint probe(double x) { return (int)sqrt(x); }\n"


def _compiles(path: str, flags: tuple[str, ...]) -> bool:
    with tempfile.TemporaryDirectory(prefix="hexsitl-probe-") as tmp:
        src = Path(tmp) / "probe.c"
        src.write_text(_PROBE)
        res = run_command([path, *BASE_FLAGS, *flags, "-o", str(Path(tmp) / "probe.so"), str(src)])
        return res.returncode == 0


def run_command(cmd, timeout: float = 300.0):
    """subprocess.run with captured text output; a timeout or a missing program is a failed
    CompletedProcess (return code 1, the reason in stderr), never an exception."""
    try:
        return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return subprocess.CompletedProcess(cmd, 1, "", f"timed out after {timeout:.0f} s")
    except OSError as exc:
        return subprocess.CompletedProcess(cmd, 1, "", str(exc))
