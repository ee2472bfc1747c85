"""hexsitl: evolve unconventional multirotor bodies, learn their controllers, take both into real flight stacks.

Top-level names load lazily so `import hexsitl` stays light:
`from hexsitl import Airframe, hover, Simulator`.
"""

from __future__ import annotations

from hexsitl.lazy import lazy_getattr

__version__ = "0.2.0"  # the one place the version is written (pyproject reads it)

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


__getattr__ = lazy_getattr("hexsitl", _LAZY, globals())
