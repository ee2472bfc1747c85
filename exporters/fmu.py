"""Export a body's flight dynamics as an FMI 2.0 FMU (Co-Simulation and/or Model Exchange) for other simulators.

The FMU is a zip holding modelDescription.xml, binaries/linux64/<modelIdentifier>.so (compiled
here with gcc), the C sources under sources/ (so it can be rebuilt for another platform) and,
under resources/, the airframe and physics settings it was made from. What it computes and
exposes is described in `hexsitl.exporters.fmu_model`; the C API is `exporters/c/hexsitl_fmi2*`.
"""

from __future__ import annotations

import hashlib
import io
import json
import platform
import re
import sys
import tempfile
import uuid
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import tomli_w

from hexsitl.enums import ParseEnum
from hexsitl.errors import ConfigError, ExportError
from hexsitl.exporters.fmu_build import (
    FmuSources,
    check_exports,
    compile_binary,
    generate_sources,
    wrapper_sources,
)
from hexsitl.exporters.fmu_model import build_layout, fmu_functions
from hexsitl.exporters.fmu_xml import DescriptionInfo, model_description
from hexsitl.models.airframe import Airframe
from hexsitl.models.dynamics import PhysicsConfig

_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
#: fixed timestamp of every zip entry, so that the same export gives the same bytes
_ZIP_TIME = (2024, 1, 1, 0, 0, 0)


class FmuKind(ParseEnum, what="FMU kind"):
    """Which FMI interfaces the FMU carries."""

    CS = "cs"
    ME = "me"
    BOTH = "both"
    default = "cs"


    @property
    def co_simulation(self) -> bool:
        return self is not FmuKind.ME

    @property
    def model_exchange(self) -> bool:
        return self is not FmuKind.CS


@dataclass(frozen=True)
class FmuConfig:
    """What FMU to build.

    Attributes:
        kind: cs (Co-Simulation), me (Model Exchange) or both in one FMU.
        physics: the simulation settings (physics, dt, substeps, inertia clamp, motor tau,
            drag); Co-Simulation steps with the config's dt and substeps.
        model_identifier: C identifier naming the binary; default `hexsitl_<body name>`.
        stop_time: DefaultExperiment stop time (s).
    """

    kind: FmuKind = FmuKind.CS
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    model_identifier: str | None = None
    stop_time: float = 5.0

    def __post_init__(self):
        object.__setattr__(self, "kind", FmuKind.parse(self.kind))
        if not isinstance(self.physics, PhysicsConfig):
            raise ConfigError(f"physics must be a PhysicsConfig, got {type(self.physics).__name__}")
        if self.model_identifier is not None and not _IDENTIFIER.match(self.model_identifier):
            raise ConfigError(f"model identifier {self.model_identifier!r} is not a C identifier")
        if not self.stop_time > 0:
            raise ConfigError(f"stop_time must be positive, got {self.stop_time}")

    def identifier_for(self, airframe: Airframe) -> str:
        if self.model_identifier is not None:
            return self.model_identifier
        return "hexsitl_" + (re.sub(r"[^A-Za-z0-9_]", "_", airframe.name) or "body")


@dataclass(frozen=True)
class FmuExport:
    """What `export_fmu` wrote.

    Attributes:
        path: the .fmu file. model_identifier, guid: as in its modelDescription.
        variables: names of all FMI variables, index = value reference.
        feasible: whether the body passed the free-attitude hover test.
        warnings: messages for the user (an infeasible body is exported with a warning).
    """

    path: Path
    model_identifier: str
    guid: str
    variables: tuple
    feasible: bool
    warnings: tuple = ()


def platform_folder() -> tuple[str, str]:
    """(binaries/ sub-folder, library suffix) for this machine; only linux64 is built."""
    if sys.platform.startswith("linux") and platform.machine() in ("x86_64", "AMD64"):
        return "linux64", ".so"
    raise ExportError(f"FMU binaries can be built on linux x86_64 only, not {sys.platform} "
                      f"{platform.machine()}")


def _digest(airframe: Airframe, config: FmuConfig, identifier: str) -> str:
    from hexsitl import __version__

    facts = {"genome": airframe.genome.tolist(), "propeller": airframe.propeller.name,
             "name": airframe.name, "physics": config.physics.to_dict(), "kind": config.kind.value,
             "identifier": identifier, "version": __version__, "wrapper": wrapper_sources()}
    return hashlib.sha256(json.dumps(facts, sort_keys=True).encode()).hexdigest()


