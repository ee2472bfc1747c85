"""PX4 control-allocation parameters (CA_*) of an airframe: a QGroundControl .params file or an airframe script.

PX4's control allocator (ActuatorEffectivenessRotors) takes, per rotor n (numbered from 0):
position CA_ROTORn_PX/PY/PZ (m, FRD, relative to the CG), thrust axis CA_ROTORn_AX/AY/AZ,
thrust coefficient CA_ROTORn_CT (thrust = CT u^2) and moment ratio CA_ROTORn_KM (reaction
moment = KM thrust, positive for counter-clockwise rotors). It builds each rotor's column of the
effectiveness matrix, per unit of u^2, as force = CT a and moment = CT (p x a) - CT KM a.
With hexsitl's normalised thrust U = (omega / omega_max)^2 that column equals the airframe's
allocation column when CT = k_f omega_max^2 and KM = -s k_m / k_f (s = +1 clockwise).

QGroundControl reads a .params file line by line: lines starting with '#' are comments, every
other line is `vehicle_id<TAB>component_id<TAB>NAME<TAB>VALUE<TAB>MAV_PARAM_TYPE`; the vehicle id
must match the connected vehicle and the type must match the parameter's (6 = INT32 for
CA_AIRFRAME and CA_ROTOR_COUNT, 9 = REAL32 for the rest).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hexsitl.enums import ParseEnum
from hexsitl.errors import ConfigError, ExportError, FileFormatError
from hexsitl.models.airframe import Airframe

#: MAVLink MAV_PARAM_TYPE values used by the CA_* parameters
MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9
#: CA_AIRFRAME value of a multirotor
CA_AIRFRAME_MULTIROTOR = 0
#: rotors PX4's allocator accepts (CA_ROTOR0 .. CA_ROTOR11)
PX4_MAX_ROTORS = 12
#: values below this magnitude (round-off of cos(pi/2) and of the CG) are written as 0
ZERO_BELOW = 1e-12


class Px4Format(ParseEnum, what="PX4 format"):
    """Output format: QGroundControl parameter file, or PX4 airframe script lines."""

    PARAMS = "params"
    SCRIPT = "script"
    default = "params"


@dataclass(frozen=True)
class Px4Config:
    """How the PX4 parameters are written.

    Attributes:
        format: `params` (QGroundControl .params, tab separated) or `script` (lines
            `param set-default NAME VALUE` for a PX4 airframe file in ROMFS/init.d).
        vehicle_id: MAVLink system id written in the first column of a .params file; QGC refuses
            a file whose id differs from the connected vehicle's.
        component_id: MAVLink component id (1 = autopilot).
        force: write the file even for a body that cannot hover (not flyable by PX4).
    """

    format: Px4Format = Px4Format.PARAMS
    vehicle_id: int = 1
    component_id: int = 1
    force: bool = False

    def __post_init__(self):
        object.__setattr__(self, "format", Px4Format.parse(self.format))
        for key in ("vehicle_id", "component_id"):
            value = getattr(self, key)
            if int(value) != value or not 1 <= value <= 255:
                raise ConfigError(f"{key} must be an integer in 1..255, got {value}")


@dataclass(frozen=True)
class Px4Param:
    """One PX4 parameter: name, value and MAV_PARAM_TYPE (6 INT32, 9 REAL32)."""

    name: str
    value: float
    type: int

    def text(self) -> str:
        """The value as written: an integer, or 9 significant digits (exact for float32)."""
        if self.type == MAV_PARAM_TYPE_INT32:
            return str(int(self.value))
        v = 0.0 if abs(self.value) < ZERO_BELOW else float(self.value)
        return f"{v:.9g}"


@dataclass(frozen=True)
class Px4Export:
    """What `export_px4` wrote.

    Attributes:
        path: the file.
        params: the parameters, in file order.
        feasible: whether the body passed the (free-attitude) hover test.
        thrust_to_weight: torque-balanced thrust-to-weight ratio of the hover test.
        warnings: messages for the user (e.g. an infeasible body exported with force).
    """

    path: Path
    params: tuple
    feasible: bool
    thrust_to_weight: float
    warnings: tuple = ()


def rotor_table(airframe: Airframe) -> dict:
    """Per-rotor PX4 geometry of a body.

    Returns:
        dict with position (n, 3) m FRD relative to the CG, axis (n, 3) unit thrust axes,
        ct (n,) N per unit u^2 and km (n,) m (reaction moment per unit thrust, + for ccw).
    """
    prop = airframe.propeller
    n = airframe.n_rotors
    return {
        "position": np.asarray(airframe.motor_positions) - np.asarray(airframe.cg),
        "axis": np.asarray(airframe.motor_axes),
        "ct": np.full(n, prop.k_f * prop.omega_max**2),
        "km": -np.asarray(airframe.spin) * prop.k_m / prop.k_f,
    }


def px4_parameters(airframe: Airframe) -> tuple[Px4Param, ...]:
    """CA_AIRFRAME, CA_ROTOR_COUNT and CA_ROTORn_PX/PY/PZ/AX/AY/AZ/CT/KM of a body, in order.

    Raises:
        ExportError: more rotors than PX4 supports.
    """
    n = airframe.n_rotors
    if n > PX4_MAX_ROTORS:
        raise ExportError(f"PX4 supports at most {PX4_MAX_ROTORS} rotors, body has {n}")
    table = rotor_table(airframe)
    params = [Px4Param("CA_AIRFRAME", CA_AIRFRAME_MULTIROTOR, MAV_PARAM_TYPE_INT32),
              Px4Param("CA_ROTOR_COUNT", n, MAV_PARAM_TYPE_INT32)]
    for i in range(n):
        values = dict(zip(("PX", "PY", "PZ"), table["position"][i]))
        values.update(zip(("AX", "AY", "AZ"), table["axis"][i]))
        values.update(CT=table["ct"][i], KM=table["km"][i])
        params += [Px4Param(f"CA_ROTOR{i}_{key}", float(v), MAV_PARAM_TYPE_REAL32)
                   for key, v in values.items()]
    return tuple(params)


def _summary(airframe: Airframe, feasible: bool, ratio: float) -> list[str]:
    spins = " ".join("cw" if s > 0 else "ccw" for s in airframe.spin)
    return [f"hexsitl airframe '{airframe.name}': {airframe.n_rotors} rotors, "
            f"mass {airframe.mass:.4f} kg, propeller {airframe.propeller.name}",
            f"spin by rotor index: {spins}",
            f"hover test (free attitude): {'feasible' if feasible else 'NOT FEASIBLE'}, "
            f"torque-balanced thrust-to-weight {ratio:.3f}",
            "positions FRD relative to the CG (m); KM > 0 counter-clockwise"]


def format_params(params, config: Px4Config = Px4Config(), comments=()) -> str:
    """Text of a QGroundControl .params file (header, comments, one tab-separated line each)."""
    lines = [f"# Onboard parameters for Vehicle {config.vehicle_id}", "#",
             "# Stack: PX4 Pro", "# Vehicle: Multi-Rotor"]
    lines += [f"# {c}" for c in comments]
    lines += ["#", "# Vehicle-Id Component-Id Name Value Type"]
    lines += [f"{config.vehicle_id}\t{config.component_id}\t{p.name}\t{p.text()}\t{p.type}"
              for p in params]
    return "\n".join(lines) + "\n"


def format_script(params, comments=()) -> str:
    """Lines for a PX4 airframe script: `param set-default NAME VALUE` (defaults, user may override)."""
    lines = ["#!/bin/sh", "# PX4 airframe parameters written by hexsitl"]
    lines += [f"# {c}" for c in comments]
    lines += [f"param set-default {p.name} {p.text()}" for p in params]
    return "\n".join(lines) + "\n"


def read_params_file(path) -> dict[str, tuple[float, int]]:
    """Parse a QGroundControl .params file the way QGC does.

    Returns:
        {name: (value, mav_param_type)} for every non-comment line.
    Raises:
        FileFormatError: a line without 5 tab-separated fields, or a non-numeric field.
    """
    path = Path(path)
    out = {}
    for k, line in enumerate(path.read_text().splitlines(), start=1):
        if line.startswith("#") or not line.strip():
            continue
        fields = line.split("\t")
        if len(fields) != 5:
            raise FileFormatError(path, f"line {k}", f"expected 5 tab-separated fields, got {len(fields)}")
        try:
            value, ptype = float(fields[3]), int(fields[4])
            int(fields[0]), int(fields[1])
        except ValueError:
            raise FileFormatError(path, f"line {k}", f"non-numeric field in {line!r}") from None
        if not math.isfinite(value):
            raise FileFormatError(path, f"line {k}", f"{fields[2]} is not finite")
        out[fields[2]] = (value, ptype)
    return out


def export_px4(airframe: Airframe, path, config: Px4Config = Px4Config(), *,
               hover_result=None) -> Px4Export:
    """Write the PX4 allocation parameters of a hover-feasible body.

    Args:
        airframe: the body.
        path: output file (.params or a script).
        config: format, ids and `force`.
        hover_result: a precomputed free-attitude `HoverResult` (computed when None).
    Raises:
        ExportError: the body cannot hover and `config.force` is off, or too many rotors.
    """
    if hover_result is None:
        from hexsitl.models.hover import hover

        hover_result = hover(airframe, mode="free")
    feasible = bool(hover_result.feasible)
    ratio = float(hover_result.thrust_to_weight)
    warnings = ()
    if not feasible:
        problem = (f"body '{airframe.name}' cannot hover (torque-balanced thrust-to-weight "
                   f"{ratio:.3f} < 1 or no zero-moment command)")
        if not config.force:
            raise ExportError(problem + "; PX4 could not fly it (use --force to write anyway)")
        warnings = (problem + "; written anyway (--force)",)
    params = px4_parameters(airframe)
    comments = _summary(airframe, feasible, ratio)
    text = (format_params(params, config, comments) if config.format is Px4Format.PARAMS
            else format_script(params, comments))
    path = Path(path)
    try:
        path.write_text(text)
    except OSError as exc:
        raise ExportError(f"cannot write {path}: {exc.strerror}") from None
    return Px4Export(path, params, feasible, ratio, warnings)


__all__ = ["Px4Config", "Px4Export", "Px4Format", "Px4Param", "export_px4", "format_params",
           "format_script", "px4_parameters", "read_params_file", "rotor_table"]
