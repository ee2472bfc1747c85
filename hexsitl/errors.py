"""Exception hierarchy of hexsitl: every error the library raises on purpose derives from HexsitlError."""

from __future__ import annotations


class HexsitlError(Exception):
    """Base class of all hexsitl errors. The CLI prints these as one line and exits with status 2."""


class ConfigError(HexsitlError):
    """An invalid combination of settings, detected at construction."""


class OutputError(ConfigError):
    """An output path that cannot be written, or whose writing would destroy what is there."""


class FileFormatError(HexsitlError):
    """A malformed input file (airframe, track, run store, ONNX, ...).

    The message names the file, the field and what was expected.
    """

    def __init__(self, path, field: str | None, problem: str):
        self.path = str(path) if path is not None else "<memory>"
        self.field = field
        self.problem = problem
        where = f"{self.path}: {field}: " if field else f"{self.path}: "
        super().__init__(where + problem)


class ConfigFileError(FileFormatError, ConfigError):
    """A config file (evolution, training, comparison) whose keys or values are not a valid config."""


class AirframeError(HexsitlError):
    """An airframe that cannot be built (bad genome, colliding motors, ...)."""


class AirframeFileError(FileFormatError, AirframeError):
    """A malformed airframe file."""


class TrackError(HexsitlError):
    """An invalid track."""


class TrackFileError(FileFormatError, TrackError):
    """A malformed track file."""


class HoverError(HexsitlError):
    """A body that cannot hover where hovering is required."""


class SimulationError(HexsitlError):
    """Failure to build or run the simulator (compiler, shapes, ...)."""


class TrainingError(HexsitlError):
    """Invalid training setup or missing training artefacts."""


class RunStoreError(HexsitlError):
    """A corrupted, foreign or incompatible run store."""


class ExportError(HexsitlError):
    """An export that cannot be made (untrained run, infeasible body, ...)."""


class SitlError(HexsitlError):
    """A MAVLink SITL vehicle that cannot start."""


class MissingExtraError(HexsitlError, ImportError):
    """An optional dependency is not installed; the message names the extra to install."""

    def __init__(self, package: str, extra: str):
        super().__init__(
            f"this feature needs the '{package}' package: pip install 'hexsitl[{extra}]'"
        )


def require(module: str, extra: str):
    """Import an optional dependency lazily, raising MissingExtraError naming the extra."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise MissingExtraError(module.split(".")[0], extra) from exc
