"""The numeric stack a solve ran on.

IPOPT finds a local minimum along its own path, and that path depends on the exact CasADi build
(its IPOPT and MUMPS) and, through the guess's arithmetic, on numpy: the same body, track and
hexsitl version gave 103 gates on figure8 with CasADi 3.8.1 and 108 with 3.8.2 (docs/optimal.md,
"Determinism"). A solve is bit-identical on one stack; an optimum, its cache key and a run's
records therefore name the stack they came from.
"""

from __future__ import annotations

import functools


@functools.cache
def _stack() -> tuple[tuple[str, str], ...]:
    import platform

    import casadi
    import numpy

    meta = getattr(casadi, "CasadiMeta", None)
    revision = str(meta.git_revision()) if meta is not None and hasattr(meta, "git_revision") else "unknown"
    return (("casadi", str(getattr(casadi, "__version__", "unknown"))), ("casadi_revision", revision),
            ("numpy", str(numpy.__version__)), ("machine", platform.machine()))


def solver_stack() -> dict[str, str]:
    """{"casadi": version, "casadi_revision": the build's git revision (two builds of one version, a
    wheel and a conda package, can link different IPOPT and MUMPS), "numpy": version, "machine": the
    CPU architecture} of this process (a new dict each call)."""
    return dict(_stack())


def same_stack(recorded: dict | None, here: dict) -> bool:
    """Whether a recorded stack is this one, compared on the keys it has (a record from before a key
    was kept is compared on the others); None (a record from before stacks were kept) matches."""
    return recorded is None or all(here.get(k) == v for k, v in recorded.items())
