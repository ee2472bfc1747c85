"""hexsitl: evolve unconventional multirotor bodies, learn their controllers, take both into real flight stacks.

Top-level names load lazily so `import hexsitl` stays light:
`from hexsitl import Airframe, hover, Simulator`.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_LAZY = {
    "Airframe": "hexsitl.models.airframe:Airframe",
    "hover": "hexsitl.models.hover:hover",
    "HoverResult": "hexsitl.models.hover:HoverResult",
    "Simulator": "hexsitl.simulator:Simulator",
    "PhysicsConfig": "hexsitl.models.dynamics:PhysicsConfig",
    "Physics": "hexsitl.models.dynamics:Physics",
    "Track": "hexsitl.tracks:Track",
    "HexsitlError": "hexsitl.errors:HexsitlError",
}

__all__ = sorted(_LAZY) + ["__version__"]


def __getattr__(name):
    if name in _LAZY:
        module, attr = _LAZY[name].split(":")
        value = getattr(importlib.import_module(module), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'hexsitl' has no attribute {name!r}")