def build_sources(airframe: Airframe, config: FmuConfig = FmuConfig()):
    """Everything of the FMU except the binary: (layout, sources, DescriptionInfo, xml text)."""
    from hexsitl import __version__

    identifier = config.identifier_for(airframe)
    digest = _digest(airframe, config, identifier)
    prefix, guid = f"hexsitl_{digest[:12]}_", "{" + str(uuid.UUID(digest[:32])) + "}"
    kind, phys = config.kind, config.physics
    layout = build_layout(airframe, phys, kind.model_exchange)
    functions = fmu_functions(phys, airframe.n_rotors, prefix)
    sources = generate_sources(functions, layout, phys, prefix, guid, kind.co_simulation,
                               kind.model_exchange)
    info = DescriptionInfo(
        model_identifier=identifier, model_name=f"hexsitl {airframe.name}",
        description=(f"{phys.physics.value} flight dynamics of the {airframe.n_rotors}-rotor body "
                     f"'{airframe.name}' (NED world, FRD body), step {phys.dt} s "
                     f"({phys.substeps} substep(s)), generated by hexsitl"),
        guid=guid, version=__version__, co_simulation=kind.co_simulation,
        model_exchange=kind.model_exchange, dt=phys.dt, sources=tuple(sources.files),
        stop_time=config.stop_time)
    return layout, sources, info, model_description(layout, info)


def _resources(airframe: Airframe, config: FmuConfig) -> dict[str, bytes]:
    with tempfile.TemporaryDirectory(prefix="hexsitl_res_") as tmp:
        body = airframe.save(Path(tmp) / "airframe.toml").read_bytes()
    physics = {k: v for k, v in config.physics.to_dict().items() if v is not None}
    settings = {"kind": config.kind.value, "physics": physics}
    return {"resources/airframe.toml": body, "resources/fmu.toml": tomli_w.dumps(settings).encode()}


def _write_zip(path: Path, entries: dict[str, bytes]) -> None:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in entries.items():
            info = zipfile.ZipInfo(name, date_time=_ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, data)
    try:
        path.write_bytes(buffer.getvalue())
    except OSError as exc:
        raise ExportError(f"cannot write {path}: {exc.strerror}") from None


def export_fmu(airframe: Airframe, path, config: FmuConfig = FmuConfig(), *,
               hover_result=None) -> FmuExport:
    """Build the FMU of `airframe` and write it to `path` (.fmu).

    Args:
        airframe: the body.
        path: output file.
        config: interfaces, physics settings, model identifier.
        hover_result: a precomputed free-attitude HoverResult (computed when None). A body that
            cannot hover is still exported, with a warning in the result.
    Raises:
        ExportError: no C compiler, a compile failure, an unsupported platform, an unwritable path.
    """
    if hover_result is None:
        from hexsitl.models.hover import hover

        hover_result = hover(airframe, mode="free")
    warnings = ()
    if not hover_result.feasible:
        warnings = (f"body '{airframe.name}' cannot hover (torque-balanced thrust-to-weight "
                    f"{hover_result.thrust_to_weight:.3f}); the FMU simulates it anyway",)
    folder, suffix = platform_folder()
    layout, sources, info, xml = build_sources(airframe, config)
    path = Path(path)
    with tempfile.TemporaryDirectory(prefix="hexsitl_bin_") as tmp:
        library = compile_binary(sources, Path(tmp) / f"{info.model_identifier}{suffix}")
        check_exports(library, sources.prefix)
        entries = {"modelDescription.xml": xml.encode(),
                   f"binaries/{folder}/{info.model_identifier}{suffix}": library.read_bytes()}
    entries.update({f"sources/{name}": text.encode() for name, text in sources.files.items()})
    entries.update(_resources(airframe, config))
    _write_zip(path, entries)
    return FmuExport(path, info.model_identifier, info.guid,
                     tuple(v.name for v in layout.variables), bool(hover_result.feasible), warnings)


__all__ = ["FmuConfig", "FmuExport", "FmuKind", "FmuSources", "build_sources", "export_fmu",
           "platform_folder"]
