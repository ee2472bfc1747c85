"""Choose the env core once at construction: the compiled C core when available, else numpy."""

from __future__ import annotations

from enum import Enum

from hexsitl.env.config import EnvConfig
from hexsitl.errors import ConfigError


class CoreBackend(str, Enum):
    AUTO = "auto"
    COMPILED = "compiled"
    NUMPY = "numpy"


def resolve_inputs(airframe, track):
    """Accept names/paths or objects for the airframe and the track."""
    from hexsitl.models.airframe import Airframe
    from hexsitl.tracks import Track

    if not isinstance(airframe, (Airframe, list, tuple)):
        airframe = Airframe.load(airframe)
    if not isinstance(track, Track):
        track = Track.load(track)
    return airframe, track


def make_core(airframes, track, config: EnvConfig = EnvConfig(), n_envs: int = 1, seed: int = 0,
              threads: int = 1, backend: str | CoreBackend = CoreBackend.AUTO):
    """A batched racing core (see hexsitl.env.core.NumpyRaceCore for the interface)."""
    backend = CoreBackend(backend)
    airframes, track = resolve_inputs(airframes, track)
    if backend in (CoreBackend.AUTO, CoreBackend.COMPILED):
        try:
            from hexsitl.env.ccore import CompiledRaceCore
        except ImportError:
            if backend is CoreBackend.COMPILED:
                raise ConfigError("the compiled env core is not available") from None
        else:
            return CompiledRaceCore(airframes, track, config, n_envs=n_envs, seed=seed, threads=threads)
    from hexsitl.env.core import NumpyRaceCore

    return NumpyRaceCore(airframes, track, config, n_envs=n_envs, seed=seed, threads=threads)
