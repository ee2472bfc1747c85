"""What an exported FMU computes and exposes: its CasADi functions and its table of FMI variables.

Everything the FMU computes is composed from the one CasADi model (`models/dynamics.py`):

- step(x, u, p, w) -> x_next: `discrete_step(config, n)` (the config's dt and substeps: RK4 in
  realistic, explicit Euler in paper physics). Wind w (NED, m/s, constant over the step) enters
  by a Galilean change of frame: the step is taken in a frame moving with the air (velocity
  v - w, where the still-air dynamics apply unchanged, rotor drag then acting on the airspeed),
  and the result is moved back (v + w, position + w dt). For constant wind this is exactly the
  dynamics with drag on v - w; with w = 0 it is bit-equal to `discrete_step`.
- deriv(x, u, p, w) -> xdot: `continuous_dynamics` at the airspeed, position rate = v (Model
  Exchange). The realistic quaternion is not renormalised by Model Exchange.
- outputs(x) -> y: the derived outputs; realistic: roll, pitch, yaw (ZYX) of the normalised
  quaternion; paper: the quaternion of the Euler angles, then n zeros (no rotor state).

Value references equal the 0-based position in the variable table, blocks in this order:
states (nx), derived outputs, motor commands u1..un, wind (realistic only), parameters,
state derivatives (Model Exchange only).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from hexsitl.models.airframe import Airframe
from hexsitl.models.dynamics import (
    ParamLayout,
    Physics,
    PhysicsConfig,
    continuous_dynamics,
    discrete_step,
    initial_state,
    param_vector,
    state_names,
)

_UNITS = {"x": "m", "y": "m", "z": "m", "vx": "m/s", "vy": "m/s", "vz": "m/s",
          "phi": "rad", "theta": "rad", "psi": "rad", "p": "rad/s", "q": "rad/s", "r": "rad/s",
          "qw": None, "qx": None, "qy": None, "qz": None}
_DESCRIPTIONS = {
    "x": "north position (NED)", "y": "east position (NED)", "z": "down position (NED)",
    "vx": "north velocity", "vy": "east velocity", "vz": "down velocity",
    "qw": "attitude quaternion w (body FRD to world NED)", "qx": "attitude quaternion x",
    "qy": "attitude quaternion y", "qz": "attitude quaternion z",
    "phi": "roll (ZYX Euler)", "theta": "pitch (ZYX Euler)", "psi": "yaw (ZYX Euler)",
    "p": "body roll rate (FRD)", "q": "body pitch rate (FRD)", "r": "body yaw rate (FRD)",
}
#: unit name -> SI base-unit exponents, for the modelDescription's UnitDefinitions
UNITS = {"m": {"m": 1}, "m/s": {"m": 1, "s": -1}, "m/s2": {"m": 1, "s": -2}, "rad": {"rad": 1},
         "rad/s": {"rad": 1, "s": -1}, "kg": {"kg": 1}, "kg.m2": {"kg": 1, "m": 2},
         "N": {"kg": 1, "m": 1, "s": -2}, "N.m": {"kg": 1, "m": 2, "s": -2}, "s": {"s": 1},
         "1/rad": {"rad": -1}, "1": {}}
WIND_NAMES = ("wind_n", "wind_e", "wind_d")
_ALLOC_ROWS = ("fx", "fy", "fz", "mx", "my", "mz")
#: exposed inertia entries -> (row, col) of the symmetric tensor (both halves are set)
_INERTIA = {"Ixx": (0, 0), "Iyy": (1, 1), "Izz": (2, 2), "Ixy": (0, 1), "Ixz": (0, 2), "Iyz": (1, 2)}


@dataclass(frozen=True)
class FmuVariable:
    """One FMI ScalarVariable (all are Real).

    Attributes:
        name, vr: name and value reference (= 0-based index in the table).
        causality: output | input | parameter | local. variability: continuous | fixed | constant.
        initial: exact | calculated | None (inputs). start: start value or None.
        unit, description, min, max: as in the modelDescription.
        derivative_of: vr of the state this variable is the derivative of (ME), else None.
        targets: parameter entries p[k] written by this variable (parameters only).
    """

    name: str
    vr: int
    causality: str
    variability: str
    initial: str | None
    start: float | None
    unit: str | None = None
    description: str = ""
    min: float | None = None
    max: float | None = None
    derivative_of: int | None = None
    targets: tuple = ()


@dataclass(frozen=True)
class FmuLayout:
    """The variable table and block offsets of one FMU.

    Attributes:
        variables: every variable, index = value reference.
        blocks: block name -> (first vr, count) for state, output, u, wind, param, deriv.
        nx, nu, np: sizes of x, u and the parameter vector p.
        p0: (np,) default parameter vector (`param_vector`). x0: (nx,) start state.
    """

    variables: tuple
    blocks: dict
    nx: int
    nu: int
    np: int
    p0: np.ndarray
    x0: np.ndarray

    def by_name(self) -> dict:
        return {v.name: v for v in self.variables}


def parameter_specs(physics: Physics, n: int) -> list[tuple]:
    """(name, p indices, unit, description) of the exposed physical parameters."""
    sl = ParamLayout(n).slices()
    specs = []
    for i in range(n):
        for r, row in enumerate(_ALLOC_ROWS):
            unit = "N" if row[0] == "f" else "N.m"
            what = "force" if row[0] == "f" else "moment about the CG"
            specs.append((f"alloc_{row}_{i + 1}", (sl["alloc"].start + 6 * i + r,), unit,
                          f"rotor {i + 1} body {what} {row[1]} per unit command (allocation)"))
    specs.append(("mass", (sl["mass"].start,), "kg", "mass"))
    specs.append(("g", (sl["g"].start,), "m/s2", "gravity (acts along +z, NED)"))
    base = sl["inertia"].start
    for name, (r, c) in _INERTIA.items():
        idx = (base + 3 * r + c,) if r == c else (base + 3 * r + c, base + 3 * c + r)
        specs.append((name, idx, "kg.m2", f"inertia tensor entry ({r + 1},{c + 1}) about the CG, body axes"))
    if physics is Physics.REALISTIC:
        specs += [("omega_max", (sl["omega_max"].start,), "rad/s", "rotor speed at full command"),
                  ("tau", (sl["tau"].start,), "s", "motor time constant"),
                  ("kx", (sl["kx"].start,), "1/rad", "body-x rotor drag (specific force per speed per rad/s)"),
                  ("ky", (sl["ky"].start,), "1/rad", "body-y rotor drag (specific force per speed per rad/s)")]
    return specs


def derived_output_names(physics: Physics, n: int) -> tuple[str, ...]:
    if physics is Physics.REALISTIC:
        return ("phi", "theta", "psi")
    return ("qw", "qx", "qy", "qz") + tuple(f"omega{i + 1}" for i in range(n))


def build_layout(airframe: Airframe, config: PhysicsConfig, model_exchange: bool) -> FmuLayout:
    """The variable table of an FMU for this body and physics."""
    physics, n = config.physics, airframe.n_rotors
    names = state_names(physics, n)
    x0 = initial_state(physics, n)
    p0 = param_vector(airframe, config)
    rows: list[FmuVariable] = []
    blocks = {}

    def block(key, items):
        blocks[key] = (len(rows), len(items))
        for make in items:
            rows.append(make(len(rows)))

    def state(k, name):
        unit = _UNITS.get(name, "rad/s")
        desc = _DESCRIPTIONS.get(name, f"rotor {name[5:]} speed")
        return lambda vr: FmuVariable(name, vr, "output", "continuous", "exact", float(x0[k]), unit, desc)

    block("state", [state(k, nm) for k, nm in enumerate(names)])

    def derived(name):
        if name.startswith("omega"):
            return lambda vr: FmuVariable(name, vr, "output", "constant", "exact", 0.0, "rad/s",
                                          f"rotor {name[5:]} speed: not modelled by paper physics, always 0")
        return lambda vr: FmuVariable(name, vr, "output", "continuous", "calculated", None,
                                      _UNITS[name], _DESCRIPTIONS[name])

    block("output", [derived(nm) for nm in derived_output_names(physics, n)])
    block("u", [lambda vr, i=i: FmuVariable(f"u{i + 1}", vr, "input", "continuous", None, 0.0, "1",
                                            f"motor {i + 1} command (normalised thrust, in [0, 1])",
                                            min=0.0, max=1.0) for i in range(n)])
    wind = physics is Physics.REALISTIC
    block("wind", [lambda vr, nm=nm: FmuVariable(nm, vr, "input", "continuous", None, 0.0, "m/s",
                                                 f"wind velocity {nm[-1].upper()} (NED), held over a step")
                   for nm in (WIND_NAMES if wind else ())])
    block("param", [lambda vr, s=s: FmuVariable(s[0], vr, "parameter", "fixed", "exact",
                                                float(p0[s[1][0]]), s[2], s[3], targets=s[1])
                    for s in parameter_specs(physics, n)])
    first = blocks["state"][0]
    derivs = [lambda vr, k=k, nm=nm: FmuVariable(f"der({nm})", vr, "local", "continuous", "calculated",
                                                 None, None, f"time derivative of {nm}",
                                                 derivative_of=first + k)
              for k, nm in enumerate(names)] if model_exchange else []
    block("deriv", derivs)
    return FmuLayout(tuple(rows), blocks, len(names), n, p0.size, p0, x0)


# ---- CasADi functions -------------------------------------------------------------------------
def euler_from_quaternion(q):
    """ZYX roll, pitch, yaw of the (normalised) quaternion q = (w, x, y, z), symbolic (3,)."""
    qn = q / ca.sqrt(ca.sumsqr(q))
    w, x, y, z = qn[0], qn[1], qn[2], qn[3]
    phi = ca.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    theta = ca.asin(ca.fmin(ca.fmax(2 * (w * y - z * x), -1), 1))
    psi = ca.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return ca.vertcat(phi, theta, psi)


def quaternion_from_euler(phi, theta, psi):
    """Quaternion (w, x, y, z) of R = Rz(psi) Ry(theta) Rx(phi), symbolic (4,)."""
    cf, sf = ca.cos(phi / 2), ca.sin(phi / 2)
    ct, st = ca.cos(theta / 2), ca.sin(theta / 2)
    cp, sp = ca.cos(psi / 2), ca.sin(psi / 2)
    return ca.vertcat(cf * ct * cp + sf * st * sp, sf * ct * cp - cf * st * sp,
                      cf * st * cp + sf * ct * sp, cf * ct * sp - sf * st * cp)


def fmu_functions(config: PhysicsConfig, n: int, prefix: str) -> dict[str, ca.Function]:
    """The FMU's CasADi functions named `<prefix>step`, `<prefix>deriv`, `<prefix>outputs`."""
    physics = config.physics
    F = discrete_step(config, n)
    f = continuous_dynamics(physics, n)
    x = ca.SX.sym("x", F.size1_in(0))
    u = ca.SX.sym("u", n)
    p = ca.SX.sym("p", ParamLayout(n).size)
    w = ca.SX.sym("w", 3)
    if physics is Physics.REALISTIC:
        x_air = ca.vertcat(x[0:3], x[3:6] - w, x[6:])
        xn = F(x_air, u, p)
        x_next = ca.vertcat(xn[0:3] + config.dt * w, xn[3:6] + w, xn[6:])
        xd = f(x_air, u, p)
        outputs = euler_from_quaternion(x[6:10])
    else:  # no aerodynamics: wind has no effect, and there is no wind input
        x_next = F(x, u, p)
        xd = f(x, u, p)
        outputs = ca.vertcat(quaternion_from_euler(x[6], x[7], x[8]), ca.DM.zeros(n))
    xdot = ca.vertcat(x[3:6], xd[3:])
    dense = ca.densify  # the C wrapper reads every entry of every output
    return {
        "step": ca.Function(f"{prefix}step", [x, u, p, w], [dense(x_next)], ["x", "u", "p", "w"], ["x_next"]),
        "deriv": ca.Function(f"{prefix}deriv", [x, u, p, w], [dense(xdot)], ["x", "u", "p", "w"], ["xdot"]),
        "outputs": ca.Function(f"{prefix}outputs", [x], [dense(outputs)], ["x"], ["y"]),
    }


__all__ = ["FmuLayout", "FmuVariable", "build_layout", "derived_output_names",
           "euler_from_quaternion", "fmu_functions", "parameter_specs", "quaternion_from_euler"]
