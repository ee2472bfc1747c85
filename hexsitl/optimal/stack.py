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
def solver_stack() -> dict[str, str]:
    """{"casadi": version, "numpy": version} of this process."""
    import casadi
    import numpy

    return {"casadi": str(getattr(casadi, "__version__", "unknown")), "numpy": str(numpy.__version__)}
