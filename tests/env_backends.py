"""The env-core backends tests parametrise over: numpy always, compiled where it can be built."""

import pytest


def _compiled_available() -> bool:
    try:
        import hexsitl.env.ccore  # noqa: F401
    except ImportError:
        return False
    return True


BACKENDS = ["numpy", pytest.param("compiled", marks=pytest.mark.skipif(
    not _compiled_available(), reason="the compiled env core is not available"))]
