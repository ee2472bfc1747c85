"""Lazy package attributes: names that import their module on first use (keeps imports light)."""

from __future__ import annotations

import importlib


def lazy_getattr(package: str, names: dict[str, str], namespace: dict):
    """A module-level `__getattr__` for `package`.

    Args:
        names: attribute -> "module" (attribute of the same name) or "module:attribute".
        namespace: the package's globals(); a loaded value is cached there.
    """

    def __getattr__(name):
        if name not in names:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        module, _, attr = names[name].partition(":")
        value = getattr(importlib.import_module(module), attr or name)
        namespace[name] = value
        return value

    return __getattr__
