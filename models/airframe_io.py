"""Airframe files: strict TOML reading and exact writing, bundled airframes by name."""

from __future__ import annotations

import math
import sys
from importlib import resources
from pathlib import Path

import numpy as np

from hexsitl import layout
from hexsitl.atomic import write_text
from hexsitl.errors import AirframeError, AirframeFileError
from hexsitl.models.genome import GENOME_HIGH, GENOME_LOW, MAX_ARMS, MIN_ARMS
from hexsitl.models.propellers import DEFAULT_PROPELLER, PROPELLERS

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

SCHEMA_VERSION = 1
TOP_KEYS = {"schema_version": True, "name": True, "propeller": False, "description": False,
            "allow_collisions": False, "arms": True}
ARM_KEYS = ("l", "psi_a", "theta_a", "psi_m", "theta_m", "spin")
SPINS = {"cw": 1.0, "ccw": 0.0}


def bundled_airframes() -> list[str]:
    """Names of the airframe files shipped with hexsitl."""
    folder = resources.files("hexsitl.models") / "airframes"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def resolve_airframe_path(name_or_path) -> Path:
    """A bundled name ("hexacopter") or a filesystem path to a .toml file."""
    text = str(name_or_path)
    candidate = Path(text)
    if candidate.suffix == ".toml" or candidate.exists() or "/" in text:
        if candidate.is_dir():
            hint = (" (a training folder: its body is airframe.toml in it)"
                    if (candidate / layout.AIRFRAME).is_file() else "")
            raise AirframeFileError(candidate, None, f"a folder, not an airframe file{hint}")
        if not candidate.is_file():
            raise AirframeFileError(candidate, None, "no such airframe file")
        return candidate
    resource = resources.files("hexsitl.models") / "airframes" / f"{text}.toml"
    if not resource.is_file():
        raise AirframeError(f"unknown airframe {text!r}: not a file and not one of {bundled_airframes()}")
    return Path(str(resource))


def load_airframe(name_or_path, allow_collisions: bool | None = None):
    """Read and validate an airframe file; every field is checked.

    Args:
        allow_collisions: override the file's `allow_collisions` flag (None keeps it).
    Raises:
        AirframeFileError naming the file, the field and the allowed values.
    """
    from hexsitl.models.airframe import Airframe

    path = resolve_airframe_path(name_or_path)
    try:
        data = tomllib.loads(path.read_bytes().decode("utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise AirframeFileError(path, None, f"not valid TOML ({exc})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise AirframeFileError(path, None, f"cannot read ({exc})") from None
    genome, propeller, name, allowed = _parse(path, data)
    if allow_collisions is not None:
        allowed = allow_collisions
    airframe = Airframe.from_genome(genome, propeller, name=name)
    if airframe.collisions and not allowed:
        pairs = ", ".join(f"{i}-{j}" for i, j in airframe.collisions)
        raise AirframeFileError(path, "arms", f"motor boxes collide (arms {pairs}); set "
                                "allow_collisions = true to load it anyway")
    return airframe


def _parse(path, data: dict):
    for key in data:
        if key not in TOP_KEYS:
            raise AirframeFileError(path, key, f"unknown key; allowed keys: {sorted(TOP_KEYS)}")
    for key, required in TOP_KEYS.items():
        if required and key not in data:
            raise AirframeFileError(path, key, "missing required key")
    version = data["schema_version"]
    if type(version) is not int or version != SCHEMA_VERSION:
        raise AirframeFileError(path, "schema_version", f"must be the integer {SCHEMA_VERSION}, got {version!r}")
    name = data["name"]
    if not isinstance(name, str) or not name:
        raise AirframeFileError(path, "name", "must be a non-empty string")
    propeller = data.get("propeller", DEFAULT_PROPELLER)
    if not isinstance(propeller, str) or propeller not in PROPELLERS:
        raise AirframeFileError(path, "propeller", f"must be one of {sorted(PROPELLERS)}, got {propeller!r}")
    if "description" in data and not isinstance(data["description"], str):
        raise AirframeFileError(path, "description", "must be a string")
    allowed = data.get("allow_collisions", False)
    if not isinstance(allowed, bool):
        raise AirframeFileError(path, "allow_collisions", "must be true or false")
    arms = data["arms"]
    if not isinstance(arms, list) or not all(isinstance(a, dict) for a in arms):
        raise AirframeFileError(path, "arms", "must be an array of tables ([[arms]])")
    if not MIN_ARMS <= len(arms) <= MAX_ARMS:
        raise AirframeFileError(path, "arms", f"must have {MIN_ARMS}..{MAX_ARMS} arms, got {len(arms)}")
    genome = np.array([_parse_arm(path, k, arm) for k, arm in enumerate(arms)])
    return genome, propeller, name, allowed


def _parse_arm(path, k: int, arm: dict) -> list[float]:
    for key in arm:
        if key not in ARM_KEYS:
            raise AirframeFileError(path, f"arms[{k}].{key}", f"unknown key; allowed keys: {list(ARM_KEYS)}")
    row = []
    for col, key in enumerate(ARM_KEYS):
        where = f"arms[{k}].{key}"
        if key not in arm:
            raise AirframeFileError(path, where, "missing required key")
        value = arm[key]
        if key == "spin":
            if not isinstance(value, str) or value not in SPINS:
                raise AirframeFileError(path, where, f"must be \"cw\" or \"ccw\", got {value!r}")
            row.append(SPINS[value])
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise AirframeFileError(path, where, f"must be a number, got {type(value).__name__}")
        value = float(value)
        lo, hi = GENOME_LOW[col], GENOME_HIGH[col]
        unit = "m" if key == "l" else "rad"
        if not math.isfinite(value):
            raise AirframeFileError(path, where, f"must be finite, allowed range [{lo:g}, {hi:g}] {unit}")
        if not lo <= value <= hi:
            raise AirframeFileError(path, where,
                                    f"{value:g} {unit} is outside the allowed range [{lo:g}, {hi:g}] {unit}")
        row.append(value)
    return row


def airframe_to_toml(airframe, description: str | None = None) -> str:
    """TOML text of an airframe; floats are written with repr, so reading back is exact."""
    lines = [f"schema_version = {SCHEMA_VERSION}", f"name = {_q(airframe.name)}",
             f"propeller = {_q(airframe.propeller.name)}"]
    if description:
        lines.append(f"description = {_q(description)}")
    if airframe.collisions:
        lines.append("allow_collisions = true")
    lines.append("# per arm: l arm length (m), psi_a arm yaw, theta_a arm elevation, psi_m motor-axis")
    lines.append("# azimuth, theta_m motor-axis tilt (rad, body FRD), spin \"cw\" | \"ccw\"")
    for row in airframe.genome:
        lines.append("")
        lines.append("[[arms]]")
        for key, value in zip(ARM_KEYS[:5], row[:5]):
            lines.append(f"{key} = {float(value)!r}")
        lines.append(f"spin = {_q('cw' if row[5] > 0.5 else 'ccw')}")
    return "\n".join(lines) + "\n"


def save_airframe(airframe, path, description: str | None = None) -> Path:
    """Write `airframe` to `path` as TOML atomically (parent folders created); returns the path."""
    return write_text(path, airframe_to_toml(airframe, description))


def _q(text: str) -> str:
    """A TOML basic string (quotes, backslashes and control characters escaped)."""
    import tomli_w

    return tomli_w.dumps({"v": text})[4:].rstrip("\n")
