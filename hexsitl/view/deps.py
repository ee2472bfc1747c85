"""viser, the optional 3-D view dependency: imported only when a view is built, with a message naming the extra."""

from __future__ import annotations

from types import ModuleType

from hexsitl.errors import ConfigError

EXTRA_HINT = "pip install 'hexsitl[view]'"


def require_viser() -> ModuleType:
    """The viser module, or ConfigError saying how to install it (the `view` extra)."""
    try:
        import viser
    except ImportError as exc:
        raise ConfigError(f"the 3-D view needs viser ({exc}); install the view extra: {EXTRA_HINT}") from None
    return viser
